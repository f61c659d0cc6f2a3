"""The simulated firmware's safety rules (issue 10), with hand-worked numbers.

The firmware is driven through its link (PTRCF, PTRCM, PTRRA) and its pins (pot
ADC count, encoder counts, e-stop level) exactly as the world drives it; the pot
noise is off so every reading is the count given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from teachrepeat.devices import link
from teachrepeat.devices.link import (FAULT_COMMAND, FAULT_CONFIG, FAULT_ENCODER, FAULT_ESTOP, FAULT_POT,
                                      FAULT_TIMEOUT, REFUSED_BAD_CONFIG, REFUSED_CAUSE_PRESENT, REFUSED_LATCHED,
                                      REFUSED_NOT_CONFIGURED, REFUSED_OUT_OF_RANGE, STATE_ACTIVE, STATE_SAFE,
                                      STATE_UNCONFIGURED)
from teachrepeat.sim.firmware import SimFirmware


@dataclass
class Pins:
    """What the world puts on the firmware's inputs; each test sets them."""

    adc: float = 493.0
    counts: tuple[int, int] = (0, 0)
    estop_from_s: float = 1e9
    estop_until_s: float = -1.0
    reset_at_s: float | None = None

    def estop(self, t: float) -> bool:
        return self.estop_from_s <= t < self.estop_until_s

    def reset(self, t: float) -> bool:
        if self.reset_at_s is not None and t >= self.reset_at_s:
            self.reset_at_s = None
            return True
        return False


@dataclass
class Truth:
    articulation_rad: float = 0.0


CONFIG = dict(pot_centre_count=493.0, pot_left_slope_deg_per_count=0.1902, pot_right_slope_deg_per_count=0.1932075,
              threshold_deg=2.0, min_switch_interval_ms=0, command_timeout_ms=500, max_articulation_deg=45.0,
              swash_min_pct=0.0, swash_neutral_pct=50.0, swash_max_pct=100.0, throttle_min_pct=0.0,
              throttle_max_pct=100.0)


class Rig:
    """A SimFirmware on a bench: pins, a 5 ms physics step, the link both ways."""

    def __init__(self) -> None:
        self.pins = Pins()
        self.fw = SimFirmware(50.0, lambda rad: self.pins.adc, lambda truth: self.pins.counts,
                              np.random.default_rng(0), 20, 0.0, estop_pressed=self.pins.estop,
                              controller_reset=self.pins.reset)
        self.t = 0.0
        self.seq = 0
        self.out = []  # every (t, pins) the firmware drove
        self.msgs = []
        self._reader = link.LinkReader()

    def send(self, msg) -> tuple:
        """Write one host sentence now and return the firmware's PTRAK for it."""
        self.fw.receive(self.t, link.encode(msg))
        self._drain()
        acks = [m for m in self.msgs if isinstance(m, link.Ack) and m.seq == msg.seq]
        return acks[-1]

    def next_seq(self) -> int:
        self.seq += 1
        return self.seq

    def configure(self, **over):
        return self.send(link.Config(self.next_seq(), **{**CONFIG, **over}))

    def command(self, target_deg=0.0, swash_pct=80.0, throttle_pct=80.0, enable=1):
        return self.send(link.Command(self.next_seq(), target_deg, swash_pct, throttle_pct, enable))

    def rearm(self):
        return self.send(link.Rearm(self.next_seq()))

    def run(self, seconds: float, heartbeat: bool = False) -> None:
        """Step the pins every 5 ms; with ``heartbeat`` re-send the last command every 100 ms."""
        end = self.t + seconds
        while self.t < end - 1e-9:
            if heartbeat and round(self.t * 1000) % 100 == 0:
                self.command(self._target)
            self.out.append((self.t, self.fw.tick(self.t, Truth())))
            self._drain()
            self.t = round(self.t + 0.005, 6)

    def drive_left(self, target_deg: float = 10.0) -> None:
        """Configured, enabled, turning left: the left relay is on."""
        self._target = target_deg
        assert self.configure().accepted == 1
        assert self.command(target_deg).accepted == 1
        self.run(0.05)
        assert self.fw.outputs()[:2] == (1, 0)

    def telemetry(self):
        return [m for m in self.msgs if isinstance(m, link.Telemetry)][-1]

    def _drain(self) -> None:
        self.msgs += self._reader.feed(self.fw.take_output())


def safe_since(rig: Rig, t_fault: float) -> float:
    """Seconds from the fault to the first step with both relays off and the swashplate at neutral."""
    return next(t for t, out in rig.out if t >= t_fault and out == (0, 0, 50.0)) - t_fault


def test_fresh_boot_drives_without_rearm():
    rig = Rig()
    rig.run(0.02)
    tl = rig.telemetry()
    assert (tl.state, tl.faults, tl.latched_faults) == (STATE_UNCONFIGURED, FAULT_CONFIG, 0)
    rig.drive_left()
    assert rig.fw.state == STATE_ACTIVE


def test_pot_stuck_at_adc_0_is_pot_fault_safe_within_50ms_and_latched():
    rig = Rig()
    rig.drive_left()
    # ADC 0 with centre 493 and 0.1902 deg/count: (493 - 0) * 0.1902 = +93.8 deg, beyond 45 + 10.
    t_fault = rig.t
    rig.pins.adc = 0.0
    rig.run(0.1, heartbeat=True)
    assert rig.fw.articulation_deg == pytest.approx(93.7686)
    assert safe_since(rig, t_fault) <= 0.05
    tl = rig.telemetry()
    assert (tl.relay_left, tl.relay_right, tl.swash_us, tl.throttle_us) == (0, 0, 1500, 1000)
    assert tl.state == STATE_SAFE and tl.faults & FAULT_POT and tl.latched_faults & FAULT_POT
    # The heartbeats go on but drive nothing; a re-arm is refused while the wire is still broken.
    assert rig.command(10.0).code == REFUSED_LATCHED
    assert rig.rearm().code == REFUSED_CAUSE_PRESENT
    # Wire mended: the cause has gone but the latch holds until the host re-arms.
    rig.pins.adc = 493.0
    rig.run(0.03)
    assert rig.telemetry().faults & FAULT_POT == 0 and rig.telemetry().latched_faults & FAULT_POT
    assert rig.command(10.0).code == REFUSED_LATCHED
    assert rig.rearm().accepted == 1
    assert rig.command(10.0).accepted == 1


def test_pot_stuck_at_1023_is_pot_fault():
    rig = Rig()
    rig.drive_left()
    # (1023 - 493) * 0.1932075 = 102.4 deg to the right.
    rig.pins.adc = 1023.0
    rig.run(0.02)
    assert rig.fw.articulation_deg == pytest.approx(-102.40)
    assert rig.fw.outputs() == (0, 0, 50.0) and rig.fw.latched_faults & FAULT_POT


@pytest.mark.parametrize("adc, fault", [(200.0, True), (212.0, False)])
def test_pot_range_is_max_articulation_plus_10_degrees(adc, fault):
    rig = Rig()
    rig.pins.adc = adc  # already there when configured: no rate from before, only the range
    rig.configure()
    rig.run(0.02)
    # (493 - 200) * 0.1902 = 55.73 deg > 55; (493 - 212) * 0.1902 = 53.45 deg < 55.
    assert bool(rig.fw.latched_faults & FAULT_POT) is fault


@pytest.mark.parametrize("jump_count, fault", [(25, True), (20, False)])
def test_pot_moving_faster_than_the_valves_is_pot_fault(jump_count, fault):
    rig = Rig()
    rig.configure()
    rig.run(0.02)
    # One loop may move 200 deg/s * 10 ms + 2 deg = 4 deg: 25 counts * 0.1902 = 4.76 deg is too
    # fast, 20 counts = 3.80 deg is not (and 468-473 counts is well inside the range).
    rig.pins.adc = 493.0 - jump_count
    rig.run(0.02)
    assert bool(rig.fw.latched_faults & FAULT_POT) is fault


def test_pot_near_a_rail_is_a_fault_before_any_configuration():
    rig = Rig()
    rig.pins.adc = 7.0  # within 8 counts of the rail: a broken wire whatever the calibration
    rig.run(0.02)
    assert rig.fw.faults & FAULT_POT and rig.fw.state == STATE_UNCONFIGURED


def test_estop_of_10ms_latches_until_rearm():
    rig = Rig()
    rig.drive_left()
    t_press = rig.t
    rig.pins.estop_from_s, rig.pins.estop_until_s = t_press, t_press + 0.01
    rig.run(0.1, heartbeat=True)
    assert safe_since(rig, t_press) == 0.0  # sampled on the very step it is pressed
    tl = rig.telemetry()
    # Released long ago: FAULT_ESTOP is no longer present, but latched.
    assert tl.faults & FAULT_ESTOP == 0 and tl.latched_faults & FAULT_ESTOP
    assert all(out[:2] == (0, 0) for t, out in rig.out if t >= t_press)
    assert rig.command(10.0).code == REFUSED_LATCHED
    assert rig.rearm().accepted == 1
    rig.run(0.02)
    assert rig.telemetry().latched_faults == 0
    assert rig.command(10.0).accepted == 1


def test_rearm_refused_while_estop_held():
    rig = Rig()
    rig.configure()
    rig.pins.estop_from_s, rig.pins.estop_until_s = 0.0, 1.0
    rig.run(0.05)
    ack = rig.rearm()
    assert (ack.accepted, ack.code) == (0, REFUSED_CAUSE_PRESENT)


@pytest.mark.parametrize("field, value", [("target_deg", 9999.0), ("target_deg", 45.01), ("target_deg", -45.01),
                                          ("swash_pct", 9999.9), ("swash_pct", -0.1), ("throttle_pct", 100.1),
                                          ("enable", 2)])
def test_out_of_range_command_is_refused_not_clamped(field, value):
    rig = Rig()
    rig.drive_left()
    ack = rig.command(**{"target_deg": 10.0, field: value})
    assert (ack.accepted, ack.code) == (0, REFUSED_OUT_OF_RANGE)
    assert rig.fw.outputs() == (0, 0, 50.0)
    assert rig.fw.faults & FAULT_COMMAND and rig.fw.latched_faults & FAULT_COMMAND
    assert rig.command(10.0).code == REFUSED_LATCHED  # a good command does not undo the latch
    assert rig.rearm().accepted == 1 and rig.command(10.0).accepted == 1


def test_limits_themselves_are_accepted():
    rig = Rig()
    rig.configure()
    assert rig.command(45.0, 100.0, 100.0).accepted == 1
    assert rig.command(-45.0, 0.0, 0.0).accepted == 1
    assert rig.fw.target_deg == -45.0  # as sent, not clamped


@pytest.mark.parametrize("over, ok", [({"command_timeout_ms": 1000}, True), ({"command_timeout_ms": 1001}, False),
                                      ({"command_timeout_ms": 5000}, False), ({"swash_neutral_pct": 55.0}, True),
                                      ({"swash_neutral_pct": 55.1}, False), ({"swash_neutral_pct": 44.9}, False),
                                      ({"swash_neutral_pct": 100.0}, False),
                                      ({"swash_min_pct": 60.0, "swash_neutral_pct": 50.0}, False)])
def test_configuration_outside_compiled_bounds_is_refused(over, ok):
    rig = Rig()
    ack = rig.configure(**over)
    assert ack.accepted == (1 if ok else 0) and ack.code == (0 if ok else REFUSED_BAD_CONFIG)
    assert rig.fw.state == (STATE_SAFE if ok else STATE_UNCONFIGURED)
    assert rig.command().code == (0 if ok else REFUSED_NOT_CONFIGURED)


def test_safe_throttle_is_idle_whatever_the_configuration():
    rig = Rig()
    rig.configure(throttle_min_pct=30.0)
    rig.run(0.02)
    assert rig.telemetry().throttle_us == 1000


@pytest.mark.parametrize("jump, fault", [(101, True), (100, False)])
def test_encoder_jump_beyond_the_wheels_is_encoder_fault(jump, fault):
    rig = Rig()
    rig.drive_left()
    # 10000 counts/s at most: 100 counts in one 10 ms loop.
    rig.pins.counts = (rig.pins.counts[0] + jump, rig.pins.counts[1])
    rig.run(0.02)
    assert bool(rig.fw.latched_faults & FAULT_ENCODER) is fault
    assert (rig.fw.outputs()[:2] == (0, 0)) is fault


def test_command_timeout_is_latched_for_the_host_but_does_not_block():
    rig = Rig()
    rig.drive_left()
    rig.run(0.6)  # no heartbeat: 500 ms timeout
    tl = rig.telemetry()
    assert tl.state == STATE_SAFE and tl.faults & FAULT_TIMEOUT and tl.latched_faults & FAULT_TIMEOUT
    assert rig.command(10.0).accepted == 1  # a host that speaks again is in charge


def test_controller_reset_reboots_unconfigured():
    rig = Rig()
    rig.drive_left()
    rig.pins.reset_at_s = rig.t
    t_reset = rig.t
    rig.run(0.05)
    boots = [m for m in rig.msgs if isinstance(m, link.Boot)]
    assert len(boots) == 2 and boots[-1].protocol_version == link.PROTOCOL_VERSION
    tl = rig.telemetry()
    assert tl.state == STATE_UNCONFIGURED and tl.faults == FAULT_CONFIG and tl.latched_faults == 0
    assert tl.ms <= 50  # millis() restarted
    assert safe_since(rig, t_reset) == 0.0
    assert rig.command(10.0).code == REFUSED_NOT_CONFIGURED
