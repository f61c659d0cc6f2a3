"""Bulb turns: a U-turn widened so that the rover can drive it (``spline --offset-m``). Pure: no I/O.

Moving a path across the rows (``spline --offset-m``) moves a U-turn's inside arc toward its
centre: a turn taught at 2.67 m moved 0.76 m inward is 1.91 m, under the 2.20 m the articulated
rover turns at full lock. A centre-articulated rover cannot tighten that; what a driver does is a
*bulb* (keyhole, omega) turn: swing away from the turn first, go round a circle it can drive, and
swing back into the next row. Here the bulb is built from a curvature profile that is linear in
arc length piece by piece, so that both the curvature (at most ``1 / radius_m``) and its rate
along the path (at most ``rate_1pm2``: how fast the articulation swings at the repeat speed) are
within what the rover does:

    k_in -> -K (away),  hold -K for a,  -K -> +K,  hold +K for b,  +K -> -K,  hold -K for a,  -K -> k_out

with a straight (at the entry's or the exit's curvature) of length ``|e|`` before it (``e > 0``) or
after it (``e < 0``) when the two rows do not end level. For a left U-turn ``K > 0``; a right one
is the mirror image. The three unknowns ``a``, ``b``, ``e`` are solved for so that the bulb ends
exactly at the exit point, heading and curvature. Where the rows are nearly an arc's diameter
apart the away lobe's peak shrinks below ``K`` (and ``a`` is 0); farther apart there is no swing
away: two arcs at ``K`` whose curvature dips between them (``k_in -> +K``, hold, ``-> k_mid -> +K``,
hold, ``-> k_out``), or with a straight across (``k_mid = 0`` held).

With no rate limit (``rate_1pm2 = inf``) and rows ending level, this is the classic omega of three
arcs of ``radius_m``: rows ``w`` apart, the away angle is ``acos((R + w / 2) / (2 R))`` and the
bulb reaches ``R + 2 R sin(alpha)`` past the row ends, at most ``(1 + sqrt 3) R`` (``w -> 0``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Gauss-Legendre nodes per sub-interval and sub-intervals per piece: the position of a piece
#: whose heading is quadratic in s, integrated to well under a micrometre for pieces of metres.
_GL_NODES, _GL_SUBS = 12, 16
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_GL_NODES)


@dataclass(frozen=True)
class Pose:
    """A point of a path: position (m), heading (rad, ENU yaw) and curvature (1/m, positive left)."""

    x_m: float
    y_m: float
    heading_rad: float
    curvature_1pm: float


@dataclass(frozen=True)
class Bulb:
    """A solved bulb turn.

    Attributes
    ----------
    pieces : ``(length_m, k_start_1pm, k_end_1pm)`` in order, curvature linear along each.
    x_m, y_m, heading_rad, curvature_1pm : the bulb sampled at ``spacing_m`` (first and last samples
        are the entry and the exit).
    reach_m : how far the bulb goes past the entry point along the entry's heading, m (the row end's
        line: the headland it uses).
    swings_away : whether it swings away from the turn first (a bulb proper); False: two arcs with a
        straight across or a dip of curvature between them (rows as far apart as the arcs' diameter or
        farther).
    """

    pieces: tuple[tuple[float, float, float], ...]
    x_m: np.ndarray
    y_m: np.ndarray
    heading_rad: np.ndarray
    curvature_1pm: np.ndarray
    reach_m: float
    swings_away: bool = True

    @property
    def length_m(self) -> float:
        return float(sum(p[0] for p in self.pieces))


def _piece_end(x, y, h, length, k0, k1):
    """Position and heading after a piece of ``length`` whose curvature goes linearly ``k0 -> k1``."""
    if length <= 0.0:
        return x, y, h
    edges = np.linspace(0.0, length, _GL_SUBS + 1)
    mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * np.diff(edges)
    s = (mid[:, None] + half[:, None] * _GL_X[None, :]).ravel()
    w = (half[:, None] * _GL_W[None, :]).ravel()
    hs = h + k0 * s + (k1 - k0) * s * s / (2.0 * length)
    return x + float(np.sum(w * np.cos(hs))), y + float(np.sum(w * np.sin(hs))), h + 0.5 * (k0 + k1) * length


def _ramp(k0: float, k1: float, rate: float) -> tuple[float, float, float]:
    """The piece that takes curvature from ``k0`` to ``k1`` at ``rate`` per metre (none at an infinite rate)."""
    return (abs(k1 - k0) / rate if math.isfinite(rate) else 0.0, k0, k1)


def _pieces(params, k_in, k_out, kmax, rate):
    """The curvature profile of the bulb for unknowns ``(q, b, e)`` (see the module's docstring).

    ``q >= 0`` is the away lobe's hold ``a`` at peak ``-kmax``; ``q < 0`` shrinks that peak to
    ``kmax * exp(q)`` with no hold (continuous at 0, so the solve sees one smooth family).
    """
    q, b, e = (float(v) for v in params)
    a, away = (q, kmax) if q >= 0.0 else (0.0, kmax * math.exp(q))
    b = max(b, 0.0)

    def ramp(k0, k1):
        return _ramp(k0, k1, rate)

    out = []
    if e > 0.0:
        out.append((e, k_in, k_in))
    out += [ramp(k_in, -away), (a, -away, -away), ramp(-away, kmax), (b, kmax, kmax), ramp(kmax, -away),
            (a, -away, -away), ramp(-away, k_out)]
    if e < 0.0:
        out.append((-e, k_out, k_out))
    # A length under a micrometre is the solve's rounding (rows ending level), not a piece.
    return [p for p in out if p[0] > 1e-9]


def _flat_pieces(params, k_in, k_out, kmax, rate):
    """The profile of a wide U-turn at ``kmax`` for unknowns ``(b, m, e)``: a quarter-ish arc held for ``b``,
    a straight of ``m`` across, the same arc again (rows farther apart than the arcs' diameter)."""
    b, m, e = (max(float(v), 0.0) if i < 2 else float(v) for i, v in enumerate(params))

    def ramp(k0, k1):
        return _ramp(k0, k1, rate)

    out = [(e, k_in, k_in)] if e > 0.0 else []
    out += [ramp(k_in, kmax), (b, kmax, kmax), ramp(kmax, 0.0), (m, 0.0, 0.0), ramp(0.0, kmax), (b, kmax, kmax),
            ramp(kmax, k_out)]
    if e < 0.0:
        out.append((-e, k_out, k_out))
    return [p for p in out if p[0] > 1e-9]


def _dip_pieces(params, k_in, k_out, kmax, rate):
    """Between the two: two arcs at ``kmax`` held for ``b`` whose curvature dips to ``kmax / (1 + exp(-z))``
    between them (unknowns ``(b, z, e)``): rows a little farther apart than one arc's diameter."""
    b, z, e = (float(v) for v in params)
    b, kmid = max(b, 0.0), kmax / (1.0 + math.exp(-max(min(z, 50.0), -50.0)))

    def ramp(k0, k1):
        return _ramp(k0, k1, rate)

    out = [(e, k_in, k_in)] if e > 0.0 else []
    out += [ramp(k_in, kmax), (b, kmax, kmax), ramp(kmax, kmid), ramp(kmid, kmax), (b, kmax, kmax), ramp(kmax, k_out)]
    if e < 0.0:
        out.append((-e, k_out, k_out))
    return [p for p in out if p[0] > 1e-9]


def _end(pieces):
    x = y = h = 0.0
    for length, k0, k1 in pieces:
        x, y, h = _piece_end(x, y, h, length, k0, k1)
    return x, y, h


def _sample(pieces, spacing_m):
    """The profile sampled every ``spacing_m`` of arc (and at its end), in the entry's frame."""
    total = sum(p[0] for p in pieces)
    s_all = np.append(np.arange(0.0, total, spacing_m), total)
    xs, ys, hs, ks = [], [], [], []
    x = y = h = 0.0
    start = 0.0
    for length, k0, k1 in pieces:
        here = s_all[(s_all >= start) & (s_all < start + length)] - start
        for t in here:
            px, py, ph = _piece_end(x, y, h, float(t), k0, k0 + (k1 - k0) * t / length)
            xs.append(px), ys.append(py), hs.append(ph), ks.append(k0 + (k1 - k0) * t / length)
        x, y, h = _piece_end(x, y, h, length, k0, k1)
        start += length
    xs.append(x), ys.append(y), hs.append(h), ks.append(pieces[-1][2])
    return np.array(xs), np.array(ys), np.array(hs), np.array(ks)


def bulb_turn(entry: Pose, exit_: Pose, radius_m: float, rate_1pm2: float = math.inf,
              spacing_m: float = 0.05) -> Bulb | None:
    """The bulb turn from ``entry`` to ``exit_`` at curvature up to ``1 / radius_m`` and its rate up to ``rate_1pm2``.

    Parameters
    ----------
    entry, exit_ : where the bulb leaves the first row and joins the next (the turn's ends), in any
        one frame of metres; their headings should differ by about 180 degrees (a U-turn).
    radius_m : the bulb's tightest radius (the rover's minimum with a margin), m.
    rate_1pm2 : largest change of curvature per metre of path, 1/m^2 (``inf``: arcs meet directly).
    spacing_m : sample spacing of the result, m.

    Returns
    -------
    Bulb in the frame of ``entry`` and ``exit_``, or None if no bulb of this family joins them
    (the solve did not converge, or it needs a negative length).
    """
    from scipy.optimize import fsolve

    c, s = math.cos(entry.heading_rad), math.sin(entry.heading_rad)
    dx, dy = exit_.x_m - entry.x_m, exit_.y_m - entry.y_m
    # The exit in the entry's frame (x along its heading, y to its left), heading relative to it.
    tx, ty = c * dx + s * dy, -s * dx + c * dy
    dh = math.remainder(exit_.heading_rad - entry.heading_rad, 2.0 * math.pi)
    sign = 1.0 if ty >= 0.0 else -1.0  # a left U-turn, or its mirror image
    # Solve the left-turn case: mirror the right one across the entry's heading.
    ty_l, dh_l = sign * ty, sign * dh
    if dh_l < 0.0:
        dh_l += 2.0 * math.pi  # a U-turn to the left turns through about +pi
    k_in, k_out = sign * entry.curvature_1pm, sign * exit_.curvature_1pm
    kmax = 1.0 / radius_m

    longest_m = 2.0 * math.pi * radius_m + 4.0 * kmax / min(rate_1pm2, 1e6) * 3.0 + abs(tx) + abs(ty) + 10.0

    def solve(family, guesses):
        def resid(p):
            x, y, h = _end(family(p, k_in, k_out, kmax, rate_1pm2))
            return [x - tx, y - ty_l, h - dh_l]

        best = None
        for guess in guesses:
            sol, _, ok, _ = fsolve(resid, guess, full_output=True, xtol=1e-12)
            err = float(np.max(np.abs(resid(sol))))
            # A solution of metres, not one that goes round a few more times (lengths of hundreds of metres).
            total = sum(p[0] for p in family(sol, k_in, k_out, kmax, rate_1pm2))
            if ok == 1 and err < 1e-6 and total < longest_m and (best is None or err < best[1]):
                best = (sol, err)
        return None if best is None else family(best[0], k_in, k_out, kmax, rate_1pm2)

    # Start from the omega of three arcs with rows level: its away angle, held at -kmax.
    w = max(ty_l, 0.0)
    cos_a = min(1.0, (radius_m + w / 2.0) / (2.0 * radius_m))
    alpha = math.acos(cos_a)
    # Rows closer than the arcs' diameter: a bulb (swing away, round, swing back); farther: two arcs and a
    # straight across; in between, two arcs whose curvature dips between them. The first family that joins
    # the ends (each clamps its lengths at 0, so a solution is one of its own shapes).
    pieces = solve(_pieces, ([alpha * radius_m, (math.pi + 2 * alpha) * radius_m, tx], [0.5, math.pi * radius_m, tx],
                             [-1.0, math.pi * radius_m, tx]))
    if pieces is None:
        pieces = solve(_flat_pieces, ([0.5 * math.pi * radius_m, max(w - 2 * radius_m, 0.1), tx],
                                      [0.1, max(w - 2 * radius_m, 0.1) + 2.0, tx]))
    if pieces is None:
        pieces = solve(_dip_pieces, ([0.5 * math.pi * radius_m, 0.0, tx], [0.2, 2.0, tx], [0.2, -2.0, tx]))
    if pieces is None:
        return None
    x, y, h, k = _sample(pieces, spacing_m)
    y, h, k = sign * y, sign * h, sign * k
    # Back to the frame the poses were given in.
    X = entry.x_m + c * x - s * y
    Y = entry.y_m + s * x + c * y
    away = any(min(k0, k1) < -1e-9 for _, k0, k1 in pieces[1:-1])  # a lobe the other way (left case)
    return Bulb(tuple((float(L), sign * k0, sign * k1) for L, k0, k1 in pieces), X, Y, entry.heading_rad + h, k,
                float(np.max(x)), away)


def omega_reach_m(radius_m: float, spacing_m: float) -> float:
    """How far past the row ends the omega of three arcs of ``radius_m`` goes between rows ``spacing_m``
    apart that end level: ``R + 2 R sin(acos((R + w / 2) / (2 R)))``, m (the hand-worked case)."""
    cos_a = min(1.0, (radius_m + spacing_m / 2.0) / (2.0 * radius_m))
    return radius_m + 2.0 * radius_m * math.sin(math.acos(cos_a))
