"""Service functions behind the CLI: each builds the ports for one job and runs it.

The CLI calls exactly one of these; they choose between the simulator and the
serial devices, and nothing below them knows which it got.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from teachrepeat.errors import InputFileError
from teachrepeat.profile import Profile


def _scenario(file: str | None):
    if file is None:
        return None
    from teachrepeat.sim.session import load_scenario

    return load_scenario(file)


def record_sim(profile: Profile, out_file: str, seed: int, route_file: str | None, min_quality: str,
               min_spacing_m: float, duration_s: float | None, scenario_file: str | None = None,
               realtime: bool = False, progress: Callable | None = None):
    """Teach on the simulated rover: the scripted person drives the route while fixes are recorded."""
    from teachrepeat.logs import read_table
    from teachrepeat.runtime.recorder import record
    from teachrepeat.sim.routes import densify, load_route, paper_field_route
    from teachrepeat.sim.session import teach_session

    if route_file is None:
        zone, e, n = paper_field_route()
    else:
        zone, e, n = load_route(read_table(route_file, required=("lat_deg", "lon_deg")))
        e, n = densify(e, n, 0.1)
    world, clock, gnss, operator = teach_session(profile, seed, zone, e, n, _scenario(scenario_file), realtime)
    limit = duration_s if duration_s is not None else max(600.0, 10.0 * operator.length_m)
    summary = record(gnss, clock, out_file, min_quality, min_spacing_m, limit, zone,
                     stop_when=lambda: operator.done and abs(world.physics.v) < 0.01, progress=progress)
    if duration_s is None and not operator.done:
        summary.ended_by = f"time limit {limit:g} s (the simulated person did not reach the route's end)"
    return summary


def record_gnss(profile: Profile, out_file: str, port: str, baud: int, min_quality: str, min_spacing_m: float,
                duration_s: float | None, progress: Callable | None = None):
    """Teach with a real receiver on a serial device."""
    from teachrepeat.devices.serial import SerialPort
    from teachrepeat.runtime.ports import MonotonicClock
    from teachrepeat.runtime.recorder import record

    source = SerialPort(port, baud, "GNSS receiver")
    try:
        return record(source, MonotonicClock(), out_file, min_quality, min_spacing_m, duration_s, progress=progress)
    finally:
        source.close()


def spline(profile: Profile, waypoints_file: str, out_file: str, spacing_m: float, smoothing_m: float):
    """Waypoints to a path at the reference point (the antenna's lever arm taken off)."""
    from teachrepeat.pathio import spline_waypoints

    a = profile.antenna
    return spline_waypoints(waypoints_file, out_file, spacing_m, smoothing_m, a.ahead_of_front_axle_m, a.left_of_centre_m)


def _runner(profile, path_file, log_file, tracker_name, rate_hz, lookahead_m, k, speed_mps):
    from teachrepeat.control.trackers import make_tracker, tracker_rate_hz
    from teachrepeat.pathio import load_path

    path, zone = load_path(path_file)
    if Path(log_file).resolve() == Path(path_file).resolve():
        raise InputFileError("--log would overwrite the path file; choose another name")
    name = tracker_name or profile.control.tracker
    tracker = make_tracker(name, profile, lookahead_m, k)
    rate = tracker_rate_hz(name, profile) if rate_hz is None else rate_hz
    speed = profile.control.target_speed_mps if speed_mps is None else speed_mps
    return path, zone, tracker, rate, speed


def repeat_sim(profile: Profile, path_file: str, log_file: str, seed: int, tracker_name: str | None = None,
               rate_hz: float | None = None, lookahead_m: float | None = None, k: float | None = None,
               speed_mps: float | None = None, scenario_file: str | None = None, realtime: bool = False,
               progress: Callable | None = None):
    """An autonomous pass on the simulated rover, placed at the path's start."""
    from teachrepeat.runtime.loop import PassRunner
    from teachrepeat.sim.session import repeat_session

    path, zone, tracker, rate, speed = _runner(profile, path_file, log_file, tracker_name, rate_hz, lookahead_m, k, speed_mps)
    start = (float(path.easting_m[0]), float(path.northing_m[0]), float(path.heading_rad[0]))
    world, clock, gnss, ctrl = repeat_session(profile, seed, zone, start, _scenario(scenario_file), realtime)
    return PassRunner(profile, path, zone, gnss, ctrl, clock, log_file, tracker, rate, speed,
                      truth=world.truth, progress=progress).run()


def hil_files(elf: str | None, harness: str | None) -> tuple[str, str]:
    """The firmware ELF and the harness for ``--hil``: as given, else ``firmware/build/`` here or
    beside the installed package (a source checkout)."""
    def default(name: str) -> str:
        here = Path("firmware/build") / name
        if here.exists():
            return str(here)
        beside = Path(__file__).resolve().parents[2] / "firmware" / "build" / name
        return str(beside if beside.exists() else here)

    return elf or default("teachrepeat_nav.elf"), harness or default("tr_harness")


def repeat_hil(profile: Profile, path_file: str, log_file: str, seed: int, elf: str | None = None,
               harness: str | None = None, tracker_name: str | None = None, rate_hz: float | None = None,
               lookahead_m: float | None = None, k: float | None = None, speed_mps: float | None = None,
               scenario_file: str | None = None, realtime: bool = False, progress: Callable | None = None,
               harness_stderr: str | None = None):
    """An autonomous pass on the simulated rover with the REAL firmware closing the articulation loop.

    The built ELF runs on the simulated ATmega2560 (tr_harness, libsimavr, lockstep with the
    simulated clock); the host speaks to it over the harness's pty as a serial port; the relay pins
    and the swashplate pulse drive the simulated hydraulics, which feed back the pot voltage and the
    encoder edges (teachrepeat.sim.hil). The harness is ended on every exit path.
    """
    from teachrepeat.runtime.loop import PassRunner
    from teachrepeat.sim.session import hil_repeat_session

    elf, harness = hil_files(elf, harness)
    path, zone, tracker, rate, speed = _runner(profile, path_file, log_file, tracker_name, rate_hz, lookahead_m, k, speed_mps)
    start = (float(path.easting_m[0]), float(path.northing_m[0]), float(path.heading_rad[0]))
    with hil_repeat_session(profile, seed, zone, start, elf, harness, _scenario(scenario_file), realtime,
                            harness_stderr) as (world, clock, gnss, ctrl):
        return PassRunner(profile, path, zone, gnss, ctrl, clock, log_file, tracker, rate, speed,
                          truth=world.truth, progress=progress).run()


def repeat_devices(profile: Profile, path_file: str, log_file: str, gnss_port: str, gnss_baud: int,
                   controller_port: str, controller_baud: int, tracker_name: str | None = None,
                   rate_hz: float | None = None, lookahead_m: float | None = None, k: float | None = None,
                   speed_mps: float | None = None, progress: Callable | None = None):
    """An autonomous pass on the real rover: receiver and navigation controller on serial devices."""
    from teachrepeat.runtime.loop import PassRunner
    from teachrepeat.devices.serial import SerialPort
    from teachrepeat.runtime.ports import MonotonicClock

    path, zone, tracker, rate, speed = _runner(profile, path_file, log_file, tracker_name, rate_hz, lookahead_m, k, speed_mps)
    gnss = SerialPort(gnss_port, gnss_baud, "GNSS receiver")
    try:
        ctrl = SerialPort(controller_port, controller_baud, "navigation controller")
    except Exception:
        gnss.close()
        raise
    try:
        return PassRunner(profile, path, zone, gnss, ctrl, MonotonicClock(), log_file, tracker, rate, speed,
                          progress=progress).run()
    finally:
        gnss.close()
        ctrl.close()


