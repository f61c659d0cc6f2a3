"""segment_stats against hand-computed values."""

import math

import numpy as np
import pytest

from teachrepeat.report.metrics import segment_stats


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
