"""Telemetry range and continuity checks (devices/telemetry.py), with hand-worked limits.

The paper's rover: 45 degree stop (+10 margin), full-swashplate speed 1.8 m/s
(twice that believed), 1.9151 m / 1024 counts = 1.870 mm per count. In a 20 ms
frame the wheels can turn at most 3.6 * 0.020 / 0.001870 + 4 = 42.5 counts.
"""

from __future__ import annotations

import pytest

from teachrepeat.devices import link
from teachrepeat.devices.telemetry import MS_MODULUS, MsUnwrap, TelemetryCheck, TelemetryLimits

LIMITS = TelemetryLimits(max_articulation_deg=45.0, articulation_margin_deg=10.0, max_wheel_speed_mps=3.6,
                         m_per_count=1.9151 / 1024)


def frame(ms, left=0, right=0, art=0.0, adc=493.0, relays=(0, 0), state=2):
    return link.Telemetry(ms, left, right, adc, art, relays[0], relays[1], 1500, 1800, state, 0, 0, 0, 0, 0)


def test_limits_worked_by_hand():
    check = TelemetryCheck(LIMITS)
    assert check.check(frame(1000))[0] is not None
    ok, problem = check.check(frame(1020, 42, 42))  # 42 counts in 20 ms: the wheels can (42.5)
    assert ok is not None and problem == ""
    ok, problem = check.check(frame(1040, 42 + 43, 42))  # 43 more: beyond
    assert ok is None and check.kind == "encoder" and "+43 / +0 counts in 20 ms" in problem


@pytest.mark.parametrize("art, fine", [(55.0, True), (-55.0, True), (55.01, False), (93.8, False), (-102.4, False)])
def test_articulation_beyond_the_stop_plus_margin_is_a_pot_fault(art, fine):
    check = TelemetryCheck(LIMITS)
    ok, problem = check.check(frame(0, art=art))
    assert (ok is not None) == fine
    if not fine:
        assert check.kind == "pot" and "beyond the rover's 45 degree stop" in problem


def test_both_relays_on_or_an_unknown_state_is_refused():
    check = TelemetryCheck(LIMITS)
    assert check.check(frame(0, relays=(1, 1)))[0] is None and check.kind == "invalid"
    assert check.check(frame(0, state=7))[0] is None and check.kind == "invalid"


def test_a_glitch_is_refused_and_the_next_good_frame_is_judged_against_the_last_good_one():
    check = TelemetryCheck(LIMITS)
    check.check(frame(0, 100, 100))
    assert check.check(frame(20, 1_000_100, 110))[0] is None  # +10^6 counts (issue 10's frame)
    ok, _ = check.check(frame(40, 120, 120))  # 20 counts in 40 ms since the last good frame
    assert ok is not None and (ok.enc_left_count, ok.enc_right_count) == (120, 120)


def test_millis_wrap_after_49_7_days_is_unwrapped():
    check = TelemetryCheck(LIMITS)
    first, _ = check.check(frame(MS_MODULUS - 10, 5, 5))
    ok, problem = check.check(frame(10, 15, 15))  # 20 ms later, the uint32 wrapped
    assert problem == "" and ok.ms == first.ms + 20 and ok.enc_left_count == 15


def test_encoder_counts_wrapping_at_int32_are_unwrapped():
    check = TelemetryCheck(LIMITS)
    check.check(frame(0, 2**31 - 5, 0))
    ok, problem = check.check(frame(20, -(2**31) + 5, 10))  # +10 counts across the int32 wrap
    assert problem == "" and ok.enc_left_count == 2**31 + 5


def test_a_clock_going_back_is_a_restart_and_a_repeat_is_ignored():
    check = TelemetryCheck(LIMITS)
    check.check(frame(60_000))
    assert check.check(frame(60_000)) == (None, "")  # the same frame again: nothing new
    ok, problem = check.check(frame(40))  # a fresh millis() after a reset
    assert ok is None and check.kind == "restart" and "clock went back from 60000 to 40 ms" in problem


def test_ms_unwrap_of_an_imu_stream():
    u = MsUnwrap()
    assert [u(x) for x in (MS_MODULUS - 20, MS_MODULUS - 10, 0, 10)] == [MS_MODULUS - 20, MS_MODULUS - 10,
                                                                         MS_MODULUS, MS_MODULUS + 10]
