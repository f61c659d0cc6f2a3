"""A person at the terminal: the controller is read while they work, not only after they press Enter.

The review found it: ``ConsoleOperator.act`` blocked in ``input()`` for the
whole of the circles and nothing read the controller meanwhile, so a real
compass session recorded no IMU sample at all (recording stopped the moment
Enter came back, before the next read) and the fit was refused; the pot and
encoder flows left the port unread during every prompt too, so the first read
after Enter was of frames queued (or dropped) long before. The simulated
person pumps the link itself, which is why the simulated sessions passed.

Here a fake controller sends telemetry and IMU frames in the link's real
protocol as the injected clock passes, into a bounded receive buffer that
drops what does not fit (a tty without flow control), and a fake keyboard
types its lines at set times on that clock. Everything is deterministic.
"""

from __future__ import annotations

import io as stdio
import math
import os
import shutil
from contextlib import contextmanager

import numpy as np
import pytest

from teachrepeat.calibrate import flows
from teachrepeat.calibrate.compass import DEFAULT_DIP_DEG
from teachrepeat.calibrate.flows import CalIO, ConsoleOperator, Quit, StdinLines
from teachrepeat.calibrate.options import CalibrationOptions, CompassOptions
from teachrepeat.calibrate.rig import CalibrationRig
from teachrepeat.calibrate.service import calibrate
from teachrepeat.devices import link
from teachrepeat.logs import read_table
from teachrepeat.profile import DEFAULT_PROFILE, load_profile
from teachrepeat.runtime.rig import InstantClock  # the injected clock: time passes only when someone sleeps until later

FIELD_GAUSS = load_profile().imu.field_gauss
HARD_IRON = {1: (0.21, -0.13, 0.08), 2: (-0.05, 0.17, -0.02)}
TURN_DPS = 7.2  # 0.4 m/s on the 3.4 m radius of 30 degrees' articulation: two circles in 100 s
TELEMETRY_HZ, IMU_HZ = 50, 20
RX_BUFFER_BYTES = 4096  # the kernel's n_tty receive buffer; beyond it, without flow control, bytes are lost


class CirclingController:
    """The navigation controller of a rover driven in slow level circles, as its serial port gives it.

    Frames are made at their own times (telemetry at 50 Hz, each IMU at 20 Hz) up to the clock's
    now when the port is read, and queue in a receive buffer of ``RX_BUFFER_BYTES``: a frame that
    does not fit is lost, as on a tty whose reader is away.
    """

    def __init__(self, clock: InstantClock, imus: tuple[int, ...] = (1, 2)) -> None:
        self.clock, self.imus = clock, imus
        self.made_until = 0.0
        self.next_tl, self.next_im = 0.0, 0.0
        self.buffer = bytearray()
        self.imu_sent: dict[int, list[float]] = {1: [], 2: []}  # when each IMU frame was made
        self.imu_lost = 0

    @staticmethod
    def mag(imu_id: int, t: float) -> tuple[float, float, float]:
        """The raw magnetometer at time ``t``: the field turned by the heading, plus the IMU's hard iron."""
        psi = math.radians(TURN_DPS * t)
        h, v = FIELD_GAUSS * math.cos(math.radians(DEFAULT_DIP_DEG)), -FIELD_GAUSS * math.sin(math.radians(DEFAULT_DIP_DEG))
        hx, hy, hz = HARD_IRON[imu_id]
        return hx + h * math.cos(-psi), hy + h * math.sin(-psi), hz + v

    def _queue(self, frame: bytes) -> bool:
        if len(self.buffer) + len(frame) > RX_BUFFER_BYTES:
            return False
        self.buffer += frame
        return True

    def _make(self, until: float) -> None:
        while min(self.next_tl, self.next_im) <= until + 1e-9:
            if self.next_tl <= self.next_im:
                fields = {f: 0 for f in link.Telemetry._fields}
                fields.update(ms=round(1000 * self.next_tl), pot_adc_count=493.0, enc_left_count=round(100 * self.next_tl),
                              enc_right_count=round(101 * self.next_tl))
                self._queue(link.encode(link.Telemetry(**fields)))
                self.next_tl += 1.0 / TELEMETRY_HZ
            else:
                t = self.next_im
                for imu_id in self.imus:
                    mx, my, mz = self.mag(imu_id, t)
                    frame = link.encode(link.Imu(round(1000 * t), imu_id, 0.0, TURN_DPS, 0.0, 0.0, 9.81, 0.0, 0.0,
                                                 TURN_DPS, mx, my, mz))
                    if self._queue(frame):
                        self.imu_sent[imu_id].append(t)
                    else:
                        self.imu_lost += 1
                self.next_im += 1.0 / IMU_HZ

    def read(self) -> bytes:
        self._make(self.clock.now())
        out, self.buffer = bytes(self.buffer), bytearray()
        return out

    def write(self, data: bytes) -> int:
        return len(data)

    def close(self) -> None:
        pass


class Keyboard:
    """A person at the keyboard: each ``(t, line)`` is typed, Enter included, once the clock reaches ``t``.

    A line that is an exception class happens then instead: ``KeyboardInterrupt`` is a Ctrl-C (the
    SIGINT arrives while the operator waits), ``EOFError`` the end of input (Ctrl-D, the ssh session
    gone). After the script, the input is at its end.
    """

    def __init__(self, clock: InstantClock, script: list[tuple[float, object]]) -> None:
        self.clock, self.script = clock, list(script)
        self.asked_at: list[float] = []

    def line(self, timeout: float | None = 0.0) -> str | None:
        self.asked_at.append(self.clock.now())
        if not self.script:
            raise EOFError
        t, text = self.script[0]
        if self.clock.now() < t:
            if timeout is None:  # blocking: the person's time passes
                self.clock.sleep_until(t)
            else:
                return None
        self.script.pop(0)
        if isinstance(text, type):
            raise text
        return text


def terminal_rig(clock: InstantClock, ctrl: CirclingController):
    """The serial rig's shape (no scripted person, no truth), on the fake controller and the injected clock."""

    @contextmanager
    def factory(profile, *, surface, need_gnss):
        yield CalibrationRig(ctrl, clock)

    return factory


@pytest.fixture
def compass_at_the_terminal(tmp_path, monkeypatch):
    """A compass calibration with a person at the terminal: (run(script), controller, samples path)."""
    shutil.copy(DEFAULT_PROFILE, tmp_path / "rover.toml")
    clock = InstantClock()
    ctrl = CirclingController(clock)
    samples = tmp_path / "compass.csv"
    con = __import__("rich.console", fromlist=["Console"]).Console(file=stdio.StringIO(), width=100)
    monkeypatch.setattr("teachrepeat.calibrate.render.console", lambda: con)

    def run(script):
        keys = Keyboard(clock, script)
        monkeypatch.setattr(flows, "StdinLines", lambda: keys)
        opts = CalibrationOptions(str(tmp_path / "rover.toml"), samples_out=str(samples), yes=True)
        try:
            return calibrate(CompassOptions(), opts, terminal_rig(clock, ctrl))
        finally:
            run.screen = con.file.getvalue()

    return run, ctrl, samples, clock


def test_the_circles_are_recorded_while_the_operator_drives_them(compass_at_the_terminal):
    """Enter 105 s into the circles: every IMU frame of those 105 s is in the samples file and the fit accepted."""
    run, ctrl, samples, clock = compass_at_the_terminal
    start = 0.02  # wait_for_controller sees the first telemetry at its first 20 ms read; the circle's prompt follows
    out = run([(start + 105.0, "")])
    t = read_table(samples)
    rows = [dict(zip(t.columns, r)) for r in t.rows]
    for imu_id in (1, 2):
        times = [float(r["t_s"]) for r in rows if r["imu"] == str(imu_id)]
        sent = [s for s in ctrl.imu_sent[imu_id] if start < s <= start + 105.0 + 1e-9]
        # every frame the IMU made from the prompt to Enter (20 a second for 105 s), none lost, none read late
        assert len(times) == len(sent) == 20 * 105
        assert max(abs(a - b) for a, b in zip(times, sent)) <= 0.02 + 1e-9  # read within one 20 ms poll of being made
    assert ctrl.imu_lost == 0  # the receive buffer never overflowed
    assert out.written and out.summary["imus"][0]["n_samples"] == 20 * 105
    for f in out.summary["imus"]:
        assert f["mode"] == "2d" and f["coverage_deg"] > 359.0
        assert np.allclose(f["hard_iron"], HARD_IRON[f["imu"]], atol=1e-4)
    # the live progress while waiting: the samples and the turn so far, every 5 s (not a terminal here)
    progress = [x for x in run.screen.splitlines() if x.startswith("  recording:")]
    assert progress[0] == "  recording: IMU 1 100 samples, IMU 2 100 samples; turned about 36 of 720 degrees"
    assert progress[-1] == "  recording: IMU 1 2100 samples, IMU 2 2100 samples; turned about 756 of 720 degrees"
    assert len(progress) == 21


def test_no_imu_frame_at_all_is_a_refused_fit_not_a_traceback(compass_at_the_terminal):
    """The reproduction's end on the old code: zero samples reached ``res.fits[0]`` and raised IndexError."""
    from teachrepeat.calibrate import FitRefused

    run, ctrl, samples, clock = compass_at_the_terminal
    ctrl.imus = ()  # telemetry only: the IMUs unplugged
    with pytest.raises(FitRefused) as e:
        run([(12.0, "")])
    assert str(e.value) == ("compass fit refused: no IMU sample was recorded; check that the IMUs are connected "
                            "(the controller sends PTRIM sentences), then drive two slow full circles")
    assert e.value.exit_code == 4
    assert [x for x in run.screen.splitlines() if x.startswith("  recording:")] == \
        ["  recording: no IMU sample yet (is the IMU connected?)"] * 2  # at 5 s and 10 s


def test_ctrl_c_during_the_circles_keeps_every_sample_and_says_so(compass_at_the_terminal):
    run, ctrl, samples, clock = compass_at_the_terminal
    with pytest.raises(Quit) as e:
        run([(40.0, KeyboardInterrupt)])
    t = read_table(samples)
    n = len(t.rows)
    # both IMUs' frames from the prompt (0.02 s) to the Ctrl-C, 20 a second each
    assert n == len([s for i in (1, 2) for s in ctrl.imu_sent[i] if 0.02 < s <= 40.0 + 1e-9]) == 2 * 20 * 40
    assert str(e.value) == f"interrupted (Ctrl-C); nothing written to the profile; the {n} samples taken are in {samples}"
    assert e.value.exit_code == 1


def test_quit_during_the_circles_keeps_the_samples(compass_at_the_terminal):
    run, ctrl, samples, clock = compass_at_the_terminal
    with pytest.raises(Quit) as e:
        run([(10.0, "q")])
    assert str(e.value) == (f"calibration ended by the operator; nothing written to the profile; the {2 * 20 * 10} "
                            f"samples taken are in {samples}")
    assert len(read_table(samples).rows) == 2 * 20 * 10


def test_stdin_closed_during_the_circles_ends_with_one_line_and_keeps_the_samples(compass_at_the_terminal):
    """The end of input (a closed ssh session, ``< /dev/null``) is neither a hang nor a traceback."""
    run, ctrl, samples, clock = compass_at_the_terminal
    with pytest.raises(Quit) as e:
        run([(25.0, EOFError)])
    assert str(e.value) == ("standard input closed while waiting for the operator; nothing written to the profile; "
                            f"the {2 * 20 * 25} samples taken are in {samples}")
    assert e.value.exit_code == 1 and len(read_table(samples).rows) == 2 * 20 * 25


def test_a_slow_answer_to_a_prompt_leaves_no_stale_frames_in_the_port():
    """While the person tapes Z or thinks about a review, the port is drained: the next reading is of now."""
    clock = InstantClock()
    ctrl = CirclingController(clock)
    io = CalIO(ctrl, clock)
    keys = Keyboard(clock, [(30.0, "1.234 1.236"), (60.0, "")])
    op = ConsoleOperator(flows_console(), io=io, keys=keys)
    assert op.measure("z_m", "Z") == pytest.approx(1.235)
    assert op.review("step 1") == "keep"
    assert ctrl.imu_lost == 0 and len(ctrl.buffer) == 0
    # read as it came: the last reading is of now, and each one was read within the 20 ms poll it was made in
    assert io.t == pytest.approx(60.0) and io.telemetry.ms == 60000
    assert len(io.pot_log) > 900 and np.allclose(np.diff([t for t, _ in io.pot_log]), 0.02)


def test_without_a_rig_a_prompt_just_waits():
    """From a samples file there is no controller: the prompt blocks on the keyboard alone."""
    clock = InstantClock()
    keys = Keyboard(clock, [(12.0, "y")])
    assert ConsoleOperator(flows_console(), keys=keys).accept("fit shown") is True
    assert keys.asked_at == [0.0]  # one blocking wait, no polling


def flows_console():
    from rich.console import Console

    return Console(file=stdio.StringIO(), width=100)


def test_stdin_lines_polls_a_pipe_without_blocking():
    """The real keyboard reader: select() on the descriptor, whole lines only, the end of input said once."""
    r, w = os.pipe()
    with os.fdopen(r, "rb", buffering=0) as stream:
        keys = StdinLines(stream)
        assert keys.line() is None  # nothing typed yet: returns at once
        os.write(w, b"0.91")
        assert keys.line() is None  # a line not yet ended by Enter is not an answer
        os.write(w, b"5\r\nd\n")
        assert keys.line() == "0.915"
        assert keys.line() == "d"  # the second line of one read is not lost
        os.close(w)
        with pytest.raises(EOFError):
            keys.line()


def test_on_a_terminal_the_live_reading_is_redrawn_above_the_prompt():
    """Articulating to a target reading, the person sees the pot move: the line above the prompt, redrawn in place."""
    from rich.console import Console

    clock = InstantClock()
    io = CalIO(CirclingController(clock), clock)
    io.pump(0.02)  # the first telemetry
    con = Console(file=stdio.StringIO(), width=80, force_terminal=True, color_system=None)
    op = ConsoleOperator(con, io=io, keys=Keyboard(clock, [(1.02, "")]))
    assert op.act("articulate", "Articulate LEFT until the reading is about 473", side="left", target_adc=473) == "ok"
    redraw = "\x1b7\x1b[1A\r\x1b[K  pot 493.0, encoders left {} right {}\x1b8"
    assert con.file.getvalue() == ("Articulate LEFT until the reading is about 473\n"
                                   "  pot 493.0, encoders left 2 right 2\n"
                                   "Enter when done, d when this series is finished, q to quit: "
                                   + redraw.format(52, 53) + redraw.format(102, 103))
