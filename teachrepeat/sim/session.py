"""Builds simulated sessions: a world, its clock and its ports, from a profile and a seed."""

from __future__ import annotations

import math
import tomllib
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teachrepeat.devices.nmea import MIN_QUALITY_NAMES
from teachrepeat.errors import InputFileError, ProfileError
from teachrepeat.geo import UtmZone
from teachrepeat.profile import Profile, Sim, build_section, file_kind, toml_kind, with_sim_overlay
from teachrepeat.sim.operator import ScriptedOperator
from teachrepeat.sim.physics import Field, Patch
from teachrepeat.sim.world import SimClock, SimControllerPort, SimEvent, SimGnssPort, SimWorld

EVENT_KINDS = ("gnss_outage", "fix", "slip", "pot_stuck", "estop", "encoder_glitch", "controller_reset", "valve_stuck",
               "corrections_outage", "base_moved")

#: Each kind's own keys beside ``kind`` and ``start_s``.
_EVENT_KEYS = {"gnss_outage": (), "fix": ("quality",), "slip": ("ratio",), "pot_stuck": ("adc",), "estop": (),
               "encoder_glitch": ("counts", "wheel"), "controller_reset": (), "valve_stuck": ("side",),
               "corrections_outage": (), "base_moved": ("east_m", "north_m")}
#: Kinds whose ``duration_s`` may be left out: the fault then lasts for the rest of the run.
_OPEN_ENDED = ("pot_stuck", "encoder_glitch", "valve_stuck", "corrections_outage", "base_moved")
#: Farthest a ``base_moved`` event may move the base along each axis, m (a base set up on another mark).
MAX_BASE_MOVE_M = 1000.0
#: The shortest e-stop press the simulator is sure to see: it samples the input every physics
#: step (5 ms at the default 200 Hz), so a press of two steps cannot fall between samples.
MIN_ESTOP_S = 0.01
#: Steepest ``[field] cross_slope_deg``, degrees: beyond it a rover of this size does not work a field
#: across the slope (and the creep's linear tyre model no longer holds).
MAX_CROSS_SLOPE_DEG = 20.0
#: Farthest a ``[[field.patch]]`` centre may lie from the path's first point along each axis, m.
MAX_PATCH_OFFSET_M = 5000.0
#: Largest ``[[field.patch]]`` radius, m.
MAX_PATCH_RADIUS_M = 500.0
#: Lowest ``[[field.patch]]`` traction, fraction of nominal grip: below it the ground is not driven
#: (and slip, understeer and creep, which divide by it, would be unbounded).
MIN_TRACTION = 0.05
#: The keys of ``[field]`` and of each ``[[field.patch]]``, with their units (docs/design.md §7).
FIELD_KEYS = {"cross_slope_deg": "the plane's slope, degrees",
              "downhill_heading_deg": "compass heading of the fall line, degrees clockwise from north",
              "patch": "patches of lower traction, an array of tables [[field.patch]]"}
PATCH_KEYS = {"east_m": "centre east of the path's first point, m", "north_m": "centre north of it, m",
              "radius_m": "radius, m", "traction": "grip as a fraction of nominal, (0, 1]"}


@dataclass(frozen=True)
class Scenario:
    """A ``--sim-scenario`` file: a ``[sim]`` overlay, scheduled ``[[events]]`` and a ``[field]``.

    ``field`` is the ground fixed in place (None: the level field of the rolling waves alone); its
    patches are placed from the path's first point, which the sessions below are given.
    """

    sim_overlay: dict
    events: tuple[SimEvent, ...]
    source: str = ""
    field: Field | None = None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML; every problem reported at once."""
    p = Path(path)
    expected = "expected a scenario ([sim] overlay, [[events]] and [field], as in profiles/scenarios/)"
    try:
        text = p.read_text(encoding="utf-8")
        data = tomllib.loads(text)
    except FileNotFoundError:
        raise InputFileError(f"{p}: no such scenario file") from None
    except tomllib.TOMLDecodeError as exc:
        other = file_kind(text)
        raise InputFileError(f"{p}: this is {other}, {expected}" if other
                             else f"{p}: cannot read scenario ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(f"{p}: cannot read scenario ({exc})") from None
    if toml_kind(data) == "rover profile":  # one line, not one per profile section
        raise InputFileError(f"{p}: this is a rover profile, {expected}")
    problems = []
    for k in data:
        if k not in ("sim", "events", "field", "name", "description"):
            problems.append(f"unknown key {k!r} (expected [sim], [[events]], [field], name, description)")
    events, tables = [], data.get("events", [])
    if not isinstance(tables, list):
        problems.append("events must be an array of tables ([[events]])")
        tables = []
    for i, ev in enumerate(tables):
        event = _event(f"events[{i}]", ev, problems)
        if event is not None:
            events.append(event)
    overlay = data.get("sim", {})
    if not isinstance(overlay, dict):
        problems.append("[sim] must be a table")
        overlay = {}
    # The overlay's keys checked here too (known, type, range), not only when it is applied, so that
    # one load lists the events' problems and the overlay's together. Applying it checks them again.
    build_section(Sim, overlay, "sim", problems)
    field = _field(data["field"], problems) if "field" in data else None
    if problems:
        raise ProfileError(problems, str(p))
    return Scenario(overlay, tuple(events), str(p), field)


def _field(table, problems: list[str]) -> Field | None:
    """The ``[field]`` table to a :class:`Field`; its problems appended, one line each, with the key's unit."""
    if not isinstance(table, dict):
        problems.append("[field] must be a table")
        return None
    n_before = len(problems)
    for k in table:
        if k not in FIELD_KEYS:
            problems.append(f"field: unknown key {k!r} (expected {', '.join(FIELD_KEYS)})")
    slope, heading = table.get("cross_slope_deg", 0.0), table.get("downhill_heading_deg")
    if not _number(slope) or not 0.0 <= slope <= MAX_CROSS_SLOPE_DEG:
        problems.append(f"field: cross_slope_deg must be a number of degrees in [0, {MAX_CROSS_SLOPE_DEG:g}]")
    if heading is None:
        if _number(slope) and slope > 0:
            problems.append("field: downhill_heading_deg (compass heading of the fall line, degrees clockwise "
                            "from north) is needed with a cross_slope_deg above 0")
        heading = 0.0
    elif not _number(heading) or not 0.0 <= heading < 360.0:
        problems.append("field: downhill_heading_deg must be a compass heading in degrees, [0, 360)")
    tables = table.get("patch", [])
    if not isinstance(tables, list):
        problems.append("field: patch must be an array of tables ([[field.patch]])")
        tables = []
    patches = []
    for i, q in enumerate(tables):
        where = f"field.patch[{i}]"
        if not isinstance(q, dict):
            problems.append(f"{where}: must be a table")
            continue
        for k in q:
            if k not in PATCH_KEYS:
                problems.append(f"{where}: unknown key {k!r} (expected {', '.join(PATCH_KEYS)})")
        values = {k: q.get(k) for k in PATCH_KEYS}
        for k in ("east_m", "north_m"):
            if not _number(values[k]) or abs(values[k]) > MAX_PATCH_OFFSET_M:
                problems.append(f"{where}: {k} must be a number of metres from the path's first point, within "
                                f"+-{MAX_PATCH_OFFSET_M:g}")
        if not _number(values["radius_m"]) or not 0.0 < values["radius_m"] <= MAX_PATCH_RADIUS_M:
            problems.append(f"{where}: radius_m must be a number of metres in (0, {MAX_PATCH_RADIUS_M:g}]")
        if not _number(values["traction"]) or not MIN_TRACTION <= values["traction"] <= 1.0:
            problems.append(f"{where}: traction must be a fraction of nominal grip in [{MIN_TRACTION:g}, 1]")
        patches.append(values)
    if len(problems) > n_before:
        return None
    return Field(float(slope), float(heading), tuple(Patch(*(float(v[k]) for k in PATCH_KEYS)) for v in patches))


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _event(where: str, ev, problems: list[str]) -> SimEvent | None:
    """One ``[[events]]`` table to a :class:`SimEvent`; its problems appended, one line each."""
    if not isinstance(ev, dict):
        problems.append(f"{where}: must be a table")
        return None
    kind = ev.get("kind")
    if kind not in EVENT_KINDS:
        problems.append(f"{where}: kind {kind!r} is not one of {', '.join(EVENT_KINDS)}")
        return None
    n_before = len(problems)
    allowed = {"kind", "start_s", *_EVENT_KEYS[kind]} | (set() if kind == "controller_reset" else {"duration_s"})
    for k in ev:
        if k not in allowed:
            problems.append(f"{where}: unknown key {k!r} for kind {kind!r}")
    start, dur = ev.get("start_s"), ev.get("duration_s", math.inf if kind in _OPEN_ENDED else None)
    if not _number(start) or start < 0:
        problems.append(f"{where}: start_s must be a number of seconds >= 0")
    if kind == "controller_reset":
        dur = 0.0  # an instant: the chip reboots once
    elif kind == "estop":
        if not _number(dur) or dur < MIN_ESTOP_S:
            problems.append(f"{where}: duration_s must be a number of seconds >= {MIN_ESTOP_S:g} for an estop")
    elif not ((_number(dur) or dur == math.inf) and dur > 0):
        problems.append(f"{where}: duration_s must be a number of seconds > 0"
                        + (" (or left out: for the rest of the run)" if kind in _OPEN_ENDED else ""))
    fields: dict = {}
    if kind == "fix":
        fields["quality"] = ev.get("quality", "")
        if fields["quality"] not in MIN_QUALITY_NAMES:
            problems.append(f"{where}: quality must be one of {', '.join(MIN_QUALITY_NAMES)}")
    elif kind == "slip":
        fields["ratio"] = ev.get("ratio")
        if not _number(fields["ratio"]) or not 0.0 <= fields["ratio"] < 0.9:
            problems.append(f"{where}: ratio must be a fraction in [0, 0.9)")
    elif kind == "pot_stuck":
        fields["adc"] = ev.get("adc")
        if not _number(fields["adc"]) or not 0 <= fields["adc"] <= 1023:
            problems.append(f"{where}: adc must be an ADC count in [0, 1023] (0 or 1023: a broken wire)")
    elif kind == "encoder_glitch":
        fields["counts"], fields["wheel"] = ev.get("counts"), ev.get("wheel", "left")
        if not isinstance(fields["counts"], int) or isinstance(fields["counts"], bool) or fields["counts"] == 0:
            problems.append(f"{where}: counts must be a whole number of encoder counts, not 0")
        if fields["wheel"] not in ("left", "right"):
            problems.append(f"{where}: wheel must be left or right")
    elif kind == "valve_stuck":
        fields["side"] = ev.get("side")
        if fields["side"] not in ("left", "right"):
            problems.append(f"{where}: side must be left or right (the valve that stays open)")
    elif kind == "base_moved":
        for k in ("east_m", "north_m"):
            fields[k] = ev.get(k, 0.0)
            if not _number(fields[k]) or abs(fields[k]) > MAX_BASE_MOVE_M:
                problems.append(f"{where}: {k} must be a number of metres within +-{MAX_BASE_MOVE_M:g}")
    if len(problems) > n_before:
        return None
    for k in ("ratio", "adc", "east_m", "north_m"):
        if k in fields:
            fields[k] = float(fields[k])
    return SimEvent(kind, float(start), float(dur), **fields)


def apply_scenario(profile: Profile, scenario: Scenario | None) -> Profile:
    if scenario is None or not scenario.sim_overlay:
        return profile
    return with_sim_overlay(profile, scenario.sim_overlay, scenario.source)


def teach_session(profile: Profile, seed: int, zone: UtmZone, route_e: np.ndarray, route_n: np.ndarray,
                  scenario: Scenario | None = None, realtime: bool = False):
    """A simulated person driving the route: returns (world, clock, gnss_port, operator)."""
    profile = apply_scenario(profile, scenario)
    heading = math.atan2(route_n[min(5, len(route_n) - 1)] - route_n[0], route_e[min(5, len(route_e) - 1)] - route_e[0])
    # The person starts with the front axle on the route's first point, which is the field's origin: the
    # path taught here starts there (to within the person's first metre's weave), so a pass, whose origin
    # is the path's first point, finds the field's patches where the teach did.
    start = (route_e[0], route_n[0], heading)
    world = SimWorld(profile, seed, start, zone, scenario.events if scenario else (),
                     field=scenario.field if scenario else None, field_origin=(float(route_e[0]), float(route_n[0])))
    operator = ScriptedOperator(profile, route_e, route_n, world.rng_driver)
    world.driver = operator
    return world, SimClock(world, realtime), SimGnssPort(world), operator


def repeat_session(profile: Profile, seed: int, zone: UtmZone, start: tuple[float, float, float],
                   scenario: Scenario | None = None, realtime: bool = False,
                   field_origin: tuple[float, float] | None = None):
    """An autonomous pass on the simulated rover: returns (world, clock, gnss_port, controller_port).

    ``field_origin`` (easting_m, northing_m): where the scenario's ``[field]`` patches are placed from,
    the path's first point; None: ``start``, which is that point for a pass started on the path."""
    profile = apply_scenario(profile, scenario)
    world = SimWorld(profile, seed, start, zone, scenario.events if scenario else (),
                     field=scenario.field if scenario else None, field_origin=field_origin)
    return world, SimClock(world, realtime), SimGnssPort(world), SimControllerPort(world)


@contextmanager
def hil_repeat_session(profile: Profile, seed: int, zone: UtmZone, start: tuple[float, float, float],
                       elf: str | Path, harness: str | Path, scenario: Scenario | None = None,
                       realtime: bool = False, stderr_path: str | None = None,
                       field_origin: tuple[float, float] | None = None):
    """An autonomous pass with the real firmware ELF on the simulated chip, the rest of the rover simulated.

    A context manager yielding (world, clock, gnss_port, controller_port): the
    controller port is the chip's pseudo-terminal opened as a
    :class:`~teachrepeat.runtime.ports.SerialPort`, with the world's IMU
    sentences merged in (:mod:`teachrepeat.sim.hil`). The harness process
    ends, and the pty closes, however the block is left. ``field_origin`` as for :func:`repeat_session`.
    """
    from teachrepeat.devices.serial import SerialPort
    from teachrepeat.sim.hil import Harness, HilControllerPort, HilFirmware, check_files

    profile = apply_scenario(profile, scenario)
    check_files(elf, harness)
    chip = Harness(harness, elf, stderr_path)
    link = None
    try:
        link = SerialPort(chip.pty, profile.controller.baud, "simulated navigation controller")

        def firmware(world, rng):
            return HilFirmware(chip, link, world.pot_adc_count, world.encoder_counts, rng,
                               profile.sim.pot_noise_count, profile.controller.swash_neutral_pct, world=world)

        world = SimWorld(profile, seed, start, zone, scenario.events if scenario else (), firmware=firmware,
                         field=scenario.field if scenario else None, field_origin=field_origin)
        yield world, SimClock(world, realtime), SimGnssPort(world), HilControllerPort(world.firmware, world)
    finally:
        if link is not None:
            link.close()
        chip.close()
