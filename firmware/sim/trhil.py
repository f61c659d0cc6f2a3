"""Drive the simulated navigation controller (tr_harness on libsimavr) from the firmware's tests.

Used by tests/firmware and ``make -C firmware bench``. The harness process and
its control channel (stdin/stdout, firmware/README.md, "Harness") are
``teachrepeat.sim.hil.Harness``'s, the one client that ``repeat --sim --hil``
uses too; this module runs it free at a speed (not in lockstep), reads it in a
thread, and speaks the link (``teachrepeat.devices.link``) over the harness's
pseudo-terminal with pyserial. The configuration it sends is the reference
profile's (``profiles/mpr.toml``), built as the host's handshake builds it.

All times here are SIMULATED: ``t_us`` from harness events, ``ms`` from the
firmware's own telemetry clock (millis(), which starts at the chip's reset;
the harness's clock starts at the same instant, so ms ~= t_us / 1000 until a
watchdog reset restarts millis()).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import serial

from teachrepeat.devices import link
from teachrepeat.errors import DeviceError
from teachrepeat.profile import load_profile
from teachrepeat.runtime.session import firmware_config
from teachrepeat.sim.hil import Harness as Chip

FIRMWARE_DIR = Path(__file__).resolve().parent.parent
ELF = FIRMWARE_DIR / "build" / "teachrepeat_nav.elf"
HARNESS = FIRMWARE_DIR / "build" / "tr_harness"
PROFILE = FIRMWARE_DIR.parent / "profiles" / "mpr.toml"

#: The reference profile's link settings: the PTRCF fields (after ``seq``) the host's handshake sends.
DEFAULT_CONFIG = {k: v for k, v in firmware_config(load_profile(PROFILE), 0)._asdict().items() if k != "seq"}


@dataclass
class Received:
    wall: float
    msg: tuple


@dataclass
class Events:
    """The chip's events as :class:`~teachrepeat.sim.hil.Harness` records them (the same lists)."""

    relays: list = field(default_factory=list)  # (t_us, left, right)
    servos: list = field(default_factory=list)  # (t_us, swash_us, throttle_us)
    rx_lines: list = field(default_factory=list)  # t_us of each '\n' delivered to UART0
    resets: list = field(default_factory=list)  # t_us
    other: list = field(default_factory=list)


class Harness:
    """One simulated chip: the harness (paused until :meth:`go`), its pty and two reader threads."""

    def __init__(self, speed: float = 1.0, lockstep: bool = False, stderr_path: str | None = None):
        self.chip = Chip(HARNESS, ELF, stderr_path, lockstep=lockstep, speed=speed, go=False)
        self.pty = self.chip.pty
        self.cv = threading.Condition()
        c = self.chip
        self.events = Events(c.relay_events, c.servo_events, c.rx_lines, c.resets)
        self.replies: list[str] = []
        self.received: list[Received] = []
        self.host_bad = 0
        self._stop = False
        try:
            self.serial = serial.Serial(self.pty, 115200, timeout=0.02)
        except BaseException:
            self.chip.close()
            raise
        self._t_ctl = threading.Thread(target=self._read_ctl, daemon=True)
        self._t_ser = threading.Thread(target=self._read_serial, daemon=True)
        self._t_ctl.start()
        self._t_ser.start()

    # ---- readers ---------------------------------------------------------
    def _read_ctl(self) -> None:
        while True:
            try:
                line = self.chip.read_line(timeout=None)
            except (DeviceError, OSError, ValueError):
                return  # the harness ended (close())
            with self.cv:
                k = self.chip.record(line)
                if k in ("K", "P", "T", "E"):
                    self.replies.append(line)
                elif k and k not in ("R", "S", "X", "B"):
                    self.events.other.append(line)
                self.cv.notify_all()

    def _read_serial(self) -> None:
        framer = link.LineFramer()
        while not self._stop:
            try:
                data = self.serial.read(4096)
            except (serial.SerialException, OSError, TypeError):
                break
            if not data:
                continue
            now = time.monotonic()
            for raw in framer.feed(data):
                if not raw.strip():
                    continue  # the firmware ends any cut line with CRLF at boot
                try:
                    msg = link.decode(raw)
                except link.LinkDecodeError:
                    with self.cv:
                        self.host_bad += 1
                    continue
                with self.cv:
                    self.received.append(Received(now, msg))
                    self.cv.notify_all()

    # ---- control channel -------------------------------------------------
    def ctl(self, line: str, timeout: float = 5.0) -> str:
        """Send one control command; return its reply line (K/P/T/E ...)."""
        with self.cv:
            n = len(self.replies)
        self.chip.send([line])
        with self.cv:
            if not self.cv.wait_for(lambda: len(self.replies) > n, timeout):
                raise TimeoutError(f"no reply to {line!r}")
            reply = self.replies[n]
        if reply.startswith("E"):
            raise RuntimeError(reply)
        return reply

    def ctl_time_us(self, line: str) -> int:
        return int(self.ctl(line).split()[1])

    def status(self) -> dict:
        p = self.ctl("?").split()
        keys = ["t_us", "relay_left", "relay_right", "swash_us", "throttle_us", "adc",
                "enc_left_steps", "enc_right_steps", "estop_level", "enc_left_pending",
                "enc_right_pending", "tx_dropped"]
        return dict(zip(keys, map(int, p[1:])))

    def go(self) -> None:
        self.ctl("go")

    # ---- link --------------------------------------------------------------
    def send(self, msg: tuple) -> None:
        self.serial.write(link.encode(msg))

    def send_raw(self, data: bytes) -> None:
        self.serial.write(data)

    def messages(self, name: str | None = None, since: int = 0) -> list:
        with self.cv:
            got = self.received[since:]
        return [r.msg for r in got if name is None or type(r.msg).__name__ == name]

    def mark(self) -> int:
        with self.cv:
            return len(self.received)

    def wait_msg(self, pred, since: int = 0, timeout: float = 5.0):
        """First message (from index ``since``) with pred(msg) true."""
        deadline = time.monotonic() + timeout
        i = since
        with self.cv:
            while True:
                while i < len(self.received):
                    m = self.received[i].msg
                    i += 1
                    if pred(m):
                        return m
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError("message not seen")
                self.cv.wait(left)

    def telemetry(self, since: int = 0) -> list:
        return self.messages("PTRTL", since)

    def last_telemetry(self, timeout: float = 5.0):
        """The first telemetry sent after now (simulated), so never a stale one."""
        m = self.mark()
        t_us = self.status()["t_us"]
        with self.cv:
            base = self.events.resets[-1] if self.events.resets else 0
        after_ms = (t_us - base) / 1000.0
        return self.wait_msg(lambda x: type(x).__name__ == "PTRTL" and x.ms > after_ms, since=m,
                             timeout=timeout)

    def sim_ms(self) -> int:
        return self.last_telemetry().ms

    def command(self, seq: int, target: float, swash: float = 50.0, throttle: float = 0.0,
                enable: int = 1, ack: bool = True):
        m = self.mark()
        self.send(link.Command(seq, target, swash, throttle, enable))
        if ack:
            return self.wait_msg(lambda x: type(x).__name__ == "PTRAK" and x.seq == seq, since=m)
        return None

    def boot_and_configure(self, seq: int = 1, **overrides):
        """Start the chip, wait for PTRBT, send PTRCF; returns (boot, ack)."""
        self.go()
        boot = self.wait_msg(lambda x: type(x).__name__ == "PTRBT")
        cfg = dict(DEFAULT_CONFIG, **overrides)
        m = self.mark()
        self.send(link.Config(seq, **cfg))
        ack = self.wait_msg(lambda x: type(x).__name__ == "PTRAK" and x.seq == seq, since=m)
        return boot, ack

    def rearm(self, seq: int):
        """Send PTRRA; returns its PTRAK."""
        m = self.mark()
        self.send(link.Rearm(seq))
        return self.wait_msg(lambda x: type(x).__name__ == "PTRAK" and x.seq == seq, since=m)

    def move_pot(self, adc: int, counts_per_step: int = 10, wall_step: float = 0.01) -> None:
        """Walk the pot to ``adc`` no faster than the valves could (the firmware's rate check)."""
        now = self.status()["adc"]
        while now != adc:
            now = now + max(-counts_per_step, min(counts_per_step, adc - now))
            self.ctl(f"adc {now}")
            time.sleep(wall_step)

    def hold(self, seq: int, target: float, sim_ms: float, swash: float = 50.0,
             throttle: float = 0.0, period_wall: float = 0.02) -> int:
        """Keep sending the same command for ``sim_ms`` simulated ms; returns next seq.

        ``self.hold_gap_s`` is the longest wall time between two of its commands: a host stalled past the
        firmware's command timeout (``command_timeout_ms`` over the harness's speed) is timed out rightly.
        """
        start = self.sim_ms()
        self.hold_gap_s, last = 0.0, None
        while True:
            self.send(link.Command(seq, target, swash, throttle, 1))
            now = time.monotonic()
            if last is not None:
                self.hold_gap_s = max(self.hold_gap_s, now - last)
            last = now
            seq += 1
            time.sleep(period_wall)
            tl = self.messages("PTRTL", max(0, self.mark() - 3))
            if tl and tl[-1].ms - start >= sim_ms:
                return seq

    # ---- teardown ----------------------------------------------------------
    def close(self) -> None:
        self._stop = True
        self.chip.stop()  # the control reader sees the end of the harness's output and returns
        self._t_ctl.join(timeout=5)
        self.chip.close()
        try:
            self.serial.close()
        except Exception:  # noqa: BLE001 - best effort teardown
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ---- measurements shared by the tests and `make -C firmware bench` -----------

def measure_relay_latency(h: Harness, seq: int = 10) -> tuple[list[float], int]:
    """Step targets across the threshold; ms from the command's arrival at the
    UART (harness event X) to the relay pin change, 3 degrees past the threshold and just past it
    (0.5 degrees). Returns (latencies, next seq)."""
    h.ctl("adc 493")  # 0 deg measured
    seq = h.hold(seq, 0.0, 150)
    lat = []
    far, near = DEFAULT_CONFIG["threshold_deg"] + 3.0, DEFAULT_CONFIG["threshold_deg"] + 0.5
    for target, want in ((far, (1, 0)), (0.0, (0, 0)), (-far, (0, 1)), (0.0, (0, 0)),
                         (near, (1, 0)), (-near, (0, 1))):
        with h.cv:
            nx, nr = len(h.events.rx_lines), len(h.events.relays)
        h.ctl("log rx 1")
        h.command(seq, target)
        seq += 1
        h.ctl("log rx 0")
        with h.cv:
            t_cmd = h.events.rx_lines[nx]
            ok = h.cv.wait_for(lambda: any((l, r) == want for _, l, r in h.events.relays[nr:]), 5)
            if not ok:
                raise AssertionError(f"relays never reached {want} for target {target}")
            t_rel = next(t for t, l, r in h.events.relays[nr:] if (l, r) == want)
        lat.append((t_rel - t_cmd) / 1000.0)
        seq = h.hold(seq, target, 250)
    return lat, seq


def measure_timeout(h: Harness, seq: int = 100) -> tuple[float, float, int]:
    """Go ACTIVE with a relay on, then fall silent. Returns (ms from the last
    command's arrival to both relays off, ms to safe state in telemetry, seq)."""
    h.ctl("adc 493")
    seq = h.hold(seq, 10.0, 200)
    with h.cv:
        nr = len(h.events.relays)
    h.ctl("log rx 1")
    h.command(seq, 10.0)
    seq += 1
    h.ctl("log rx 0")
    with h.cv:
        t_last = h.events.rx_lines[-1]
    m = h.mark()
    tl = h.wait_msg(lambda x: type(x).__name__ == "PTRTL" and x.state == link.STATE_SAFE, since=m,
                    timeout=10)
    with h.cv:
        h.cv.wait_for(lambda: any((l, r) == (0, 0) for _, l, r in h.events.relays[nr:]), 5)
        t_off = next(t for t, l, r in h.events.relays[nr:] if (l, r) == (0, 0))
    assert tl.faults & link.FAULT_TIMEOUT
    return (t_off - t_last) / 1000.0, tl.ms - t_last / 1000.0, seq


def measure_telemetry(h: Harness, sim_seconds: float, seq: int = 1000) -> dict:
    """Keep commands flowing and watch telemetry for ``sim_seconds``."""
    m = h.mark()
    bad0 = h.host_bad
    start = h.sim_ms()
    wall0 = time.monotonic()
    while True:
        h.send(link.Command(seq, 0.0, 50.0, 0.0, 1))
        seq += 1
        time.sleep(0.02)
        tl = h.messages("PTRTL", max(m, h.mark() - 3))
        if tl and tl[-1].ms - start >= sim_seconds * 1000:
            break
    wall = time.monotonic() - wall0
    tls = [t for t in h.telemetry(m) if t.ms >= start]
    gaps = [b.ms - a.ms for a, b in zip(tls, tls[1:])]
    span = tls[-1].ms - tls[0].ms
    return dict(
        count=len(tls), span_ms=span, rate_hz=1000.0 * (len(tls) - 1) / span,
        max_gap_ms=max(gaps), min_gap_ms=min(gaps), expected=span // 20 + 1,
        host_bad=h.host_bad - bad0, fw_bad=tls[-1].bad_sentences, wall_s=wall,
        tx_dropped=h.status()["tx_dropped"], timeouts=sum(1 for t in tls if t.faults & link.FAULT_TIMEOUT),
    )
