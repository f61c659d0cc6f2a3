"""Fail stopped on the real ELF (issue 10): the firmware's own sensor checks,
the latched e-stop, refusals instead of clamps, the compiled-in safe state, and
a power-on reset in mid-run. Every time is SIMULATED (harness t_us) and every
"safe" is read from the chip's pins (relays D7/D8, servo pulses D11/D12).
"""

from __future__ import annotations

import pytest

import trhil
from teachrepeat.devices import link

from .test_fw_hil import SPEED

SAFE_WITHIN_MS = 50.0  # issue 10: relays off and swashplate neutral within 50 ms


@pytest.fixture
def chip(tmp_path):
    h = trhil.Harness(speed=SPEED, stderr_path=str(tmp_path / "harness.stderr"))
    try:
        boot, ack = h.boot_and_configure()
        assert ack.accepted == 1 and ack.code == link.ACCEPTED
        yield h
    finally:
        h.close()
    assert not any(l and r for _, l, r in h.events.relays), "both relays HIGH at some point"


def _driving(h, seq=1):
    """ACTIVE, left relay on (target 10 deg, pot at centre), swash 70 %, throttle 30 %."""
    h.ctl("adc 493")
    seq = h.hold(seq, 10.0, 200, swash=70.0, throttle=30.0)
    st = h.status()
    # Off here is the safe state; say which fault and how long this host went between commands (a host
    # stalled past the command timeout on a loaded machine is the firmware doing right).
    timeout_ms = trhil.DEFAULT_CONFIG["command_timeout_ms"]
    assert (st["relay_left"], st["relay_right"]) == (1, 0), (
        f"relays {st['relay_left'], st['relay_right']}; telemetry {h.last_telemetry()}; longest wall gap "
        f"between commands {h.hold_gap_s * 1000:.0f} ms (the timeout: {timeout_ms} ms simulated at {SPEED:g}x)")
    assert abs(st["swash_us"] - 1700) <= 1 and abs(st["throttle_us"] - 1300) <= 1
    with h.cv:
        return seq, len(h.events.relays), len(h.events.servos)


def _ms_to_safe(h, t0_us, nr, ns):
    """Simulated ms from t0 to relays off, and to the servo pulses at neutral / idle (from the pins)."""
    with h.cv:
        assert h.cv.wait_for(lambda: any((l, r) == (0, 0) for _, l, r in h.events.relays[nr:]), 5)
        assert h.cv.wait_for(lambda: any(abs(s - 1500) <= 1 and abs(t - 1000) <= 1
                                         for _, s, t in h.events.servos[ns:]), 5)
        t_off = next(t for t, l, r in h.events.relays[nr:] if (l, r) == (0, 0))
        t_neutral = next(t for t, s, th in h.events.servos[ns:] if abs(s - 1500) <= 1 and abs(th - 1000) <= 1)
    return (t_off - t0_us) / 1000.0, (t_neutral - t0_us) / 1000.0


def _no_drive_after(h, nr, ns):
    with h.cv:
        assert all((l, r) == (0, 0) for _, l, r in h.events.relays[nr:]), h.events.relays[nr:]
        assert all(abs(s - 1500) <= 1 and abs(t - 1000) <= 1 for _, s, t in h.events.servos[ns:])


@pytest.mark.parametrize("adc", [0, 1023])
def test_pot_stuck_at_a_rail_gives_the_safe_state_latched(chip, adc):
    seq, nr, ns = _driving(chip)
    t0 = chip.ctl_time_us(f"adc {adc}")  # a broken wire
    off_ms, neutral_ms = _ms_to_safe(chip, t0, nr, ns)
    print(f"pot stuck at {adc}: relays off after {off_ms:.1f} ms, swash neutral after {neutral_ms:.1f} ms")
    assert off_ms <= SAFE_WITHIN_MS and neutral_ms <= SAFE_WITHIN_MS
    tl = chip.last_telemetry()
    assert tl.state == link.STATE_SAFE
    assert tl.faults & link.FAULT_POT and tl.latched_faults & link.FAULT_POT
    # the heartbeats go on: refused, nothing moves; re-arm refused while the wire is broken
    ack = chip.command(seq, 10.0, swash=70.0, throttle=30.0)
    assert (ack.accepted, ack.code) == (0, link.REFUSED_LATCHED)
    assert chip.rearm(seq + 1).code == link.REFUSED_CAUSE_PRESENT
    chip.move_pot(493, counts_per_step=1023)  # repaired (the jump back trips the rate check once)
    chip.last_telemetry()
    tl = chip.last_telemetry()
    assert not tl.faults & link.FAULT_POT and tl.latched_faults & link.FAULT_POT
    assert chip.command(seq + 2, 10.0).code == link.REFUSED_LATCHED
    _no_drive_after(chip, nr + 1, ns + 1)
    assert chip.rearm(seq + 3).accepted == 1
    assert chip.command(seq + 4, 10.0).accepted == 1
    assert chip.last_telemetry().state == link.STATE_ACTIVE


def test_pot_jumping_faster_than_the_valves_trips(chip):
    seq, nr, ns = _driving(chip)
    t0 = chip.ctl_time_us("adc 400")  # 93 counts = 17.7 deg in one step, inside the range
    off_ms, neutral_ms = _ms_to_safe(chip, t0, nr, ns)
    assert off_ms <= SAFE_WITHIN_MS and neutral_ms <= SAFE_WITHIN_MS
    tl = chip.last_telemetry()
    assert tl.latched_faults & link.FAULT_POT and not tl.faults & link.FAULT_POT  # the jump is over
    assert tl.articulation_deg == pytest.approx(17.69, abs=0.01)


@pytest.mark.parametrize("press_ms", [10, 2])
def test_short_estop_press_latches_until_rearm(chip, press_ms):
    seq, nr, ns = _driving(chip)
    t0 = chip.ctl_time_us(f"estop_pulse {press_ms}")
    off_ms, neutral_ms = _ms_to_safe(chip, t0, nr, ns)
    print(f"e-stop {press_ms} ms: relays off after {off_ms:.2f} ms, swash neutral after {neutral_ms:.1f} ms")
    assert off_ms <= 5.0, "the 1 kHz sampler sees it within a loop pass"
    assert neutral_ms <= SAFE_WITHIN_MS
    chip.last_telemetry()
    tl = chip.last_telemetry()
    assert chip.status()["estop_level"] == 1, "released"
    assert not tl.faults & link.FAULT_ESTOP and tl.latched_faults & link.FAULT_ESTOP
    assert tl.state == link.STATE_SAFE
    # the host's heartbeats keep coming: refused for as long as nobody re-arms
    for k in range(5):
        assert chip.command(seq + k, 10.0, swash=70.0, throttle=30.0).code == link.REFUSED_LATCHED
    _no_drive_after(chip, nr + 1, ns + 1)
    assert chip.last_telemetry().state == link.STATE_SAFE
    assert chip.rearm(seq + 10).accepted == 1
    assert chip.last_telemetry().latched_faults == 0
    assert chip.command(seq + 11, 10.0).accepted == 1
    assert chip.last_telemetry().state == link.STATE_ACTIVE


#: Command limits narrower than the reference profile's 0-100 %: the configured limits refuse, not only the compiled.
NARROW = dict(swash_min_pct=10.0, swash_max_pct=90.0, throttle_max_pct=80.0)


@pytest.mark.parametrize("bad", [
    dict(target=9999.0), dict(target=-45.01), dict(swash=90.1), dict(swash=9.9),
    dict(throttle=80.1), dict(enable=2),
])
def test_out_of_range_command_is_refused_and_safe(chip, bad):
    m = chip.mark()
    chip.send(link.Config(2, **dict(trhil.DEFAULT_CONFIG, **NARROW)))
    assert chip.wait_msg(lambda x: type(x).__name__ == "PTRAK" and x.seq == 2, since=m).accepted == 1
    seq, nr, ns = _driving(chip, seq=3)
    cmd = dict(target=10.0, swash=70.0, throttle=30.0, enable=1, **{})
    cmd.update(bad)
    m = chip.mark()
    with chip.cv:
        nx = len(chip.events.rx_lines)
    chip.ctl("log rx 1")
    chip.send(link.Command(seq, cmd["target"], cmd["swash"], cmd["throttle"], cmd["enable"]))
    ack = chip.wait_msg(lambda x: type(x).__name__ == "PTRAK" and x.seq == seq, since=m)
    chip.ctl("log rx 0")
    assert (ack.accepted, ack.code) == (0, link.REFUSED_OUT_OF_RANGE)
    with chip.cv:
        t0 = chip.events.rx_lines[nx]
    off_ms, neutral_ms = _ms_to_safe(chip, t0, nr, ns)
    assert off_ms <= SAFE_WITHIN_MS and neutral_ms <= SAFE_WITHIN_MS  # never clamped: stopped
    tl = chip.last_telemetry()
    assert tl.state == link.STATE_SAFE and tl.latched_faults & link.FAULT_COMMAND
    assert chip.command(seq + 1, 10.0).code == link.REFUSED_LATCHED
    assert chip.rearm(seq + 2).accepted == 1
    assert chip.command(seq + 3, 10.0).accepted == 1


@pytest.mark.parametrize("override,accepted", [
    (dict(swash_neutral_pct=60.0), 0),  # neutral outside the compiled 45..55 % window: would drive
    (dict(swash_neutral_pct=44.9), 0),
    (dict(swash_min_pct=0.0, swash_neutral_pct=100.0, swash_max_pct=100.0), 0),  # neutral = max
    (dict(command_timeout_ms=1001), 0),  # hard maximum 1000 ms
    (dict(command_timeout_ms=5000), 0),
    (dict(command_timeout_ms=1000), 1),
    (dict(swash_neutral_pct=55.0), 1),
    (dict(throttle_min_pct=100.0, throttle_max_pct=100.0), 1),  # narrows commands; the safe throttle stays idle
])
def test_configuration_cannot_move_the_safe_state(chip, override, accepted):
    m = chip.mark()
    chip.send(link.Config(7, **dict(trhil.DEFAULT_CONFIG, **override)))
    ack = chip.wait_msg(lambda x: type(x).__name__ == "PTRAK" and x.seq == 7, since=m)
    assert ack.accepted == accepted
    assert ack.code == (link.ACCEPTED if accepted else link.REFUSED_BAD_CONFIG)
    chip.last_telemetry()
    tl = chip.last_telemetry()
    neutral_us = 1000 + round(10 * override.get("swash_neutral_pct", 50.0)) if accepted else 1500
    assert (tl.relay_left, tl.relay_right, tl.swash_us, tl.throttle_us) == (0, 0, neutral_us, 1000)
    st = chip.status()
    assert abs(st["swash_us"] - neutral_us) <= 1 and abs(st["throttle_us"] - 1000) <= 1
    assert tl.state == (link.STATE_SAFE if accepted else link.STATE_UNCONFIGURED)


def test_encoder_glitch_trips_and_latches(chip):
    seq, nr, ns = _driving(chip)
    t0 = chip.ctl_time_us("glitch l 400 20")  # 400 counts in 8 ms: 0.75 m, no wheel does that
    off_ms, neutral_ms = _ms_to_safe(chip, t0, nr, ns)
    assert off_ms <= SAFE_WITHIN_MS and neutral_ms <= SAFE_WITHIN_MS
    chip.last_telemetry()
    tl = chip.last_telemetry()
    assert tl.latched_faults & link.FAULT_ENCODER and tl.state == link.STATE_SAFE
    assert tl.enc_left_count == 400
    assert chip.command(seq, 10.0).code == link.REFUSED_LATCHED
    assert chip.rearm(seq + 1).accepted == 1
    assert chip.command(seq + 2, 10.0).accepted == 1


def test_power_on_reset_mid_run_boots_safe_and_unconfigured(chip):
    seq, nr, ns = _driving(chip)
    m = chip.mark()
    t0 = chip.ctl_time_us("reset")
    boot = chip.wait_msg(lambda x: type(x).__name__ == "PTRBT", since=m)
    assert boot.reset_cause == 0 and boot.protocol_version == link.PROTOCOL_VERSION
    off_ms, neutral_ms = _ms_to_safe(chip, t0, nr, ns)
    assert off_ms <= SAFE_WITHIN_MS and neutral_ms <= SAFE_WITHIN_MS
    tl = chip.last_telemetry()
    assert tl.state == link.STATE_UNCONFIGURED and tl.faults == link.FAULT_CONFIG and tl.latched_faults == 0
    assert tl.ms < 1000, "millis() restarted"
    assert chip.command(seq, 10.0).code == link.REFUSED_NOT_CONFIGURED
    # the encoder queue still runs after the reset (the harness re-arms its timers)
    chip.ctl("enc l 8")
    m = chip.mark()
    chip.wait_msg(lambda x: type(x).__name__ == "PTRTL" and x.enc_left_count == 8, since=m)
