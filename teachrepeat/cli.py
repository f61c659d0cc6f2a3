"""``teachrepeat``: teach a path by driving it once, then let the rover repeat it.

Thin by design: parse the options, call one service function, map the
project's error type to one line on stderr and an exit code. Heavy libraries
are imported inside the commands so that ``--help`` answers at once.
"""

from __future__ import annotations

import sys
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from teachrepeat.calibrate.options import COMPASS_MODES, ENCODER_METHODS
from teachrepeat.devices.nmea import MIN_QUALITY_NAMES
from teachrepeat.errors import ExitCode, OptionError, TeachRepeatError

app = typer.Typer(
    name="teachrepeat",
    help=("Teach-and-repeat path following for centre-articulated, hydrostatic-drive rovers.\n\n"
          "Workflow: record (drive the rows once by hand) -> spline (smooth path in UTM metres) -> "
          "repeat (autonomous pass) -> report (cross-track error per row and turn). "
          "Every command runs against a simulated rover with --sim."),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    context_settings=dict(help_option_names=["-h", "--help"]),  # inherited by every command's context
)

DEFAULT_PROFILE = "profiles/mpr.toml"
ProfileOpt = typer.Option(DEFAULT_PROFILE, "--profile", help="Rover profile (TOML).")


def _choices(name: str, values) -> type[Enum]:
    """An Enum of ``values`` (each member's value the name as typed): typer shows them in the help and refuses others."""
    return Enum(name, {v.replace("-", "_"): v for v in values}, type=str)


#: ``--tracker`` choices: the names of control/trackers.py TRACKERS, default first, written out here so that
#: ``repeat --help`` does not import numpy; tests/integration/test_cli_conventions.py keeps them the same.
TRACKER_NAMES = ("preview", "paper", "pure-pursuit", "stanley")

#: The enumerated options' choices, from their tables: ``--min-quality`` from the one FixQuality table
#: (devices/nmea.py), ``--method`` and ``--mode`` from calibrate/options.py. Imported here although heavy
#: imports wait for the commands: both modules need only the standard library.
Quality = _choices("Quality", MIN_QUALITY_NAMES)
Tracker = _choices("Tracker", TRACKER_NAMES)
EncoderMethod = _choices("EncoderMethod", ENCODER_METHODS)
CompassMode = _choices("CompassMode", COMPASS_MODES)
Join = _choices("Join", ("nearest",))


def _profile_file(path: str) -> str:
    """The profile file a command uses: as given, or the packaged one when the default is not here."""
    from teachrepeat.profile import DEFAULT_PROFILE as PACKAGED

    p = Path(path)
    if path == DEFAULT_PROFILE and not p.exists():
        p = PACKAGED  # run from anywhere: fall back to the profile shipped beside the package
    return str(p)


def _profile(path: str):
    from teachrepeat.profile import load_profile

    return load_profile(_profile_file(path))


def _reads(**files) -> tuple[tuple[str, str], ...]:
    """``(what, file)`` of the files a command reads that were given, for the never-overwrite check."""
    return tuple((what.replace("_", " "), str(f)) for what, f in files.items() if f is not None)


_FORCE = typer.Option(False, "--force", help="Write over an existing output file (never over one of the command's inputs).")
_NTRIP = typer.Option(None, "--ntrip", help="RTK corrections from an NTRIP caster, ntrip://USER@HOST:PORT/MOUNTPOINT (NTRIP 1 or 2; port 2101 if left out), written unchanged to the --gnss receiver; the password from TEACHREPEAT_NTRIP_PASSWORD or --ntrip-password-file.")
_NTRIP_PW = typer.Option(None, "--ntrip-password-file", help="With --ntrip: file whose first line is the caster's password (refused unless only its owner may read it: chmod 600).")
_BAUD = typer.Option(None, "--baud", help="With --gnss: the receiver's baud rate (default the profile's [gnss] baud).")
_CONTROLLER_BAUD = typer.Option(None, "--controller-baud", help="With --controller: its baud rate (default the profile's [controller] baud).")
_QUIET = typer.Option(False, "--quiet", help="No live view and no progress lines: only the summary line at the end.")


def _ntrip_options(ntrip: Optional[str], password_file: Optional[Path], serial: bool):
    """``--ntrip`` and its password as :class:`NtripOptions`, or None; only with a real receiver (``--gnss``)."""
    if ntrip is None:
        if password_file is not None:
            raise OptionError("--ntrip-password-file goes with --ntrip")
        return None
    if not serial:
        raise OptionError("--ntrip goes with --gnss PORT: it sends the corrections to that receiver")
    import os

    from teachrepeat.runtime.options import NtripOptions

    return NtripOptions.from_flags(ntrip, _s(password_file), os.environ)


def _err(text: str) -> None:
    typer.echo(text, err=True)


def _show_version(value: bool) -> None:
    if value:
        from teachrepeat.logs import software_version  # the same text every file header carries

        typer.echo(software_version())
        raise typer.Exit(ExitCode.OK)


@app.callback()
def _main_options(
    version: bool = typer.Option(False, "--version", is_eager=True, callback=_show_version,
                                 help="Print the version and exit."),
) -> None:
    """Options of ``teachrepeat`` itself, before the command."""


@app.command()
def record(
    out: Optional[Path] = typer.Option(None, "--out", help="Waypoint CSV to write (default waypoints-DATE-TIME.csv here, so two teaches never collide)."),
    sim: bool = typer.Option(False, "--sim", help="Teach on the simulated rover (a scripted person drives)."),
    route: Optional[Path] = typer.Option(None, "--route", help="With --sim: CSV with lat_deg, lon_deg columns to drive (default: the paper's field)."),
    gnss: Optional[str] = typer.Option(None, "--gnss", help="Serial device of a real receiver, e.g. /dev/ttyACM0."),
    from_file: Optional[Path] = typer.Option(None, "--from-file", help="A receiver log saved earlier (NMEA, e.g. from u-center): read it as fast as the disk allows, through the same reader and gates as --gnss."),
    baud: Optional[int] = _BAUD,
    min_quality: Quality = typer.Option(Quality.rtk_float, "--min-quality", help="Lowest fix kept."),
    min_spacing: float = typer.Option(0.03, "--min-spacing", help="Skip fixes closer than this to the last kept one, m (0 keeps all)."),
    duration: Optional[float] = typer.Option(None, "--duration", help="Stop after this many seconds."),
    seed: int = typer.Option(1, "--seed", help="Seed of the simulation."),
    realtime: bool = typer.Option(False, "--realtime", help="With --sim: run at wall-clock speed."),
    quiet: bool = _QUIET,
    sim_scenario: Optional[Path] = typer.Option(None, "--sim-scenario", help="With --sim: scenario TOML ([sim] overlay and [[events]])."),
    ntrip: Optional[str] = _NTRIP,
    ntrip_password_file: Optional[Path] = _NTRIP_PW,
    force: bool = _FORCE,
    patch: Optional[Path] = typer.Option(None, "--patch", help="Re-teach a stretch of this waypoint file: record the stretch (kept in --out's .stretch.csv), start and stop within 1 m of the old teach, and write to --out the old teach with the stretch replaced."),
    profile: str = ProfileOpt,
) -> None:
    """Record waypoints while the rover is driven by hand (one row per accepted GGA fix).

    Ends cleanly, every accepted fix saved, on Ctrl-C, at --duration, when the
    device goes away, or (with --sim) at the route's end. A GNSS gap longer than
    spline's limit is warned of as it closes and listed in the summary; --patch
    mends it with a second teach of that stretch.
    """
    from teachrepeat.runtime import services
    from teachrepeat.runtime.options import DeviceOptions, SimOptions, TeachOptions

    if [sim, gnss is not None, from_file is not None].count(True) != 1:
        raise OptionError("give exactly one of --sim, --gnss PORT or --from-file RECEIVER.log")
    if baud is not None and gnss is None:
        raise OptionError("--baud goes with --gnss PORT: it is the receiver's baud rate")
    _with_sim_only(sim, {"--route": route is not None, "--sim-scenario": sim_scenario is not None,
                         "--realtime": realtime})
    from teachrepeat.logs import timestamped

    options = TeachOptions(str(out) if out is not None else timestamped("waypoints"), min_quality.value, min_spacing,
                           duration, force=force, patch_file=_s(patch), reads=_reads(profile=_profile_file(profile), route=route,
                                                               scenario=sim_scenario, receiver_log=from_file,
                                                               ntrip_password_file=ntrip_password_file))
    corrections = _ntrip_options(ntrip, ntrip_password_file, gnss is not None)
    p = _profile(profile)
    if patch is not None:  # the teach to mend is read before anything is driven
        from teachrepeat.patch import read_teach

        read_teach(patch)

    if sim:
        from teachrepeat.sim.rig import sim_teach_rig

        rig = sim_teach_rig(p, SimOptions(seed, _s(sim_scenario), realtime, route_file=_s(route)))
    elif from_file is not None:
        from teachrepeat.runtime.rig import file_rig

        rig = file_rig(from_file)
    else:
        from teachrepeat.runtime.rig import serial_rig

        rig = serial_rig(DeviceOptions(gnss_port=gnss, gnss_baud=baud), p.gnss.baud, ntrip=corrections)
    from teachrepeat.live.view import live_view

    # Said once the port is open and set (the rig is entered first): pyserial empties the port's input
    # as it opens it, so from this line on every byte the receiver sends is read.
    started = f"record: reading the GNSS receiver at {gnss} ({baud or p.gnss.baud} baud)" if gnss else ""
    # The live view on a terminal, plain lines on stderr otherwise (teachrepeat/live/view.py).
    with rig as r, live_view("record", quiet, started=started) as sink:
        summary = services.record(p, options, r, status_sink=sink)
    typer.echo(summary.line)
    if summary.device_lost:  # every accepted fix is saved; the exit says the receiver went away
        _err(f"teachrepeat: {summary.ended_by}; the {summary.accepted} rows before are in {summary.out_file}")
        raise typer.Exit(ExitCode.DEVICE)
    if options.patch_file is not None:
        typer.echo(services.mend(options).line)


def _with_sim_only(sim: bool, given: dict[str, bool]) -> None:
    """Refuse options that act on the simulator only when there is none: silently ignored, a
    --sim-scenario meant to inject a fault would leave a real teach or pass untested."""
    named = [k for k, v in given.items() if v]
    if named and not sim:
        raise OptionError(f"{', '.join(named)} {'go' if len(named) > 1 else 'goes'} with --sim: without the "
                               f"simulated rover {'they' if len(named) > 1 else 'it'} would be ignored")


@app.command()
def spline(
    waypoints: Path = typer.Argument(..., help="Waypoint CSV from `teachrepeat record`."),
    out: Path = typer.Option(..., "--out", help="Path CSV to write."),
    spacing: float = typer.Option(0.1, "--spacing", help="Resampling interval along the path, m."),
    smoothing: float = typer.Option(0.02, "--smoothing", help="RMS distance the curve may keep from the waypoints, m (0: interpolate)."),
    force: bool = typer.Option(False, "--force", help="Write over an existing output file (never over one of the command's inputs)."),
    accept_undrivable: bool = typer.Option(False, "--accept-undrivable", help="Write a path the rover cannot drive (too tight, a gap in the waypoints, a reversal), each place named in its header; repeat drives those places, but never a gap over [safety] max_path_gap_m."),
    offset_m: float = typer.Option(0.0, "--offset-m", help="Write the taught path moved this far to the right of its direction of travel, m (negative: left): the next bed, or a tool offset. A U-turn the offset makes tighter than the rover turns is widened into a bulb turn (out past the row end and back; header bulb_turns: how far); any other turn made too tight is refused, naming the place; the header says offset_m and its source."),
    profile: str = ProfileOpt,
) -> None:
    """Turn waypoints into a smooth path in UTM metres at the rover's reference point.

    An arc-length cubic spline (works through U-turns), resampled, with heading,
    curvature and row-N / turn-N labels; repeated and stationary points dropped.
    Refuses a path tighter than the rover's turning radius, with a gap in the
    waypoints or a reversal, saying where (arc length, segment); --accept-undrivable
    writes it with each place named in its header. The header ends with the SHA-256
    of the file: repeat drives only a path that still matches it.
    """
    from teachrepeat.runtime import services
    from teachrepeat.runtime.options import SplineOptions

    options = SplineOptions(str(waypoints), str(out), spacing, smoothing, force=force, accept_undrivable=accept_undrivable,
                            reads=_reads(profile=_profile_file(profile)), offset_m=offset_m)
    s = services.spline(_profile(profile), options)
    for warning in s.warnings:  # written with --accept-undrivable: say so every time
        _err(f"spline: warning: {warning}")
    if s.refused_by_repeat:
        _err(f"spline: warning: {s.refused_by_repeat}")
    if s.bulb_turns:
        _err(f"spline: bulb turns: {s.bulb_turns}")
    if not s.base_station:
        _err("spline: warning: the waypoints name no base station (no base_station header line): repeat refuses "
             "the path unless --accept-base-shift")
    segs = ", ".join(f"{name} {length:.1f} m" for name, length in s.segments)
    typer.echo(f"spline: {s.waypoints_used} of {s.waypoints_read} waypoints used ({s.dropped_stationary} repeated or "
               f"stationary dropped); path {s.length_m:.1f} m in UTM {s.zone}: {segs}; written to {out}")


@app.command()
def repeat(
    path: Path = typer.Option(..., "--path", help="Path CSV from `teachrepeat spline`."),
    log: Optional[Path] = typer.Option(None, "--log", help="Run log CSV to write (one row per control tick); needed unless --check."),
    check: bool = typer.Option(False, "--check", help="Only check, as the pass's start-up would, every check made before it would enable the drive (profile, path, devices, firmware handshake and protocol, re-arm, zone, fix, base, the rover at the start or a join point, heading, corrections, the supervisor's first look), as a checklist, one line each with its value and limit; never enables the drive, writes nothing (no --log). Exit 0 when all pass, 1 when any fails."),
    sim: bool = typer.Option(False, "--sim", help="Drive the simulated rover."),
    gnss: Optional[str] = typer.Option(None, "--gnss", help="Serial device of the receiver."),
    controller: Optional[str] = typer.Option(None, "--controller", help="Serial device of the navigation controller."),
    baud: Optional[int] = _BAUD,
    controller_baud: Optional[int] = _CONTROLLER_BAUD,
    tracker: Optional[Tracker] = typer.Option(None, "--tracker", help="Tracking law (default: the profile's [control] tracker); its parameters are its [control.<name>] table, written into the run log's header. An unknown name is refused with the list."),
    rate: Optional[float] = typer.Option(None, "--rate", help="Control loop rate, Hz (default: the law's [control.<name>] rate_hz)."),
    lookahead: Optional[float] = typer.Option(None, "--lookahead", help="Look-ahead distance L, m (the law's look-ahead; refused for a law without one)."),
    k: Optional[float] = typer.Option(None, "--k", help="Path-error gain K of Eq. 12 (refused for a law without one)."),
    speed: Optional[float] = typer.Option(None, "--speed", help="Target speed, m/s."),
    seed: int = typer.Option(1, "--seed", help="Seed of the simulation."),
    realtime: bool = typer.Option(False, "--realtime", help="With --sim: run at wall-clock speed."),
    quiet: bool = _QUIET,
    sim_scenario: Optional[Path] = typer.Option(None, "--sim-scenario", help="With --sim: scenario TOML."),
    ntrip: Optional[str] = _NTRIP,
    ntrip_password_file: Optional[Path] = _NTRIP_PW,
    hil: bool = typer.Option(False, "--hil", help="With --sim: the real firmware on the simulated chip closes the articulation loop (hardware in the loop; firmware/README.md)."),
    hil_elf: Optional[Path] = typer.Option(None, "--hil-elf", help="With --sim: firmware ELF to run, implies --hil (default firmware/build/teachrepeat_nav.elf)."),
    hil_harness: Optional[Path] = typer.Option(None, "--hil-harness", help="With --hil: the simavr harness (default firmware/build/tr_harness)."),
    force: bool = _FORCE,
    accept_base_shift: bool = typer.Option(False, "--accept-base-shift", help="Start although the day's RTK base station is not the teach's (moved past [safety] max_base_shift_m, another id, or unknown), or the path names none: every taught row moves with the base. Warned about, and written into the run log's header."),
    join: Optional[Join] = typer.Option(None, "--join", help="nearest: start wherever the rover stands, at the nearest point of the path ahead, within [safety] join_max_offset_m and join_max_heading_deg of it (else refused, saying how far and which way; exit 2, nothing moves)."),
    resume: Optional[Path] = typer.Option(None, "--resume", help="Continue the stopped pass of this path whose run log this is: --join nearest, no earlier than where it stopped; the new log's header says `continues:`. With --sim the rover stands where that pass left it."),
    reverse: bool = typer.Option(False, "--reverse", help="Drive the path from its end to its start, in forward gear (the rover turned round at the end by hand or in a taught turn); labels are kept, the checks are the same, and the run log's header says `direction: reverse`. With --sim the rover stands at the path's end facing back along it."),
    learn: bool = typer.Option(False, "--learn", help="Drive with the path's field memory, PATH.learned.csv beside it (PATH.reverse.learned.csv with --reverse), and update it at the pass's end from the rover's own RTK fixed fixes of its error where it repeats: an articulation feed-forward along the path, bounded by [learn] bound_share of the hinge's range, never a higher speed ([learn]; docs/design.md §5.8). A memory of another path, direction, rover or tracker is refused."),
    forget: bool = typer.Option(False, "--forget", help="With --learn: start a new memory (the one beside the path is replaced at the pass's end)."),
    sim_start_s_m: Optional[float] = typer.Option(None, "--sim-start-s-m", help="With --sim: place the simulated rover at this arc length of the path, m (default 0; with --join or --resume)."),
    sim_start_offset_m: Optional[float] = typer.Option(None, "--sim-start-offset-m", help="With --sim: place it this far left of the path (negative: right), m."),
    sim_start_heading_deg: Optional[float] = typer.Option(None, "--sim-start-heading-deg", help="With --sim: facing this many degrees left of the path's direction (negative: right)."),
    profile: str = ProfileOpt,
) -> None:
    """Drive the taught path autonomously: sense -> estimate -> pursue -> actuate.

    Starts at the path's start, stops at its end, and stops early, saying why,
    on a lost fix, a large cross-track error, a controller fault or Ctrl-C
    (exit code 1).
    """
    from functools import partial

    from teachrepeat.runtime import services
    from teachrepeat.runtime.options import DeviceOptions, LearnOptions, PassOptions, SimOptions

    if sim and (gnss or controller or baud is not None or controller_baud is not None):
        raise OptionError("--sim drives the simulated rover; do not give --gnss, --controller or their bauds with it")
    _with_sim_only(sim, {"--sim-scenario": sim_scenario is not None, "--realtime": realtime,
                         "--sim-start-s-m": sim_start_s_m is not None, "--sim-start-offset-m": sim_start_offset_m is not None,
                         "--sim-start-heading-deg": sim_start_heading_deg is not None})
    if not sim and not (gnss and controller):
        raise OptionError("give --sim, or both --gnss PORT and --controller PORT")
    hil = hil or hil_elf is not None or hil_harness is not None
    if hil and not sim:
        raise OptionError("--hil, --hil-elf and --hil-harness go with --sim")
    options = PassOptions(str(path), _s(log), _v(tracker), rate, lookahead, k, speed, force=force,
                          accept_base_shift=accept_base_shift, profile_file=_profile_file(profile),
                          reads=_reads(scenario=sim_scenario, firmware_elf=hil_elf, harness=hil_harness,
                                       ntrip_password_file=ntrip_password_file),
                          join=_v(join), resume_log=_s(resume), reverse=reverse, check=check)
    learning = LearnOptions.from_flags(learn, forget)
    corrections = _ntrip_options(ntrip, ntrip_password_file, not sim)
    devices = DeviceOptions(gnss_port=gnss, gnss_baud=baud, controller_port=controller, controller_baud=controller_baud)
    if check:
        from teachrepeat.runtime.checklist import Checklist

        checks = Checklist(collect=True)
        p = _checked_profile(profile, checks)
        taught = _checked_path(p, options, checks)
    else:
        p = _profile(profile)
    plan = options.resolve(p, learning)  # a flag the law does not take, a --speed the profile refuses: before any device opens
    # A path unfit to drive, or with no base to check: refused before any device opens.
    if not check:
        taught = services.load_pass_path(options.path_file, p, accept_base_shift)
    for warning in taught.path.warnings:  # each place `spline --accept-undrivable` wrote: driven, and said so
        _err(f"teachrepeat: warning: {warning}")
    # A log of another path, or of a pass that reached the end: refused before any device opens.
    resumed = services.resumed(p, taught, options) if options.resume_log is not None else None
    # Another path's or rover's memory, or a file at its name that is not one: refused before any device opens.
    memory = services.learned_memory(p, taught, plan) if plan.learn is not None else None
    if sim:
        from teachrepeat.sim.rig import field_origin, sim_repeat_rig, sim_start

        sim_options = SimOptions(seed, _s(sim_scenario), realtime, hil=hil, hil_elf=_s(hil_elf),
                                 hil_harness=_s(hil_harness), start_s_m=sim_start_s_m,
                                 start_offset_m=sim_start_offset_m, start_heading_deg=sim_start_heading_deg)
        if sim_options.placed and not (options.joins or check):
            raise OptionError("--sim-start-s-m, --sim-start-offset-m and --sim-start-heading-deg place the rover off "
                              "the path's start: give --join nearest or --resume LOG with them (or --check)")
        make_rig = partial(sim_repeat_rig, p, sim_start(taught, sim_options, resumed, options.reverse), taught.zone,
                           sim_options, field_origin=field_origin(taught))
    else:
        from teachrepeat.runtime.rig import serial_rig

        make_rig = partial(serial_rig, devices, p.gnss.baud, p.controller.baud, ntrip=corrections)
    if check:
        _check_on(make_rig, p, taught, plan, checks)
    rig = make_rig()
    from teachrepeat.live.view import live_view

    with rig as r, live_view("repeat", quiet) as sink:
        s = services.repeat(p, taught, plan, r, status_sink=sink,
                            warn=lambda text: _err(f"teachrepeat: warning: {text}"), memory=memory)
    from teachrepeat.control.safety import StopCode

    code = s.stop.code if s.stop is not None else None
    if code is StopCode.LOG_UNWRITABLE:
        # A full disk may take stdout with it: the summary goes to stderr, as the one line of an
        # unwritable output, and the exit is a full disk's everywhere (the rover was stopped first).
        _err(f"teachrepeat: {s.line}")
        raise typer.Exit(ExitCode.INPUT)
    typer.echo(s.line)
    if code is StopCode.DEVICE_LOST:
        _err(f"teachrepeat: {s.stop_reason}; the rover was stopped first")
        raise typer.Exit(ExitCode.DEVICE)  # device gone is 3 everywhere
    if not s.completed:
        raise typer.Exit(ExitCode.STOPPED)


def _checked_profile(profile: str, checks):
    """``repeat --check``: the profile loaded, its answer told to ``checks``; a refused one ends the list."""
    from teachrepeat.errors import ProfileError

    try:
        p = _profile(profile)
    except ProfileError as exc:
        checks.failed("profile", "; ".join(exc.problems), "the profile's ranges (the firmware's)")
        _checklist_end(checks)
    checks.report("profile", True, f"{_profile_file(profile)}: {p.name}, valid", "the profile's ranges (the firmware's)")
    return p


def _checked_path(p, options, checks):
    """``repeat --check``: the path read and judged (``services.check_pass_path``); one unreadable ends the list."""
    from teachrepeat.runtime import services

    try:
        taught = services.load_pass_path(options.path_file)
    except TeachRepeatError as exc:
        checks.failed("path", str(exc))
        _checklist_end(checks)
    services.check_pass_path(p, taught, options.accept_base_shift, checks)
    return taught


def _check_on(make_rig, p, taught, plan, checks) -> None:
    """``repeat --check``: the devices opened and the pass's start-up checked on them; the list, then the exit."""
    from teachrepeat.errors import DeviceError
    from teachrepeat.runtime import services

    try:
        with make_rig() as r:
            checks.report("devices", True, f"{r.kind}: receiver and navigation controller open", "both open")
            services.check(p, taught, plan, r, checks)
    except DeviceError as exc:
        checks.ended_by(exc)
    _checklist_end(checks)


def _checklist_end(checks) -> None:
    """Print the checklist and end: exit 0 when every check passed, 1 (a pass would not start) when any failed."""
    for line in checks.lines:
        typer.echo(line)
    items = checks.all()
    failed = sum(item.ok is False for item in items)
    unchecked = sum(item.ok is None for item in items)
    if checks.passed:
        typer.echo(f"repeat --check: all {len(items)} checks pass; the drive was never enabled")
        raise typer.Exit(ExitCode.OK)
    typer.echo(f"repeat --check: {failed} of {len(items)} checks fail" + (f", {unchecked} not checked" if unchecked else "")
               + "; the pass would not start (the drive was never enabled)")
    raise typer.Exit(ExitCode.STOPPED)


@app.command()
def report(
    runlogs: list[Path] = typer.Argument(..., help="Run log CSV(s) from `teachrepeat repeat`: one pass, or several passes of the same path side by side."),
    path: Path = typer.Option(..., "--path", help="The path CSV the passes followed."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Also write every figure as JSON (- for standard output, the tables then on stderr)."),
    figure: Optional[Path] = typer.Option(None, "--figure", help="Also draw a PNG: for one pass the map, signed error, articulation and speed; for several, the passes over the path, signed error per pass and box plots per pass (the paper's Figs 16-17)."),
    force: bool = _FORCE,
    accept_damaged: bool = typer.Option(False, "--accept-damaged-log", help="Report on a run log that is not as repeat wrote it (no header, rows out of time order, damaged cells read as empty), saying so under the table; refused otherwise."),
    profile: str = ProfileOpt,
) -> None:
    """Cross-track error per row, per turn and overall, as in the paper's Table 1 (passes side by side).

    From the GNSS trace as the paper measured it, from the estimate, and in
    simulation from the true pose; MAE ± SD, 95th percentile and maximum.
    Tables fit the terminal (a compact layout in narrow ones). A run log with
    its rows out of time order, without its header or with a damaged cell is
    refused, naming the line (--accept-damaged-log reports on it all the same;
    --force is for writing over outputs, not for this).
    """
    from teachrepeat.logs import is_stdout, stdout_for_data

    with stdout_for_data(is_stdout(json_out)):  # `--json -`: the JSON alone on stdout, the tables on stderr
        _report(runlogs, path, json_out, figure, force, accept_damaged, profile)


def _report(runlogs: list[Path], path: Path, json_out: Optional[Path], figure: Optional[Path], force: bool,
            accept_damaged: bool, profile: str) -> None:
    from rich.console import Console

    _profile(profile)  # validated like every command's; the run log carries what the report needs
    console = Console()  # its file is sys.stdout when it writes: stderr under stdout_for_data
    from teachrepeat.errors import InputFileError
    from teachrepeat.report.checks import figure_suffix_problem
    from teachrepeat.report.parts import pass_chains

    if figure_suffix_problem("--figure", _s(figure)):  # before any work, as report_run would
        raise InputFileError(figure_suffix_problem("--figure", _s(figure)))

    # The logs of one pass (a log and those that continue it, `repeat --resume`) are reported as one.
    passes = pass_chains([str(f) for f in runlogs])
    if len(passes) == 1:
        from teachrepeat.report import report_run
        from teachrepeat.report.render import render_report

        render_report(report_run(passes[0][0] if len(passes[0]) == 1 else passes[0], str(path), _s(json_out),
                                 _s(figure), force=force, accept_damaged=accept_damaged), console)
    else:
        from teachrepeat.report.passes import report_passes
        from teachrepeat.report.render import render_passes

        render_passes(report_passes(passes, str(path), _s(json_out), _s(figure), force=force,
                                    accept_damaged=accept_damaged), console)


class ExportFormat(str, Enum):
    geojson = "geojson"
    kml = "kml"
    gpx = "gpx"


@app.command()
def export(
    file: Path = typer.Argument(..., help="Waypoint CSV (record), path CSV (spline) or run log CSV (repeat)."),
    to: ExportFormat = typer.Option(..., "--to", help="geojson (QGIS, web maps) | kml (Google Earth) | gpx (GPS tools)."),
    out: Optional[Path] = typer.Option(None, "--out", help="File to write (default FILE with the format's suffix; - for standard output)."),
    force: bool = _FORCE,
) -> None:
    """A waypoint file, a path or a run log in WGS84, for GIS and farm tools.

    Converted through pyproj with the file's own UTM zone; a path's segments and
    a run log's traces (true, GNSS, estimate) are separate named features, the
    stop marked with its reason.
    """
    from teachrepeat.export import export_file
    from teachrepeat.logs import is_stdout, stdout_for_data

    with stdout_for_data(is_stdout(out)):  # `--out -`: the export alone on stdout, the summary on stderr
        typer.echo(export_file(str(file), to.value, _s(out), force=force).line)


calibrate_app = typer.Typer(
    help=("Calibrate the rover in the field: the articulation pot, the wheel encoders, the compasses. "
          "Each saves its raw samples to CSV, shows the fit, and writes the accepted result into the profile "
          "(comments kept, a backup beside it). A refused fit exits 4 and writes nothing."),
    no_args_is_help=True, rich_markup_mode=None, context_settings=dict(help_option_names=["-h", "--help"]))
app.add_typer(calibrate_app, name="calibrate")

_CAL_SIM = typer.Option(False, "--sim", help="Calibrate the simulated rover (a scripted person does the steps).")
_CAL_SEED = typer.Option(1, "--seed", help="With --sim: seed of the run (the rover itself is [sim] rover_seed).")
_CAL_CTRL = typer.Option(None, "--controller", help="Serial device of the navigation controller, e.g. /dev/ttyUSB0.")
_CAL_FILE = typer.Option(None, "--from-file", help="Redo the fit from samples CSVs saved earlier (no driving): one, several (repeat the flag, or list them after it) or a quoted glob such as 'calibrate-compass-*.csv'.")
_CAL_MORE = typer.Argument(None, hidden=True, metavar="[MORE_SAMPLES.csv]...")
_CAL_FORCE = typer.Option(False, "--force", help="Write over existing samples or JSON files (never over the profile or a samples file read).")
_CAL_JSON = typer.Option(None, "--json", help="Also write the result as JSON (- for standard output).")
_CAL_SAMPLES = typer.Option(None, "--samples-out", help="Raw samples CSV to write (default calibrate-KIND-DATE.csv here).")
_CAL_DRY = typer.Option(False, "--dry-run", help="Show the change to the profile; write nothing to it.")
_CAL_YES = typer.Option(False, "--yes", help="Accept the fit without asking (scripts).")


_CAL_PROFILE = typer.Option(None, "--profile", help="The rover's own profile (TOML) to write the result into; "
                            "needed unless --dry-run (the shipped profiles/mpr.toml is never written unasked).")


def _cal_profile(path: Optional[str], dry_run: bool) -> str:
    """The profile to calibrate: as given; without --profile only for a dry run (the reference rover's)."""
    from teachrepeat.profile import DEFAULT_PROFILE as PACKAGED

    if path is not None:
        return path
    if not dry_run:
        raise OptionError("give --profile PATH, the rover's own profile to write into (start from a copy: "
                               "cp profiles/mpr.toml rover.toml), or --dry-run to see the change only")
    return str(Path(DEFAULT_PROFILE) if Path(DEFAULT_PROFILE).exists() else PACKAGED)


def _calibrate(kind_options, *, profile: Optional[str], sim: bool, seed: int, controller: Optional[str],
               from_file: Optional[list[Path]], samples_out: Optional[Path], json_out: Optional[Path], dry_run: bool,
               yes: bool, gnss: Optional[str] = None, force: bool = False, more: Optional[list[Path]] = None) -> None:
    """A calibration's composition root: the options checked, the rig factory picked (sim or serial), the template run."""
    from functools import partial

    from teachrepeat.calibrate.options import CalibrationOptions, CalibrationSource
    from teachrepeat.calibrate.service import calibrate

    if more and not from_file:
        raise OptionError(f"unexpected argument {more[0]}: samples files go after --from-file")
    # `--from-file calibrate-compass-*.csv` unquoted: the shell's expansion arrives as the flag's value and extra arguments.
    files = tuple(str(f) for f in [*(from_file or []), *(more or [])]) or None
    src = CalibrationSource(sim=sim, seed=seed, controller=controller, gnss=gnss, from_file=files)
    src.check_kind(kind_options)
    options = CalibrationOptions(_cal_profile(profile, dry_run), samples_out=_s(samples_out), json_out=_s(json_out),
                                 dry_run=dry_run, yes=yes, force=force)
    factory = None
    if src.sim:
        from teachrepeat.sim.calibration import sim_rig

        factory = partial(sim_rig, seed=src.seed)
    elif src.controller is not None:
        from teachrepeat.calibrate.rig import serial_rig

        factory = partial(serial_rig, controller=src.controller, gnss=src.gnss)
    from teachrepeat.logs import is_stdout, stdout_for_data

    with stdout_for_data(is_stdout(json_out)):  # `--json -`: the JSON alone on stdout, the rest on stderr
        typer.echo(calibrate(kind_options, options, factory, src.from_file).line)


@calibrate_app.command("pot")
def calibrate_pot(
    sim: bool = _CAL_SIM, seed: int = _CAL_SEED, controller: Optional[str] = _CAL_CTRL,
    from_file: Optional[list[Path]] = _CAL_FILE, json_out: Optional[Path] = _CAL_JSON,
    samples_out: Optional[Path] = _CAL_SAMPLES, dry_run: bool = _CAL_DRY, yes: bool = _CAL_YES,
    force: bool = _CAL_FORCE, more: Optional[list[Path]] = _CAL_MORE,
    angle: bool = typer.Option(False, "--angle", help="Enter each articulation angle (gauge) instead of Z."),
    tape_sd_mm: float = typer.Option(2.5, "--tape-sd-mm", help="1-sigma of one tape reading of Z, mm."),
    tape_reads: int = typer.Option(2, "--tape-reads", help="Tape readings averaged into each Z entered."),
    figure: Optional[Path] = typer.Option(None, "--figure", help="Also draw the fit (as the paper's Fig. 5) to a PNG."),
    profile: Optional[str] = _CAL_PROFILE,
) -> None:
    """Articulation pot: centre and left/right slopes from 20-count steps each way (paper §2.3, Fig. 5)."""
    from teachrepeat.calibrate.options import PotOptions

    _calibrate(PotOptions(angle=angle, tape_sd_mm=tape_sd_mm, tape_reads=tape_reads, figure=_s(figure)),
               profile=profile, sim=sim, seed=seed, controller=controller, from_file=from_file,
               samples_out=samples_out, json_out=json_out, dry_run=dry_run, yes=yes, force=force, more=more)


@calibrate_app.command("encoders")
def calibrate_encoders(
    sim: bool = _CAL_SIM, seed: int = _CAL_SEED, controller: Optional[str] = _CAL_CTRL,
    from_file: Optional[list[Path]] = _CAL_FILE, json_out: Optional[Path] = _CAL_JSON,
    samples_out: Optional[Path] = _CAL_SAMPLES, dry_run: bool = _CAL_DRY, yes: bool = _CAL_YES,
    force: bool = _CAL_FORCE, more: Optional[list[Path]] = _CAL_MORE,
    method: EncoderMethod = typer.Option(EncoderMethod.distance, "--method", help="distance (tape on the ground) | rtk (fixes at each end) | revolution (the paper's: lifted wheel, one turn)."),
    runs: int = typer.Option(3, "--runs", help="Runs (or revolutions) to take."),
    distance: float = typer.Option(20.0, "--distance", help="Length of each straight run, m."),
    gnss: Optional[str] = typer.Option(None, "--gnss", help="With --method rtk and --controller: serial device of the RTK receiver."),
    profile: Optional[str] = _CAL_PROFILE,
) -> None:
    """Wheel encoders: metres per count for each front wheel, with an uncertainty."""
    from teachrepeat.calibrate.options import EncoderOptions

    _calibrate(EncoderOptions(method=method.value, runs=runs, distance_m=distance), profile=profile, sim=sim, seed=seed,
               controller=controller, gnss=gnss, from_file=from_file, samples_out=samples_out, json_out=json_out,
               dry_run=dry_run, yes=yes, force=force, more=more)


@calibrate_app.command("compass")
def calibrate_compass(
    sim: bool = _CAL_SIM, seed: int = _CAL_SEED, controller: Optional[str] = _CAL_CTRL,
    from_file: Optional[list[Path]] = _CAL_FILE, json_out: Optional[Path] = _CAL_JSON,
    samples_out: Optional[Path] = _CAL_SAMPLES, dry_run: bool = _CAL_DRY, yes: bool = _CAL_YES,
    force: bool = _CAL_FORCE, more: Optional[list[Path]] = _CAL_MORE,
    field_gauss: Optional[float] = typer.Option(None, "--field-gauss", help="Local field strength, gauss (default [imu] field_gauss)."),
    lat: Optional[float] = typer.Option(None, "--lat", help="Latitude of the field, degrees (for the World Magnetic Model)."),
    lon: Optional[float] = typer.Option(None, "--lon", help="Longitude of the field, degrees east."),
    on_date: Optional[str] = typer.Option(None, "--date", help="Date for the declination, YYYY-MM-DD (default today)."),
    mode: CompassMode = typer.Option(CompassMode.auto, "--mode", help="auto | 2d | 3d (auto decides from the spread of the samples)."),
    turns: float = typer.Option(2.0, "--turns", help="Circles to drive while collecting."),
    profile: Optional[str] = _CAL_PROFILE,
) -> None:
    """Compasses: hard- and soft-iron per IMU, and the declination from the World Magnetic Model."""
    from teachrepeat.calibrate.options import CompassOptions

    _calibrate(CompassOptions(field_gauss=field_gauss, lat_deg=lat, lon_deg=lon, on_date=on_date, mode=mode.value, turns=turns),
               profile=profile, sim=sim, seed=seed, controller=controller, from_file=from_file,
               samples_out=samples_out, json_out=json_out, dry_run=dry_run, yes=yes, force=force, more=more)


def _s(p: Optional[Path]) -> Optional[str]:
    return str(p) if p is not None else None


def _v(choice: Optional[Enum]) -> Optional[str]:
    """A choice's value (the name as typed), or None when the option was not given."""
    return choice.value if choice is not None else None


def _click():
    """click's exceptions: typer 0.29 vendors click as typer._click; older releases depend on click itself."""
    try:
        from click import exceptions
    except ImportError:
        from typer._click import exceptions
    return exceptions


def _endings() -> dict[type, ExitCode | None]:
    """The one mapping from what ended the command to its exit code; None: the exception's own code."""
    click = _click()
    return {TeachRepeatError: None,  # its type's, errors.EXIT_CODES
            click.NoArgsIsHelpError: ExitCode.OK, click.UsageError: ExitCode.INPUT,
            click.ClickException: None, typer.Exit: None,
            typer.Abort: ExitCode.STOPPED, KeyboardInterrupt: ExitCode.STOPPED}


def ending_code(exc: BaseException) -> int:
    """The exit code of an exception that ended a command (:func:`_endings`, nearest class first)."""
    endings = _endings()
    for cls in type(exc).__mro__:
        if cls in endings:
            code = endings[cls]
            return code if code is not None else exc.exit_code
    raise TypeError(f"{type(exc).__name__} does not end a command with a code")


def ending_lines(exc: BaseException, how_interrupted) -> list[str]:
    """What is said on stderr (each line after ``teachrepeat: ``) when ``exc`` ended a command."""
    click = _click()
    if isinstance(exc, TeachRepeatError):
        return str(exc).splitlines()
    if isinstance(exc, click.BadParameter) and exc.param is not None and getattr(exc.param, "opts", None):
        return [f"{_bad_value(exc)}  (see --help)"]
    if isinstance(exc, click.UsageError):
        return [f"{exc.format_message()}  (see --help)"]
    if isinstance(exc, click.ClickException):
        return [exc.format_message()]
    if isinstance(exc, typer.Abort):
        return ["aborted"]
    if isinstance(exc, KeyboardInterrupt):
        return [f"interrupted ({how_interrupted(exc)})"]
    return []  # typer.Exit: its code alone


def _bad_value(exc) -> str:
    """A value typer refused, in the project's words: ``--tracker must be one of preview, paper, ..., got 'great'``.

    typer 0.29 coerces through pydantic, whose wording ("Value error, 'great' is not one of ...", "Input should
    be a valid integer, unable to parse string as an integer") is not the user's business. The value comes from
    the validation error typer chains; the expectation from the option's annotation. What is not known is left
    out, never guessed.
    """
    param = exc.param
    flag = max(param.opts, key=len)
    errors = getattr(exc.__cause__, "errors", None)
    value = errors()[0].get("input") if callable(errors) and errors() else None
    got = f", got {value!r}" if isinstance(value, str) else ""
    kind = getattr(getattr(param, "type_descriptor", None), "annotation", None)
    if isinstance(kind, type) and issubclass(kind, Enum):
        return f"{flag} must be one of {', '.join(m.value for m in kind)}{got}"
    if kind is int:
        return f"{flag} must be a whole number{got}"
    if kind is float:
        return f"{flag} must be a number{got}"
    return f"{flag}: {exc.message.removeprefix('Value error, ')}"


def main() -> None:
    """Entry point: run the app; turn every expected error into one line and an exit code."""
    from teachrepeat.runtime.signals import how_interrupted, last_interrupt, signals_as_interrupts

    try:
        with signals_as_interrupts(to_the_end=True):  # the process ends with it: a late signal may not kill it
            rc = app(standalone_mode=False)
    except (TeachRepeatError, _click().ClickException, typer.Exit, typer.Abort, KeyboardInterrupt) as exc:
        if isinstance(exc, _click().NoArgsIsHelpError):  # `teachrepeat` alone: help, not an error
            typer.echo(exc.ctx.get_help() if exc.ctx else "")
        else:
            for line in ending_lines(exc, how_interrupted):
                _err(f"teachrepeat: {line}")
        sys.exit(ending_code(exc))
    # Without standalone mode, `raise typer.Exit(code)` in a command comes back as the return value,
    # and so does a Ctrl-C or signal typer caught itself (before a pass's loop or a teach took over
    # the interrupt): its bare 130 becomes the one line and exit 1 any other interrupt gets.
    if rc == 130 and last_interrupt() is not None:
        _err(f"teachrepeat: interrupted ({last_interrupt()})")
        sys.exit(ExitCode.STOPPED)
    sys.exit(rc if isinstance(rc, int) else 0)


if __name__ == "__main__":
    main()
