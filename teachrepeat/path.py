"""The taught path: arc-length spline fit, resampling, heading, curvature,
row/turn labels and a nearest-point search that stays local. Pure: no I/O.

The paper's Algorithm 2 fits ``y(x)``, which needs ``x`` strictly increasing
and so cannot represent a U-turn (docs/design.md §5.6). Here ``x(s)`` and ``y(s)`` are
fitted against cumulative chord length and the result re-parametrised by the
fitted curve's true arc length, so any shape a rover can drive is a path.

Conventions: positions are UTM metres (easting, northing); heading is ENU yaw
(rad, counter-clockwise from east); curvature is 1/m, positive turning left;
cross-track error is positive when the point lies LEFT of the path direction.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from teachrepeat.errors import InputFileError, TeachRepeatError, ValueRefused
from teachrepeat.geo import PI, TWO_PI, wrap_pi

#: Fewest distinct waypoints a path can be fitted through: a cubic needs four.
MIN_WAYPOINTS = 4

#: Fewest distinct waypoints a *smoothing* spline can be fitted through (scipy's
#: penalised spline needs five; four can only be interpolated).
MIN_SMOOTHING_WAYPOINTS = 5

#: Largest resampling spacing accepted: beyond it the polyline no longer
#: follows a 2-3 m radius turn closely enough for projection.
MAX_SPACING_M = 5.0
#: Smallest: RTK fixes are good to about 1 cm, so a denser path adds nothing but points (a probe's
#: --spacing 1e-4 took 14 s and 435 MB for a 41 MB file; 1e-6 was killed for memory, silently).
MIN_SPACING_M = 0.01


@dataclass(frozen=True, eq=False)
class TaughtPath:
    """A dense path, resampled at (nearly) constant arc-length spacing.

    Attributes
    ----------
    s_m : arc length from the start, strictly increasing, ``s_m[0] == 0``.
    easting_m, northing_m : position of the rover's reference point, UTM metres.
    heading_rad : path direction, ENU yaw (CCW from east), wrapped to [-pi, pi).
    curvature_1pm : signed curvature, 1/m, positive turning left.
    segment : one label per sample: ``row-1``, ``turn-1``, ``row-2``...
    spacing_m : nominal sample spacing (the last gap may be shorter).
    warnings : why the path was written although it is not drivable (``spline --force``),
        one line each, empty for a drivable path; ``repeat`` repeats them.

    Arrays are made read-only so a path shared between the loop and the
    report cannot be changed under either (``eq=False``: identity equality,
    hashable).
    """

    s_m: np.ndarray
    easting_m: np.ndarray
    northing_m: np.ndarray
    heading_rad: np.ndarray
    curvature_1pm: np.ndarray
    segment: tuple[str, ...]
    spacing_m: float
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.s_m)
        for name in ("s_m", "easting_m", "northing_m", "heading_rad", "curvature_1pm"):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.shape != (n,):
                raise ValueError(f"TaughtPath.{name} has shape {arr.shape}, expected ({n},)")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        seg = tuple(str(x) for x in self.segment)
        if len(seg) != n:
            raise ValueError(f"TaughtPath.segment has {len(seg)} labels for {n} samples")
        object.__setattr__(self, "segment", seg)
        object.__setattr__(self, "spacing_m", float(self.spacing_m))
        object.__setattr__(self, "warnings", tuple(str(w) for w in self.warnings))
        if n < 2:
            raise ValueError("TaughtPath needs at least 2 samples")

    @property
    def length_m(self) -> float:
        """Total arc length, metres."""
        return float(self.s_m[-1])

    def __len__(self) -> int:
        return len(self.s_m)

    def segment_lengths(self) -> list[tuple[str, float]]:
        """``(label, length_m)`` for each segment, in path order."""
        return [(label, float(self.s_m[b] - self.s_m[a])) for label, a, b in self.segment_spans()]

    def segment_spans(self) -> list[tuple[str, int, int]]:
        """``(label, first_index, last_index)`` for each segment, in path order.

        A segment runs to the first sample of the next one (the last one to the
        path's last sample), so consecutive spans share a sample and their arc
        lengths add up to the path's length.
        """
        n = len(self.segment)
        return [(label, a, min(b, n - 1)) for label, a, b in label_runs(self.segment)]


# --------------------------------------------------------------------------- fit

def _drop_stationary(e: np.ndarray, n: np.ndarray, min_step_m: float) -> np.ndarray:
    """Indices of points kept: each at least ``min_step_m`` from the last KEPT one.

    Comparing with the last kept point (not the previous raw one) also drops a
    rover creeping forward at a few millimetres per fix, which would otherwise
    survive as a cloud of nearly coincident knots.
    """
    keep = [0]
    e, n = np.asarray(e, dtype=float).tolist(), np.asarray(n, dtype=float).tolist()  # floats: 3x numpy scalars' speed
    le, ln = e[0], n[0]
    lim2 = min_step_m * min_step_m
    for i in range(1, len(e)):
        de, dn = e[i] - le, n[i] - ln
        d2 = de * de + dn * dn
        if d2 >= lim2 and d2 > 0.0:
            keep.append(i)
            le, ln = e[i], n[i]
    return np.asarray(keep, dtype=int)


def _divided_difference_weights(x: np.ndarray) -> np.ndarray:
    """``1 / prod_{k != i} (x[i] - x[k])`` for each i: the weights of the divided difference on ``x``.

    ``x`` is (points,) or (points, windows), one window a column; the products are taken in the
    order of ``k``, as scipy's ``_coeff_of_divided_diff`` takes them one window at a time.
    """
    out = np.empty(x.shape)
    for i in range(x.shape[0]):
        pp = np.ones(x.shape[1:])
        for k in range(x.shape[0]):
            if k != i:
                pp = pp * (x[i] - x[k])
        out[i] = 1.0 / pp
    return out


class _SmoothingSplines:
    """``scipy.interpolate.make_smoothing_spline(x, y, lam=lam, axis=0)`` for many ``lam`` on one data set.

    The fit solves ``(X + lam W^-1 E) c = y`` in the natural-spline basis (scipy's equations, [4] of its
    docstring); X and E do not depend on ``lam``, and scipy builds E with a Python loop over the
    points (1.1 s of each of 12 fits at 1e5 waypoints). Here both are built once, E's coefficients
    with numpy over all the windows at once in the same order of operations, and :meth:`fit` is the
    rest of scipy's function: the same doubles (tests/unit/test_path.py compares the two).
    """

    def __init__(self, x: np.ndarray, y: np.ndarray) -> None:
        from scipy.interpolate import BSpline

        x = np.ascontiguousarray(x, dtype=float)
        self.y = np.ascontiguousarray(y, dtype=float).reshape((len(x), -1))
        self.y_shape1 = np.shape(y)[1:]
        n = len(x)
        if n <= 4:
            raise ValueError("``x`` and ``y`` length must be at least 5")
        t = np.r_[[x[0]] * 3, x, [x[-1]] * 3]
        xb = BSpline.design_matrix(x, t, 3)
        X = np.zeros((5, n))
        for i in range(1, 4):
            X[i, 2: -2] = xb[i: i - 4, 3: -3][np.diag_indices(n - 4)]
        X[1, 1] = xb[0, 0]
        X[2, :2] = ((x[2] + x[1] - 2 * x[0]) * xb[0, 0], xb[1, 1] + xb[1, 2])
        X[3, :2] = ((x[2] - x[0]) * xb[1, 1], xb[2, 2])
        X[1, -2:] = (xb[-3, -3], (x[-1] - x[-3]) * xb[-2, -2])
        X[2, -2:] = (xb[-2, -3] + xb[-2, -2], (2 * x[-1] - x[-2] - x[-3]) * xb[-1, -1])
        X[3, -2] = xb[-1, -1]
        # W^-1 E with unit weights (dividing by a weight of 1.0 changes no bit)
        wE = np.zeros((5, n))
        wE[2:, 0] = _divided_difference_weights(x[:3])
        wE[1:, 1] = _divided_difference_weights(x[:4])
        j = np.arange(2, n - 2)
        windows = np.stack([x[j - 2 + i] for i in range(5)])
        wE[:, 2:n - 2] = (x[j + 2] - x[j - 2]) * _divided_difference_weights(windows)
        wE[:-1, -2] = -_divided_difference_weights(x[-4:])
        wE[:-2, -1] = _divided_difference_weights(x[-3:])
        wE *= 6
        self.t, self.X, self.wE, self._bspline = t, X, wE, BSpline

    def fit(self, lam: float):
        """The smoothing spline of penalty ``lam`` (a ``scipy.interpolate.BSpline``)."""
        from scipy.linalg import solve_banded

        t = self.t
        c = solve_banded((2, 2), self.X + lam * self.wE, self.y)
        c = c.reshape((c.shape[0], *self.y_shape1))
        c0, c1 = c[0:1, ...], c[1:2, ...]
        cm0, cm1 = c[-1:-2:-1, ...], c[-2:-3:-1, ...]
        c_ = np.r_[c0 * (t[5] + t[4] - 2 * t[3]) + c1,
                   c0 * (t[5] - t[3]) + c1,
                   c[1: -1, ...],
                   cm0 * (t[-4] - t[-6]) + cm1,
                   cm0 * (2 * t[-4] - t[-5] - t[-6]) + cm1]
        return self._bspline.construct_fast(t, c_, 3, axis=0)


def _curve(u: np.ndarray, x: np.ndarray, y: np.ndarray, smoothing_m: float):
    """A C2 parametric curve through (or near) the points; ``ev(t, der)`` -> (2, len(t))."""
    if smoothing_m > 0.0:
        # A penalised cubic smoothing spline (knots at every waypoint, so the
        # smoothing is uniform along the path, unlike FITPACK's adaptive knots)
        # whose penalty is set so the RMS distance of the waypoints from the
        # curve is smoothing_m: the RTK noise plus a human's weave. An
        # interpolating spline through ~0.24 m-spaced noisy knots would put
        # ~0.3 1/m of curvature noise on a straight row.
        pts = np.column_stack([x, y])
        target = len(u) * smoothing_m ** 2
        family = _SmoothingSplines(u, pts)  # the bisection fits 12 times: what is the same for every lam, once

        def fit(log_lam):
            return family.fit(10.0 ** log_lam)

        def resid(spl):
            return float(np.sum((spl(u) - pts) ** 2))

        lo, hi = -8.0, 6.0
        spl = fit(hi)
        if resid(spl) > target:
            # Residual grows with the penalty: bisect log10(lam) to the target.
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                if resid(fit(mid)) > target:
                    hi = mid
                else:
                    lo = mid
                if hi - lo < 0.02:
                    break
            spl = fit(lo)

        def ev(t, der=0):
            return spl(t, der).T
    else:
        from scipy.interpolate import CubicSpline

        cs = CubicSpline(u, np.column_stack([x, y]), bc_type="natural")

        def ev(t, der=0):
            return cs(t, der).T
    return ev


def _resample_by_arc(ev, u0: float, u1: float, spacing_m: float, approx_len_m: float):
    """Sample the curve ``ev`` on [u0, u1] at constant true arc-length spacing.

    Returns s, x, y, heading, curvature arrays.
    """
    # A dense grid (1/8 of the spacing, and never coarser than 12.5 mm so that
    # each ~0.24 m knot span gets many points even at a coarse spacing) makes
    # the trapezoid arc length and its linear inversion accurate to under a mm.
    step = min(spacing_m, 0.1) / 8.0
    m = int(max(256, math.ceil(approx_len_m / step))) + 1
    t = np.linspace(u0, u1, m)
    d1 = ev(t, 1)
    speed = np.hypot(d1[0], d1[1])
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t))])
    length = float(arc[-1])
    s = np.arange(0.0, length, spacing_m)
    if length - s[-1] < 1e-3 and len(s) > 1:
        s = s[:-1]  # avoid a sub-millimetre last segment
    s = np.append(s, length)
    tk = np.interp(s, arc, t)
    p = ev(tk, 0)
    v = ev(tk, 1)
    a = ev(tk, 2)
    vn = np.hypot(v[0], v[1])
    vn3 = np.maximum(vn, 1e-12) ** 3
    heading = np.arctan2(v[1], v[0])
    curvature = (v[0] * a[1] - v[1] * a[0]) / vn3
    return s, p[0], p[1], heading, curvature


def _chord(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])


def fit_path(easting_m, northing_m, spacing_m: float = 0.1, smoothing_m: float = 0.02,
             min_step_m: float = 0.02, antenna_ahead_m: float = 0.0, antenna_left_m: float = 0.0,
             turn_curvature_1pm: float = 0.12) -> TaughtPath:
    """Fit a taught path through recorded antenna positions.

    Parameters
    ----------
    easting_m, northing_m : antenna positions in UTM metres, in recording order.
    spacing_m : arc-length spacing of the resampled path, metres (0 < spacing <= 5).
    smoothing_m : expected RMS distance of a waypoint from the intended path, metres;
        ``0`` gives the plain interpolating natural cubic spline.
    min_step_m : consecutive points closer than this are repeats or standstill and dropped.
    antenna_ahead_m, antenna_left_m : horizontal lever arm of the GNSS antenna from
        the reference point (front axle centre), in the body frame (ahead, left).
    turn_curvature_1pm : |curvature| above which a stretch is a turn (see :func:`label_segments`).

    Returns
    -------
    TaughtPath
        of the reference point, not the antenna.

    Raises
    ------
    InputFileError
        fewer than 4 distinct waypoints, or non-finite coordinates.
    TeachRepeatError
        spacing or smoothing out of range.
    """
    _check_spacing(spacing_m)
    if not (smoothing_m >= 0.0 and math.isfinite(smoothing_m)):
        raise ValueRefused(f"smoothing must be >= 0 m, got {smoothing_m}")
    e = np.asarray(easting_m, dtype=float).ravel()
    n = np.asarray(northing_m, dtype=float).ravel()
    if e.shape != n.shape:
        raise ValueError("easting_m and northing_m differ in length")
    if len(e) and not (np.all(np.isfinite(e)) and np.all(np.isfinite(n))):
        raise InputFileError("waypoints hold empty or non-finite coordinates")
    keep = _drop_stationary(e, n, min_step_m) if len(e) else np.zeros(0, dtype=int)
    if len(keep) < MIN_WAYPOINTS:
        raise InputFileError(
            f"only {len(keep)} distinct waypoints; need at least {MIN_WAYPOINTS} — did the rover move?")
    if smoothing_m > 0.0 and len(keep) < MIN_SMOOTHING_WAYPOINTS:
        raise InputFileError(
            f"only {len(keep)} distinct waypoints; smoothing needs at least {MIN_SMOOTHING_WAYPOINTS} "
            "(give smoothing 0 to interpolate them, or teach a longer path)")
    # Work relative to the first point: UTM eastings are ~5e5 m and northings
    # up to 1e7 m, which costs the spline fit several digits of precision.
    e0, n0 = float(e[keep[0]]), float(n[keep[0]])
    x, y = e[keep] - e0, n[keep] - n0
    u = _chord(x, y)
    ev = _curve(u, x, y, smoothing_m)
    s, px, py, heading, curvature = _resample_by_arc(ev, 0.0, float(u[-1]), spacing_m, float(u[-1]))

    if antenna_ahead_m or antenna_left_m:
        # The waypoints are where the ANTENNA was; the path is where the
        # reference point must go: ref = ant - R(heading) @ [ahead, left].
        c, sn = np.cos(heading), np.sin(heading)
        rx = px - (antenna_ahead_m * c - antenna_left_m * sn)
        ry = py - (antenna_ahead_m * sn + antenna_left_m * c)
        # The shifted samples are smooth and dense, so an interpolating refit
        # recovers arc length, heading and curvature of the reference curve.
        u2 = _chord(rx, ry)
        ok = np.concatenate([[True], np.diff(u2) > 1e-9])
        rx, ry, u2 = rx[ok], ry[ok], u2[ok]
        ev2 = _curve(u2, rx, ry, 0.0)
        s, px, py, heading, curvature = _resample_by_arc(ev2, 0.0, float(u2[-1]), spacing_m, float(u2[-1]))

    labels = label_segments(curvature, spacing_m, turn_curvature_1pm=turn_curvature_1pm)
    return TaughtPath(s, px + e0, py + n0, wrap_pi(heading), curvature, labels, spacing_m)


def _check_spacing(spacing_m: float) -> None:
    if not (isinstance(spacing_m, (int, float)) and math.isfinite(spacing_m)
            and 0.0 < spacing_m <= MAX_SPACING_M):
        raise ValueRefused(f"spacing must be > 0 and <= {MAX_SPACING_M:g} m, got {spacing_m}")


# ------------------------------------------------------------------------ labels

def label_runs(labels: Sequence) -> list[tuple]:
    """Run-length encoding of a sequence: ``(value, start, end_exclusive)`` per run of equal values.

    The one place the path's samples are grouped into segments (and the
    turn flags into pieces); ``labels[start:end_exclusive]`` are all ``value``.

    >>> label_runs(["row-1", "row-1", "turn-1", "row-2"])
    [('row-1', 0, 2), ('turn-1', 2, 3), ('row-2', 3, 4)]
    """
    n = len(labels)
    if n == 0:
        return []
    # The run boundaries by numpy (a path of 2.4e5 samples is labelled and split seven times in spline)
    arr = np.asarray(labels)
    edges = (np.flatnonzero(arr[1:] != arr[:-1]) + 1).tolist() if arr.ndim == 1 else \
        [i for i in range(1, n) if labels[i] != labels[i - 1]]
    bounds = [0, *edges, n]
    return [(labels[a], a, b) for a, b in zip(bounds[:-1], bounds[1:])]


def _runs(flags: np.ndarray) -> list[tuple[bool, int, int]]:
    """Run-length pieces ``(is_turn, start, end_exclusive)`` of the turn flags."""
    return [(bool(v), a, b) for v, a, b in label_runs(flags)]


def label_segments(curvature_1pm, spacing_m: float, turn_curvature_1pm: float = 0.12,
                   min_turn_m: float = 1.0, min_row_m: float = 3.0) -> tuple[str, ...]:
    """Label each sample ``row-N`` or ``turn-N``, numbered in path order.

    Parameters
    ----------
    curvature_1pm : signed curvature per sample, 1/m, at constant spacing.
    spacing_m : sample spacing, metres.
    turn_curvature_1pm : a stretch whose smoothed |curvature| rises above this is a turn;
        it stays a turn until it falls below 60 % of it (hysteresis, so curvature
        noise near the threshold does not chop a turn into pieces).
    min_turn_m, min_row_m : pieces shorter than these are merged into their neighbours
        (a short "row" at a bulb turn's inflection is still the turn).

    Returns
    -------
    tuple of str, one label per sample.
    """
    k = np.abs(np.asarray(curvature_1pm, dtype=float))
    n = len(k)
    if n == 0:
        return ()
    # ~1 m running median: it removes spline ripple and a human's weave like
    # an average would, but keeps a turn's edges where they are (an average
    # would spread a curvature step by half a metre each way).
    w = max(1, int(round(1.0 / spacing_m)))
    if w > 1 and n > 1:
        from scipy.ndimage import median_filter

        k = median_filter(k, size=w | 1, mode="nearest")
    enter, leave = turn_curvature_1pm, 0.6 * turn_curvature_1pm
    flags = np.zeros(n, dtype=bool)
    in_turn = False
    for i in range(n):
        if in_turn:
            in_turn = k[i] >= leave
        else:
            in_turn = k[i] > enter
        flags[i] = in_turn
    # Hysteresis finds the turns; their edges then go where |curvature|
    # crosses half the turn's own typical value. The spline blurs a curvature
    # step symmetrically, so the half-height crossing is where the driven turn
    # began and ended, for tight and gentle turns alike (a fixed threshold
    # would start every tight turn early and end it late).
    refined = np.zeros(n, dtype=bool)
    for is_turn, a, b in _runs(flags):
        if not is_turn:
            continue
        level = max(0.5 * float(np.median(k[a:b])), leave)
        while b - 1 > a and k[b - 1] < level:
            b -= 1
        while a + 1 < b and k[a] < level:
            a += 1
        while b < n and not flags[b] and k[b] >= level:
            b += 1
        while a > 0 and not flags[a - 1] and k[a - 1] >= level:
            a -= 1
        refined[a:b] = True
    flags = refined

    # Merge the shortest too-short piece into its neighbours, one at a time, so
    # a short row between two turns joins them rather than splitting them.
    while True:
        runs = _runs(flags)
        if len(runs) <= 1:
            break
        worst, worst_len = None, math.inf
        for r in runs:
            length = (r[2] - r[1]) * spacing_m
            if length < (min_turn_m if r[0] else min_row_m) and length < worst_len:
                worst, worst_len = r, length
        if worst is None:
            break
        flags[worst[1]:worst[2]] = not worst[0]

    labels: list[str] = []
    rows = turns = 0
    for is_turn, a, b in _runs(flags):
        if is_turn:
            turns += 1
            lab = f"turn-{turns}"
        else:
            rows += 1
            lab = f"row-{rows}"
        labels.extend([lab] * (b - a))
    return tuple(labels)


# ------------------------------------------------------------------- drivability

#: Longest straight step between consecutive taught waypoints, m, that is still a
#: path: a fix or two lost at teaching speed (1.8 m/s at 5 Hz is 0.36 m a fix).
#: Beyond it the spline invents the way, and a 12 m outage gap is not a row.
MAX_WAYPOINT_GAP_M = 3.0
#: Path length over which curvature is averaged before it is held against the
#: rover's limit, m: the articulation takes about that long to swing, so a
#: shorter spike of spline ripple is not a demand the rover has to meet.
CURVATURE_WINDOW_M = 1.0
#: How far the averaged curvature may read above the geometric limit 1/r_min:
#: a turn taught at full lock reads a few per cent tight from RTK noise and the
#: smoothing, and must pass; a spline that shrank the turn is far beyond it.
RADIUS_TOLERANCE = 0.05
#: Chord baseline either side of a waypoint for the reversal test, m. Over 2 x
#: 0.5 m of arc the tightest articulated turn (r ~ 2.2 m) turns ~26 degrees and
#: RTK noise tilts a 0.5 m chord by ~3 degrees; a reversal turns ~180 degrees.
REVERSAL_BASE_M = 0.5


@dataclass(frozen=True)
class Undrivable:
    """One reason a fitted path cannot be driven.

    Attributes
    ----------
    kind : ``"radius"`` (tighter than the rover turns), ``"gap"`` (waypoints far apart),
        ``"reversal"`` (the taught rover backed up); for a path read from a file,
        ``"heading"``, ``"curvature"``, ``"arc"`` (a column that disagrees with the coordinates,
        :func:`column_problems`).
    s_m : arc length on the path where it is, m.
    segment : the path's label there (``row-2``, ``turn-1``...).
    text : what is wrong, where, and what to do, one clause (no flag names).
    """

    kind: str
    s_m: float
    segment: str
    text: str


def _segment_at(path: TaughtPath, s_m: float) -> str:
    i = int(min(max(np.searchsorted(path.s_m, s_m), 0), len(path) - 1))
    return path.segment[i]


def radius_problems(path: TaughtPath, min_turn_radius_m: float | None) -> list[Undrivable]:
    """Where the path's curvature, averaged over :data:`CURVATURE_WINDOW_M`, is tighter than the rover turns.

    The radius part of :func:`drivability_problems` (``spline``), on its own so that a path read
    back from a file for driving is held against the same rule (``None`` or 0: no check).
    """
    out: list[Undrivable] = []
    if min_turn_radius_m is None or not min_turn_radius_m > 0.0:
        return out
    k = np.abs(_windowed_curvature(path))
    limit = (1.0 + RADIUS_TOLERANCE) / min_turn_radius_m
    for tight, a, b in label_runs(k > limit):
        if not tight:
            continue
        i = a + int(np.argmax(k[a:b]))
        out.append(Undrivable(
            "radius", float(path.s_m[i]), path.segment[i],
            f"radius {1.0 / k[i]:.2f} m at s = {path.s_m[i]:.1f} m ({path.segment[i]}) is tighter than the "
            f"rover's minimum {min_turn_radius_m:.2f} m; smooth less or teach the turn wider"))
    return out


def drivability_problems(path: TaughtPath, waypoints_e, waypoints_n, min_turn_radius_m: float | None = None,
                         max_gap_m: float = MAX_WAYPOINT_GAP_M, min_step_m: float = 0.02) -> list[Undrivable]:
    """Where a fitted path asks what the rover cannot do, in path order.

    Parameters
    ----------
    path : the fitted path.
    waypoints_e, waypoints_n : the waypoints it was fitted through, UTM metres, in recording order.
    min_turn_radius_m : the rover's tightest front-axle radius (at full articulation), m;
        None skips the radius check.
    max_gap_m : longest step between kept waypoints accepted, m.
    min_step_m : the fit's ``min_step_m`` (repeats dropped the same way).

    Returns
    -------
    list of :class:`Undrivable`, empty for a drivable path. A waypoint's arc length is its
    chord length scaled to the path's (they differ by the smoothing, centimetres).
    """
    out = radius_problems(path, min_turn_radius_m)
    e = np.asarray(waypoints_e, dtype=float).ravel()
    n = np.asarray(waypoints_n, dtype=float).ravel()
    keep = _drop_stationary(e, n, min_step_m) if len(e) else np.zeros(0, dtype=int)
    if len(keep) >= 2:
        x, y = e[keep], n[keep]
        u = _chord(x, y)
        scale = path.length_m / u[-1] if u[-1] > 0 else 1.0
        step = np.diff(u)
        for i in np.flatnonzero(step > max_gap_m):
            s = float(u[i] * scale)
            seg = _segment_at(path, s)
            out.append(Undrivable(
                "gap", s, seg, f"{step[i]:.1f} m between waypoints at s = {s:.1f} m ({seg}): the teach lost its "
                               "fix there; teach that stretch again"))
        for i in _reversal_indices(u, x, y):
            s = float(u[i] * scale)
            seg = _segment_at(path, s)
            out.append(Undrivable(
                "reversal", s, seg, f"the waypoints reverse at s = {s:.1f} m ({seg}): the rover backed up while "
                                    "it was taught; cut the reversal out of the waypoint file or teach again"))
    out.sort(key=lambda p: p.s_m)
    return out


def _reversal_indices(u: np.ndarray, x: np.ndarray, y: np.ndarray) -> list[int]:
    """Where the points (x, y) at arc lengths u turn back: the chords :data:`REVERSAL_BASE_M` before
    and after a point point more than 90 degrees apart. One index per run, the sharpest."""
    m = len(u)
    j = np.searchsorted(u, u - REVERSAL_BASE_M, side="right") - 1
    kk = np.searchsorted(u, u + REVERSAL_BASE_M, side="left")
    idx = np.arange(m)
    ok = (j >= 0) & (kk < m)
    cos = np.ones(m)
    if np.any(ok):
        i, jj, k2 = idx[ok], j[ok], kk[ok]
        ax, ay = x[i] - x[jj], y[i] - y[jj]
        bx, by = x[k2] - x[i], y[k2] - y[i]
        cos[ok] = (ax * bx + ay * by) / np.maximum(np.hypot(ax, ay) * np.hypot(bx, by), 1e-12)
    return [a + int(np.argmin(cos[a:b])) for back, a, b in label_runs(cos < 0.0) if back]


def path_reversal_problems(path: TaughtPath) -> list[Undrivable]:
    """Where a path read from a file turns back on itself: the reversal test of
    :func:`drivability_problems` on the path's own samples (``repeat`` has no waypoints).

    Over 2 x :data:`REVERSAL_BASE_M` of arc a turn of radius r turns 1/r rad, so only a radius
    under 4 x 0.5 / pi = 0.64 m reads as a reversal: no rover's turn does (this one's is 2.2 m).
    On a path sampled coarser than the baseline the chords are whole sample steps and a drivable
    turn can read as one, so such a path is not tested here (spline's header still names the
    reversals it found in the waypoints, and the radius check sees the cusp).
    """
    if path.spacing_m > REVERSAL_BASE_M:
        return []
    out = []
    for i in _reversal_indices(path.s_m, path.easting_m, path.northing_m):
        s, seg = float(path.s_m[i]), path.segment[i]
        out.append(Undrivable("reversal", s, seg, f"the path turns back on itself at s = {s:.1f} m ({seg})"))
    return out


def longest_waypoint_gap(path: TaughtPath, waypoints_e, waypoints_n, min_step_m: float = 0.02) -> tuple[float, float, str]:
    """The longest straight step between kept waypoints (m), its arc length on ``path`` (m) and segment.

    What ``spline`` writes into the path's header (``longest_waypoint_gap_m``): where the spline
    invented the way, which ``repeat`` holds against ``[safety] max_path_gap_m`` (the path alone
    cannot show it: across a gap the spline is as smooth as anywhere). (0, 0, first label) for
    fewer than two kept waypoints.
    """
    e = np.asarray(waypoints_e, dtype=float).ravel()
    n = np.asarray(waypoints_n, dtype=float).ravel()
    keep = _drop_stationary(e, n, min_step_m) if len(e) else np.zeros(0, dtype=int)
    if len(keep) < 2:
        return 0.0, 0.0, path.segment[0]
    u = _chord(e[keep], n[keep])
    step = np.diff(u)
    i = int(np.argmax(step))
    s = float(u[i] * (path.length_m / u[-1] if u[-1] > 0 else 1.0))
    return float(step[i]), s, _segment_at(path, s)


# ------------------------------------------------------------------- consistency

# A path file's heading, curvature and arc-length columns must agree with its own coordinates.
# Between two samples i, i+1 (arc-length step ds, heading change dh = wrap(h1 - h0)) the path is
# taken as an arc whose curvature changes linearly from k0 to k1. Then, to first order in the
# change of curvature:
#   * the chord points along  h0 + dh/2 - (k1 - k0) ds / 12            (heading check)
#   * the heading turns       dh = ds (k0 + k1) / 2                    (curvature check)
#   * the chord is            ds sinc(dh/2) long                        (arc-length check)
# What is left over is the truncation error of that model (the curvature's second derivative
# within a step, ripple finer than the spacing) and the 9 decimals the file is written with;
# it grows as the step squared, so each tolerance is a floor plus a ds-squared (ds-cubed for a
# length) term, ds in metres.
#
# Measured on spline's own output (``record --sim`` of the paper's field, seeds 1-5, and the
# first 12 routes of the benchmark family, ``route_family(2024)``, taught with seed 7; spline at
# --spacing 0.02-5 m and --smoothing 0.005-0.5 m; the largest disagreement over every path
# spline writes without --force):
#
#   spacing        heading (rad)   curvature (1/m)   arc length (m per step)
#   0.1 (default)  8.8e-6          1.4e-3            1.1e-8
#   0.25           5.8e-5          1.9e-3            9.4e-8
#   0.5            1.9e-4          2.3e-3            1.9e-6
#   1.0            1.1e-2 *        1.5e-1 *          1.1e-3 *
#   2.0            3.5e-3          3.3e-2            1.7e-3
#   5.0            2.5e-2          9.1e-2            4.8e-2
#   (* --smoothing 0.005: ripple at the 0.24 m knots that a 1 m spacing does not resolve; 7e-4,
#      5e-3, 6e-5 at the default smoothing)
#
# The tolerances below are at the default spacing 2300x (heading), 25x (curvature) and 1e5x
# (length) the measurement, and at every spacing at least 2.8x, 3.5x and 10x; they still
# refuse, at the default spacing, a heading off by 0.05 rad on one row, a curvature off by
# 0.04 1/m over more than a row and an arc-length step off by more than 2 mm (2 %). Paths written with --force from
# (nearly) unsmoothed waypoints (--smoothing 0, or 0.005 at 0.1 m) are not resolved by their
# own samples at all (curvature to 1000 1/m, the curve looping between samples) and fail here.

#: Heading tolerance, rad: floor, and per square metre of step.
HEADING_TOL_RAD = 0.02
HEADING_TOL_PER_M2 = 0.01
#: Curvature tolerance, 1/m: floor, and per square metre of step.
CURVATURE_TOL_1PM = 0.03
CURVATURE_TOL_PER_M2 = 0.5
#: Arc-length tolerance per step, m: floor, and per cubic metre of step (1/m^2, times ds cubed).
ARC_TOL_M = 0.002
ARC_TOL_PER_M3 = 0.01


def column_disagreements(path: TaughtPath) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """How far each step's heading, curvature and arc length disagree with the coordinates.

    Returns
    -------
    heading_rad, curvature_1pm, arc_m : one value per step i -> i+1 (``len(path) - 1``), signed:
        the chord's direction minus the one the headings and curvatures predict (rad); the
        curvature columns' mean minus the heading change over the step per metre (1/m); the arc
        length the chord and the heading change imply minus the ``s_m`` step (m).
    """
    s, e, n = path.s_m, path.easting_m, path.northing_m
    h, k = path.heading_rad, path.curvature_1pm
    ds = np.diff(s)
    dh = wrap_pi(np.diff(h))
    dk = np.diff(k)
    de, dn = np.diff(e), np.diff(n)
    heading = wrap_pi(np.arctan2(dn, de) - (h[:-1] + 0.5 * dh - dk * ds / 12.0))
    curvature = 0.5 * (k[:-1] + k[1:]) - dh / ds
    arc = np.hypot(de, dn) / np.sinc(dh / (2.0 * np.pi)) - ds  # np.sinc(x) = sin(pi x)/(pi x)
    return heading, curvature, arc


def column_problems(path: TaughtPath) -> list[Undrivable]:
    """Where a path's columns disagree with its own geometry: the first place of each kind.

    Kinds ``heading``, ``curvature``, ``arc`` (checked in that order, so that a heading edited
    by hand is named as such and not as the curvature it implies). The place is the sample that
    ends the first step out of tolerance (a hand edit starting at a row is named at that row),
    with the largest disagreement over the run of steps out of tolerance from there and its length.
    Tolerances: :data:`HEADING_TOL_RAD` and the others, measured in the comment above them.
    """
    ds = np.diff(path.s_m)
    dh_err, dk_err, ds_err = column_disagreements(path)
    out: list[Undrivable] = []
    checks = (
        ("heading", dh_err, HEADING_TOL_RAD + HEADING_TOL_PER_M2 * ds ** 2),
        ("curvature", dk_err, CURVATURE_TOL_1PM + CURVATURE_TOL_PER_M2 * ds ** 2),
        ("arc", ds_err, ARC_TOL_M + ARC_TOL_PER_M3 * ds ** 3),
    )
    for kind, err, tol in checks:
        runs = [(a, b) for bad, a, b in label_runs(~(np.abs(err) <= tol)) if bad]  # NaN is out of tolerance too
        if not runs:
            continue
        a, b = runs[0]  # steps a..b-1, samples a..b
        i = a + int(np.argmax(np.abs(err[a:b]) - tol[a:b]))  # the step furthest out of tolerance
        s, seg = float(path.s_m[a + 1]), path.segment[a + 1]
        over = f"over {path.s_m[b] - path.s_m[a + 1]:.1f} m" if b - a > 1 else "on one step"
        more = f", and {len(runs) - 1} more place{'s' if len(runs) > 2 else ''}" if len(runs) > 1 else ""
        if kind == "heading":
            what = (f"heading_rad from s = {s:.1f} m ({seg}) is up to {abs(err[i]):.2f} rad off the direction of the "
                    f"path's own coordinates, {over} (tolerance {tol[i]:.2f} rad{more})")
        elif kind == "curvature":
            what = (f"curvature_1pm from s = {s:.1f} m ({seg}) is up to {abs(err[i]):.3f} 1/m off the turn of the "
                    f"path's own heading, {over} (tolerance {tol[i]:.3f} 1/m{more})")
        else:
            what = (f"s_m from s = {s:.1f} m ({seg}) is up to {abs(err[i]):.3f} m a step off the distance between the "
                    f"path's own points, {over} (tolerance {tol[i]:.3f} m{more})")
        out.append(Undrivable(kind, s, seg, what))
    return out


# -------------------------------------------------------------------- projection

@dataclass(frozen=True)
class Projection:
    """A point projected onto the path.

    Attributes
    ----------
    index : nearest path sample.
    s_m : arc length of the foot point, continuous; below 0 or beyond the length
        when the point lies before the start or past the end (extended end tangents).
    cross_track_m : signed distance, positive when the point is LEFT of the path direction.
    heading_rad, curvature_1pm : path heading and curvature at the foot point.
    segment : label of the nearest sample.
    """

    index: int
    s_m: float
    cross_track_m: float
    heading_rad: float
    curvature_1pm: float
    segment: str


def _foot(path: TaughtPath, idx: np.ndarray, e: np.ndarray, n: np.ndarray):
    """Project points onto the polyline segments either side of their nearest samples.

    Returns s, cross-track, heading, curvature arrays.
    """
    last = len(path.s_m) - 1
    pe, pn = path.easting_m, path.northing_m
    best = None
    for a in (idx - 1, idx):
        a = np.clip(a, 0, last - 1)
        b = a + 1
        de, dn = pe[b] - pe[a], pn[b] - pn[a]
        seg2 = np.maximum(de * de + dn * dn, 1e-18)
        qe, qn = e - pe[a], n - pn[a]
        t = (qe * de + qn * dn) / seg2
        # Clamp inside the path; past the first/last sample, follow the end
        # tangent so cross-track stays the perpendicular distance to it.
        lo = np.where(a == 0, -np.inf, 0.0)
        hi = np.where(b == last, np.inf, 1.0)
        tc = np.clip(t, lo, hi)
        fe, fn = pe[a] + tc * de, pn[a] + tc * dn
        dist2 = (e - fe) ** 2 + (n - fn) ** 2
        seglen = np.sqrt(seg2)
        cross = (de * qn - dn * qe) / seglen
        # At a vertex outside a corner the clamped foot is the vertex: the
        # distance is to the vertex but the side is the segment's.
        dist = np.sqrt(dist2)
        signed = np.where(cross >= 0.0, dist, -dist)
        s = path.s_m[a] + tc * (path.s_m[b] - path.s_m[a])
        ti = np.clip(tc, 0.0, 1.0)
        ha, hb = path.heading_rad[a], path.heading_rad[b]
        head = wrap_pi(ha + ti * wrap_pi(hb - ha))
        ka, kb = path.curvature_1pm[a], path.curvature_1pm[b]
        curv = ka + ti * (kb - ka)
        cand = (dist2, s, signed, head, curv)
        if best is None:
            best = cand
        else:
            better = cand[0] < best[0]
            best = tuple(np.where(better, c, b_) for c, b_ in zip(cand, best))
    _, s, signed, head, curv = best
    return s, signed, head, curv


def _foot_point(path: TaughtPath, i: int, e: float, n: float) -> tuple[float, float, float, float]:
    """:func:`_foot` for one point on plain floats (the loop projects one estimate a tick): the same
    operations in the same order, so the same doubles, without one-element array arithmetic.

    Returns s, cross-track, heading, curvature.
    """
    last = len(path.s_m) - 1
    pe, pn, ps, ph, pk = path.easting_m, path.northing_m, path.s_m, path.heading_rad, path.curvature_1pm
    best = None
    # Each min(max(v, lo), hi) of two is written as the comparisons min and max make (the same value, a
    # NaN's and -0.0's included), without the builtin calls: eight a projection, every tick.
    for a in (i - 1, i):
        a = 0 if a < 0 else a
        a = last - 1 if a > last - 1 else a
        b = a + 1
        ea, na = pe.item(a), pn.item(a)
        de, dn = pe.item(b) - ea, pn.item(b) - na
        seg2 = de * de + dn * dn
        seg2 = 1e-18 if 1e-18 > seg2 else seg2
        qe, qn = e - ea, n - na
        t = (qe * de + qn * dn) / seg2
        # Clamp inside the path; past the first/last sample, follow the end tangent (as _foot).
        lo, hi = -math.inf if a == 0 else 0.0, math.inf if b == last else 1.0
        tc = lo if lo > t else t
        tc = hi if hi < tc else tc
        fe, fn = ea + tc * de, na + tc * dn
        dist2 = (e - fe) * (e - fe) + (n - fn) * (n - fn)
        cross = (de * qn - dn * qe) / math.sqrt(seg2)
        dist = math.sqrt(dist2)
        sa = ps.item(a)
        ti = 0.0 if 0.0 > tc else tc
        ti = 1.0 if 1.0 < ti else ti
        ha, ka = ph.item(a), pk.item(a)
        # wrap_pi(ha + ti * wrap_pi(ph[b] - ha)), its float branch written out (two calls a candidate, 20 000 a pass).
        dh = (ph.item(b) - ha + PI) % TWO_PI - PI
        cand = (dist2, sa + tc * (ps.item(b) - sa), dist if cross >= 0.0 else -dist,
                (ha + ti * dh + PI) % TWO_PI - PI, ka + ti * (pk.item(b) - ka))
        if best is None or cand[0] < best[0]:
            best = cand
    return best[1], best[2], best[3], best[4]


def _window(path: TaughtPath, hint_index: int, window_m: float) -> tuple[int, int]:
    s = path.s_m
    s0 = s[hint_index]
    # The array's own method: np.searchsorted's result, without its Python-level dispatch (each control tick).
    lo = int(s.searchsorted(s0 - window_m, side="left"))
    hi = int(s.searchsorted(s0 + window_m, side="right"))
    return lo, max(hi, lo + 1)


def project(path: TaughtPath, easting_m: float, northing_m: float, hint_index: int | None = None,
            window_m: float = 5.0) -> Projection:
    """Project a point onto the path.

    Parameters
    ----------
    path : the taught path.
    easting_m, northing_m : the point, UTM metres.
    hint_index : the previous projection's index; when given, only samples within
        ``window_m`` of arc length of it are searched, so on a U-turn the search
        never jumps to the return row a few metres away. ``None``: global search.
    window_m : half-width of the local search, metres of arc length.

    Returns
    -------
    Projection
    """
    if hint_index is None:
        lo, hi = 0, len(path.s_m)
    else:
        hint = int(min(max(hint_index, 0), len(path.s_m) - 1))
        lo, hi = _window(path, hint, window_m)
    d2 = (path.easting_m[lo:hi] - easting_m) ** 2 + (path.northing_m[lo:hi] - northing_m) ** 2
    i = lo + int(d2.argmin())
    s, ct, h, k = _foot_point(path, i, float(easting_m), float(northing_m))
    return Projection(i, s, ct, h, k, path.segment[i])


def project_many(path: TaughtPath, easting_m, northing_m, window_m: float = 5.0):
    """Project a sequence of points (a run's trace) carrying the hint along.

    The first finite point is projected globally, each next one locally around
    the previous one's index, exactly as :func:`project` with ``hint_index``.
    Non-finite points (and any beyond 1e8 m) give NaN s and cross-track, label ``""``, and do not move
    the hint.

    Returns
    -------
    s_m : ndarray
    cross_track_m : ndarray, signed, positive left.
    segment : list of str
    """
    from scipy.spatial import cKDTree

    e = np.asarray(easting_m, dtype=float).ravel()
    n = np.asarray(northing_m, dtype=float).ravel()
    m = len(e)
    s_out = np.full(m, np.nan)
    ct_out = np.full(m, np.nan)
    labels = [""] * m
    # No position at all beyond 1e8 m (UTM stays within 1e7): a damaged cell of 1e300 is finite,
    # but the tree finds no neighbour for it and an index past the path's end crashed report.
    with np.errstate(invalid="ignore"):
        ok = np.flatnonzero((np.abs(e) < 1e8) & (np.abs(n) < 1e8))
    if len(ok) == 0:
        return s_out, ct_out, labels
    # The global nearest sample is also the windowed nearest whenever it lies
    # inside the window, which is nearly always; only the rest (a point closer
    # to another row than to its own) needs the windowed search. That keeps
    # the sequential pass to an integer compare per point.
    tree = cKDTree(np.column_stack([path.easting_m, path.northing_m]))
    _, nearest = tree.query(np.column_stack([e[ok], n[ok]]))
    nearest = np.asarray(nearest, dtype=int)
    s_path = path.s_m
    idx = np.empty(len(ok), dtype=int)
    hint = int(nearest[0])
    idx[0] = hint
    for j in range(1, len(ok)):
        g = int(nearest[j])
        if abs(s_path[g] - s_path[hint]) <= window_m:
            hint = g
        else:
            lo, hi = _window(path, hint, window_m)
            pj = ok[j]
            d2 = (path.easting_m[lo:hi] - e[pj]) ** 2 + (path.northing_m[lo:hi] - n[pj]) ** 2
            hint = lo + int(np.argmin(d2))
        idx[j] = hint
    s, ct, _, _ = _foot(path, idx, e[ok], n[ok])
    s_out[ok] = s
    ct_out[ok] = ct
    seg = path.segment
    for j, pj in enumerate(ok):
        labels[pj] = seg[idx[j]]
    return s_out, ct_out, labels


def point_at(path: TaughtPath, s_m: float) -> tuple[float, float, float]:
    """Position and heading at arc length ``s_m`` (clamped to [0, length]), by linear interpolation.

    Returns
    -------
    (easting_m, northing_m, heading_rad)
    """
    s = min(max(float(s_m), 0.0), path.length_m)
    i = int(np.searchsorted(path.s_m, s, side="right")) - 1
    i = min(max(i, 0), len(path.s_m) - 2)
    s0, s1 = path.s_m[i], path.s_m[i + 1]
    t = (s - s0) / (s1 - s0) if s1 > s0 else 0.0
    e = path.easting_m[i] + t * (path.easting_m[i + 1] - path.easting_m[i])
    n = path.northing_m[i] + t * (path.northing_m[i + 1] - path.northing_m[i])
    h0 = path.heading_rad[i]
    h = wrap_pi(h0 + t * wrap_pi(path.heading_rad[i + 1] - h0))
    return float(e), float(n), float(h)


# -------------------------------------------------------------------- transforms

def reverse_path(path: TaughtPath) -> TaughtPath:
    """The same path driven from its end to its start (``repeat --reverse``), forward gear.

    Arc length runs the other way (``s' = L - s``, reordered so it increases from 0), every heading
    turns by pi, every curvature changes sign (a left turn driven backwards along the ground is a
    right turn), and each sample keeps its label (``row-3`` is still ``row-3``), so the segments
    come in the opposite order. The spacing and the warnings are kept. Pure; its own inverse.
    """
    length = path.length_m
    return TaughtPath(length - path.s_m[::-1], path.easting_m[::-1], path.northing_m[::-1],
                      wrap_pi(path.heading_rad[::-1] + math.pi), -path.curvature_1pm[::-1],
                      path.segment[::-1], path.spacing_m, path.warnings)


def _windowed_curvature(path: TaughtPath) -> np.ndarray:
    """The path's curvature averaged over :data:`CURVATURE_WINDOW_M`, as :func:`radius_problems` holds it."""
    w = max(1, int(round(CURVATURE_WINDOW_M / path.spacing_m)))
    return moving_average_nearest(np.asarray(path.curvature_1pm, dtype=float), w)


def moving_average_nearest(x: np.ndarray, size: int) -> np.ndarray:
    """The mean of each ``size`` samples around each sample, the ends repeated: ``scipy.ndimage.uniform_filter1d(x,
    size, mode="nearest")`` to the last bit.

    In numpy because a pass reads its path before its first tick and scipy.ndimage took 0.3-0.5 s to
    import for this one call. The same arithmetic as scipy's C loop (ni_filters.c): the window of sample
    i is ``x[i - size // 2 : i - size // 2 + size]``; a running sum, begun as the plain left-to-right
    sum of the first window and moved on by (incoming - outgoing), divided by ``size`` at each output.
    ``np.cumsum`` adds left to right as that loop does (``np.sum`` would add pairwise, other bits);
    tests/unit/test_path.py compares the two on random arrays.
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n == 0:
        return x.copy()
    left = size // 2
    padded = np.concatenate([np.full(left, x[0]), x, np.full(size - left - 1, x[-1])])
    first = np.cumsum(padded[:size])[-1]
    running = np.cumsum(np.concatenate([[first], padded[size:size + n - 1] - padded[:n - 1]]))
    return running / size


def offset_curvature(curvature_1pm, left_offset_m: float) -> np.ndarray:
    """Curvature of a curve moved ``left_offset_m`` to its left (negative: right): ``k / (1 - k d)``.

    Valid where ``1 - k d > 0``; where it is not, the offset passes the centre of the turn and the moved
    curve folds back on itself (returned as +-inf or of the wrong sign; :func:`offset_problems` refuses it).
    """
    k = np.asarray(curvature_1pm, dtype=float)
    with np.errstate(divide="ignore"):
        return k / (1.0 - k * left_offset_m)


def _side(offset_right_m: float) -> str:
    return f"{abs(offset_right_m):.2f} m {'right' if offset_right_m >= 0.0 else 'left'}"


def offset_problems(path: TaughtPath, offset_right_m: float, min_turn_radius_m: float | None) -> list[Undrivable]:
    """Where moving the path ``offset_right_m`` to the right (negative: left) asks what the rover cannot do.

    On the curvature averaged over :data:`CURVATURE_WINDOW_M` (the rule of :func:`radius_problems`):
    where ``1 - k d <= 0`` (``d = -offset_right_m``, the left offset) the offset is beyond the turn's
    centre; where the new radius ``(1 - k d) / |k|`` is under the rover's minimum (with
    :data:`RADIUS_TOLERANCE`) the turn is too tight. No bulb turn is made. One problem per run, the
    tightest place; kind ``offset``.
    """
    d = -float(offset_right_m)
    k = _windowed_curvature(path)
    den = 1.0 - k * d
    kn = np.abs(offset_curvature(k, d))
    limit = math.inf if min_turn_radius_m is None or not min_turn_radius_m > 0.0 else (
        (1.0 + RADIUS_TOLERANCE) / min_turn_radius_m)
    bad = (den <= 0.0) | (kn > limit)
    out: list[Undrivable] = []
    for tight, a, b in label_runs(bad):
        if not tight:
            continue
        folds = den[a:b] <= 0.0
        i = a + (int(np.argmin(den[a:b])) if folds.any() else int(np.argmax(kn[a:b])))
        s, seg, r0 = float(path.s_m[i]), path.segment[i], 1.0 / max(abs(float(k[i])), 1e-12)
        if den[i] <= 0.0:
            what = (f"offset {_side(offset_right_m)} passes the centre of the turn at s = {s:.1f} m ({seg}), whose "
                    f"radius is {r0:.2f} m: the moved path would fold back on itself")
        else:
            what = (f"offset {_side(offset_right_m)} makes the radius at s = {s:.1f} m ({seg}) {den[i] * r0:.2f} m "
                    f"(taught {r0:.2f} m), tighter than the rover's minimum {min_turn_radius_m:.2f} m")
        out.append(Undrivable("offset", s, seg, what + "; no bulb turn is made: offset less or teach the turn wider"))
    return out


#: Smallest heading change of a turn segment, degrees, that makes it a U-turn between two rows
#: (which ``spline --offset-m`` may widen into a bulb turn); a turn of less (a corner, a bend) is not.
U_TURN_MIN_DEG = 135.0
#: A bulb turn's tightest radius over the rover's minimum: the tracker needs room to correct in it,
#: as a driver does not turn a bulb at full lock.
BULB_RADIUS_MARGIN = 0.10
#: Farthest a bulb turn may go past the row end beyond where the taught turn went (along the row), m:
#: the headland a field leaves for turning is 8-12 m for a tractor and its tool, and the taught turn
#: already used some; a bulb wanting more is refused.
MAX_BULB_EXTRA_M = 5.0
#: A bulb starts and ends where the moved path is nearly straight (curvature under this, 1/m), at most
#: :data:`BULB_LEAD_MAX_M` into the rows from the turn's labelled ends: a taught turn's labels start
#: where its curvature passes 0.12 1/m, part way into the driver's swing, and a bulb joined there
#: would have to undo that swing.
BULB_ROW_CURVATURE_1PM = 0.03
BULB_LEAD_MAX_M = 3.0


def u_turns(path: TaughtPath) -> dict[str, tuple[int, int]]:
    """The turn segments that turn at least :data:`U_TURN_MIN_DEG` (the heading change between their
    first and last samples, unwrapped along the turn): ``{label: (first_index, last_index)}``."""
    out = {}
    for label, a, b in path.segment_spans():
        if label.startswith("turn") and b > a:
            dh = float(np.sum(wrap_pi(np.diff(path.heading_rad[a:b + 1]))))
            if abs(math.degrees(dh)) >= U_TURN_MIN_DEG:
                out[label] = (a, b)
    return out


@dataclass(frozen=True)
class BulbNote:
    """A U-turn ``spline --offset-m`` widened: its label, the bulb's radius, and how far past the row end
    it and the taught turn go (m, along the first row's direction from the turn's labelled start)."""

    segment: str
    radius_m: float
    reach_m: float
    taught_reach_m: float
    swings_away: bool = True

    def text(self) -> str:
        shape = "a bulb turn" if self.swings_away else "a wider turn (no swing away)"
        return (f"{self.segment} widened into {shape} of radius {self.radius_m:.2f} m, goes {self.reach_m:.1f} m "
                f"past the row end (the taught turn {self.taught_reach_m:.1f} m)")


def _reach_m(e, n, heading_rad: float) -> float:
    """How far the points go past the first one along ``heading_rad``, m."""
    return float(np.max((e - e[0]) * math.cos(heading_rad) + (n - n[0]) * math.sin(heading_rad)))


def offset_path(path: TaughtPath, offset_right_m: float) -> TaughtPath:
    """The path moved ``offset_right_m`` to the right (negative: left), no turn widened
    (:func:`offset_path_with_bulbs` with no bulbs)."""
    return offset_path_with_bulbs(path, offset_right_m)[0]


def offset_path_with_bulbs(path: TaughtPath, offset_right_m: float, bulbs: Sequence[str] = (),
                           bulb_radius_m: float = 0.0,
                           bulb_rate_1pm2: float = math.inf) -> tuple[TaughtPath, list[BulbNote]]:
    """The path moved ``offset_right_m`` to the right of its direction of travel (negative: left).

    Each sample moves along its normal; the moved samples are refitted with an interpolating
    spline and resampled at the path's spacing, so that ``s`` is the new curve's arc length and
    heading and curvature are its own (on a turn, ``k' = k / (1 - k d)``, ``d`` the left offset).
    Each new sample keeps the label of the sample it came from. Pure; check
    :func:`offset_problems` first (a fold-back is not refused here).

    Parameters
    ----------
    bulbs : labels of U-turns (:func:`u_turns`) to widen: the moved turn between its entry and its
        exit is replaced by a bulb turn (:func:`teachrepeat.bulb.bulb_turn`) of curvature up to
        ``1 / bulb_radius_m`` and curvature rate up to ``bulb_rate_1pm2``, labelled as the turn. It
        starts and ends where the moved path is nearly straight (:data:`BULB_ROW_CURVATURE_1PM`,
        at most :data:`BULB_LEAD_MAX_M` into the rows).

    Returns
    -------
    (TaughtPath, list of :class:`BulbNote`, one per bulb, in path order)

    Raises
    ------
    ValueRefused
        if a bulb cannot be solved between the turn's ends, or goes more than :data:`MAX_BULB_EXTRA_M`
        farther past the row end than the taught turn (naming the turn).
    """
    from teachrepeat.bulb import Pose, bulb_turn

    d = -float(offset_right_m)
    e0, n0 = float(path.easting_m[0]), float(path.northing_m[0])
    h = path.heading_rad
    x = path.easting_m - e0 - d * np.sin(h)
    y = path.northing_m - n0 + d * np.cos(h)
    src = np.arange(len(x))
    spans = u_turns(path)
    k_moved = offset_curvature(path.curvature_1pm, d)
    notes: list[BulbNote] = []
    # Last turn first, so that the indices of the earlier ones still hold as the arrays change length.
    for label in sorted(bulbs, key=lambda lab: -spans[lab][0]):
        a, b = spans[label]
        lead = int(round(BULB_LEAD_MAX_M / path.spacing_m))
        a0, b0 = a, b
        while a > max(a0 - lead, 1) and abs(k_moved[a]) > BULB_ROW_CURVATURE_1PM:
            a -= 1
        while b < min(b0 + lead, len(x) - 2) and abs(k_moved[b]) > BULB_ROW_CURVATURE_1PM:
            b += 1
        entry = Pose(float(x[a]), float(y[a]), float(h[a]), float(k_moved[a]))
        exit_ = Pose(float(x[b]), float(y[b]), float(h[b]), float(k_moved[b]))
        bulb = bulb_turn(entry, exit_, bulb_radius_m, bulb_rate_1pm2, path.spacing_m)
        if bulb is None:
            raise ValueRefused(f"no bulb turn of radius {bulb_radius_m:.2f} m joins the ends of {label} moved "
                               f"{_side(offset_right_m)} (s = {path.s_m[a]:.1f}-{path.s_m[b]:.1f} m)")
        # Both reaches from the turn's labelled start, along the first row (the row end's line).
        ca, sa = math.cos(h[a0]), math.sin(h[a0])
        taught_reach = float(np.max((path.easting_m[a0:b0 + 1] - path.easting_m[a0]) * ca
                                    + (path.northing_m[a0:b0 + 1] - path.northing_m[a0]) * sa))
        reach = float(np.max((bulb.x_m + e0 - path.easting_m[a0]) * ca + (bulb.y_m + n0 - path.northing_m[a0]) * sa))
        if reach - taught_reach > MAX_BULB_EXTRA_M:
            raise ValueRefused(f"the bulb turn that {label} moved {_side(offset_right_m)} needs goes {reach:.1f} m past "
                               f"the row end at s = {path.s_m[a0]:.1f} m, {reach - taught_reach:.1f} m beyond the taught "
                               f"turn, over the {MAX_BULB_EXTRA_M:g} m more headland a bulb may use")
        notes.append(BulbNote(label, bulb_radius_m, reach, taught_reach, bulb.swings_away))
        # The bulb's last sample is the exit itself: keep the row's.
        x = np.concatenate([x[:a], bulb.x_m[:-1], x[b:]])
        y = np.concatenate([y[:a], bulb.y_m[:-1], y[b:]])
        src = np.concatenate([src[:a], np.full(len(bulb.x_m) - 1, a0), src[b:]])
    u = _chord(x, y)
    ok = np.concatenate([[True], np.diff(u) > 1e-9])
    x, y, u, src = x[ok], y[ok], u[ok], src[ok]
    ev = _curve(u, x, y, 0.0)
    s, px, py, heading, curvature = _resample_by_arc(ev, 0.0, float(u[-1]), path.spacing_m, float(u[-1]))
    # The chord length of the dense moved samples is the new arc length to well under a millimetre:
    # each new sample takes the label of the moved sample it lies after.
    j = np.clip(np.searchsorted(u, s * (u[-1] / s[-1]), side="right") - 1, 0, len(u) - 1)
    labels = tuple(path.segment[int(src[i])] for i in j)
    moved = TaughtPath(s, px + e0, py + n0, wrap_pi(heading), curvature, labels, path.spacing_m, path.warnings)
    return moved, notes[::-1]
