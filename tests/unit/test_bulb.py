"""Bulb turns (issue 29 item 4): a U-turn ``spline --offset-m`` makes tighter than the rover turns is widened
(teachrepeat/bulb.py, ``path.offset_path_with_bulbs``, ``pathio.offset_spline``); any other turn stays refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teachrepeat.bulb import Pose, bulb_turn, omega_reach_m
from teachrepeat.errors import InputFileError
from teachrepeat.path import (column_problems, fit_path, offset_path_with_bulbs, offset_problems,
                              path_reversal_problems, radius_problems, u_turns)
from teachrepeat.pathio import offset_spline

R_MIN_M = 2.2  # the paper's rover at full lock (Eq. 7, 45 deg, l1 = l2 = 0.91 m)


def test_the_omega_between_rows_3_8_m_apart_at_2_2_m_by_hand():
    # A semicircle of radius 1.9 m joins rows 3.8 m apart; at 2.2 m: swing away by
    # alpha = acos((2.2 + 1.9) / 4.4) = 21.30 deg (arc 0.817 m), round (pi + 2 alpha) x 2.2 = 8.546 m, back 0.817 m.
    b = bulb_turn(Pose(0.0, 0.0, math.pi / 2, 0.0), Pose(-3.8, 0.0, -math.pi / 2, 0.0), R_MIN_M)
    lengths = [p[0] for p in b.pieces]
    assert lengths == pytest.approx([0.8170, 8.5455, 0.8170], abs=2e-4)
    assert [p[1] for p in b.pieces] == pytest.approx([-1 / 2.2, 1 / 2.2, -1 / 2.2])
    # It goes 2.2 + 4.4 sin(21.30 deg) = 3.797 m past the row ends (the semicircle: 1.9 m) ...
    assert b.reach_m == pytest.approx(3.797, abs=2e-3) and omega_reach_m(2.2, 3.8) == pytest.approx(3.797, abs=1e-3)
    # ... and 2.2 - 1.9 = 0.3 m out beyond each row's line.
    assert b.x_m.max() == pytest.approx(0.3, abs=2e-3) and b.x_m.min() == pytest.approx(-4.1, abs=2e-3)
    assert (b.x_m[-1], b.y_m[-1]) == pytest.approx((-3.8, 0.0), abs=1e-6)


def test_the_omega_never_goes_past_1_plus_root_3_radii():
    assert omega_reach_m(2.2, 0.0) == pytest.approx((1 + math.sqrt(3)) * 2.2)
    assert omega_reach_m(2.2, 4.4) == pytest.approx(2.2)  # a semicircle fits: no swing away


@pytest.mark.parametrize("left", [True, False])
def test_a_rate_limited_bulb_keeps_curvature_and_its_rate_and_lands_on_the_exit(left):
    sign = 1.0 if left else -1.0
    rate, radius = 0.169, 2.42
    entry, exit_ = Pose(0.0, 0.0, 0.0, 0.0), Pose(1.0, sign * 3.8, math.pi, 0.0)
    b = bulb_turn(entry, exit_, radius, rate, spacing_m=0.05)
    assert b is not None
    assert np.max(np.abs(b.curvature_1pm)) <= 1 / radius + 1e-9
    assert np.max(np.abs(np.diff(b.curvature_1pm))) / 0.05 <= rate * 1.001
    assert (b.x_m[-1], b.y_m[-1]) == pytest.approx((1.0, sign * 3.8), abs=1e-6)
    assert math.remainder(b.heading_rad[-1] - math.pi, 2 * math.pi) == pytest.approx(0.0, abs=1e-6)
    # Its swing away is to the right of a left turn (and the other way round); the rows' 1 m stagger is a straight.
    assert np.min(sign * b.y_m) < -0.3
    assert b.pieces[0] == pytest.approx((1.0, 0.0, 0.0), abs=1e-6)
    assert b.reach_m > omega_reach_m(radius, 3.8) + 1.0  # the swings take room: more headland than the omega


def _u_turn(radius_m=5.0):
    """A 20 m row north, a right-hand half circle of ``radius_m``, a 20 m row south (waypoints 0.25 m apart)."""
    a = np.arange(0.0, 20.0, 0.25)
    th = np.linspace(math.pi, 0.0, int(radius_m * 12))[1:-1]
    e = np.concatenate([0.0 * a, radius_m + radius_m * np.cos(th), 2 * radius_m + 0.0 * a])
    n = np.concatenate([a, 20.0 + radius_m * np.sin(th), 20.0 - a])
    return fit_path(e, n, smoothing_m=0.0)


def test_an_offset_that_makes_a_u_turn_too_tight_widens_it_into_a_drivable_bulb():
    p = _u_turn(3.0)
    assert list(u_turns(p)) == ["turn-1"]
    assert offset_problems(p, 1.0, R_MIN_M)  # 3.0 m moved 1.0 m inward: 2.0 m, under 2.2 m
    moved, notes = offset_spline(p, "wp.csv", 1.0, R_MIN_M, 0.169)
    assert radius_problems(moved, R_MIN_M) == [] and column_problems(moved) == [] and path_reversal_problems(moved) == []
    order = [lab for i, lab in enumerate(moved.segment) if i == 0 or moved.segment[i - 1] != lab]
    assert order == ["row-1", "turn-1", "row-2"]
    (note,) = notes
    assert note.segment == "turn-1" and note.radius_m == pytest.approx(1.1 * R_MIN_M)
    assert note.taught_reach_m == pytest.approx(3.0, abs=0.1)  # the taught half circle
    assert 3.0 + 1.0 < note.reach_m < 3.0 + 5.0
    assert note.text().startswith("turn-1 widened into a bulb turn of radius 2.42 m, goes ")
    # The rows are still the offset rows: 1 m right of the taught ones (east of the northward row).
    i = int(np.searchsorted(moved.s_m, 5.0))
    assert moved.easting_m[i] == pytest.approx(1.0, abs=1e-6)


def test_the_outward_side_needs_no_bulb():
    moved, notes = offset_spline(_u_turn(3.0), "wp.csv", -1.0, R_MIN_M, 0.169)
    assert notes == [] and radius_problems(moved, R_MIN_M) == []


def test_a_corner_made_too_tight_stays_refused_with_the_place_named():
    # A 90-degree right-hand corner of radius 2.5 m moved 0.5 m inward is 2.0 m: not a U-turn, no bulb.
    a = np.arange(0.0, 15.0, 0.25)
    th = np.linspace(math.pi, math.pi / 2, 20)[1:-1]
    e = np.concatenate([0.0 * a, 2.5 + 2.5 * np.cos(th), 2.5 + a])
    n = np.concatenate([a, 15.0 + 2.5 * np.sin(th), 17.5 + 0.0 * a])
    p = fit_path(e, n, smoothing_m=0.0)
    assert u_turns(p) == {}
    with pytest.raises(InputFileError, match=r"wp.csv: offset path not drivable: offset 0.50 m right makes the radius "
                                             r"at s = 1\d\.\d m \(turn-1\) 1\.9\d m \(taught 2\.4\d m\), tighter than "
                                             r"the rover's minimum 2\.20 m; no bulb turn is made"):
        offset_spline(p, "wp.csv", 0.5, R_MIN_M, 0.169)


@pytest.mark.parametrize("apart_m", [5.2, 7.0])
def test_rows_an_arcs_diameter_apart_or_more_get_a_wider_turn_with_no_swing_away(apart_m):
    # 5.2 m: a dip of curvature between two arcs of 2.42 m; 7 m: a straight across between them.
    b = bulb_turn(Pose(0.0, 0.0, 0.0, 0.0), Pose(0.0, apart_m, math.pi, 0.0), 2.42, 0.169, spacing_m=0.05)
    assert b is not None and not b.swings_away
    assert np.min(b.curvature_1pm) >= -1e-9 and np.max(b.curvature_1pm) <= 1 / 2.42 + 1e-9
    assert np.max(np.abs(np.diff(b.curvature_1pm))) / 0.05 <= 0.169 * 1.001
    assert (b.x_m[-1], b.y_m[-1]) == pytest.approx((0.0, apart_m), abs=1e-6)
    assert b.y_m.min() >= -1e-6 and b.y_m.max() <= apart_m + 1e-6  # never outside the rows' lines
