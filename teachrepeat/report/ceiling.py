"""The learnable ceiling of a set of passes of one path (issue 30): how much of their error repeats. Pure.

A controller that learns from pass to pass can remove only what is the same on every
pass. Given the passes' signed cross-track errors, each resampled on one arc-length grid
``s`` of the path, the **repeated part** is their mean over passes at each ``s``,
``m(s) = mean_k e_k(s)``; what is left when it is removed, ``r_k(s) = e_k(s) - m(s)``, is what
no learning can remove. The **ceiling** is that residual's figures: the rows' mean absolute
error (over every pass and every grid point on a row) and the largest absolute error in the
first ``exit_m`` of each row after a turn, the figures the tracking benchmark holds to. The
**repeated fraction** is ``1 - ceiling rows MAE / rows MAE``: the share of the rows' error the
repeated part accounts for.

The mean of N passes holds 1/N of each pass's own random error, so the ceiling is a little
better than a learner that saw only the other passes could reach: for purely random errors
the residual is ``sqrt((N - 1) / N)`` of the error (0.89 at N = 5), i.e. 11 % looks repeated.
Read a repeated fraction against that floor.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from teachrepeat.report.metrics import _ROW, _TURN  # one reading of the segment labels for every figure


@dataclass(frozen=True)
class Ceiling:
    """What repeats across passes and what would be left without it (metres).

    Attributes
    ----------
    passes : the number of passes.
    rows_mae_m : the passes' rows MAE on the grid (every pass, every row point).
    exit_max_m : their largest absolute error in the first ``exit_m`` of each row after a turn.
    ceiling_rows_mae_m : the rows MAE left with the repeated part removed from each pass.
    ceiling_exit_max_m : the largest exit error left with it removed.
    repeated_fraction : ``1 - ceiling_rows_mae_m / rows_mae_m``.
    repeated_m : the repeated part ``m(s)`` on the grid (NaN where a pass did not reach).
    """

    passes: int
    rows_mae_m: float
    exit_max_m: float
    ceiling_rows_mae_m: float
    ceiling_exit_max_m: float
    repeated_fraction: float
    repeated_m: np.ndarray

    def as_dict(self) -> dict:
        return {"passes": self.passes, "rows_mae_m": self.rows_mae_m, "exit_max_m": self.exit_max_m,
                "ceiling_rows_mae_m": self.ceiling_rows_mae_m, "ceiling_exit_max_m": self.ceiling_exit_max_m,
                "repeated_fraction": self.repeated_fraction}


def resample(s_m, cross_track_m, grid_s_m) -> np.ndarray:
    """One pass's signed cross-track error at the grid's arc lengths, linearly interpolated, m.

    The pass's samples are taken in order of ``s`` (a pass that stood still or crept back repeats
    an ``s``: the later sample wins); grid points outside the span it drove are NaN.
    """
    s, e = np.asarray(s_m, dtype=float), np.asarray(cross_track_m, dtype=float)
    ok = np.isfinite(s) & np.isfinite(e)
    s, e = s[ok], e[ok]
    grid = np.asarray(grid_s_m, dtype=float)
    if s.size < 2:
        return np.full(grid.shape, np.nan)
    order = np.argsort(s, kind="stable")
    s, e = s[order], e[order]
    keep = np.r_[s[1:] > s[:-1], True]  # of equal s, the last in order
    s, e = s[keep], e[keep]
    out = np.interp(grid, s, e)
    out[(grid < s[0]) | (grid > s[-1])] = np.nan
    return out


def exit_mask(grid_s_m, segment: Sequence[str], exit_m: float = 5.0) -> np.ndarray:
    """The grid points in the first ``exit_m`` of each row that follows a turn (in the grid's order)."""
    s = np.asarray(grid_s_m, dtype=float)
    seg = list(segment)
    mask = np.zeros(s.shape, dtype=bool)
    for i in range(1, len(seg)):
        if _ROW.match(seg[i]) and _TURN.match(seg[i - 1]):
            mask |= (np.array(seg) == seg[i]) & (s >= s[i]) & (s < s[i] + exit_m)
    return mask


def learnable_ceiling(passes: Sequence[tuple], grid_s_m, segment: Sequence[str], exit_m: float = 5.0) -> Ceiling:
    """The learnable ceiling of ``passes`` of one path (module docstring).

    Parameters
    ----------
    passes : each pass's ``(s_m, cross_track_m)``: arc length along the path and signed cross-track
        error (positive left) of its samples, m.
    grid_s_m : the common arc-length grid, m, increasing (e.g. the path's own points).
    segment : the path's segment label (``row-N``/``turn-N``) at each grid point.
    exit_m : the length of a row's exit after a turn, m.

    Only the grid points every pass reached count, so each figure compares like with like.

    Raises
    ------
    ValueError
        fewer than two passes, a segment list not as long as the grid, or no row point every pass reached.
    """
    if len(passes) < 2:
        raise ValueError("the learnable ceiling needs at least two passes of the path")
    grid = np.asarray(grid_s_m, dtype=float)
    if len(segment) != grid.size:
        raise ValueError(f"{len(segment)} segment labels for a grid of {grid.size} points")
    e = np.vstack([resample(s, ct, grid) for s, ct in passes])  # passes x grid
    everyone = np.all(np.isfinite(e), axis=0)
    rows = np.array([bool(_ROW.match(x)) for x in segment]) & everyone
    if not rows.any():
        raise ValueError("no row point of the grid was reached by every pass")
    exits = exit_mask(grid, segment, exit_m) & everyone
    repeated = np.where(everyone, np.mean(np.where(everyone, e, 0.0), axis=0), np.nan)
    r = e - repeated
    rows_mae, ceiling_mae = float(np.mean(np.abs(e[:, rows]))), float(np.mean(np.abs(r[:, rows])))

    def largest(a):
        return float(np.max(np.abs(a[:, exits]))) if exits.any() else float("nan")

    fraction = 1.0 - ceiling_mae / rows_mae if rows_mae > 0 else float("nan")
    return Ceiling(len(passes), rows_mae, largest(e), ceiling_mae, largest(r), fraction, repeated)
