"""Named speed limits (issue 32 item 1): each rule that lowers the speed target says which it is and by how much,
on the hand-worked cases of tests/unit/test_preview_pursuit.py, and the speed loop adds the corrections-age cap."""

from __future__ import annotations

import math

import pytest

from teachrepeat.control.speedlimits import (CORRECTIONS_AGE, END_APPROACH, LAG, TURN, TURN_EXIT, SpeedLimit,
                                             in_force)
from teachrepeat.path import Projection
from teachrepeat.profile import load_profile

from test_preview_pursuit import D2R, _straight, _tracker, _turn_exit


def _named(limits) -> dict:
    return {(lim.cause, lim.detail): lim.value_mps for lim in limits}


def test_a_turn_exit_names_the_lag_rule_with_its_value():
    # 2 m past the exit of a 0.3 /m turn, the joint still at 12 degrees, the path asking 0 ahead:
    # late 2 deg at 10 deg/s, t = 0.35 + 0.2 = 0.55 s, v <= 0.25 m / 0.55 s = 0.4545 m/s: unwinding, a turn exit.
    tr = _tracker()
    limits = tr.speed_limits(_turn_exit(), 50.0, 1.0, 12 * D2R)
    assert _named(limits) == {(TURN_EXIT, "joint still unwinding"): pytest.approx(0.25 / 0.55, rel=1e-12)}
    assert not limits[0].is_safety
    assert tr.limited_speed_mps(limits) == tr.speed_limit_mps(_turn_exit(), 50.0, 1.0, 12 * D2R)


def test_a_joint_short_of_a_turn_ahead_is_lag():
    # 2 m before the exit of the 0.3 /m turn (it needs 31.7 degrees up to 52 m), the joint at 0: it has to swing
    # *into* what the path asks, not unwind out of it: lag, not a turn exit.
    tr = _tracker()
    limits = tr.speed_limits(_turn_exit(exit_s_m=52.0), 50.0, 1.0, 0.0)
    causes = {lim.cause for lim in limits}
    assert LAG in causes and TURN_EXIT not in causes
    # The turn's own rules bind too: lateral acceleration sqrt(0.25 / 0.3) = 0.913 m/s.
    assert _named(limits)[(TURN, "lateral accel")] == pytest.approx(math.sqrt(0.25 / 0.3), rel=1e-12)


def test_braking_into_the_end_is_the_end_approach():
    # 1.5 m from the end of a 200 m straight: 0.3 + sqrt(2 x 0.25 x 0.5) = 0.8 m/s; 3 m from it, cruise: none.
    tr, path = _tracker(end_creep_m=1.0), _straight()
    assert _named(tr.speed_limits(path, 198.5, 1.0, None)) == {(END_APPROACH, "braking"): pytest.approx(0.8, rel=1e-12)}
    assert tr.speed_limits(path, 197.0, 1.0, None) == ()


def test_each_limit_is_at_least_the_floor_and_their_lowest_is_the_target():
    # 30 degrees still to unwind: the lag rule asks 0.106 m/s, the floor 0.3 holds it (as the target is held).
    tr = _tracker()
    limits = tr.speed_limits(_turn_exit(), 50.0, 1.0, 30 * D2R)
    assert _named(limits)[(TURN_EXIT, "joint still unwinding")] == pytest.approx(0.3)
    assert tr.limited_speed_mps(limits) == pytest.approx(0.3) == tr.speed_limit_mps(_turn_exit(), 50.0, 1.0, 30 * D2R)


def test_in_force_keeps_the_ones_below_the_speed_asked_lowest_first():
    a, b, c = SpeedLimit(TURN, 0.9), SpeedLimit(CORRECTIONS_AGE, 0.5, True), SpeedLimit(END_APPROACH, 1.2)
    assert in_force((a, b, c), 1.2) == (b, a)
    assert in_force((a, b, c), 0.4) == ()


def test_the_speed_loop_adds_the_corrections_cap_as_a_safety_limit():
    from teachrepeat.runtime.steering import Steering

    p = load_profile()

    class Pot:  # the estimator's pot line, as the steering asks it
        def pot_reading_rad(self, a):
            return a

    st = Steering(p, _straight(), None, 1.2, 10.0, Pot())
    st.start(0.0)
    st.regulate(0.0, 1.2, 4.9)  # under corrections_slow_age_s (5 s): nothing named
    assert st.cmd.limits == () and st.cmd.speed_target_mps == 1.2
    st.regulate(0.1, 1.2, 5.1)
    cap = p.safety.corrections_slow_speed_mps
    assert st.cmd.limits == (SpeedLimit(CORRECTIONS_AGE, cap, True, "older than 5 s"),)
    assert st.cmd.speed_target_mps == cap
    st.stop()
    assert st.cmd.limits == ()


def test_the_lowest_of_each_cause_lowest_first():
    from teachrepeat.control.speedlimits import lowest_by_cause

    v, lat, ex = SpeedLimit(TURN, 0.37, False, "valve rate"), SpeedLimit(TURN, 0.85), SpeedLimit(TURN_EXIT, 0.46)
    assert lowest_by_cause((lat, ex, v)) == (v, ex)
