"""Cross-track error statistics per segment, in the style of the paper's Table 1. Pure."""

from __future__ import annotations

import math
import re
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: The summary rows under the segments, in the paper's order (its "Overall (1st and 2nd Rows)" is ``rows``).
GROUPS = ("rows", "turns", "overall")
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


@dataclass(frozen=True)
class Switching:
    """Relay switches the navigation controller made over a stretch of a pass (valve chatter, issue 13).

    Attributes
    ----------
    switches : changes of relay state counted there.
    distance_m : arc length of the path driven there, m.
    """

    switches: int
    distance_m: float

    @property
    def per_m(self) -> float:
        """Switches per metre driven; NaN where nothing was driven."""
        return self.switches / self.distance_m if self.distance_m > 0.0 else math.nan

    def as_dict(self) -> dict:
        return {"switches": self.switches, "distance_m": self.distance_m,
                "per_m": None if math.isnan(self.per_m) else self.per_m}


def relay_switch_increments(relay_switches) -> np.ndarray:
    """Each log row's new relay switches, from the controller's cumulative count.

    The count is the controller's since it booted, so it only grows; a cell that does not
    (negative, not a number) is no reading and its switches are counted at the next row that
    has one. A count lower than the last is a controller that restarted: its switches since
    then are the new count.

    Parameters
    ----------
    relay_switches : the run log's ``relay_switches`` column, one value per row.

    Returns
    -------
    numpy.ndarray : switches added at each row (0 at the first reading and at rows without one).
    """
    c = np.asarray(relay_switches, dtype=float)
    out = np.zeros(c.shape)
    last = math.nan
    for i, x in enumerate(c):
        if not (math.isfinite(x) and x >= 0.0):
            continue
        if not math.isnan(last):
            out[i] = x - last if x >= last else x
        last = x
    return out


def segment_switching(increments, s_m, labels: Sequence[str], order: Sequence[str] | None = None) -> dict[str, Switching]:
    """Relay switches and distance driven per segment, for all rows, all turns and overall.

    Parameters
    ----------
    increments : switches added at each row (:func:`relay_switch_increments`).
    s_m : arc length of each row's position projected on the path, m (NaN: no position, no distance).
    labels : the segment label of each row; ``""`` is not counted.
    order : segment labels in path order (as :func:`segment_stats`).

    Returns
    -------
    dict
        keys as :func:`segment_stats`'. A row's switches and the distance from the row before
        count in that row's segment.
    """
    inc = np.asarray(increments, dtype=float)
    s = np.asarray(s_m, dtype=float)
    lab = np.asarray(list(labels), dtype=object)
    if not inc.shape == s.shape == lab.shape:
        raise ValueError(f"{inc.size} increments, {s.size} arc lengths and {lab.size} labels")
    # The distance since the row before that had a position (none before the estimate starts).
    ds = np.zeros(s.shape)
    at = np.flatnonzero(np.isfinite(s))
    ds[at[1:]] = np.abs(np.diff(s[at]))
    good = np.array([bool(x) for x in lab], dtype=bool)
    inc, ds, lab = inc[good], ds[good], lab[good]
    keys = [x for x in dict.fromkeys(order or ()) if x in set(lab.tolist())]
    keys += [x for x in dict.fromkeys(lab.tolist()) if x not in keys]
    groups = {k: lab == k for k in keys}
    rows = np.array([bool(_ROW.match(x)) for x in lab], dtype=bool)
    turns = np.array([bool(_TURN.match(x)) for x in lab], dtype=bool)
    groups.update({k: m for k, m in (("rows", rows), ("turns", turns), ("overall", np.ones(lab.shape, bool)))
                   if m.any()})
    return {k: Switching(int(round(float(inc[m].sum()))), float(ds[m].sum())) for k, m in groups.items()}


#: A gap between accepted fixes longer than this is a GNSS outage, s: three periods of a 1 Hz
#: receiver's jitter-free gap would be 1 s, so 1.5 s never flags a receiver that is only slow.
OUTAGE_MIN_S = 1.5


@dataclass(frozen=True)
class Outage:
    """A stretch of a pass without an accepted fix, dead-reckoned by the estimator.

    Attributes
    ----------
    start_s : pass time of the last fix before it, s.
    length_s : until the next fix (or the end of the log, when ``ended`` is False), s.
    dead_reckoned_m : distance the estimate moved meanwhile, m.
    max_position_sd_m : largest 1-sigma of the estimated position meanwhile, m.
    ended : a fix came back before the log ended.
    """

    start_s: float
    length_s: float
    dead_reckoned_m: float
    max_position_sd_m: float
    ended: bool = True

    @property
    def text(self) -> str:
        """``at 2.4 s for 10.0 s, 12.03 m dead-reckoned, 1-sigma up to 0.312 m``"""
        return (f"at {self.start_s:.1f} s for {self.length_s:.1f} s{'' if self.ended else ' (still out at the end)'}, "
                f"{self.dead_reckoned_m:.2f} m dead-reckoned, 1-sigma up to {self.max_position_sd_m:.3f} m")

    def as_dict(self) -> dict:
        return {"start_s": self.start_s, "length_s": self.length_s, "dead_reckoned_m": self.dead_reckoned_m,
                "max_position_sd_m": self.max_position_sd_m, "ended": self.ended}


def find_outages(t_s, fix_age_s, est_easting_m, est_northing_m, est_position_sd_m,
                 min_gap_s: float = OUTAGE_MIN_S) -> list[Outage]:
    """The GNSS outages of a pass, from its log rows.

    Parameters
    ----------
    t_s : pass time of each row, s, increasing.
    fix_age_s : time since the last accepted fix at each row, s (NaN before the first fix).
    est_easting_m, est_northing_m : the estimated position at each row, m.
    est_position_sd_m : its 1-sigma, m.
    min_gap_s : shortest gap between fixes that counts.

    Returns
    -------
    list of Outage
        in time order. An outage starts at the last fix before rows whose fix age
        exceeds ``min_gap_s`` and ends at the fix that brings the age back down;
        the distance is the estimate's path over that span.
    """
    t = np.asarray(t_s, dtype=float)
    age = np.asarray(fix_age_s, dtype=float)
    e, n = np.asarray(est_easting_m, dtype=float), np.asarray(est_northing_m, dtype=float)
    sd = np.asarray(est_position_sd_m, dtype=float)
    out: list[Outage] = []
    long_gap = np.isfinite(age) & (age > min_gap_s)
    i, m = 0, len(t)
    while i < m:
        if not long_gap[i]:
            i += 1
            continue
        start = t[i] - age[i]
        j = i
        while j + 1 < m and long_gap[j + 1]:
            j += 1
        ended = j + 1 < m
        end = t[j + 1] - age[j + 1] if ended and np.isfinite(age[j + 1]) else t[j]
        span = (t >= start - 1e-9) & (t <= end + 1e-9)
        es, ns = e[span], n[span]
        ok = np.isfinite(es) & np.isfinite(ns)
        es, ns = es[ok], ns[ok]
        dist = float(np.sum(np.hypot(np.diff(es), np.diff(ns)))) if len(es) > 1 else 0.0
        sds = sd[span]
        sds = sds[np.isfinite(sds)]
        out.append(Outage(float(start), float(end - start), dist, float(sds.max()) if len(sds) else math.nan, ended))
        i = j + 1
    return out


class OutageFinder:
    """:func:`find_outages` over rows given one at a time, holding only the rows a later outage can still use.

    A pass that kept every row for its summary's outages grew by ~0.2 KB a row, without bound; this
    holds, while fixes come, the rows of the last :attr:`KEEP_S` before the latest fix (an outage's span
    begins at its last fix), and during an outage the rows since its last fix. Each outage is found by
    :func:`find_outages` itself over the rows held, which hold its whole span, so the figures are the
    same doubles as over the whole log (tests/unit/test_report_metrics.py compares the two).

    Parameters
    ----------
    min_gap_s : shortest gap between fixes that counts, s.
    """

    #: Rows this much older than the latest fix are let go, s: an outage starts at a fix no earlier than
    #: the latest one but for the rounding of ``fix_age_s`` (a millisecond), so a second is ample.
    KEEP_S = 1.0

    def __init__(self, min_gap_s: float = OUTAGE_MIN_S) -> None:
        self.min_gap_s = min_gap_s
        self.rows: deque = deque()  # (t_s, fix_age_s, est e, est n, est 1-sigma) a later outage may span
        self.found: list[Outage] = []  # the outages that have ended
        self.in_gap = False

    def add(self, t_s: float, fix_age_s: float, est_easting_m: float, est_northing_m: float,
            est_position_sd_m: float) -> None:
        """One log row (``fix_age_s`` NaN before the first fix)."""
        self.rows.append((t_s, fix_age_s, est_easting_m, est_northing_m, est_position_sd_m))
        if math.isfinite(fix_age_s) and fix_age_s > self.min_gap_s:
            self.in_gap = True
            return
        if self.in_gap:  # this row's fix ends the outage: the rows held are its span and the rows before it
            self.found.extend(find_outages(*zip(*self.rows), min_gap_s=self.min_gap_s))
            self.in_gap = False
            last = self.rows.pop()
            self.rows.clear()  # every later outage begins at this fix or after it
            self.rows.append(last)
        if math.isfinite(fix_age_s):
            horizon = t_s - fix_age_s - self.KEEP_S
            while self.rows[0][0] < horizon:
                self.rows.popleft()

    def outages(self) -> list[Outage]:
        """The outages so far, in time order (the last still open if no fix has ended it)."""
        return self.found + (find_outages(*zip(*self.rows), min_gap_s=self.min_gap_s) if self.in_gap else [])

