"""Rigs on the simulated rover: the factories ``record --sim`` and ``repeat --sim [--hil]`` use.

The same factories serve the CLI, the tests and the benchmarks, so a pass is
wired in one place whatever runs it. Each is a context manager that closes
what it opened (the simavr harness and its pty for ``--hil``).
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from teachrepeat.geo import UtmZone
from teachrepeat.profile import Profile
from teachrepeat.runtime.options import SimOptions
from teachrepeat.runtime.rig import Rig
from teachrepeat.sim.session import hil_repeat_session, load_scenario, repeat_session, teach_session


def truth_row(world) -> dict:
    """The run log's ``true_*`` columns for the world now (rounded as the log writes them)."""
    tp = world.truth()
    return {"true_easting_m": round(tp.easting_m, 4), "true_northing_m": round(tp.northing_m, 4),
            "true_heading_rad": round(tp.heading_rad, 5),
            "true_articulation_deg": round(math.degrees(tp.articulation_rad), 3),
            "true_speed_mps": round(tp.speed_mps, 4),
            "true_roll_deg": round(math.degrees(tp.roll_rad), 3),
            "true_pitch_deg": round(math.degrees(tp.pitch_rad), 3)}


def sim_base(world):
    """The simulated base station now (``teachrepeat.devices.ntrip.BaseStation``): the profile's
    ``[sim] base_*`` point, moved by any active ``base_moved`` event, as RTCM 1006 would give it."""
    from teachrepeat.devices.ntrip import BaseStation, ecef_from_lla_m, ecef_shift_m

    sim = world.profile.sim
    x, y, z = ecef_from_lla_m(sim.base_lat_deg, sim.base_lon_deg, sim.base_height_m)
    dx, dy, dz = ecef_shift_m(sim.base_lat_deg, sim.base_lon_deg, *world.gnss.base_shift_m)
    return BaseStation(sim.base_station_id, (x + dx, y + dy, z + dz), 0.0)


def sim_base_header(profile: Profile) -> str:
    """The ``base_station`` header line a teach on the simulator records (the base unmoved), for a
    path built without a teach: ``repeat`` refuses a path that names no base."""
    from teachrepeat.devices.ntrip import BaseStation, ecef_from_lla_m

    sim = profile.sim
    return BaseStation(sim.base_station_id, ecef_from_lla_m(sim.base_lat_deg, sim.base_lon_deg,
                                                            sim.base_height_m), 0.0).header_text()


@contextmanager
def sim_teach_rig(profile: Profile, sim: SimOptions) -> Iterator[Rig]:
    """A scripted person drives the route (``sim.route_file``, else the paper's field) while fixes stream."""
    from teachrepeat.logs import read_table
    from teachrepeat.sim.routes import densify, load_route, paper_field_route

    if sim.route_file is None:
        zone, e, n = paper_field_route()
    else:
        zone, e, n = load_route(read_table(sim.route_file, required=("lat_deg", "lon_deg")))
        e, n = densify(e, n, 0.1)
    scenario = load_scenario(sim.scenario_file) if sim.scenario_file else None
    world, clock, gnss, operator = teach_session(profile, sim.seed, zone, e, n, scenario, sim.realtime)
    rig = Rig(gnss=gnss, clock=clock, kind="sim", zone=zone, world=world,
              done=lambda: operator.done and abs(world.physics.v) < 0.01,
              time_limit_s=max(600.0, 10.0 * operator.length_m), base=lambda: sim_base(world))
    try:
        yield rig
    finally:
        gnss.close()


def field_origin(taught) -> tuple[float, float]:
    """Where a scenario's ``[field]`` is placed from for a pass on ``taught`` (the path as taught, the
    file): its first point (easting_m, northing_m), also for a ``--reverse`` pass, a ``--join`` or a
    ``--resume``, so the ground lies where it lay at the teach whatever the pass starts from."""
    return float(taught.path.easting_m[0]), float(taught.path.northing_m[0])


def start_on_path(taught, lateral_offset_m: float = 0.0) -> tuple[float, float, float]:
    """Where the simulated rover is placed for a pass: at the path's first point, facing along it,
    ``lateral_offset_m`` to its left (easting_m, northing_m, heading_rad)."""
    p = taught.path
    h = float(p.heading_rad[0])
    return (float(p.easting_m[0]) - lateral_offset_m * math.sin(h),
            float(p.northing_m[0]) + lateral_offset_m * math.cos(h), h)


def start_at(taught, s_m: float = 0.0, lateral_offset_m: float = 0.0,
             heading_off_deg: float = 0.0) -> tuple[float, float, float]:
    """The simulated rover placed at arc length ``s_m`` of the path, ``lateral_offset_m`` to its left, facing
    ``heading_off_deg`` left of its direction there (easting_m, northing_m, heading_rad). Only where it
    stands: the estimator, the sensors and the drive start as for any pass."""
    import numpy as np

    from teachrepeat.geo import wrap_pi

    # The simulator's own reading of the path's points (not path.py's projection, which the pass uses):
    # the point at s_m on the polyline, facing along the chord it lies on.
    p = taught.path
    s = np.asarray(p.s_m, dtype=float)
    i = int(np.clip(np.searchsorted(s, s_m, side="right") - 1, 0, len(s) - 2))
    f = (min(max(s_m, s[0]), s[-1]) - s[i]) / (s[i + 1] - s[i])
    de, dn = float(p.easting_m[i + 1] - p.easting_m[i]), float(p.northing_m[i + 1] - p.northing_m[i])
    e, n, h = float(p.easting_m[i]) + f * de, float(p.northing_m[i]) + f * dn, math.atan2(dn, de)
    return (e - lateral_offset_m * math.sin(h), n + lateral_offset_m * math.cos(h),
            float(wrap_pi(h + math.radians(heading_off_deg))))


def start_at_end(taught) -> tuple[float, float, float]:
    """Where the simulated rover is placed for a ``--reverse`` pass: at the path's last point, facing back
    along the chord to the point before it (the simulator's own reading of the points, as :func:`start_at`)."""
    p = taught.path
    e, n = float(p.easting_m[-1]), float(p.northing_m[-1])
    return e, n, math.atan2(float(p.northing_m[-2]) - n, float(p.easting_m[-2]) - e)


def sim_start(taught, sim: SimOptions, resumed=None, reverse: bool = False) -> tuple[float, float, float]:
    """Where a pass's simulated rover stands: ``--sim-start-*`` when given; else, for ``--resume``, the resumed
    log's last true pose (where that pass left it; ``runtime/join.py`` Resumed); else the path's start, which
    for a ``--reverse`` pass is the taught path's end, facing along the reversed path (:func:`start_at_end`).

    ``taught`` is the path as taught (the file), also for ``reverse``: then ``--sim-start-s-m`` and
    ``--sim-start-offset-m`` are measured along and to the left of the reversed path, from the taught end."""
    if sim.placed:
        s, off, dh = sim.start_s_m or 0.0, sim.start_offset_m or 0.0, sim.start_heading_deg or 0.0
        if not reverse:
            return start_at(taught, s, off, dh)
        from teachrepeat.geo import wrap_pi

        e, n, h = start_at(taught, taught.path.length_m - s, -off, dh)
        return e, n, float(wrap_pi(h + math.pi))
    if resumed is not None and resumed.true_pose is not None:
        return resumed.true_pose
    return start_at_end(taught) if reverse else start_on_path(taught)


def hil_files(sim: SimOptions) -> tuple[str, str]:
    """The firmware ELF and the harness for ``--hil``: as given, else those built in this checkout.

    The checkout's ``firmware/build/`` comes first: a ``tr_harness`` lying in
    whatever directory the command happens to run from is not the one built
    for this firmware.
    """
    def default(name: str) -> str:
        beside = Path(__file__).resolve().parents[2] / "firmware" / "build" / name
        here = Path("firmware/build") / name
        return str(beside if beside.exists() or not here.exists() else here)

    return sim.hil_elf or default("teachrepeat_nav.elf"), sim.hil_harness or default("tr_harness")


@contextmanager
def sim_repeat_rig(profile: Profile, start: tuple[float, float, float], zone: UtmZone,
                   sim: SimOptions, harness_stderr: str | None = None,
                   field_origin: tuple[float, float] | None = None) -> Iterator[Rig]:
    """The simulated rover placed at ``start`` (easting_m, northing_m, heading_rad) for a pass.

    ``field_origin``: the path's first point (:func:`field_origin`), from which a scenario's ``[field]``
    patches are placed; None: ``start`` (the same point for a pass started on the path).

    With ``sim.hil`` the real firmware ELF runs on the simulated ATmega2560
    (``teachrepeat.sim.hil``) and closes the articulation loop; the harness is
    ended on every exit path.
    """
    scenario = load_scenario(sim.scenario_file) if sim.scenario_file else None
    if sim.hil:
        elf, harness = hil_files(sim)
        with hil_repeat_session(profile, sim.seed, zone, start, elf, harness, scenario, sim.realtime,
                                harness_stderr, field_origin) as (world, clock, gnss, ctrl):
            yield Rig(gnss=gnss, clock=clock, controller=ctrl, kind="hil", truth_row=lambda: truth_row(world),
                      zone=zone, world=world, base=lambda: sim_base(world))
        return
    world, clock, gnss, ctrl = repeat_session(profile, sim.seed, zone, start, scenario, sim.realtime, field_origin)
    try:
        yield Rig(gnss=gnss, clock=clock, controller=ctrl, kind="sim", truth_row=lambda: truth_row(world),
                  zone=zone, world=world, base=lambda: sim_base(world))
    finally:
        gnss.close()
        ctrl.close()
