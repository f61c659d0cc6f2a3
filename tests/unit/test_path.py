"""Taught path: spline by arc length, labels, local projection (hand-worked values)."""

import dataclasses
import math

import numpy as np
import pytest

from teachrepeat.errors import InputFileError, TeachRepeatError
from teachrepeat.path import TaughtPath, fit_path, label_runs, label_segments, point_at, project, project_many

ROW_M = 18.5
ROW_SEP_M = 3.66  # 4 rows of 0.9144 m
BULB_R_M = 3.0


def _resample(pts: np.ndarray, step_m: float):
    d = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    s = np.arange(0.0, d[-1] + 1e-9, step_m)
    return np.interp(s, d, pts[:, 0]), np.interp(s, d, pts[:, 1])


def _uturn(step_m=0.24, noise_m=0.01, seed=3, e0=500000.0, n0=3480000.0):
    """Row north along x=0, a bulb turn (right, left round, right), row south along x=-3.66.

    Returns easting, northing of the samples and the exact turn length.
    """
    L, sep, r = ROW_M, ROW_SEP_M, BULB_R_M
    # The bulb circle (centre on x=-sep/2) touches two transition circles of
    # the same radius centred at (r, L) and (-sep-r, L): centres 2r apart.
    yc = L + math.sqrt(4 * r * r - (r + sep / 2) ** 2)
    phi1 = math.atan2(yc - L, -sep / 2 - r)

    def arc(cx, cy, a0, a1):
        a = np.linspace(a0, a1, int(abs(a1 - a0) * r / 0.005) + 2)
        return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])

    parts = [np.array([[0.0, 0.0], [0.0, L]]),
             arc(r, L, math.pi, phi1),
             arc(-sep / 2, yc, phi1 - math.pi, 2 * math.pi - phi1),
             arc(-sep - r, L, math.atan2(yc - L, sep / 2 + r), 0.0),
             np.array([[-sep, L], [-sep, 0.0]])]
    turn_m = 2 * r * (math.pi - phi1) + r * (math.pi + 2 * (math.pi - phi1))
    x, y = _resample(np.vstack(parts), step_m)
    rng = np.random.default_rng(seed)
    return x + rng.normal(0, noise_m, x.size) + e0, y + rng.normal(0, noise_m, y.size) + n0, turn_m


def _northbound(length_m=20.0, step_m=0.25, e0=500000.0, n0=3480000.0):
    n = np.arange(0.0, length_m + 1e-9, step_m)
    return np.full(n.size, e0), n0 + n


def test_straight_line_heading_and_zero_curvature():
    e = 400000.0 + np.arange(0.0, 10.01, 0.5) * math.cos(math.radians(30))
    n = 4000000.0 + np.arange(0.0, 10.01, 0.5) * math.sin(math.radians(30))
    p = fit_path(e, n, spacing_m=0.1)
    assert p.length_m == pytest.approx(10.0, abs=1e-3)
    assert np.allclose(p.heading_rad, math.radians(30), atol=1e-6)
    assert np.allclose(p.curvature_1pm, 0.0, atol=1e-6)
    assert np.allclose(np.diff(p.s_m), 0.1, atol=1e-6)
    assert set(p.segment) == {"row-1"}
    # northbound: ENU yaw pi/2
    q = fit_path(*_northbound())
    assert np.allclose(q.heading_rad, math.pi / 2, atol=1e-6)


def test_noisy_circle_curvature_within_5_percent():
    rng = np.random.default_rng(1)
    th = np.arange(0.0, 0.9 * 2 * math.pi, 0.24 / 3.0)  # 0.24 m apart, as 5 Hz at 1.2 m/s
    e = 3.0 * np.cos(th) + rng.normal(0, 0.01, th.size)
    n = 3.0 * np.sin(th) + rng.normal(0, 0.01, th.size)
    p = fit_path(e, n)
    inner = (p.s_m > 2.0) & (p.s_m < p.length_m - 2.0)  # natural end conditions relax curvature
    k = p.curvature_1pm[inner]
    assert np.median(k) == pytest.approx(1 / 3, rel=0.05)
    assert np.sqrt(np.mean((k - 1 / 3) ** 2)) < 0.05 / 3  # RMS error within 5 %
    assert np.all(np.abs(k - 1 / 3) < 0.15 / 3)  # and no sample beyond 15 %
    # the interpolating spline through the same noise is far worse: why we smooth
    raw = fit_path(e, n, smoothing_m=0.0)
    inner_raw = (raw.s_m > 2.0) & (raw.s_m < raw.length_m - 2.0)
    assert np.max(np.abs(raw.curvature_1pm[inner_raw] - 1 / 3)) > 0.1


def test_uturn_splines_and_labels_row_turn_row():
    e, n, turn_m = _uturn()
    p = fit_path(e, n)
    segs = p.segment_lengths()
    assert [s for s, _ in segs] == ["row-1", "turn-1", "row-2"]
    lengths = dict(segs)
    assert lengths["row-1"] == pytest.approx(ROW_M, abs=0.5)
    assert lengths["turn-1"] == pytest.approx(turn_m, abs=0.5)
    assert lengths["row-2"] == pytest.approx(ROW_M, abs=0.5)
    assert p.length_m == pytest.approx(2 * ROW_M + turn_m, abs=0.3)
    # the bulb turns left overall by pi: heading goes north -> south
    assert p.heading_rad[0] == pytest.approx(math.pi / 2, abs=0.05)
    assert abs(abs(p.heading_rad[-1]) - math.pi / 2) < 0.05 and p.heading_rad[-1] < 0
    # boundaries sit at half the turn's curvature; well inside a row it is straight
    rows = np.array([s.startswith("row") for s in p.segment])
    assert np.max(np.abs(p.curvature_1pm[rows])) < 0.5 / BULB_R_M
    mid_row = (p.s_m > 1.0) & (p.s_m < ROW_M - 1.5)
    assert np.max(np.abs(p.curvature_1pm[mid_row])) < 0.03


def test_gentle_curve_stays_a_row_and_leading_turn_is_turn_1():
    rng = np.random.default_rng(5)
    th = np.arange(0.0, 0.9, 0.24 / 20.0)  # radius 20 m, 18 m long
    p = fit_path(20 * np.cos(th) + rng.normal(0, 0.01, th.size), 20 * np.sin(th) + rng.normal(0, 0.01, th.size))
    assert set(p.segment) == {"row-1"}
    k = np.concatenate([np.full(40, 0.33), np.zeros(100)])  # 4 m turn then 10 m straight
    labels = label_segments(k, 0.1)
    assert labels[0] == "turn-1" and labels[-1] == "row-1"
    # a short dip in a turn (bulb inflection) stays inside the turn
    k2 = np.concatenate([np.zeros(60), np.full(30, 0.33), np.zeros(15), np.full(30, 0.33), np.zeros(60)])
    assert sorted(set(label_segments(k2, 0.1))) == ["row-1", "row-2", "turn-1"]


def test_project_sign_left_is_positive():
    p = fit_path(*_northbound())
    e0, n0 = p.easting_m[0], p.northing_m[0]
    left = project(p, e0 - 1.0, n0 + 5.03)  # west of a northbound path is its left
    assert left.cross_track_m == pytest.approx(1.0, abs=1e-6)
    assert left.s_m == pytest.approx(5.03, abs=1e-6)
    assert left.heading_rad == pytest.approx(math.pi / 2, abs=1e-6)
    assert left.segment == "row-1"
    right = project(p, e0 + 0.4, n0 + 7.0)
    assert right.cross_track_m == pytest.approx(-0.4, abs=1e-6)
    # past the end: perpendicular distance to the extended end tangent
    end = project(p, e0 - 0.3, n0 + p.length_m + 2.0)
    assert end.cross_track_m == pytest.approx(0.3, abs=1e-6)
    assert end.s_m == pytest.approx(p.length_m + 2.0, abs=1e-6)
    before = project(p, e0 + 0.2, n0 - 1.0)
    assert before.cross_track_m == pytest.approx(-0.2, abs=1e-6)
    assert before.s_m == pytest.approx(-1.0, abs=1e-6)


def test_local_search_does_not_jump_rows_on_uturn():
    e, n, _ = _uturn()
    p = fit_path(e, n)
    e0, n0 = 500000.0, 3480000.0
    on_row1 = project(p, e0, n0 + 10.0)
    assert on_row1.segment == "row-1"
    # 2.2 m left of row 1 is 1.46 m from row 2: a global search picks row 2 ...
    x, y = e0 - 2.2, n0 + 10.0
    g = project(p, x, y)
    assert g.segment == "row-2"
    # ... the local one, hinted from the rover's last projection, stays on row 1.
    loc = project(p, x, y, hint_index=on_row1.index)
    assert loc.segment == "row-1"
    assert loc.cross_track_m == pytest.approx(2.2, abs=0.03)
    assert loc.s_m == pytest.approx(10.0, abs=0.05)
    # a trace drifting from row 1 towards row 2 does the same
    ys = np.linspace(5.0, 12.0, 50)
    xs = np.linspace(0.0, -2.3, 50)
    s, ct, seg = project_many(p, e0 + xs, n0 + ys)
    assert set(seg) == {"row-1"}
    assert np.allclose(ct, -xs, atol=0.03)


def test_project_many_matches_project():
    e, n, _ = _uturn()
    p = fit_path(e, n)
    rng = np.random.default_rng(9)
    s = np.linspace(0.0, p.length_m, 50_000)
    pts = np.array([point_at(p, v)[:2] for v in s[::500]])
    ee = np.interp(s, s[::500], pts[:, 0]) + rng.normal(0, 0.05, s.size)
    nn = np.interp(s, s[::500], pts[:, 1]) + rng.normal(0, 0.05, s.size)
    ee[100] = np.nan  # a tick without a position
    ps, pct, pseg = project_many(p, ee, nn)
    assert math.isnan(ps[100]) and pseg[100] == ""
    hint = None
    for j in range(0, 50_000, 997):
        pr = project(p, ee[j], nn[j], hint_index=hint)
        hint = pr.index
        assert pr.s_m == pytest.approx(ps[j], abs=1e-9)
        assert pr.cross_track_m == pytest.approx(pct[j], abs=1e-9)
        assert pr.segment == pseg[j]


def test_repeated_and_stationary_points_dropped():
    e, n = _northbound(10.0, 0.25)
    # the rover sat at the start (jittering by mm) and the receiver repeated fixes
    e2 = np.concatenate([np.full(20, e[0]) + np.linspace(0, 0.003, 20), e[:10], np.repeat(e[10:], 2)])
    n2 = np.concatenate([np.full(20, n[0]), n[:10], np.repeat(n[10:], 2)])
    p = fit_path(e2, n2)
    q = fit_path(e, n)
    assert p.length_m == pytest.approx(q.length_m, abs=0.01)
    assert np.allclose(p.curvature_1pm, 0.0, atol=1e-3)
    # the plain interpolating spline would divide by zero on a repeat
    r = fit_path(e2, n2, smoothing_m=0.0)
    assert r.length_m == pytest.approx(10.0, abs=1e-6)


def test_too_few_points_raises():
    with pytest.raises(InputFileError, match="only 3 distinct waypoints; need at least 4"):
        fit_path([0, 0, 1, 1, 2, 2.001], [0, 0, 0, 0, 0, 0])
    with pytest.raises(InputFileError, match="only 1 distinct"):
        fit_path(np.full(50, 5.0), np.full(50, 7.0))
    with pytest.raises(InputFileError, match="only 0"):
        fit_path([], [])
    with pytest.raises(TeachRepeatError, match="spacing"):
        fit_path(*_northbound(), spacing_m=0.0)
    with pytest.raises(TeachRepeatError, match="spacing"):
        fit_path(*_northbound(), spacing_m=6.0)


def test_antenna_lever_arm_moves_reference_point():
    e, n = _northbound(20.0)
    p = fit_path(e, n, antenna_ahead_m=0.5)
    # the antenna is 0.5 m ahead: the reference point was 0.5 m further south
    assert p.northing_m[0] == pytest.approx(n[0] - 0.5, abs=1e-6)
    assert p.northing_m[-1] == pytest.approx(n[-1] - 0.5, abs=1e-6)
    assert np.allclose(p.easting_m, e[0], atol=1e-6)
    assert np.allclose(p.heading_rad, math.pi / 2, atol=1e-6)
    assert p.length_m == pytest.approx(20.0, abs=1e-6)
    # antenna 0.3 m left (west, heading north): reference 0.3 m east of it
    q = fit_path(e, n, antenna_left_m=0.3)
    assert np.allclose(q.easting_m, e[0] + 0.3, atol=1e-6)
    # on a U-turn the shifted path stays smooth and keeps its labels
    ue, un, _ = _uturn()
    u = fit_path(ue, un, antenna_ahead_m=0.2, antenna_left_m=0.05)
    assert [s for s, _ in u.segment_lengths()] == ["row-1", "turn-1", "row-2"]
    assert np.all(np.isfinite(u.curvature_1pm))


def test_point_at_interpolates_and_clamps():
    p = fit_path(*_northbound(10.0))
    e, n, h = point_at(p, 3.25)
    assert n == pytest.approx(p.northing_m[0] + 3.25, abs=1e-9)
    assert h == pytest.approx(math.pi / 2)
    assert point_at(p, -4.0)[1] == pytest.approx(p.northing_m[0])
    assert point_at(p, 99.0)[1] == pytest.approx(p.northing_m[-1])


def test_path_is_frozen_and_read_only():
    e, n = _northbound(5.0)
    p = fit_path(e, n)
    assert isinstance(p, TaughtPath)
    with pytest.raises(ValueError, match="read-only"):
        p.s_m[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.spacing_m = 1.0  # type: ignore[misc]
    # The arrays are the path's own: changing what it was built from does not move it.
    q = TaughtPath(p.s_m, np.array(p.easting_m), p.northing_m, p.heading_rad, p.curvature_1pm, p.segment, p.spacing_m)
    src = np.array(q.easting_m)
    r = TaughtPath(p.s_m, src, p.northing_m, p.heading_rad, p.curvature_1pm, list(p.segment), p.spacing_m)
    src[:] = 0.0
    assert r.easting_m[0] == pytest.approx(e[0])
    assert isinstance(r.segment, tuple)
    # Identity equality (eq=False): equal contents are still two paths, and a path is a dict key.
    assert p != q
    assert {p: "a", q: "b"}[q] == "b"
    with pytest.raises(ValueError, match="5 labels for"):
        TaughtPath(p.s_m, p.easting_m, p.northing_m, p.heading_rad, p.curvature_1pm, p.segment[:5], p.spacing_m)
    with pytest.raises(ValueError, match="easting_m has shape"):
        TaughtPath(p.s_m, p.easting_m[:-1], p.northing_m, p.heading_rad, p.curvature_1pm, p.segment, p.spacing_m)


def test_label_runs_groups_equal_neighbours():
    assert label_runs(["row-1", "row-1", "turn-1", "row-2", "row-2", "row-2"]) == [
        ("row-1", 0, 2), ("turn-1", 2, 3), ("row-2", 3, 6)]
    assert label_runs(np.array([False, True, True])) == [(False, 0, 1), (True, 1, 3)]
    assert label_runs(["a"]) == [("a", 0, 1)]
    assert label_runs([]) == []
    # Equal labels apart are two runs: a run is consecutive samples.
    assert label_runs("aba") == [("a", 0, 1), ("b", 1, 2), ("a", 2, 3)]


def test_segment_spans_share_their_boundary_sample_and_add_up():
    s = np.arange(7) * 0.5  # 0 .. 3 m
    p = TaughtPath(s, s, 0 * s, 0 * s, 0 * s, ("row-1",) * 3 + ("turn-1",) * 2 + ("row-2",) * 2, 0.5)
    assert p.segment_spans() == [("row-1", 0, 3), ("turn-1", 3, 5), ("row-2", 5, 6)]
    # row-1 runs to turn-1's first sample (1.5 m), turn-1 to row-2's (2.5 m), row-2 to the end (3 m).
    assert p.segment_lengths() == [("row-1", 1.5), ("turn-1", 1.0), ("row-2", 0.5)]
    assert sum(x for _, x in p.segment_lengths()) == pytest.approx(p.length_m)


# ------------------------------------------------------------------- drivability (issue 13, item 5)

from teachrepeat.path import MAX_WAYPOINT_GAP_M, drivability_problems  # noqa: E402

#: Eq. 7 at 45 degrees with l1 = l2 = 0.91 m: 0.91 (cos 45 + 1) / sin 45 = 2.197 m.
MIN_RADIUS_M = 0.91 * (math.cos(math.pi / 4) + 1.0) / math.sin(math.pi / 4)


def _row_semicircle_row(radius_m, row_m=10.0, step_m=0.2, e0=500000.0, n0=3480000.0):
    """North along x=0, a left semicircle of ``radius_m``, south along x=-2r."""
    a = np.linspace(0.0, math.pi, int(math.pi * radius_m / 0.01) + 2)
    pts = np.vstack([[[0.0, 0.0], [0.0, row_m]],
                     np.column_stack([-radius_m + radius_m * np.cos(a), row_m + radius_m * np.sin(a)]),
                     [[-2 * radius_m, 0.0]]])
    x, y = _resample(pts, step_m)
    return x + e0, y + n0


def test_min_radius_is_eq7_at_full_lock():
    assert MIN_RADIUS_M == pytest.approx(2.197, abs=1e-3)


def test_a_turn_at_the_rovers_radius_is_drivable():
    e, n = _row_semicircle_row(2.25)  # 2.4 % wider than full lock: a turn taught at full lock
    p = fit_path(e, n, spacing_m=0.1, smoothing_m=0.0)
    assert drivability_problems(p, e, n, MIN_RADIUS_M) == []


def test_a_turn_tighter_than_the_rover_is_refused_where_it_is():
    e, n = _row_semicircle_row(1.5)  # curvature 0.667 /m against the limit 1.05 / 2.197 = 0.478 /m
    p = fit_path(e, n, spacing_m=0.1, smoothing_m=0.0)
    probs = drivability_problems(p, e, n, MIN_RADIUS_M)
    assert [q.kind for q in probs] == ["radius"]
    q = probs[0]
    # The semicircle runs from s = 10 to 10 + 1.5 pi = 14.71 m.
    assert 10.0 < q.s_m < 14.71 and q.segment.startswith("turn")
    # the interpolating spline overshoots the curvature step at the turn's entry by a few per cent
    assert float(q.text.split()[1]) == pytest.approx(1.5, abs=0.05)
    assert "2.20 m" in q.text and f"at s = {q.s_m:.1f} m ({q.segment})" in q.text
    assert drivability_problems(p, e, n, None) == []  # no radius given: no radius check


def test_a_gap_in_the_waypoints_is_refused_at_its_arc_length():
    e, n = _northbound(40.0, 0.25)
    keep = (n - n[0] < 14.1) | (n - n[0] > 26.3)  # an outage: last fix at 14.0 m, next at 26.5 m
    p = fit_path(e[keep], n[keep], spacing_m=0.1)
    probs = drivability_problems(p, e[keep], n[keep], MIN_RADIUS_M)
    assert [q.kind for q in probs] == ["gap"]
    assert probs[0].s_m == pytest.approx(14.0, abs=0.01)
    # Not 13.75 m, as it was: the fit put that at 13.7499999 with one scipy and 13.75 with another.
    assert probs[0].text.startswith("12.5 m between waypoints at s = 14.0 m (row-1)")
    # a lost fix or two is not a gap
    thin = np.r_[True, np.diff(n) > 0] & ((np.arange(n.size) % 10) == 0)  # 2.5 m apart
    assert 2.5 < MAX_WAYPOINT_GAP_M
    assert drivability_problems(fit_path(e[thin], n[thin]), e[thin], n[thin], MIN_RADIUS_M) == []


def test_a_reversal_in_the_waypoints_is_refused():
    # 10 m north, 1.5 m back, then on north to 20 m
    d = np.r_[np.arange(0.0, 10.0, 0.2), np.arange(10.0, 8.5, -0.2), np.arange(8.5, 20.0, 0.2)]
    e, n = np.full(d.size, 500000.0), 3480000.0 + d
    p = fit_path(e, n, spacing_m=0.1, smoothing_m=0.0)
    kinds = {q.kind for q in drivability_problems(p, e, n, MIN_RADIUS_M)}
    assert "reversal" in kinds
    rev = next(q for q in drivability_problems(p, e, n, MIN_RADIUS_M) if q.kind == "reversal")
    # The first turn-back is at chord 10 m of 24.5 m of chord; scaled to the path's length.
    assert rev.s_m == pytest.approx(10.0 * p.length_m / 24.6, abs=0.5)
    assert "backed up" in rev.text


def test_four_waypoints_and_smoothing_say_so_in_one_line():
    e, n = np.array([0.0, 1.0, 2.0, 3.0]) + 5e5, np.array([0.0, 0.1, 0.0, 0.1]) + 3.48e6
    with pytest.raises(InputFileError, match="only 4 distinct waypoints; smoothing needs at least 5"):
        fit_path(e, n, smoothing_m=0.02)
    assert fit_path(e, n, smoothing_m=0.0).length_m == pytest.approx(3.02, abs=0.01)


def test_moving_average_is_scipys_uniform_filter_to_the_bit():
    """The numpy window mean a pass uses (no scipy.ndimage import at start-up) gives scipy's doubles."""
    from scipy.ndimage import uniform_filter1d

    from teachrepeat.path import moving_average_nearest

    assert moving_average_nearest(np.array([0.0, 0.0, 3.0, 0.0, 0.0]), 3).tolist() == [0.0, 1.0, 1.0, 1.0, 0.0]
    assert moving_average_nearest(np.array([2.0, 4.0]), 4).tolist() == [2.5, 3.0]  # ends repeated: 2 2 | 2 4 | 4
    rng = np.random.default_rng(7)
    for _ in range(2000):
        n, size = int(rng.integers(1, 300)), int(rng.integers(1, 60))
        x = rng.normal(size=n) * 10.0 ** rng.uniform(-4, 1)
        x[rng.random(n) < 0.3] = 0.0
        assert np.array_equal(moving_average_nearest(x, size), uniform_filter1d(x, size=size, mode="nearest")), (n, size)


def test_smoothing_splines_are_scipys_make_smoothing_spline_to_the_bit():
    """spline's fit builds the penalty once for its 12 trial lambdas: the same spline as scipy's own, bit for bit."""
    from scipy.interpolate import make_smoothing_spline

    from teachrepeat.path import _SmoothingSplines

    rng = np.random.default_rng(11)
    for n in (5, 6, 9, 40, 613):
        u = np.cumsum(rng.uniform(0.05, 0.4, n))
        pts = np.column_stack([np.cos(u) * 5 + rng.normal(0, 0.02, n), np.sin(u) * 5 + rng.normal(0, 0.02, n)])
        family = _SmoothingSplines(u, pts)
        for lam in (1e-8, 3.7e-3, 1.0, 2e6):
            ours, theirs = family.fit(lam), make_smoothing_spline(u, pts, lam=lam, axis=0)
            assert np.array_equal(ours.t, theirs.t) and np.array_equal(ours.c, theirs.c), (n, lam)
            assert ours.k == theirs.k == 3
    with pytest.raises(ValueError):
        _SmoothingSplines(np.arange(4.0), np.zeros((4, 2)))
