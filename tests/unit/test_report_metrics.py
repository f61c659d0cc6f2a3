"""segment_stats and the valves' switching per segment against hand-computed values."""

import math

import numpy as np
import pytest

from teachrepeat.report.metrics import (Switching, find_outages, relay_switch_increments, segment_stats,
                                       segment_switching)


def test_segment_stats_hand_computed():
    err = np.array([0.1, -0.3, 0.2, 0.4, 1.0, -2.0, 0.05, np.nan])
    labels = ["row-1", "row-1", "row-1", "row-1", "turn-1", "turn-1", "row-2", "row-2"]
    st = segment_stats(err, labels)
    assert list(st) == ["row-1", "turn-1", "row-2", "rows", "turns", "overall"]
    r1 = st["row-1"]
    # |e| = 0.1 0.3 0.2 0.4: mean 0.25; sample SD sqrt(((.15)^2+(.05)^2*2+(.15)^2)/3) = sqrt(0.05/3)
    assert r1.n == 4
    assert r1.mae_m == pytest.approx(0.25)
    assert r1.sd_m == pytest.approx(math.sqrt(0.05 / 3))
    # p95, linear: sorted .1 .2 .3 .4, rank 0.95*3 = 2.85 -> .3 + .85*.1
    assert r1.p95_m == pytest.approx(0.385)
    assert r1.max_m == pytest.approx(0.4)
    t1 = st["turn-1"]
    assert (t1.n, t1.mae_m, t1.max_m) == (2, pytest.approx(1.5), pytest.approx(2.0))
    assert t1.sd_m == pytest.approx(math.sqrt(0.5))
    assert t1.p95_m == pytest.approx(1.95)
    r2 = st["row-2"]  # the NaN tick is ignored
    assert (r2.n, r2.sd_m) == (1, 0.0)
    rows = st["rows"]
    assert rows.n == 5 and rows.mae_m == pytest.approx(1.05 / 5)
    assert st["turns"] == t1
    assert st["overall"].n == 7 and st["overall"].mae_m == pytest.approx(4.05 / 7)
    assert st["overall"].max_m == pytest.approx(2.0)


def test_segment_stats_order_and_empty_groups():
    st = segment_stats(np.array([0.1, 0.2, 0.3]), ["row-2", "row-1", "row-2"], order=["row-1", "turn-1", "row-2"])
    assert list(st) == ["row-1", "row-2", "rows", "overall"]  # no turns: omitted
    assert segment_stats(np.array([]), []) == {}
    assert list(segment_stats(np.array([0.1, 0.2]), ["", "turn-3"])) == ["turn-3", "turns", "overall"]


def test_relay_switch_increments_by_hand():
    # no reading yet, 5 (the count at boot: not this pass's), 5, 7 (+2), a negative cell (no reading),
    # 8 (+1 since the 7), 2 (lower: the controller restarted, 2 since), 4 (+2)
    inc = relay_switch_increments([np.nan, 5, 5, 7, -1, 8, 2, 4])
    assert inc.tolist() == [0, 0, 0, 2, 0, 1, 2, 2]
    assert relay_switch_increments([]).size == 0


def test_segment_switching_by_hand():
    inc = [0, 1, 0, 2, 1, 0]
    s = [0.0, 1.0, 2.0, 3.0, np.nan, 5.0]  # the row without a position drives nothing; the next one 2 m from s = 3
    labels = ["row-1", "row-1", "turn-1", "turn-1", "row-2", "row-2"]
    sw = segment_switching(inc, s, labels, order=["row-1", "turn-1", "row-2"])
    assert list(sw) == ["row-1", "turn-1", "row-2", "rows", "turns", "overall"]
    assert sw["row-1"] == Switching(1, 1.0) and sw["turn-1"] == Switching(2, 2.0) and sw["row-2"] == Switching(1, 2.0)
    assert sw["rows"] == Switching(2, 3.0) and sw["rows"].per_m == pytest.approx(2 / 3)
    assert sw["turns"].per_m == pytest.approx(1.0) and sw["overall"] == Switching(4, 5.0)
    assert math.isnan(Switching(3, 0.0).per_m) and Switching(3, 0.0).as_dict()["per_m"] is None
    with pytest.raises(ValueError):
        segment_switching([0, 1], [0.0], ["row-1", "row-1"])


def _trace(rng, n_rows: int):
    """A pass's (t, fix age, e, n, 1-sigma) rows at ~10 Hz, fixes at 5 Hz with outages of 0.5-20 s, ages rounded as logged."""
    t = np.cumsum(rng.uniform(0.08, 0.12, n_rows))
    first_fix = rng.uniform(0.0, 3.0)
    fixes, f = [], first_fix
    while f < t[-1]:
        fixes.append(f)
        f += rng.uniform(0.5, 20.0) if rng.random() < 0.02 else 0.2
    fixes = np.array(fixes)
    k = np.searchsorted(fixes, t, side="right") - 1
    age = np.where(k >= 0, np.round(t - fixes[np.maximum(k, 0)], 3), np.nan)
    e, n = np.cumsum(rng.normal(0.1, 0.01, n_rows)), np.cumsum(rng.normal(0.0, 0.01, n_rows))
    e[rng.random(n_rows) < 0.01] = np.nan
    sd = rng.uniform(0.01, 0.3, n_rows)
    return t, age, e, n, sd


def test_outage_finder_row_by_row_is_find_outages_over_the_whole_log():
    """The pass's summary finds its outages holding a few rows: the same outages, the same doubles."""
    from teachrepeat.report.metrics import OutageFinder

    rng = np.random.default_rng(3)
    seen = 0
    for _ in range(60):
        rows = _trace(rng, int(rng.integers(10, 3000)))
        finder = OutageFinder()
        held = 0
        for r in zip(*rows):
            finder.add(*map(float, r))
            held = max(held, len(finder.rows) if not finder.in_gap else 0)
        whole = find_outages(*rows)
        assert finder.outages() == whole
        seen += len(whole)
        assert held <= 40  # ~1.2 s of rows while fixes come, however long the pass
    assert seen > 50  # the traces did have outages, ended and still open
