"""The live view of ``record`` and ``repeat`` (issue 12 item 1), read from an 80-column pseudo-terminal.

The pty tests run the real command with ``--realtime`` on a short row, its
stdout a pseudo-terminal of 80 x 24 (TIOCSWINSZ), and read the bytes the
terminal gets: every item the issue lists must be drawn, DEAD RECKONING
during the outage of ``profiles/scenarios/outage-10s.toml``, the stop in large
type, at least two frames a second, and no line wider than 80 columns. The
rest checks the pieces (lightbar, plain lines, warnings) on hand-worked values.
"""

from __future__ import annotations

import bisect
import fcntl
import io
import math
import os
import re
import select
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pytest
from rich.cells import cell_len
from rich.console import Console

from teachrepeat.control.safety import END_OF_PATH, StopCode, StopReason
from teachrepeat.devices.nmea import FixQuality
from teachrepeat.live.status import PassStatus, TeachStatus, TeachWatch, fix_missing
from teachrepeat.live.view import PlainSink, big_text, lightbar_cell, pass_frame, pass_line, teach_frame, teach_line
from teachrepeat.profile import DEFAULT_PROFILE, load_profile

sys.path.insert(0, str(Path(__file__).parent))
from sim_passes import teach_on_sim  # noqa: E402

EXE = Path(sys.executable).with_name("teachrepeat")
ROOT = Path(__file__).resolve().parents[2]
OUTAGE = ROOT / "profiles" / "scenarios" / "outage-10s.toml"
# Any control sequence: CSI (cursor moves, colours, line erase) and the lone ESC forms.
_ANSI = re.compile(r"\x1b\[[0-9;?]*[ -/]*[@-~]|\x1b[()][0-9A-Za-z]|\x1b[=>78]")
COLS, ROWS = 80, 24


def run_in_pty(args: list[str], cwd: Path, timeout_s: float = 60.0, cols: int = COLS,
               env_extra: dict | None = None) -> tuple[int | None, str, list[float], list[int]]:
    """``teachrepeat ARGS`` with stdout and stderr on a ``cols`` x 24 pseudo-terminal (80 unless told).

    Returns the exit code (None when killed at ``timeout_s``), the terminal's text with the control sequences
    taken out, and for the raw stream the wall time each chunk arrived and its
    offset in the text (to time the frames). The raw stream is left in ``run_in_pty.raw``.
    """
    rc, text, times, offsets, raw = pty_run(args, cwd, timeout_s, cols, env_extra)
    run_in_pty.raw = raw  # the stream with its control sequences, for the colour checks
    return rc, text, times, offsets


def pty_run(args: list[str], cwd: Path, timeout_s: float = 60.0, cols: int = COLS,
            env_extra: dict | None = None,
            screen: list | None = None) -> tuple[int | None, str, list[float], list[int], bytes]:
    """:func:`run_in_pty` with the raw stream returned, not kept: several may run at once (threads).
    ``screen``, when given, gets each chunk as it arrives, so that another thread can wait for what is on it.

    The real-time runs of one test (a terminal of 60 and one of 80 columns) run side by side: each is paced
    by the wall clock, not by the CPU, so together they take the time of one.
    """
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", ROWS, cols, 0, 0))
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES", "NO_COLOR", "FORCE_COLOR")}
    env["TERM"] = "xterm-256color"
    env.update(env_extra or {})
    proc = subprocess.Popen([str(EXE), *args], stdin=slave, stdout=slave, stderr=slave, cwd=cwd, env=env,
                            close_fds=True)
    os.close(slave)
    raw, times, offsets = bytearray(), [], []
    text_len = 0
    end = time.monotonic() + timeout_s
    try:
        while time.monotonic() < end:
            ready, _, _ = select.select([master], [], [], 0.2)
            if not ready:
                if proc.poll() is not None:
                    break
                continue
            try:
                data = os.read(master, 1 << 16)
            except OSError:  # EIO: the child has closed the terminal
                break
            if not data:
                break
            times.append(time.monotonic())
            offsets.append(text_len)
            raw += data
            if screen is not None:
                screen.append(bytes(data))
            text_len = len(_ANSI.sub("", raw.decode("utf-8", "replace")))
        rc = proc.wait(timeout=max(end - time.monotonic(), 0.1))
    except subprocess.TimeoutExpired:
        rc = None  # still running at the timeout: killed, and the caller's check on the code fails
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
    return rc, _ANSI.sub("", raw.decode("utf-8", "replace")), times, offsets, bytes(raw)


def side_by_side(*runs):
    """Each of ``runs`` (a callable) in its own thread, at once; their results in order."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=len(runs)) as ex:
        return [f.result() for f in [ex.submit(r) for r in runs]]


def frame_times(text: str, title: str, times: list[float], offsets: list[int]) -> list[float]:
    """Wall time each frame (its title line) reached the terminal."""
    out = []
    for m in re.finditer(re.escape(title), text):
        i = bisect.bisect_right(offsets, m.start()) - 1
        out.append(times[max(i, 0)])
    return out


def terminal_lines(text: str) -> list[str]:
    return [x for x in re.split(r"[\r\n]", text) if x.strip()]


def short_row_route(tmp_path: Path, length_m: float = 10.0) -> Path:
    """A straight 10 m row due east (zone 17N, the paper's field's): the shortest pass worth watching."""
    lat, lon = 31.47, -83.53
    dlon = length_m / (111_320.0 * math.cos(math.radians(lat)))
    route = tmp_path / "route.csv"
    route.write_text(f"lat_deg,lon_deg\n{lat},{lon}\n{lat},{lon + dlon:.9f}\n")
    return route


@pytest.fixture(scope="module")
def short_path(tmp_path_factory):
    d = tmp_path_factory.mktemp("live")
    return d, teach_on_sim(load_profile(DEFAULT_PROFILE), d, 5, route_file=str(short_row_route(d)))


def test_repeat_live_view_in_an_80_column_terminal(short_path):
    d, path = short_path
    rc, text, times, offsets = run_in_pty(["repeat", "--sim", "--realtime", "--path", path, "--log", "run-live.csv",
                                           "--sim-scenario", str(OUTAGE), "--force"], d)
    assert rc in (0, 1), text[-2000:]
    assert "Traceback" not in text
    for item in ("row-1", "m to go", "cross-track", "┃", "speed", "target", "actual m/s", "articulation",
                 "actual deg", "relays L", "fix          rtk-fixed", "s old", "position 1-sigma", "controller   active",
                 "faults none", "DEAD RECKONING: no fix for"):
        assert item in text, item
    # The stop in large type (the block font's first row of DONE or STOP) with its code as the panel's title.
    assert big_text("DONE")[0] in text or big_text("STOP")[0] in text
    assert "end-of-path" in text or "position-uncertain" in text
    assert text.rstrip().splitlines()[-1].startswith("repeat: ")  # the summary after the last frame
    # Every line the view draws fits; the summary after it is one line for scripts, wrapped by the terminal.
    wide = [x for x in terminal_lines(text)[:-1] if cell_len(x) > COLS]
    assert not wide, wide[:3]
    frames = frame_times(text, "repeat  ", times, offsets)
    span = frames[-1] - frames[0]
    rate = (len(frames) - 1) / span
    gaps = [b - a for a, b in zip(frames, frames[1:])]
    print(f"\n{len(frames)} frames over {span:.1f} s: {rate:.2f} per s, longest gap {max(gaps):.2f} s")
    assert span > 5.0  # a real-time pass of a 10 m row with an outage lasts well over 5 s
    assert rate >= 2.0, rate
    assert max(gaps) < 1.0, max(gaps)


def test_record_live_view_warns_while_the_fix_is_missing(tmp_path):
    route = short_row_route(tmp_path, 8.0)
    rc, text, times, offsets = run_in_pty(["record", "--sim", "--realtime", "--route", str(route), "--out", "wp.csv",
                                           "--sim-scenario", str(OUTAGE)], tmp_path)
    assert rc == 0, text[-2000:]
    for item in ("fix          rtk-fixed", "s old", "satellites", "HDOP", "rows kept", "distance taught", "speed",
                 "m/s", "rejected     quality", "spacing", "jumps", "bad sentences", "ended by end of route",
                 "NO FIX: the receiver reports none"):
        assert item in text, item
    assert not [x for x in terminal_lines(text)[:-1] if cell_len(x) > COLS]
    frames = frame_times(text, "record  ", times, offsets)
    assert (len(frames) - 1) / (frames[-1] - frames[0]) >= 2.0
    assert text.rstrip().splitlines()[-1].startswith("record: ")


def test_record_live_view_hints_at_the_baud_rate_when_only_garbage_arrives(tmp_path):
    """A receiver at another baud rate: bytes arrive, but not one sentence checks out."""
    import random
    import threading

    rx_master, rx_slave = os.openpty()
    rng = random.Random(7)
    garbage = bytes(rng.choice(b"\x00\x7f\xe0\xf8\xfe\x86$GP,*") for _ in range(300)).replace(b"*", b"*\r\n")
    done = threading.Event()

    def receiver() -> None:  # 300 bytes every 0.1 s, as a 5 Hz receiver's bytes look at the wrong baud rate
        while not done.wait(0.1):
            os.write(rx_master, garbage)

    feeder = threading.Thread(target=receiver, daemon=True)
    feeder.start()
    try:
        rc, text, _, _ = run_in_pty(["record", "--gnss", os.ttyname(rx_slave), "--out", "wp.csv", "--duration", "2"],
                                    tmp_path)
    finally:
        done.set()
        feeder.join(timeout=2)
        os.close(rx_master)
        os.close(rx_slave)
    assert rc == 1, text[-2000:]  # nothing kept
    assert "only bad sentences arrive: wrong baud rate (--baud)" in text
    assert "NO FIX yet" not in text.rsplit("record  ", 1)[-1]  # the final frame says how it ended instead
    assert "ended by --duration 2 s" in text


def test_quiet_and_piped_stdout_show_no_frames(short_path):
    d, path = short_path
    res = subprocess.run([str(EXE), "repeat", "--sim", "--path", path, "--log", "run-quiet.csv", "--quiet", "--force"],
                         cwd=d, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stderr == "" and res.stdout.startswith("repeat: end of path") and "╭" not in res.stdout
    # Piped without --quiet: plain lines only every 5 s of the wall clock, so a pass this short shows none.
    res = subprocess.run([str(EXE), "repeat", "--sim", "--path", path, "--log", "run-piped.csv", "--force"],
                         cwd=d, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and res.stdout.count("\n") == 1 and "╭" not in res.stdout + res.stderr


def test_a_stop_is_drawn_the_moment_it_is_decided():
    from teachrepeat.live.view import LiveSink

    out = io.StringIO()
    sink = LiveSink(Console(file=out, width=COLS, force_terminal=True, color_system=None), pass_frame)
    with sink.live:
        sink(_pass_status())
        before = out.getvalue()
        sink(_pass_status(stop=StopReason(StopCode.CROSS_TRACK, "cross-track error +1.02 m exceeds 1 m")))
        drawn = out.getvalue()[len(before):]  # written by the call itself, not by the refresh thread
        assert big_text("STOP")[0] in drawn and "cross-track error +1.02 m exceeds 1 m" in drawn


def test_a_signal_stop_reaches_the_screen_at_once_and_the_coast_is_shown(short_path, tmp_path):
    # The probe: after a SIGTERM the view kept showing "controller active" at 1.2 m/s for the
    # 4 s of the coast, and the STOP came only after it. The stop decided outside the tick (a
    # signal, a lost device) must reach the screen as the tick's own stops do.
    from teachrepeat.runtime import services
    from teachrepeat.runtime.options import PassOptions, SimOptions
    from teachrepeat.runtime.signals import Interrupted
    from teachrepeat.sim.rig import sim_repeat_rig, start_on_path

    _, path_file = short_path
    profile = load_profile(DEFAULT_PROFILE)
    taught = services.load_pass_path(path_file)
    seen, raised = [], []

    def observer(sensed, loop):
        if not raised and sensed.t - loop.t_start > 3.0:
            raised.append(sensed.t - loop.t_start)
            raise Interrupted("SIGTERM")

    with sim_repeat_rig(profile, start_on_path(taught), taught.zone, SimOptions(5)) as rig:
        summary = services.repeat(profile, taught, PassOptions(path_file, str(tmp_path / "run.csv")).resolve(profile), rig,
                                  observer=observer, status_sink=seen.append)
    assert summary.stop_reason == "stopped by the operator (SIGTERM)"
    stopped = [st for st in seen if st.stop is not None]
    assert stopped[0].t_s == pytest.approx(raised[0], abs=0.05)  # on the screen the tick it was decided
    assert not stopped[0].enabled and stopped[0].speed_mps > 0.8  # still rolling: the coast is to come
    # The coast is shown at the live view's rate until the rover is at rest.
    gaps = [b.t_s - a.t_s for a, b in zip(stopped, stopped[1:])]
    assert len(stopped) >= 5 and max(gaps) <= 0.25
    assert stopped[-1].speed_mps < stopped[0].speed_mps - 0.5


# -- the pieces, on hand-worked values ---------------------------------------------------------------

def _pass_status(**kw) -> PassStatus:
    base = dict(t_s=12.4, segment="row-1", s_m=4.4, length_m=56.3, cross_track_m=0.049, cross_track_limit_m=1.0,
                speed_target_mps=1.2, speed_mps=1.18, articulation_target_deg=3.2, articulation_deg=2.9,
                relay_left=True, relay_right=False, fix_quality=FixQuality.RTK_FIXED, fix_age_s=0.1,
                position_sd_m=0.012, position_sd_limit_m=0.3, dead_reckoning=False, enabled=True, fw_state=2,
                fw_faults=0, fault_text="")
    base.update(kw)
    return PassStatus(**base)


def _teach_status(**kw) -> TeachStatus:
    base = dict(t_s=34.2, fix_quality=FixQuality.RTK_FIXED, fix_age_s=0.1, num_sats=14, hdop=0.7, rows_kept=312,
                rejected_quality=0, rejected_jump=0, skipped_spacing=12, bad_sentences=0, bad_detail="",
                valid_sentences=900, distance_m=41.3, speed_mps=1.1, min_quality="rtk-float", fix_period_s=0.2)
    base.update(kw)
    return TeachStatus(**base)


def _rendered(renderable, width: int = COLS) -> list[str]:
    c = Console(file=io.StringIO(), width=width, record=True, color_system=None)
    c.print(renderable)
    return c.export_text().splitlines()


def test_lightbar_marker_by_hand():
    # 2 cm a cell, 15 cells a side, the path at cell 15; left of the path (positive) is left of centre.
    assert lightbar_cell(0.0) == 15
    assert lightbar_cell(0.049) == 13  # 2.45 cells -> 2
    assert lightbar_cell(-0.10) == 20  # 5 cells right of centre
    assert lightbar_cell(-0.235) == 27  # 11.75 cells -> 12
    assert lightbar_cell(0.31) == 0 and lightbar_cell(-5.0) == 30  # pinned to the ends beyond 0.30 m
    assert lightbar_cell(math.nan) == 15


def test_dead_reckoning_after_one_and_a_half_fix_periods():
    assert not fix_missing(0.29, 0.2) and fix_missing(0.31, 0.2) and fix_missing(None, 0.2)


def test_every_frame_fits_80_columns_even_with_long_words():
    long_faults = "e-stop, pot, encoder, refused command, watchdog reset, command timeout, configuration"
    reason = StopReason(StopCode.POT_FAULT, "articulation potentiometer out of its calibrated range or moving "
                                            "faster than the valves can (wire off?)")
    worst = _pass_status(segment="turn-12", s_m=10234.5, length_m=10500.25, cross_track_m=-12.3456,
                         speed_target_mps=-1.0, articulation_target_deg=-45.0, articulation_deg=None,
                         relay_left=None, relay_right=None, fix_quality=None, fix_age_s=None, dead_reckoning=True,
                         fw_state=None, fw_faults=127, fault_text=long_faults, stop=reason, t_s=12345.6,
                         relay_switches=4294967295, driven_m=0.001)
    for frame in (pass_frame(worst), pass_frame(_pass_status()), pass_frame(None),
                  teach_frame(_teach_status(bad_detail="46 bad checksum, 2 out of range (lat_deg 1, lon_deg 1), "
                                                       "3 not NMEA, 1 time backwards", bad_sentences=52,
                                            valid_sentences=0)),
                  teach_frame(None)):
        lines = _rendered(frame)
        assert max(cell_len(x) for x in lines) <= COLS, lines
    text = "\n".join(_rendered(pass_frame(worst)))
    assert "DEAD RECKONING: no fix for ever" in text and "configuration" in text and "pot-fault" in text
    # A wider terminal still gets 80 columns; a narrower one gets its own width.
    assert max(cell_len(x) for x in _rendered(pass_frame(_pass_status()), 160)) == COLS
    assert max(cell_len(x) for x in _rendered(pass_frame(_pass_status()), 60)) <= 60


def test_pass_frame_shows_the_values():
    text = "\n".join(_rendered(pass_frame(_pass_status(stop=END_OF_PATH, relay_switches=94, driven_m=56.3))))
    assert "valves       94 relay switches this pass, 1.67 per metre driven" in text  # 94 / 56.3
    assert "valves" not in "\n".join(_rendered(pass_frame(_pass_status())))  # before telemetry: nothing to count
    assert "  valves 94 switches" in pass_line(_pass_status(relay_switches=94, driven_m=56.3))
    # in the first metre, a count but no rate yet (2 switches over 5 cm are not 40 per metre)
    early = "\n".join(_rendered(pass_frame(_pass_status(relay_switches=2, driven_m=0.05))))
    assert "valves       2 relay switches this pass " in early  # then the panel's padding
    assert "per metre" not in early
    for item in ("row-1", "4.4 m of 56.3 m", "51.9 m to go", "+0.049 m", "1.20 target", "1.18 actual m/s",
                 "+3.2 target", "+2.9 actual deg", "relays L ON  R off", "rtk-fixed, 0.1 s old",
                 "position 1-sigma 0.012 m", "controller   active", "faults none", "end-of-path", "end of path"):
        assert item in text, item
    assert big_text("DONE")[0] in text and "DEAD RECKONING" not in text


def test_big_text_rows():
    assert big_text("stop") == [" ████ █████  ███  ████ ", "█       █   █   █ █   █",
                                " ███    █   █   █ ████ ", "    █   █   █   █ █    ", "████    █    ███  █    "]


def test_teach_warnings_and_hint():
    assert _teach_status().warning == "" and _teach_status().hint == ""
    assert _teach_status(fix_quality=None, fix_age_s=None).warning == "NO FIX yet: nothing is being recorded"
    assert _teach_status(fix_age_s=2.5).warning == "NO FIX for 2.5 s: nothing is being recorded"
    assert _teach_status(fix_quality=FixQuality.SINGLE).warning == ("fix single is below --min-quality rtk-float: "
                                                                    "not recorded")
    assert _teach_status(fix_quality=FixQuality.DEAD_RECKONING).warning.startswith("fix dead-reckoning is below")
    assert _teach_status(fix_quality=FixQuality.NONE).warning.startswith("NO FIX: the receiver reports none")
    assert "wrong baud rate" in _teach_status(bad_sentences=40, valid_sentences=0).hint
    assert _teach_status(bad_sentences=40, valid_sentences=1).hint == ""


def test_teach_watch_sums_the_distance_between_kept_fixes():
    from types import SimpleNamespace as NS

    from teachrepeat.devices.nmea import GnssFix, GnssMotion, NmeaCounts

    w = TeachWatch("rtk-float", 0.2)
    fix = GnssFix("120000.00", 31.0, -83.0, 100.0, FixQuality.RTK_FLOAT, 11, 0.9)
    a, b, c = NS(easting_m=0.0, northing_m=0.0), NS(easting_m=3.0, northing_m=4.0), NS(easting_m=3.0, northing_m=5.0)
    for t, anchor in ((0.2, None), (0.4, a), (0.6, a), (0.8, b), (1.0, c)):
        w.on_fix(t, fix, anchor)
    w.on_motion(GnssMotion("120000.00", 1.25, 90.0))
    w.on_motion(GnssMotion("120000.00", math.nan, 90.0))  # a VTG without speed keeps the last one
    st = w.status(1.3, NS(accepted=3, rejected_quality=1, rejected_jump=0, skipped_spacing=1), NmeaCounts(gga=5))
    assert st.distance_m == pytest.approx(6.0)  # 5 m from a to b, 1 m from b to c
    assert st.fix_age_s == pytest.approx(0.3) and st.speed_mps == 1.25 and st.num_sats == 11
    assert st.valid_sentences == 5 and st.warning == "" and st.rows_kept == 3
    line = teach_line(st)
    assert "3 rows" in line and "6.0 m" in line and "rtk-float, 0.3 s old" in line


def test_plain_lines_every_five_seconds_of_the_wall_clock():
    wall = [0.0]
    out: list[str] = []
    sink = PlainSink(out.append, pass_line, 5.0, lambda: wall[0])
    for t in (0.0, 1.0, 4.9, 5.0, 6.0, 9.9, 10.0):
        wall[0] = t
        sink(_pass_status(t_s=t))
    assert [x.split()[0] for x in out] == ["5.0", "10.0"]  # the first a period after the start, then each period
    wall[0] = 10.1
    sink(_pass_status(t_s=10.1, dead_reckoning=True, stop=StopReason(StopCode.NO_FIX, "no fix")))
    assert out[-1].endswith("DEAD RECKONING  STOP: no fix")  # a stop is printed at once
    sink(_pass_status(t_s=10.2, stop=StopReason(StopCode.NO_FIX, "no fix")))
    assert len(out) == 3  # and only once
    quiet = []
    short = PlainSink(quiet.append, pass_line, 5.0, lambda: 1.0)
    short(_pass_status(stop=END_OF_PATH))
    assert quiet == []  # a job shorter than a period prints only its summary



def test_the_plain_lines_begin_with_the_started_line_at_once_and_quiet_prints_none():
    from teachrepeat.live.view import live_view

    out, err = io.StringIO(), io.StringIO()  # not terminals: plain lines on stderr
    with live_view("record", stdout=out, stderr=err, started="record: reading the GNSS receiver at COM3") as sink:
        assert err.getvalue() == "record: reading the GNSS receiver at COM3\n"  # before any status
        assert isinstance(sink, PlainSink)
    with live_view("record", quiet=True, stderr=err, started="again") as sink:
        assert sink is None and "again" not in err.getvalue()  # --quiet: the summary alone


# -- issue 32 item 1: the view says why, and shows the corrections ------------------------------------

CORRECTIONS_OUTAGE = ROOT / "profiles" / "scenarios" / "corrections-outage.toml"


def test_repeat_names_the_corrections_slowdown_at_60_and_80_columns_and_no_color_means_no_colour(short_path):
    """corrections-outage: corrections lost at 2 s of the world (GGA's age 1 s then): the target falls to 0.50 at
    an age of 5 s and the screen says so, in colour, with the age; then the stop at 15 s. The terminals of 60 and
    80 columns and one of 60 with NO_COLOR run side by side (each in real time)."""
    d, path = short_path

    def run(cols: int, tag: str, env_extra: dict | None = None):
        return lambda: pty_run(["repeat", "--sim", "--realtime", "--path", path, "--log", f"run-corr{tag}.csv",
                                "--sim-scenario", str(CORRECTIONS_OUTAGE), "--force"], d, cols=cols,
                               env_extra=env_extra)

    r60, r80, plain = side_by_side(run(60, "60"), run(80, "80"), run(60, "-nocolour", {"NO_COLOR": "1"}))
    for cols, (rc, text, _, _, raw) in ((60, r60), (80, r80)):
        _corrections_slowdown_on_screen(cols, rc, text, raw.decode("utf-8", "replace"))
    raw = plain[4].decode("utf-8", "replace")
    assert "slowed by" in raw and not re.search(r"\x1b\[[0-9;]*3[1-7]m", raw)


def _corrections_slowdown_on_screen(cols: int, rc, text: str, raw: str) -> None:
    assert rc == 1, text[-2000:]
    assert "Traceback" not in text
    frames = text.split("╭─ repeat  ")[1:]
    slowed = [f for f in frames if "slowed by    corrections age 0.50 m/s" in f]
    assert slowed, text[-3000:]
    for f in slowed:  # named with its value beside the target it holds down, the age past 5 s beside it
        assert "0.50 target" in f
        age = float(re.search(r"corrections  sim  age +([0-9.]+) s", f).group(1))
        assert age > 5.0, f
    # Before the age reaches 5 s nothing is named: the target is the pass's own.
    early = [f for f in frames if (m := re.search(r"age +([0-9.]+) s", f)) and float(m.group(1)) < 4.5
             and "rtk-fixed" in f]
    assert early and not [f for f in early if "slowed by" in f]
    assert "(older than 5 s)" in text  # the rule: room for it at 60 columns as at 80
    assert "corrections-stale" in text and big_text("STOP")[0] in text
    assert "caster or radio or mobile link down?" in text  # the stop's reason in full, broken between words
    assert not [x for x in terminal_lines(text)[:-1] if cell_len(x) > cols]
    # The safety slowdown in colour (bold yellow, SGR 33) on the terminal; NO_COLOR turns colour off.
    i = raw.index("corrections age")
    assert "33m" in raw[max(i - 40, 0):i]


def test_record_shows_the_ntrip_caster_killed_for_14_s(tmp_path):
    """record --gnss PTY --ntrip: the corrections line names the caster (80) or its mountpoint (60), says
    connected, then "reconnecting in N s" with the age growing while the caster is down 14 s, then connected.
    The two terminals, each with its own receiver and caster, run side by side (each in real time)."""
    (tmp_path / "60").mkdir()
    (tmp_path / "80").mkdir()
    side_by_side(lambda: _ntrip_outage_on_screen(tmp_path / "60", 60), lambda: _ntrip_outage_on_screen(tmp_path / "80", 80))


def _ntrip_outage_on_screen(tmp_path: Path, cols: int) -> None:
    import threading

    from helpers import read_csv, wait_until
    from test_ntrip import MOUNT, PASSWORD, USER, Caster, Receiver, frames

    receiver = Receiver()
    caster = Caster(2, frames(400), period_s=0.2)
    port = caster.port
    restarted: list[Caster] = []

    screen: list[bytes] = []

    def oldest_age_shown_s() -> float:  # the last chunks only: the age grows while the caster is down
        text = _ANSI.sub("", b"".join(screen[-3:]).decode("utf-8", "replace"))
        return max((float(a) for a in re.findall(r"age +([0-9.]+) s", text)), default=0.0)

    def outage() -> None:
        wait_until("the product connected", lambda: caster.connections >= 1 and len(caster.sent) >= 10)
        caster.close()  # killed: its connections and its socket
        # Down until the screen has shown the corrections 14 s old: the outage ends on what the operator saw.
        wait_until("the screen to show the corrections 14 s old", lambda: oldest_age_shown_s() >= 14.0,
                   timeout_s=30.0)
        restarted.append(Caster(2, frames(400), period_s=0.2, port=port))

    killer = threading.Thread(target=outage, daemon=True)
    killer.start()
    try:
        rc, text, _, _, _ = pty_run(["record", "--gnss", receiver.name, "--baud", "115200", "--min-spacing", "0",
                                     "--ntrip", f"ntrip://{USER}@127.0.0.1:{port}/{MOUNT}", "--duration", "24",
                                     "--out", "wp.csv"], tmp_path, timeout_s=60.0, cols=cols,
                                    env_extra={"TEACHREPEAT_NTRIP_PASSWORD": PASSWORD}, screen=screen)
        killer.join(20)
    finally:
        for c in restarted:
            c.close()
        receiver.close()
    assert rc == 0, text[-2000:]
    assert restarted and restarted[0].connections >= 1, "the relay never reconnected"
    frames_ = text.split("╭─ record  ")[1:]
    lines = [re.search(r"corrections  (.*?) *│", f).group(1) for f in frames_ if "corrections  " in f]
    where = f"127.0.0.1:{port}/{MOUNT}" if cols == 80 else MOUNT
    assert all(where in x for x in lines), lines[:3]
    states = ["connected" if "  connected" in x else "reconnecting" if "reconnecting in" in x else "other"
              for x in lines]
    first_down = states.index("reconnecting")
    back = states.index("connected", first_down)
    assert "connected" in states[:first_down] and back > first_down
    down = lines[first_down:back]
    print(f"\n{cols} columns: last up {lines[first_down - 1]!r}; down {down[0]!r} .. {down[-1]!r}; back {lines[back]!r}")
    ages = [float(re.search(r"age +([0-9.]+) s", x).group(1)) for x in down]
    assert max(ages) > 12.0, down  # the age counted on through the outage (14 s, less the first retries)
    assert any(re.search(r"reconnecting in \d+ s", x) for x in down)
    if cols == 80:
        assert any(re.search(r"B/s", x) for x in lines[:first_down])  # bytes per second while it streams
    assert not [x for x in terminal_lines(text)[:-1] if cell_len(x) > cols]
    assert PASSWORD not in text
    meta, _ = read_csv(tmp_path / "wp.csv")
    assert meta["corrections"] == f"ntrip 127.0.0.1:{port}/{MOUNT}"


def _limited(**kw) -> PassStatus:
    from teachrepeat.control.speedlimits import SpeedLimit
    from teachrepeat.live.status import CorrectionsLink

    base = dict(speed_target_mps=0.5, relay_switches=12, driven_m=20.0, corrections_age_s=9.3,
                speed_limits=(SpeedLimit("corrections age", 0.5, True, "older than 5 s"),
                              SpeedLimit("turn exit", 0.74, False, "joint still unwinding"),
                              SpeedLimit("turn", 0.9, False, "lateral accel"),
                              SpeedLimit("turn", 1.1, False, "near full lock")),
                corrections=CorrectionsLink("ntrip caster.example:2101/MOUNT", "reconnecting in 8 s", 1234.0))
    base.update(kw)
    return _pass_status(**base)


def test_the_view_names_every_limit_at_80_and_drops_detail_in_order_at_60():
    wide = "\n".join(_rendered(pass_frame(_limited(), 80), 80))
    # At 80 every cause with its value on one line (a cause once: its lowest), the rules left out to keep it one,
    # and the whole corrections line. With two causes the lowest's rule fits.
    assert "slowed by    corrections age 0.50 m/s, turn exit 0.74 m/s, turn 0.90 m/s" in wide
    assert "1.10" not in wide and "lateral accel" not in wide
    two = "\n".join(_rendered(pass_frame(_limited(speed_limits=_limited().speed_limits[:2]), 80), 80))
    assert "slowed by    corrections age 0.50 m/s (older than 5 s), turn exit 0.74 m/s " in two
    assert "corrections  ntrip caster.example:2101/MOUNT  reconnecting in 8 s  age 9.3 s" in wide
    assert "relays L ON  R off" in wide and "0.60 per metre driven" in wide
    narrow = _rendered(pass_frame(_limited(), 60), 60)
    text = "\n".join(narrow)
    assert max(cell_len(x) for x in narrow) <= 60 and "…" not in text  # dropped, not cut
    # 60: bytes/s, the caster's host, the rules, the relays and the per-metre rate go; every limit stays,
    # the ones that do not fit on a line of their own.
    assert "slowed by    corrections age 0.50 m/s," in text and "             turn exit 0.74 m/s, turn 0.90 m/s" in text
    assert "corrections  MOUNT  reconnecting in 8 s  age 9.3 s" in text
    assert "relays" not in text and "per metre" not in text and "B/s" not in text
    # 34 columns: a line for each limit.
    tiny = _rendered(pass_frame(_limited(), 34), 34)
    assert max(cell_len(x) for x in tiny) <= 34


def test_dead_reckoning_says_no_fix_not_the_last_fix_as_current():
    st = _pass_status(dead_reckoning=True, fix_age_s=6.7)
    text = "\n".join(_rendered(pass_frame(st, 80), 80))
    assert "fix          no fix for 6.7 s (last: rtk-fixed)" in text and "6.7 s old" not in text
    assert "no fix for 6.7 s (last: rtk-fixed)" in "\n".join(_rendered(pass_frame(st, 60), 60))
    assert "fix no fix for 6.7 s (last: rtk-fixed)" in pass_line(st) and "DEAD RECKONING" in pass_line(st)


def test_the_teach_view_shows_the_corrections():
    from teachrepeat.live.status import RADIO_SOURCE, CorrectionsLink

    st = _teach_status(corrections=CorrectionsLink(RADIO_SOURCE), corrections_age_s=1.04)
    assert "corrections  radio (from the receiver's port)  age 1.0 s" in "\n".join(_rendered(teach_frame(st, 80), 80))
    assert "corrections radio (from the receiver's port), age 1.0 s" in teach_line(st)
    narrow = _rendered(teach_frame(st, 60), 60)
    assert max(cell_len(x) for x in narrow) <= 60


def test_corrections_source_names():
    from teachrepeat.live.status import RADIO_SOURCE, corrections_source

    assert corrections_source("serial", "caster.example:2101/MOUNT", True) == "ntrip caster.example:2101/MOUNT"
    assert corrections_source("sim", None, True) == corrections_source("hil", None, False) == "sim"
    assert corrections_source("serial", None, True) == RADIO_SOURCE
    assert corrections_source("serial", None, False) == corrections_source("file", None, False) == "none"
    # A rig with an NTRIP relay: the source from its caster, the state and rate from the relay's link.
    from teachrepeat.devices.ntrip import NtripLinkState
    from teachrepeat.live.status import CorrectionsLink
    from teachrepeat.runtime.rig import Rig, corrections_link

    rig = Rig(gnss=None, clock=None, corrections="caster.example:2101/MOUNT",
              ntrip_link=lambda: NtripLinkState("caster.example:2101/MOUNT", "reconnecting in 4 s", 0.0))
    assert corrections_link(rig, False) == CorrectionsLink("ntrip caster.example:2101/MOUNT", "reconnecting in 4 s", 0.0)
    assert corrections_link(Rig(gnss=None, clock=None, kind="sim"), True) == CorrectionsLink("sim")


def test_the_sim_teach_header_names_the_corrections_and_the_receivers_date(tmp_path):
    from helpers import read_csv

    route = short_row_route(tmp_path, 6.0)
    teach_on_sim(load_profile(DEFAULT_PROFILE), tmp_path, 3, route_file=str(route))
    meta, _ = read_csv(tmp_path / "wp3.csv")
    assert meta["corrections"] == "sim"
    assert re.fullmatch(r"\d{4}-\d\d-\d\d", meta["receiver_date_utc"])
