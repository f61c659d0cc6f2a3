"""SIGTERM, SIGHUP and SIGQUIT end a pass or a teach as Ctrl-C does (issue 10 item 4).

The command runs in real time against the simulator in its own process and is
sent the signal as ``systemctl stop``, a closed ssh session or ``timeout`` would:
the stop goes out, the last row and the summary are written, exit 1 for a pass
(it did not reach the path's end), and nothing already recorded is lost.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import wait_until
from sim_passes import teach_on_sim
from teachrepeat.logs import read_table
from teachrepeat.profile import load_profile

EXE = [sys.executable, "-m", "teachrepeat.cli"]


@pytest.fixture(scope="module")
def path_file(tmp_path_factory, shared_dir):
    work = tmp_path_factory.mktemp("signals")
    return teach_on_sim(load_profile(), work, 1, shared_dir=shared_dir)


@pytest.fixture(autouse=True)
def _handlers_restored():
    """The process's signal handlers as they were: ``cli.main`` keeps its own once a signal came, as its process ends."""
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)}
    yield
    for sig, handler in saved.items():
        signal.signal(sig, handler)


def _start(args, cwd):
    return subprocess.Popen(EXE + args, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_for_rows(file: Path, rows: int, timeout_s: float = 30.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if file.exists() and sum(1 for x in file.read_text().splitlines() if x and not x.startswith("#")) > rows:
            return
        time.sleep(0.1)
    raise AssertionError(f"{file} did not grow to {rows} rows")


@pytest.mark.parametrize("sig, name", [(signal.SIGTERM, "SIGTERM"), (signal.SIGHUP, "SIGHUP"), (signal.SIGQUIT, "SIGQUIT")])
def test_a_signal_stops_the_pass_with_its_name(path_file, tmp_path, sig, name):
    log = tmp_path / "run.csv"
    proc = _start(["repeat", "--sim", "--realtime", "--quiet", "--path", path_file, "--log", str(log)], tmp_path)
    _wait_for_rows(log, 10)  # driving: the log has rows
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, (out, err)
    assert b"Traceback" not in err, err
    assert f"stopped by the operator ({name})" in out.decode(), out
    table = read_table(str(log))
    reasons = [r for r in table.text("stop_reason") if r]
    assert reasons and reasons[-1] == f"stopped by the operator ({name})"
    # the stop went out at once: the host's swashplate command is neutral on the rows after the signal
    assert table.floats("speed_target_mps")[-1] == 0.0


def test_a_signal_ends_a_teach_with_every_fix_kept(tmp_path):
    out_file = tmp_path / "wp.csv"
    proc = _start(["record", "--sim", "--realtime", "--quiet", "--out", str(out_file)], tmp_path)
    _wait_for_rows(out_file, 5)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    assert b"Traceback" not in err, err
    summary = out.decode()
    assert "ended by SIGTERM" in summary, summary
    kept = int(summary.split(" accepted")[0].split()[-1])
    rows = [x for x in out_file.read_text().splitlines() if x and not x.startswith("#")]
    assert len(rows) - 1 == kept >= 5  # the header line, then one row per accepted fix


def test_a_second_ctrl_c_still_stops_and_ends_at_once(path_file, tmp_path):
    log = tmp_path / "run.csv"
    proc = _start(["repeat", "--sim", "--realtime", "--quiet", "--path", path_file, "--log", str(log)], tmp_path)
    _wait_for_rows(log, 10)
    proc.send_signal(signal.SIGINT)
    # The stop has gone out and the coast has begun: the log's rows carry the stop's reason.
    wait_until("the coast's first row in the run log",
               lambda: "stopped by the operator (Ctrl-C)" in log.read_text(), proc)
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    out, err = proc.communicate(timeout=30)
    assert time.monotonic() - t0 < 3.0  # no 4 s coast after the second press
    assert proc.returncode == 1 and b"Traceback" not in err, err
    table = read_table(str(log))
    assert [r for r in table.text("stop_reason") if r][-1] == "stopped by the operator (Ctrl-C)"
    assert table.floats("speed_target_mps")[-1] == 0.0


def test_a_signal_inside_a_deferred_block_is_raised_when_it_ends():
    # The recorder writes a row and counts it inside deferred(): a SIGTERM between the two
    # left the summary one row short of the file (this test's teach above, 1 run in ~5).
    from teachrepeat.runtime.signals import Interrupted, asked, deferred, heard, signals_as_interrupts

    done = []
    with signals_as_interrupts():
        with pytest.raises(Interrupted) as caught:
            with deferred():
                os.kill(os.getpid(), signal.SIGTERM)
                with deferred():  # nested: held until the outermost block ends
                    os.kill(os.getpid(), signal.SIGHUP)
                done.append("inner")
                done.append("outer")  # reached: nothing was raised in the middle
        assert caught.value.how == "SIGTERM"  # the first one held is the one raised
        # The ones after are counted, never raised: raised, they interrupted the stop the first
        # one asked for (issue 27 item 4).
        os.kill(os.getpid(), signal.SIGTERM)
        assert heard() == 3 and asked() == "SIGTERM"
    assert done == ["inner", "outer"]
    with signals_as_interrupts():  # a new block: outside deferred() a signal raises at once, as before
        with pytest.raises(Interrupted):
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(100):
                time.sleep(0.01)


def test_a_signal_before_the_pass_takes_over_gets_one_line_and_exit_1(path_file, tmp_path, monkeypatch, capsys):
    # Typer catches a KeyboardInterrupt raised while a command starts (opening the rig, the
    # handshake) and returns a bare 130: the probe saw exit 130 and nothing on stderr for a
    # SIGTERM 0.6-3 s after `repeat` was launched.
    from teachrepeat import cli
    from teachrepeat.runtime import services

    def interrupted_while_loading(*_args, **_kwargs):
        os.kill(os.getpid(), signal.SIGTERM)  # raised by main()'s handler as Interrupted("SIGTERM")
        # The handler raises before the next bytecode of this thread: nothing is waited for.
        raise AssertionError("the signal was not raised as it arrived")

    monkeypatch.setattr(services, "load_pass_path", interrupted_while_loading)
    monkeypatch.setattr(sys, "argv", ["teachrepeat", "repeat", "--sim", "--path", path_file,
                                      "--log", str(tmp_path / "run.csv")])
    with pytest.raises(SystemExit) as exited:
        cli.main()
    assert exited.value.code == 1
    assert capsys.readouterr().err.splitlines() == ["teachrepeat: interrupted (SIGTERM)"]
    assert not (tmp_path / "run.csv").exists()


# -- signals in any number, any order, at any moment (since issue 27 item 4) ----------------------

TAP = [sys.executable, str(Path(__file__).with_name("wire_tap.py"))]
NAMES = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM", signal.SIGHUP: "SIGHUP", signal.SIGQUIT: "SIGQUIT"}


def _tapped(args, cwd: Path, env: dict[str, str] | None = None):
    """``teachrepeat ARGS`` with every byte written to the simulated controller kept in cwd/wire.bin."""
    wire = cwd / "wire.bin"
    full = {**os.environ, "TR_WIRE_TAP": str(wire), **(env or {})}
    return subprocess.Popen(TAP + args, cwd=cwd, env=full, stdout=subprocess.PIPE, stderr=subprocess.PIPE), wire


def _assert_ended_cleanly(proc, out: bytes, err: bytes, log: Path, wire: Path, sent: list[str], suffix: str = ""):
    """Exit 1, no traceback; the summary, the run log's last row and the wire all show the one clean stop."""
    from wire_tap import commands

    assert proc.returncode == 1, (out, err)
    assert b"Traceback" not in err, err
    # The reason is the first signal the process saw: the kernel (and Python, by signal number)
    # may hand over two pending signals in either order, so any one of those sent.
    reasons = {f"stopped by the operator ({name}){suffix}" for name in sent}
    lines = [x for x in out.decode().splitlines() if x.startswith("repeat: ")]
    assert len(lines) == 1, out  # the summary, once
    table = read_table(str(log))
    last = table.text("stop_reason")[-1]
    assert last in reasons, last
    assert lines[0].startswith(f"repeat: {last} after "), lines[0]
    assert table.floats("speed_target_mps")[-1] == 0.0
    sent_commands = commands(wire.read_bytes())
    assert sent_commands and sent_commands[-1].enable == 0, sent_commands[-3:]
    enables = [c.enable for c in sent_commands]
    if 1 in enables:  # the stop went out first: once it did, the controller never got enable=1 again
        stop_at = enables.index(0, enables.index(1))
        assert 1 not in enables[stop_at:], enables[stop_at:]
    return last


@pytest.mark.parametrize("sent, at_stop", [
    ((signal.SIGTERM, signal.SIGHUP), ""),  # a supervisor's TERM as the ssh session drops
    ((signal.SIGTERM, signal.SIGINT), ""),
    # Ctrl-C pressed three times: sent from outside, the kernel folds presses microseconds apart
    # into one, so the second and third come from inside, the moment the stop begins (a few us on).
    ((signal.SIGINT,), "SIGINT,SIGINT"),
], ids=["TERM+HUP", "TERM+INT", "3xINT"])
def test_signals_back_to_back_still_stop_cleanly(path_file, tmp_path, sent, at_stop):
    # A tester's finding: SIGTERM then SIGHUP within microseconds skipped the clean stop, no
    # summary, and in 4 of 10 runs no stop at all (the port closed with enable=1 last).
    log = tmp_path / "run.csv"
    proc, wire = _tapped(["repeat", "--sim", "--realtime", "--quiet", "--path", path_file, "--log", str(log)], tmp_path,
                         {"TR_SIGNALS_AT": f"stop_command:{at_stop}"} if at_stop else None)
    _wait_for_rows(log, 10)  # driving: the log has rows
    for sig in sent:  # back to back: microseconds apart, well within 1 ms
        os.kill(proc.pid, sig)
    out, err = proc.communicate(timeout=30)
    _assert_ended_cleanly(proc, out, err, log, wire, [NAMES[s] for s in sent])
    # it had moved: enable=1 went out before the stop
    from wire_tap import commands

    assert any(c.enable for c in commands(wire.read_bytes()))


@pytest.mark.parametrize("phase, names", [
    ("handshake", "SIGTERM"),  # before the controller's boot sentence is even read
    ("initialise", "SIGTERM,SIGHUP"),  # configured and re-armed, waiting for a fix and the heading
    ("initialise", "SIGINT,SIGINT,SIGINT"),
])
def test_a_signal_during_start_up_stops_before_the_pass_moved(path_file, tmp_path, phase, names):
    log = tmp_path / "run.csv"
    proc, wire = _tapped(["repeat", "--sim", "--quiet", "--path", path_file, "--log", str(log)], tmp_path,
                         {"TR_SIGNALS_AT": f"{phase}:{names}"})
    out, err = proc.communicate(timeout=60)
    sent = [NAMES[getattr(signal, n)] for n in names.split(",")]
    _assert_ended_cleanly(proc, out, err, log, wire, sent, suffix=" before the pass moved")
    from wire_tap import commands

    assert not any(c.enable for c in commands(wire.read_bytes()))  # never enabled
    assert len(read_table(str(log)).text("stop_reason")) == 1  # one row: the stop, where it stood


def test_two_signals_back_to_back_end_a_teach_with_every_fix_kept(tmp_path):
    out_file = tmp_path / "wp.csv"
    proc = _start(["record", "--sim", "--realtime", "--quiet", "--out", str(out_file)], tmp_path)
    _wait_for_rows(out_file, 5)
    os.kill(proc.pid, signal.SIGTERM)
    os.kill(proc.pid, signal.SIGHUP)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0 and b"Traceback" not in err, (out, err)
    summary = out.decode()
    assert "ended by SIGTERM" in summary or "ended by SIGHUP" in summary, summary
    kept = int(summary.split(" accepted")[0].split()[-1])
    rows = [x for x in out_file.read_text().splitlines() if x and not x.startswith("#")]
    assert len(rows) - 1 == kept >= 5  # the held-back fix written, and counted
