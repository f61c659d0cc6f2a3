"""Cross-track error statistics per segment, in the style of the paper's Table 1. Pure."""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

_ROW = re.compile(r"^row-\d+$")
_TURN = re.compile(r"^turn-\d+$")


@dataclass(frozen=True)
class Stats:
    """Statistics of an absolute error, metres.

    Attributes
    ----------
    n : number of samples.
    mae_m : mean absolute error.
    sd_m : sample standard deviation (ddof=1) of the absolute error, as the
        paper's Table 1 quotes ``MAE ± SD``; 0 for a single sample.
    p95_m : 95th percentile (linear interpolation between order statistics).
    max_m : maximum.
    """

    n: int
    mae_m: float
    sd_m: float
    p95_m: float
    max_m: float

    def as_dict(self) -> dict:
        return {"n": self.n, "mae_m": self.mae_m, "sd_m": self.sd_m, "p95_m": self.p95_m,
                "max_m": self.max_m}


def stats(abs_error_m) -> Stats:
    """:class:`Stats` of a non-empty array of absolute errors."""
    a = np.abs(np.asarray(abs_error_m, dtype=float))
    if a.size == 0:
        raise ValueError("stats of an empty array")
    sd = float(np.std(a, ddof=1)) if a.size > 1 else 0.0
    return Stats(int(a.size), float(np.mean(a)), sd, float(np.percentile(a, 95.0)), float(np.max(a)))


def segment_stats(abs_error_m: np.ndarray, labels: Sequence[str],
                  order: Sequence[str] | None = None) -> dict[str, Stats]:
    """Error statistics per segment, for all rows, all turns and overall.

    Parameters
    ----------
    abs_error_m : absolute cross-track error per sample, metres; NaN samples are ignored.
    labels : the segment label (``row-N``/``turn-N``) of each sample; ``""`` is ignored.
    order : segment labels in path order; segments present are listed in this
        order, any others after them in order of first appearance.

    Returns
    -------
    dict
        keys in order: each segment label in order of first appearance (path
        order for a pass), then ``rows``, ``turns``, ``overall``; empty groups omitted.
    """
    a = np.abs(np.asarray(abs_error_m, dtype=float)).ravel()
    lab = np.asarray(list(labels), dtype=object)
    if lab.shape != a.shape:
        raise ValueError(f"{a.size} errors but {lab.size} labels")
    good = np.isfinite(a) & np.array([bool(x) for x in lab], dtype=bool)
    a, lab = a[good], lab[good]
    out: dict[str, Stats] = {}
    present = set(lab.tolist())
    keys: list[str] = [x for x in dict.fromkeys(order or ()) if x in present]
    listed = set(keys)
    for x in lab:
        if x not in listed:
            listed.add(x)
            keys.append(x)
    for key in keys:
        out[key] = stats(a[lab == key])
    rows = np.array([bool(_ROW.match(x)) for x in lab], dtype=bool)
    turns = np.array([bool(_TURN.match(x)) for x in lab], dtype=bool)
    if rows.any():
        out["rows"] = stats(a[rows])
    if turns.any():
        out["turns"] = stats(a[turns])
    if a.size:
        out["overall"] = stats(a)
    return out
