"""``make faults``: every fault the rover must survive, injected where it happens, and what followed.

Each row is one pass on the paper's field (taught once, seed 1) with one fault
injected about 10 s into the simulated world, on row 1 at full speed:

* at the sensor or pin it belongs to, through ``--sim-scenario`` events
  (pot wiper broken, e-stop pressed for 10 ms, an encoder glitch, the
  controller rebooting, a valve stuck open, GNSS lost for 10 s or 60 s, RTK
  float jumps) — with ``--hil`` the same events reach the real firmware's pins;
* at the host's ports (a port closed, garbage or silence on it), its process
  (SIGINT, SIGTERM, SIGHUP, SIGQUIT delivered to itself) and its disk (the run
  log's file turned into ``/dev/full``), and an out-of-range command written on
  the link, as a buggy host would;
* two or three signals back to back (issue 27 item 4): the whole ``teachrepeat
  repeat --sim`` command (``cli.main``) run in this process, the first signal at
  the fault's time and the others the moment the host next writes to the
  controller, microseconds on: the stop it is sending. Each bound is read where
  it shows: the controller's wire (the first command after the first signal and
  the last before the port closed have enable=0), the run log's last row (the
  reason), stdout (the summary) and the exit code (1).

For each: the stop reason; the time from the fault to the safe state (relays
off and swashplate neutral), read from the firmware's outputs every 10 ms
step (under HIL, from the chip's pins); the distance the rover drove after the
fault; and the true cross-track error where it came to rest (the world runs on
on after the host is done, so a host that died is judged by what the firmware
alone does; 6 s). Written to ``bench/results/faults.md`` and ``.json``.

    python -m bench.faults            # the whole matrix, simulator and HIL (make faults)
    python -m bench.faults --quick    # the simulator rows only
    python -m bench.faults --only back-to-back   # rerun the rows whose name has the words, in place
"""

from __future__ import annotations

import contextlib
import gc
import io
import json
import math
import os
import signal
import subprocess
import sys
import time
import traceback
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from bench.common import add_workers_argument, machine, run_jobs, set_workers, workers, write_results
from teachrepeat.devices import link
from teachrepeat.errors import DeviceError
from teachrepeat.path import project
from teachrepeat.profile import Profile, load_profile
from teachrepeat.runtime import services
from teachrepeat.runtime.options import PassOptions, SimOptions, SplineOptions, TeachOptions
from teachrepeat.runtime.signals import signals_as_interrupts
from teachrepeat.sim.rig import sim_base_header, sim_repeat_rig, sim_teach_rig, start_on_path
from teachrepeat.sim.session import load_scenario

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = REPO / "profiles" / "scenarios"
FAULT_T = 10.0  # world seconds: about 8 s into the pass, mid row 1 at 1.2 m/s
REST_S = 6.0  # the world runs on this long after the host is done (the drive decays over ~1 s)


def in_checkout(text: str) -> str:
    """``text`` with the checkout's own absolute path taken off the files it names (``bench/work/...``).

    A stop reason names the run log as the pass was given it; the results are committed, and must not
    carry the path of the machine they were measured on (tests/unit/test_repository_paths.py).
    """
    return text.replace(f"{REPO}/", "")


@dataclass(frozen=True)
class Case:
    """One row of the matrix: a name, how the fault is injected, and whether under HIL."""

    name: str
    scenario: str | None = None  # a file in profiles/scenarios/
    inject: str | None = None  # a host-side injection (see _Injector)
    hil: bool = False


SIM_CASES = (
    Case("pot stuck at ADC 0 (wiper broken)", "fault-pot-stuck-0.toml"),
    Case("pot stuck at ADC 1023", "fault-pot-stuck-1023.toml"),
    Case("e-stop pressed 10 ms", "fault-estop-10ms.toml"),
    Case("encoder glitch", "fault-encoder-glitch.toml"),
    Case("controller reset (brown-out)", "fault-controller-reset.toml"),
    Case("left valve stuck open", "fault-valve-stuck-left.toml"),
    Case("out-of-range command on the link", inject="bad-command"),
    Case("GNSS lost 10 s", "outage-10s.toml"),
    Case("GNSS lost 60 s", "outage-60s.toml"),
    Case("RTK float jumps", "float-jumps.toml"),
    Case("GNSS port closed", inject="gnss-closed"),
    Case("controller port closed", inject="controller-closed"),
    Case("garbage on the controller link", inject="controller-garbage"),
    Case("silence on the controller link", inject="controller-silent"),
    Case("silence on the GNSS port", inject="gnss-silent"),
    Case("GGA an hour ahead mid-pass", inject="gnss-hour-ahead"),
    Case("SIGINT (Ctrl-C)", inject="SIGINT"),
    Case("SIGTERM", inject="SIGTERM"),
    Case("SIGHUP (ssh closed)", inject="SIGHUP"),
    Case("SIGQUIT", inject="SIGQUIT"),
    Case("SIGTERM+SIGHUP back-to-back (ssh dropped as TERM came)", inject="SIGTERM+SIGHUP"),
    Case("SIGTERM+SIGINT back-to-back", inject="SIGTERM+SIGINT"),
    Case("SIGINT x3 back-to-back (Ctrl-C pressed again and again)", inject="SIGINT+SIGINT+SIGINT"),
    Case("disk full", inject="disk-full"),
)
HIL_CASES = tuple(Case(c.name, c.scenario, c.inject, hil=True) for c in SIM_CASES
                  if c.scenario and c.scenario.startswith("fault-") or c.inject == "bad-command")


@dataclass
class Row:
    fault: str
    kind: str  # "sim" or "hil"
    stop_reason: str = ""
    completed: bool = False
    safe_after_ms: float = math.nan  # from the fault to relays off and swashplate neutral, for good
    driven_after_m: float = math.nan
    cross_track_at_rest_m: float = math.nan
    at_rest: bool = False
    error: str = ""  # a traceback, if the product raised one
    # Signals back to back only (the CLI run whole; None / "" on every other row):
    signals_spread_us: float | None = None  # from the first signal sent to the last
    first_command_enable: int | None = None  # of the first command the controller got after the first signal
    last_command_enable: int | None = None  # of the last command before the port closed
    last_row_reason: str = ""  # the run log's last row's stop_reason
    summary_line: str = ""  # the summary the command printed on stdout ("repeat: ..."), "" if none
    exit_code: int | None = None


class _FaultyPort:
    """A port that, from the fault's time on, is closed, silent, sends garbage, or sends one GGA an hour ahead."""

    def __init__(self, port, world, mode: str, what: str) -> None:
        self.port, self.world, self.mode, self.what = port, world, mode, what
        self.spent = False  # "hour-ahead": the one sentence has been altered

    def _faulted(self) -> bool:
        return self.world.t >= FAULT_T

    def read(self) -> bytes:
        data = self.port.read()
        if not self._faulted():
            return data
        if self.mode == "hour-ahead":  # one GGA's time an hour later, its checksum valid: once
            if b"GGA," in data and not self.spent:
                from bench.gnss_faults import hour_ahead

                lines = data.split(b"\r\n")
                i = next(k for k, x in enumerate(lines) if b"GGA," in x)
                lines[i], self.spent = hour_ahead(lines[i]), True
                data = b"\r\n".join(lines)
            return data
        if self.mode == "closed":
            raise DeviceError(f"{self.what} went away (port closed)")
        if self.mode == "garbage":
            return bytes((i * 37 + int(self.world.t * 1000)) % 256 for i in range(64))
        return b""

    def write(self, data: bytes) -> int:
        if self._faulted() and self.mode == "closed":
            raise DeviceError(f"{self.what} went away (port closed)")
        return self.port.write(data)

    def close(self) -> None:
        self.port.close()


class _Recorder:
    """The firmware's outputs and the true pose at every 10 ms step of the world."""

    def __init__(self, world, neutral_pct: float) -> None:
        self.samples: list[tuple[float, bool, float, float, float, int, int]] = []  # t, safe, e, n, speed, relays
        fw = world.firmware
        tick = fw.tick

        def recording_tick(t, pose):
            out = tick(t, pose)
            left, right, swash = out
            safe = not left and not right and abs(swash - neutral_pct) < 0.5
            self.samples.append((t, safe, pose.easting_m, pose.northing_m, pose.speed_mps, int(left), int(right)))
            return out

        fw.tick = recording_tick  # instrumentation of the benchmark, not of the product
        fw.needs_truth = lambda t: True  # it reads the pose at every step, not only where the firmware would

    def after(self, t0: float):
        return [s for s in self.samples if s[0] >= t0]


def _fault_time(case: Case) -> float:
    if case.scenario is None:
        return FAULT_T
    return min(ev.start_s for ev in load_scenario(SCENARIOS / case.scenario).events)


def run_case(profile: Profile, path_file: str, case: Case, work: Path) -> Row:
    if is_back_to_back(case.name):
        return run_signals_case(profile, path_file, case, work)
    row = Row(case.name, "hil" if case.hil else "sim")
    taught = services.load_pass_path(path_file)
    t_fault = _fault_time(case)
    log = work / f"{row.kind}-{case.name.split(' (')[0].replace(' ', '-')}.csv"
    log.unlink(missing_ok=True)
    sim = SimOptions(1, str(SCENARIOS / case.scenario) if case.scenario else None, hil=case.hil)
    done = {"sent": False}
    try:
        with signals_as_interrupts(), sim_repeat_rig(profile, start_on_path(taught), taught.zone, sim) as rig:
            world = rig.world
            rec = _Recorder(world, profile.controller.swash_neutral_pct)
            if case.inject in ("gnss-closed", "gnss-silent", "gnss-hour-ahead"):
                rig.gnss = _FaultyPort(rig.gnss, world, case.inject.split("-", 1)[1], "GNSS receiver")
            elif case.inject and case.inject.startswith("controller-"):
                rig.controller = _FaultyPort(rig.controller, world, case.inject.split("-")[1], "navigation controller")

            def observer(_sensed, loop):
                if done["sent"] or world.t < FAULT_T or case.inject is None:
                    return
                if case.inject.startswith("SIG"):
                    done["sent"] = True
                    os.kill(os.getpid(), getattr(signal, case.inject))
                elif case.inject == "disk-full" and loop.runlog.writer is not None:
                    done["sent"] = True
                    full = os.open("/dev/full", os.O_WRONLY)  # the card is full from now on
                    os.dup2(full, loop.runlog.fileno())
                    os.close(full)
                elif case.inject == "bad-command":
                    done["sent"] = True
                    loop.rig.controller.write(link.encode(link.Command(999_999, 99.0, 50.0, 0.0, 1)))

            summary = services.repeat(profile, taught, PassOptions(path_file, str(log)).resolve(profile), rig, observer=observer)
            row.stop_reason, row.completed = in_checkout(summary.stop_reason), summary.completed
            rig.clock.sleep_until(world.t + REST_S)
            after = rec.after(t_fault)
    except BaseException as exc:  # noqa: BLE001 - the matrix reports a traceback, it must not end on one
        if isinstance(exc, SystemExit):
            raise
        row.error = in_checkout("".join(traceback.format_exception_only(type(exc), exc)).strip())
        return row
    _judge_after(row, after, taught, t_fault)
    return row


def _judge_after(row: Row, after, taught, t_fault: float) -> None:
    """The time to the safe state, the distance driven and where it came to rest, from the firmware's samples."""
    if after:
        unsafe = [s[0] for s in after if not s[1]]
        row.safe_after_ms = 1000.0 * ((unsafe[-1] + 0.01 if unsafe else after[0][0]) - t_fault)
        row.driven_after_m = sum(math.hypot(b[2] - a[2], b[3] - a[3]) for a, b in zip(after, after[1:]))
        e, n, v = after[-1][2], after[-1][3], after[-1][4]
        row.cross_track_at_rest_m = abs(project(taught.path, e, n).cross_track_m)
        row.at_rest = abs(v) < 0.01


class _WireTap:
    """The controller port, every byte the host writes kept with its time; the later signals sent on the first write after the first."""

    def __init__(self, port, followers: list[int], sent_ns: list[int]) -> None:
        self.port, self.followers, self.sent_ns = port, followers, sent_ns
        self.written: list[tuple[int, bytes]] = []

    def read(self) -> bytes:
        return self.port.read()

    def write(self, data: bytes) -> int:
        if self.sent_ns and self.followers:
            # The host's first write after the first signal: the stop. The unfixed host let the
            # next signal raise out of it (issue 27 item 4), so this is where they are sent.
            while self.followers:
                sig = self.followers.pop(0)
                self.sent_ns.append(time.perf_counter_ns())
                os.kill(os.getpid(), sig)
        self.written.append((time.perf_counter_ns(), bytes(data)))
        return self.port.write(data)

    def close(self) -> None:
        self.port.close()

    def commands_after(self, t_ns: int) -> list:
        """The commands (PTRCM) written at or after ``t_ns``, in order."""
        framer, out = link.LineFramer(), []
        for when, data in self.written:
            for line in framer.feed(data):
                try:
                    msg = link.decode(line)
                except link.LinkDecodeError:
                    continue
                if isinstance(msg, link.Command) and when >= t_ns:
                    out.append(msg)
        return out


def run_signals_case(profile: Profile, path_file: str, case: Case, work: Path) -> Row:
    """Two or three signals back to back: ``teachrepeat repeat --sim`` (``cli.main``) whole, in this process.

    The CLI makes its own rig; the benchmark's instruments are put on it as it is made
    (the firmware's samples, the wire tap) and the first signal is sent from the
    pass's observer at the fault's time. Its stdout and exit code are kept.
    """
    from teachrepeat import cli
    from teachrepeat.logs import read_table
    from teachrepeat.sim import rig as sim_rig

    row = Row(case.name, "sim")
    taught = services.load_pass_path(path_file)
    log = work / f"sim-{case.name.split(' (')[0].replace(' ', '-')}.csv"
    log.unlink(missing_ok=True)
    first, *followers = [getattr(signal, name) for name in case.inject.split("+")]
    sent_ns: list[int] = []
    made: dict = {}
    real_rig, real_repeat = sim_rig.sim_repeat_rig, services.repeat

    @contextlib.contextmanager
    def instrumented_rig(*args, **kwargs):
        with real_rig(*args, **kwargs) as rig:
            made["rec"] = _Recorder(rig.world, profile.controller.swash_neutral_pct)
            rig.controller = made["tap"] = _WireTap(rig.controller, followers, sent_ns)
            made["rig"] = rig
            yield rig

    def observer(_sensed, _loop):
        if not sent_ns and made["rig"].world.t >= FAULT_T:
            sent_ns.append(time.perf_counter_ns())
            os.kill(os.getpid(), first)

    def repeat_observed(*args, **kwargs):
        try:
            return real_repeat(*args, observer=observer, **kwargs)
        finally:  # the world runs on with the host done, whichever way it ended
            made["rig"].clock.sleep_until(made["rig"].world.t + REST_S)

    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)}
    argv, out, err = sys.argv, io.StringIO(), io.StringIO()
    sys.argv = ["teachrepeat", "repeat", "--sim", "--quiet", "--path", path_file, "--log", str(log)]
    sim_rig.sim_repeat_rig, services.repeat = instrumented_rig, repeat_observed
    gc.collect()  # a collection now, not between the signals (they are to come within 1 ms)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                cli.main()
            except SystemExit as exc:
                row.exit_code = exc.code if isinstance(exc.code, int) else 1
    except BaseException as exc:  # noqa: BLE001 - the matrix reports a traceback, it must not end on one
        row.error = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    finally:
        sim_rig.sim_repeat_rig, services.repeat, sys.argv = real_rig, real_repeat, argv
        for sig, handler in handlers.items():  # cli.main keeps its own once a signal came: its process ends
            signal.signal(sig, handler)
    lines = [x for x in out.getvalue().splitlines() if x.startswith("repeat: ")]
    row.summary_line = in_checkout(lines[0]) if len(lines) == 1 else ""
    if not row.error and "Traceback" in err.getvalue():
        row.error = err.getvalue().strip().splitlines()[-1]
    if log.exists():
        reasons = read_table(str(log)).text("stop_reason")
        row.last_row_reason = reasons[-1] if reasons else ""
    row.stop_reason = row.last_row_reason or err.getvalue().strip()
    if len(sent_ns) > 1:
        row.signals_spread_us = (sent_ns[-1] - sent_ns[0]) / 1000.0
    tap = made.get("tap")
    if tap is not None and sent_ns:
        after = tap.commands_after(sent_ns[0])
        every = tap.commands_after(0)
        row.first_command_enable = after[0].enable if after else None
        row.last_command_enable = every[-1].enable if every else None
    if "rec" in made:
        _judge_after(row, made["rec"].after(FAULT_T), taught, FAULT_T)
    return row


def long_field(work: Path, rows: int = 40, row_m: float = 250.0, spacing_m: float = 6.0) -> str:
    """A 10 km serpentine (40 rows of 250 m, 6 m apart, semicircle turns of 3 m radius) as a path file.

    Built as a path directly, not taught: a teach of it would take as long again and
    the question here is only whether a long pass is allowed to reach its end
    (issue 10: a fixed 600 s limit stopped it 9.7 km from the end).
    """
    import numpy as np

    from teachrepeat.geo import UtmZone
    from teachrepeat.path import fit_path
    from teachrepeat.pathio import save_path

    step, r = 0.5, spacing_m / 2.0
    xs, ys = [], []
    for i in range(rows):
        x = i * spacing_m
        up = i % 2 == 0
        ys_row = np.arange(0.0, row_m, step) if up else np.arange(row_m, 0.0, -step)
        xs += [x] * len(ys_row)
        ys += list(ys_row)
        if i < rows - 1:  # semicircle to the next row, turning right going up, left coming down
            a = np.arange(step / r, math.pi, step / r)
            cx, cy = x + r, (row_m if up else 0.0)
            xs += list(cx - r * np.cos(a))
            ys += list(cy + r * np.sin(a) if up else cy - r * np.sin(a))
    zone = UtmZone(17, "N")
    path = fit_path(259500.0 + np.array(xs), 3484800.0 + np.array(ys), spacing_m=0.1, smoothing_m=0.0)
    f = work / "long_field_path.csv"
    f.unlink(missing_ok=True)
    # The simulator's base, as a teach on it records it: repeat refuses a path that names none.
    save_path(path, f, zone, "bench/faults.py long_field (40 x 250 m)", "0" * 64,
              base_station=sim_base_header(load_profile()))
    return str(f)


def run_long_field(profile: Profile, work: Path) -> dict:
    """The 10 km field on the simulator, from start to end."""
    path_file = long_field(work, *LONG_FIELD)
    taught = services.load_pass_path(path_file)
    log = work / "long_field.csv"
    log.unlink(missing_ok=True)
    t0 = time.monotonic()
    with sim_repeat_rig(profile, start_on_path(taught), taught.zone, SimOptions(1)) as rig:
        s = services.repeat(profile, taught, PassOptions(path_file, str(log)).resolve(profile), rig)
    return {"length_m": taught.path.length_m, "stop_reason": in_checkout(s.stop_reason), "completed": s.completed,
            "duration_s": s.duration_s, "distance_to_end_m": s.distance_to_end_m, "wall_s": time.monotonic() - t0}


def teach(profile: Profile, work: Path) -> str:
    work.mkdir(parents=True, exist_ok=True)
    wp, path = work / "wp.csv", work / "path.csv"
    for f in (wp, path):
        f.unlink(missing_ok=True)
    with sim_teach_rig(profile, SimOptions(1)) as rig:
        services.record(profile, TeachOptions(str(wp)), rig)
    services.spline(profile, SplineOptions(str(wp), str(path), 0.1, 0.02))
    return str(path)


def _firmware_built() -> bool:
    build = REPO / "firmware" / "build"
    if not ((build / "teachrepeat_nav.elf").exists() and (build / "tr_harness").exists()):
        subprocess.run(["make", "-C", str(REPO / "firmware"), "all", "harness"], capture_output=True, timeout=600)
    return (build / "teachrepeat_nav.elf").exists() and (build / "tr_harness").exists()


FIRMWARE_DETECTED = ("pot stuck", "e-stop", "out-of-range command")


def is_back_to_back(name: str) -> bool:
    return "back-to-back" in name


def verdict(row: Row) -> str:
    """The issue's bar for each kind of fault (issue 10 and issue 27 item 4, Done when)."""
    if row.error:
        return "traceback"
    if is_back_to_back(row.fault):
        missed = [what for what, met in (
            ("safe within 100 ms", row.safe_after_ms <= 100.0),
            ("the stop the first command after the signal", row.first_command_enable == 0),
            ("the stop (enable=0) the last command", row.last_command_enable == 0),
            ("the reason in the last row", row.last_row_reason.startswith("stopped by the operator (")),
            ("the summary printed", bool(row.summary_line)
             and row.summary_line.startswith(f"repeat: {row.last_row_reason} after ")),
            ("exit 1", row.exit_code == 1)) if not met]
        if missed:
            return "MISSED: " + ", ".join(missed)
        spread_us = math.inf if row.signals_spread_us is None else row.signals_spread_us
        if spread_us > 1000.0:  # the case did not happen as named (a loaded machine stalled the host): not a pass
            return f"RERUN: the signals came {spread_us / 1000.0:.1f} ms apart, not within 1 ms (the bounds were met)"
        return "ok"
    if row.completed:
        return "rode through" if row.fault.startswith(("GNSS lost 10", "RTK float", "GGA an hour")) else "DID NOT STOP"
    if row.fault.startswith(FIRMWARE_DETECTED):
        ok = row.safe_after_ms <= 50.0 and row.cross_track_at_rest_m <= 0.5
        return "ok" if ok else "MISSED: safe within 50 ms and at rest within 0.5 m"
    if row.fault.startswith("SIG"):
        return "ok" if row.safe_after_ms <= 100.0 else "MISSED: safe within 100 ms"
    return "ok" if row.cross_track_at_rest_m <= 0.3 else "MISSED: at rest within 0.3 m of the path"


#: The 10 km field: rows, row length (m) and spacing (m) of :func:`long_field`.
LONG_FIELD = (40, 250.0, 6.0)

#: The stuck-valve sweep: the left valve sticks at each of the first VALVE_SWEEP_PULSES valve
#: pulses of a clean pass (starting within world seconds VALVE_SWEEP_WINDOW_S: rows and the
#: turn), once 20 ms after the relay opened and once 50 ms after it closed; the matrix's row
#: covers "long closed".
VALVE_SWEEP_PULSES = 10
VALVE_SWEEP_WINDOW_S = (5.0, 45.0)


def pulse_onsets(profile: Profile, path_file: str, work: Path) -> list[float]:
    """Onsets for the sweep, world seconds, from a clean pass's articulation relays (left pulses first).

    A valve that sticks while the host has it open, or just after, is the hard case: the joint
    may run on for the class's longest valve delay before anything is wrong (control/safety.py).
    Fixed onsets would test whatever phase the tracker's pulses happen to be in at those times.
    """
    taught = services.load_pass_path(path_file)
    log = work / "sim-clean-for-sweep.csv"
    log.unlink(missing_ok=True)
    with sim_repeat_rig(profile, start_on_path(taught), taught.zone, SimOptions(1)) as rig:
        rec = _Recorder(rig.world, profile.controller.swash_neutral_pct)
        services.repeat(profile, taught, PassOptions(path_file, str(log)).resolve(profile), rig)
    lo, hi = VALVE_SWEEP_WINDOW_S
    pulses = {1: [], -1: []}  # side -> [(on, off)]
    on = {1: None, -1: None}
    for t, _, _, _, _, left, right in rec.samples:
        for side, bit in ((1, left), (-1, right)):
            if bit and on[side] is None:
                on[side] = t
            elif not bit and on[side] is not None:
                if lo <= on[side] <= hi:
                    pulses[side].append((on[side], t))
                on[side] = None
    chosen = sorted((pulses[1] + pulses[-1])[:VALVE_SWEEP_PULSES])
    return [round(x, 2) for a, b in chosen for x in (a + 0.02, b + 0.05)]


def valve_sweep(profile: Profile, path_file: str, work: Path) -> list[tuple[float, Row]]:
    """(onset, row) for the left valve stuck open at each onset of :func:`pulse_onsets`: one onset in the matrix is one phase only."""
    base = (SCENARIOS / "fault-valve-stuck-left.toml").read_text(encoding="utf-8")
    onsets, cases = pulse_onsets(profile, path_file, work), []
    for t in onsets:
        f = work / f"valve-stuck-{t:.2f}.toml"
        f.write_text(base.replace("start_s = 10.0", f"start_s = {t:.2f}"), encoding="utf-8")
        cases.append(Case(f"left valve stuck open at {t:.2f} s", str(f)))
    rows = run_cases(profile, path_file, cases, work, "  sweep ")
    return list(zip(onsets, rows))


def pooled_case(case: Case) -> bool:
    """A case the benches' pool may run beside others: on the simulator alone, its figures on the simulated clock.

    A signal's case times the host's own handling of a real signal, and a HIL case paces a real harness
    process: those run alone, one after another, as on the rover.
    """
    return not case.hil and not (case.inject or "").startswith("SIG")


def _case_job(job) -> Row:
    return run_case(*job)


def run_cases(profile: Profile, path_file: str, cases: list[Case], work: Path, prefix: str = "  ") -> list[Row]:
    """:func:`run_case` for each case, the :func:`pooled_case` ones in the benches' pool first; rows in the cases' order."""
    pooled = [c for c in cases if pooled_case(c)]
    done = dict(zip(map(id, pooled), run_jobs(_case_job, [(profile, path_file, c, work) for c in pooled])))
    rows = []
    for case in cases:
        r = done[id(case)] if id(case) in done else run_case(profile, path_file, case, work)
        rows.append(r)
        print(f"{prefix}{r.kind} {r.fault}: {r.stop_reason or r.error} ({verdict(r)})", flush=True)
    return rows


def run(out_dir: Path, quick: bool = False, cases=None) -> bool:
    t0 = time.monotonic()
    profile = load_profile()
    work = REPO / "bench" / "work" / "faults"
    path_file = teach(profile, work)
    chosen = list(cases) if cases is not None else list(SIM_CASES)
    if cases is None and not quick:
        if _firmware_built():
            chosen += HIL_CASES
        else:
            print("faults: firmware/build/ has no ELF and harness (make -C firmware): HIL rows skipped")
    rows = run_cases(profile, path_file, chosen, work)
    md = ["# Faults: what the rover does when something breaks", "",
          f"Measured with `python -m bench.faults` (`make faults`) on {machine()}; the matrix in "
          f"{time.monotonic() - t0:.0f} s of wall time.",
          "Each pass: the paper's field taught with seed 1, the fault at about 10 s of simulated time (mid row 1, "
          "1.2 m/s). Safe state = both relays off and the swashplate at neutral, read every 10 ms from the "
          "firmware's outputs (under HIL from the chip's pins); at rest = the world run on 6 s after the host ended. A time of 0 ms: the outputs of the very 5 ms step the fault began in were already safe.",
          ""]
    md += matrix_md(rows)
    ok = matrix_ok(rows)
    sweep = []
    if not quick and cases is None:
        sweep = valve_sweep(profile, path_file, work)
        worst_t, worst = max(sweep, key=lambda tr: (tr[1].cross_track_at_rest_m
                                                    if not math.isnan(tr[1].cross_track_at_rest_m) else math.inf))
        held = sum(verdict(r) == "ok" for _, r in sweep)
        ok = ok and held == len(sweep)
        md += ["## A stuck valve during the row's valve pulses", "",
               f"The left valve stuck open at {len(sweep)} onsets on the simulator: 20 ms after each of the first "
               f"{VALVE_SWEEP_PULSES} valve pulses of a clean pass from {VALVE_SWEEP_WINDOW_S[0]:g} s on opened, and 50 ms after each closed "
               "(left pulses first, from the firmware's relay outputs; the matrix's row above is the valve sticking long after a pulse). "
               f"**{held} of {len(sweep)} met the 0.3 m bound; the worst rested {worst.cross_track_at_rest_m:.3f} m "
               f"off the path (onset {worst_t:.2f} s).**", "",
               "| onset (s) | stop reason | fault to safe (ms) | driven after fault (m) | cross-track at rest (m) | verdict |",
               "|---|---|---|---|---|---|"]
        for t, r in sweep:
            md.append(f"| {t:.2f} | {r.stop_reason or r.error} | {r.safe_after_ms:.0f} | "
                      f"{r.driven_after_m:.2f} | {r.cross_track_at_rest_m:.3f} | {verdict(r)} |")
        md.append("")
    long = None
    if not quick and cases is None:
        long = run_long_field(profile, work)
        ok = ok and long["completed"]
        md += ["## A 10 km field", "",
               f"{LONG_FIELD[0]} rows of {LONG_FIELD[1]:g} m, {LONG_FIELD[2]:g} m apart ({long['length_m']:.0f} m of path), "
               "one pass on the simulator: "
               f"**{long['stop_reason']}** after {long['duration_s']:.0f} s of simulated time, "
               f"{long['distance_to_end_m']:.2f} m from the path's end ({long['wall_s']:.0f} s of wall time).", ""]
        print(f"  long field: {long['stop_reason']} after {long['duration_s']:.0f} s", flush=True)
    if not quick and cases is None:
        md += ["## Verdict", "",
               f"The matrix, the stuck-valve sweep and the 10 km field together: **{'every bound met' if ok else 'NOT every bound met'}**, "
               f"in {(time.monotonic() - t0) / 60.0:.1f} min of wall time.", ""]
    write_results(out_dir, "faults", "\n".join(md),
                  {"machine": machine(), "rows": [asdict(r) for r in rows],
                   "valve_sweep": [asdict(r) for _, r in sweep], "long_field": long},
                  wall_s=time.monotonic() - t0, n_workers=workers())
    return ok


def matrix_ok(rows: list[Row]) -> bool:
    return all(verdict(r) in ("ok", "rode through") for r in rows)


def matrix_md(rows: list[Row]) -> list[str]:
    """The matrix's table, its one-line verdict, and the signals back to back's own bounds."""
    md = ["| fault | on | stop reason | fault to safe (ms) | driven after fault (m) | cross-track at rest (m) | verdict |",
          "|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r.fault} | {r.kind} | {r.stop_reason or r.error} | {r.safe_after_ms:.0f} | "
                  f"{r.driven_after_m:.2f} | {r.cross_track_at_rest_m:.3f}{'' if r.at_rest else ' (moving)'} | "
                  f"{verdict(r)} |")
    md += ["", f"All rows of the matrix stopped with their own reason and met their bound: {'yes' if matrix_ok(rows) else 'NO'}.", "",
           "The teach side (one GNSS sentence that lies with a valid checksum, and the 300-sentence fuzz through "
           "`record`) is in [gnss_faults.md](gnss_faults.md), written by `python -m bench.gnss_faults`, the second "
           "half of `make faults`.", ""]
    burst = [r for r in rows if is_back_to_back(r.fault)]
    if burst:
        md += [SIGNALS_HEADING, "",
               "The whole `teachrepeat repeat --sim` run in the benchmark's process: the first signal at the fault's time, "
               "the others the moment the host next wrote to the controller (the stop it was sending: where a second "
               "signal used to be raised, issue 27 item 4); spread: from the first signal to the last, within 1 ms or the "
               "row is to be rerun. Bounds: the first command after the first signal and the "
               "last before the port closed have enable=0, the run log's last row has the reason, the summary is "
               "printed, exit 1.", "",
               "| signals | spread (us) | first command after | last command | last row's reason | summary printed | exit |",
               "|---|---|---|---|---|---|---|"]
        for r in burst:
            spread = "-" if r.signals_spread_us is None else f"{r.signals_spread_us:.0f}"
            md.append(f"| {r.fault} | {spread} | {_enable(r.first_command_enable)} | "
                      f"{_enable(r.last_command_enable)} | {r.last_row_reason or '(none)'} | "
                      f"{'yes' if r.summary_line else 'no'} | {r.exit_code} |")
        md.append("")
    return md


SIGNALS_HEADING = "## Signals back to back"


def _enable(value: int | None) -> str:
    return "none" if value is None else f"enable={value}"


def rerun_rows(out_dir: Path, words: list[str]) -> bool:
    """Rerun the matrix's rows whose names hold any of ``words`` and write them into the results in place.

    The other rows, the sweep and the 10 km field stay as the last whole run measured them
    (``make faults`` regenerates everything, these rows included); the file says which
    rows were rerun, on what, and by which command.
    """
    t0 = time.monotonic()
    profile = load_profile()
    work = REPO / "bench" / "work" / "faults"
    path_file = teach(profile, work)
    chosen = [c for c in SIM_CASES + HIL_CASES if any(w in c.name for w in words)]
    if any(c.hil for c in chosen) and not _firmware_built():
        chosen = [c for c in chosen if not c.hil]
    new = run_cases(profile, path_file, chosen, work)
    data = json.loads((out_dir / "faults.json").read_text(encoding="utf-8"))
    known = {f.name for f in fields(Row)}
    rows = {(r.fault, r.kind): r for r in (Row(**{k: v for k, v in d.items() if k in known}) for d in data["rows"])}
    rows.update({(r.fault, r.kind): r for r in new})
    order = [(c.name, "hil" if c.hil else "sim") for c in SIM_CASES + HIL_CASES]
    ordered = [rows.pop(k) for k in order if k in rows] + list(rows.values())
    command = "python -m bench.faults " + " ".join(f"--only '{w}'" for w in words)
    rerun = {"rows": [r.fault for r in new], "machine": machine(), "command": command,
             "wall_s": round(time.monotonic() - t0, 1)}
    reruns = [x for x in data.get("reruns", []) if not set(x["rows"]) <= set(rerun["rows"])] + [rerun]
    old = (out_dir / "faults.md").read_text(encoding="utf-8").splitlines()
    head = old[:old.index(next(x for x in old if x.startswith("| fault | on |")))]
    head = [x for x in head if not x.startswith("Rows rerun in place")]
    while head and not head[-1]:
        head.pop()
    head += [f"Rows rerun in place with `{x['command']}` on {x['machine']} ({x['wall_s']:.0f} s): "
             + "; ".join(x["rows"]) + "." for x in reruns] + [""]
    after = old.index(next(x for x in old if x.startswith("All rows of the matrix"))) + 1
    tail = old[after:]
    if SIGNALS_HEADING in tail:  # this table is made again from the rows
        i = tail.index(SIGNALS_HEADING)
        j = next((k for k in range(i + 1, len(tail)) if tail[k].startswith("## ")), len(tail))
        tail = tail[:i] + tail[j:]
    while tail and not tail[0]:
        tail.pop(0)
    ok = matrix_ok(ordered)
    if not ok:
        tail = [x.replace("**every bound met**", "**NOT every bound met**") for x in tail]
    md = head + matrix_md(ordered) + tail
    data.update(rows=[asdict(r) for r in ordered], reruns=reruns)
    write_results(out_dir, "faults", "\n".join(md) + ("" if md[-1] == "" else "\n"), data,
                  wall_s=time.monotonic() - t0, n_workers=workers())  # this rerun's: the header's other lines say the rest
    return ok


def main(argv: list[str]) -> int:
    """A target missed is a finding written to the results, not a crash: exit 0 either way.

    An unknown argument (``--help`` among them) is argparse's: it exits before any pass is driven.
    """
    import argparse

    ap = argparse.ArgumentParser(prog="python -m bench.faults", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a short slice of the matrix (what make test drives)")
    ap.add_argument("--only", action="append", default=[], metavar="WORD",
                    help="rerun only the rows whose name holds WORD (again for more), merged into faults.md")
    add_workers_argument(ap)
    a = ap.parse_args(argv)
    set_workers(a.workers)
    out = Path(__file__).resolve().parent / "results"
    if a.only:
        rerun_rows(out, a.only)
    else:
        run(out, quick=a.quick)
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
