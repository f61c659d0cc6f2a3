"""A path read for driving must agree with its own geometry and be drivable (pathio.check_for_driving).

Hand-made paths: a curvature profile integrated finely (1 mm) into positions and headings,
sampled every 0.1 m and written to 9 decimals as the path writer does, so that each check is
held against exactly what a clean file holds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from teachrepeat.errors import InputFileError
from teachrepeat.path import (TaughtPath, column_disagreements, column_problems, drivability_problems,
                              label_segments, radius_problems)
from teachrepeat.pathio import check_for_driving, min_turn_radius_m

#: The reference rover's tightest front-axle radius (Eq. 7, 45 degrees, l1 = l2 = 0.91 m): 0.91 / tan(22.5 deg).
R_MIN = 0.91 / math.tan(math.radians(22.5))
RESPLINE = "the file was edited or damaged; re-run teachrepeat spline on the waypoints"


def from_curvature(knots_s, knots_k, spacing=0.1, e0=259518.7, n0=3484797.0, h0=0.0, warnings=(), labels=None):
    """A path whose curvature is piecewise linear through (knots_s, knots_k), integrated at 1 mm."""
    length = knots_s[-1]
    fine = np.linspace(0.0, length, int(round(length / 0.001)) + 1)
    k = np.interp(fine, knots_s, knots_k)
    ds = np.diff(fine)
    h = h0 + np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * ds)])
    hm = 0.5 * (h[1:] + h[:-1])  # midpoint rule for the position (exact to 1e-10 m per mm)
    e = np.concatenate([[0.0], np.cumsum(np.cos(hm) * ds)])
    n = np.concatenate([[0.0], np.cumsum(np.sin(hm) * ds)])
    idx = np.round(np.append(np.arange(0.0, length - 1e-9, spacing), length) / 0.001).astype(int)
    idx = np.unique(np.minimum(idx, len(fine) - 1))
    cols = [np.round(c, 9) for c in (fine[idx], e0 + e[idx], n0 + n[idx], np.angle(np.exp(1j * h[idx])), k[idx])]
    segs = labels if labels is not None else label_segments(cols[4], spacing)
    return TaughtPath(*cols, segs, spacing, warnings)


def edited(path, column, rows, fn):
    """The path with ``fn`` applied to ``column`` on ``rows`` (a hand edit of the file)."""
    cols = {c: np.array(getattr(path, c)) for c in ("s_m", "easting_m", "northing_m", "heading_rad", "curvature_1pm")}
    cols[column][rows] = fn(cols[column][rows])
    return TaughtPath(cols["s_m"], cols["easting_m"], cols["northing_m"], cols["heading_rad"],
                      cols["curvature_1pm"], path.segment, path.spacing_m, path.warnings)


@pytest.fixture(scope="module")
def row_and_arc():
    """20 m straight east, then a left arc of radius 20 m for 10 m (curvature steps 0 -> 0.05 just after 20 m)."""
    return from_curvature([0.0, 20.0, 20.0 + 1e-9, 30.0], [0.0, 0.0, 0.05, 0.05],
                          labels=("row-1",) * 200 + ("turn-1",) * 101)


def test_min_turn_radius_is_eq7_at_full_articulation():
    class Rover:
        max_articulation_deg, front_hinge_to_axle_m, rear_hinge_to_axle_m = 45.0, 0.91, 0.91

    assert min_turn_radius_m(Rover()) == pytest.approx(2.196934, abs=1e-6)  # 0.91 / tan(22.5 deg)


def test_disagreements_of_a_clean_row_and_arc_are_the_hand_worked_ones(row_and_arc):
    h, k, a = column_disagreements(row_and_arc)
    assert len(h) == len(row_and_arc) - 1 == 300
    # On the straight and on the circle the arc model is exact: nothing but the 9 decimals.
    for i in list(range(0, 200)) + list(range(201, 300)):
        assert abs(h[i]) < 1e-7 and abs(k[i]) < 1e-6 and abs(a[i]) < 1e-7, i
    # Step 200 -> 201 (s 20.0 -> 20.1) is arc (0.05 1/m) but its first sample reads the straight's 0:
    # the columns' mean 0.025 1/m against a turn of 0.05 1/m less the integrator's first millimetre
    # at half curvature (0.025 * 0.001 rad over 0.1 m): -0.025 + 0.00025. The heading model takes off
    # dk ds / 12 = 0.05 * 0.1 / 12 that a circle does not need, less that millimetre's 0.025 * 0.0005.
    assert k[200] == pytest.approx(-0.025 + 0.00025, abs=1e-9)
    assert h[200] == pytest.approx(0.05 * 0.1 / 12 - 0.025 * 0.0005, abs=2e-7)
    assert column_problems(row_and_arc) == []
    check_for_driving(row_and_arc, "p.csv", R_MIN)  # radius 20 m: drivable, nothing raised


def test_a_heading_edited_on_100_rows_is_refused_where_it_starts(row_and_arc):
    bad = edited(row_and_arc, "heading_rad", slice(50, 150), lambda v: v + 0.5)
    with pytest.raises(InputFileError) as exc:
        check_for_driving(bad, "p.csv", R_MIN)
    # Steps 49->50 .. 149->150 are out (101 steps, s 5.0 -> 15.0); inside, the chord is 0.50 rad off.
    assert str(exc.value) == ("p.csv: heading_rad from s = 5.0 m (row-1) is up to 0.50 rad off the direction of the "
                              "path's own coordinates, over 10.0 m (tolerance 0.02 rad): " + RESPLINE)


def test_a_curvature_edited_on_100_rows_is_refused_where_it_starts(row_and_arc):
    bad = edited(row_and_arc, "curvature_1pm", slice(50, 150), lambda v: v * 0.0 + 0.3)
    # 0.3 1/m against a heading that does not turn: 0.3 inside, 0.15 on the two edge steps,
    # the tolerance 0.03 + 0.5 * 0.1^2 = 0.035 1/m; the heading model moves by only 0.3 * 0.1 / 12.
    assert [p.kind for p in column_problems(bad)] == ["curvature"]
    with pytest.raises(InputFileError) as exc:
        check_for_driving(bad, "p.csv", R_MIN)
    assert str(exc.value) == ("p.csv: curvature_1pm from s = 5.0 m (row-1) is up to 0.300 1/m off the turn of the "
                              "path's own heading, over 10.0 m (tolerance 0.035 1/m): " + RESPLINE)


def test_an_arc_length_edited_is_refused_and_a_second_place_is_counted(row_and_arc):
    bad = edited(row_and_arc, "s_m", slice(100, 301), lambda v: v + 0.04)  # 4 cm inserted at s = 10 m
    bad = edited(bad, "s_m", slice(250, 301), lambda v: v + 0.01)  # and 1 cm at 25 m
    with pytest.raises(InputFileError) as exc:
        check_for_driving(bad, "p.csv", R_MIN)
    assert str(exc.value) == ("p.csv: s_m from s = 10.0 m (row-1) is up to 0.040 m a step off the distance between "
                              "the path's own points, on one step (tolerance 0.002 m, and 1 more place): " + RESPLINE)


@pytest.fixture(scope="module")
def tight_turn():
    """10 m row, 1 m ramp to a 0.63 m radius, 180 degrees of it, 1 m ramp back, 10 m row (smooth, as spline writes)."""
    k = 1.0 / 0.63
    arc = math.pi * 0.63 - 1.0 * k * 0.63  # the ramps turn k * 1 m / 2 each: 180 degrees in all
    s = [0.0, 10.0, 11.0, 11.0 + arc, 12.0 + arc, 22.0 + arc]
    return from_curvature(s, [0.0, 0.0, k, k, 0.0, 0.0])


def test_a_tight_turn_is_refused_without_its_forced_warning(tight_turn):
    assert column_problems(tight_turn) == []  # clean: only the radius is wrong
    problems = radius_problems(tight_turn, R_MIN)
    assert [p.kind for p in problems] == ["radius"]
    # The same rule spline holds a path against (drivability_problems without waypoints: the radius part only).
    assert [p.text for p in drivability_problems(tight_turn, [], [], R_MIN)] == [p.text for p in problems]
    p = problems[0]
    # The 1 m window sits wholly on the 0.63 m arc (s 11.0 to 12.0) first at s 11.5.
    assert p.text == ("radius 0.63 m at s = 11.5 m (turn-1) is tighter than the rover's minimum 2.20 m; "
                      "smooth less or teach the turn wider")
    with pytest.raises(InputFileError) as exc:
        check_for_driving(tight_turn, "p.csv", R_MIN)
    assert str(exc.value) == ("p.csv: path not drivable: radius 0.63 m at s = 11.5 m (turn-1) is tighter than the "
                              "rover's minimum 2.20 m; smooth less or teach the turn wider, and re-run teachrepeat "
                              "spline on the waypoints (no spline --force warning for it in the header)")


def test_a_tight_turn_with_spline_forced_warning_is_driven(tight_turn):
    warned = TaughtPath(tight_turn.s_m, tight_turn.easting_m, tight_turn.northing_m, tight_turn.heading_rad,
                        tight_turn.curvature_1pm, tight_turn.segment, tight_turn.spacing_m,
                        ("not drivable: " + radius_problems(tight_turn, R_MIN)[0].text,))
    check_for_driving(warned, "p.csv", R_MIN)
    check_for_driving(tight_turn, "p.csv", None)  # no radius given: only the columns are checked


def test_a_forced_warning_for_another_place_or_kind_does_not_cover_a_tight_turn(tight_turn):
    for w in ("not drivable: radius 0.63 m at s = 30.0 m (turn-2) is tighter than the rover's minimum 2.20 m",
              "not drivable: 12.0 m between waypoints at s = 11.5 m (turn-1): the teach lost its fix there",
              "not drivable: radius of the turn is tight"):
        warned = TaughtPath(tight_turn.s_m, tight_turn.easting_m, tight_turn.northing_m, tight_turn.heading_rad,
                            tight_turn.curvature_1pm, tight_turn.segment, tight_turn.spacing_m, (w,))
        with pytest.raises(InputFileError, match=r"path not drivable: radius 0\.63 m at s = 11\.5 m"):
            check_for_driving(warned, "p.csv", R_MIN)


# A spline-like path: curvature piecewise linear through knots 1-5 m apart, within the rover's
# radius (|k| <= 0.43 < 1 / (1.05 * 2.197)), changing by at most 0.5 1/m per metre (the tightest
# turn entered over a metre), anywhere in UTM (eastings to 8e5, northings to 1e7 m, where the 9
# decimals are 1e-9 m of a 1e7 number), at spacings 0.05-1 m.
knot = st.tuples(st.floats(1.0, 5.0), st.floats(-0.43, 0.43))


@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(knots=st.lists(knot, min_size=1, max_size=6), spacing=st.sampled_from([0.05, 0.1, 0.25, 0.5, 1.0]),
       e0=st.floats(1.7e5, 8.3e5), n0=st.floats(0.0, 1.0e7), h0=st.floats(-math.pi, math.pi))
def test_spline_like_clean_paths_always_pass(knots, spacing, e0, n0, h0):
    s, k = [0.0], [0.0]
    for gap, kk in knots:
        kk = k[-1] + max(-0.5 * gap, min(0.5 * gap, kk - k[-1]))  # slope at most 0.5 1/m^2
        s.append(s[-1] + gap)
        k.append(kk)
    s.append(s[-1] + 3.0)
    k.append(k[-1])
    path = from_curvature(s, k, spacing, e0, n0, h0)
    assert column_problems(path) == []
    check_for_driving(path, "p.csv", R_MIN)
