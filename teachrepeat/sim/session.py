"""Builds simulated sessions: a world, its clock and its ports, from a profile and a seed."""

from __future__ import annotations

import math
import tomllib
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teachrepeat.errors import InputFileError, ProfileError
from teachrepeat.geo import UtmZone
from teachrepeat.profile import Profile, with_sim_overlay
from teachrepeat.sim.operator import ScriptedOperator
from teachrepeat.sim.world import SimClock, SimControllerPort, SimEvent, SimGnssPort, SimWorld

EVENT_KINDS = ("gnss_outage", "fix", "slip")


@dataclass(frozen=True)
class Scenario:
    """A ``--sim-scenario`` file: a ``[sim]`` overlay and scheduled ``[[events]]``."""

    sim_overlay: dict
    events: tuple[SimEvent, ...]
    source: str = ""


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML; every problem reported at once."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputFileError(f"{p}: no such scenario file") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputFileError(f"{p}: cannot read scenario ({exc})") from None
    problems = []
    for k in data:
        if k not in ("sim", "events", "name", "description"):
            problems.append(f"unknown key {k!r} (expected [sim], [[events]], name, description)")
    events = []
    for i, ev in enumerate(data.get("events", [])):
        where = f"events[{i}]"
        if not isinstance(ev, dict):
            problems.append(f"{where}: must be a table")
            continue
        kind = ev.get("kind")
        if kind not in EVENT_KINDS:
            problems.append(f"{where}: kind {kind!r} is not one of {', '.join(EVENT_KINDS)}")
            continue
        allowed = {"kind", "start_s", "duration_s"} | ({"quality"} if kind == "fix" else set()) | ({"ratio"} if kind == "slip" else set())
        for k in ev:
            if k not in allowed:
                problems.append(f"{where}: unknown key {k!r} for kind {kind!r}")
        start, dur = ev.get("start_s"), ev.get("duration_s")
        if not isinstance(start, (int, float)) or isinstance(start, bool) or start < 0:
            problems.append(f"{where}: start_s must be a number of seconds >= 0")
            continue
        if not isinstance(dur, (int, float)) or isinstance(dur, bool) or dur <= 0:
            problems.append(f"{where}: duration_s must be a number of seconds > 0")
            continue
        quality, ratio = "", 0.0
        if kind == "fix":
            quality = ev.get("quality", "")
            if quality not in ("rtk-fixed", "rtk-float", "dgps", "single"):
                problems.append(f"{where}: quality must be rtk-fixed, rtk-float, dgps or single")
                continue
        if kind == "slip":
            ratio = ev.get("ratio")
            if not isinstance(ratio, (int, float)) or isinstance(ratio, bool) or not 0.0 <= ratio < 0.9:
                problems.append(f"{where}: ratio must be a fraction in [0, 0.9)")
                continue
        events.append(SimEvent(kind, float(start), float(dur), quality, float(ratio)))
    overlay = data.get("sim", {})
    if not isinstance(overlay, dict):
        problems.append("[sim] must be a table")
        overlay = {}
    if problems:
        raise ProfileError(problems, str(p))
    return Scenario(overlay, tuple(events), str(p))


def apply_scenario(profile: Profile, scenario: Scenario | None) -> Profile:
    if scenario is None or not scenario.sim_overlay:
        return profile
    return with_sim_overlay(profile, scenario.sim_overlay, scenario.source)


def teach_session(profile: Profile, seed: int, zone: UtmZone, route_e: np.ndarray, route_n: np.ndarray,
                  scenario: Scenario | None = None, realtime: bool = False):
    """A simulated person driving the route: returns (world, clock, gnss_port, operator)."""
    profile = apply_scenario(profile, scenario)
    heading = math.atan2(route_n[min(5, len(route_n) - 1)] - route_n[0], route_e[min(5, len(route_e) - 1)] - route_e[0])
    # The person starts with the front axle on the route's first point.
    start = (route_e[0], route_n[0], heading)
    world = SimWorld(profile, seed, start, zone, scenario.events if scenario else ())
    operator = ScriptedOperator(profile, route_e, route_n, world.rng_driver)
    world.driver = operator
    return world, SimClock(world, realtime), SimGnssPort(world), operator


def repeat_session(profile: Profile, seed: int, zone: UtmZone, start: tuple[float, float, float],
                   scenario: Scenario | None = None, realtime: bool = False):
    """An autonomous pass on the simulated rover: returns (world, clock, gnss_port, controller_port)."""
    profile = apply_scenario(profile, scenario)
    world = SimWorld(profile, seed, start, zone, scenario.events if scenario else ())
    return world, SimClock(world, realtime), SimGnssPort(world), SimControllerPort(world)


@contextmanager
def hil_repeat_session(profile: Profile, seed: int, zone: UtmZone, start: tuple[float, float, float],
                       elf: str | Path, harness: str | Path, scenario: Scenario | None = None,
                       realtime: bool = False, stderr_path: str | None = None):
    """An autonomous pass with the real firmware ELF on the simulated chip, the rest of the rover simulated.

    A context manager yielding (world, clock, gnss_port, controller_port): the
    controller port is the chip's pseudo-terminal opened as a
    :class:`~teachrepeat.runtime.ports.SerialPort`, with the world's IMU
    sentences merged in (:mod:`teachrepeat.sim.hil`). The harness process
    ends, and the pty closes, however the block is left.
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
            return HilFirmware(chip, link, world._ideal_adc, world._encoder_counts, rng,
                               profile.sim.pot_noise_count, profile.controller.swash_neutral_pct)

        world = SimWorld(profile, seed, start, zone, scenario.events if scenario else (), firmware=firmware)
        yield world, SimClock(world, realtime), SimGnssPort(world), HilControllerPort(world.firmware, world)
    finally:
        if link is not None:
            link.close()
        chip.close()
