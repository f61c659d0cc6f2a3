"""The ``--quick`` slice of bench/field_day.py (issue 29): route 1 of the family, seed 21, forward, reverse and
offset +0.76 m, as the CLI runs them (runtime/services), in a pool. Measured on 12c6820: rows 0.012 / 0.015 / 0.013 m and turns 0.009 /
0.011 / 0.010 m true MAE, 1.61-1.75 relay switches per metre; the bounds are the issue's targets."""

from __future__ import annotations

from bench.field_day import QUICK, build_table, measure


def test_the_quick_slice_meets_the_targets_beside_forward(tmp_path):
    routes, seeds, modes = QUICK
    m = measure(routes, seeds, modes, tmp_path, workers=2, progress=False)
    by = {p["mode"]: p for p in m["passes"]}
    assert sorted(by) == sorted(modes) and m["refused"] == {}
    for mode, p in by.items():
        assert p["completed"] and p["stop"].startswith("repeat: end of path"), (mode, p["stop"])
        assert p["rows_mae_m"] <= 0.02 and p["turns_mae_m"] <= 0.05, (mode, p)
        assert 0.5 < p["switches_per_m"] < 3.0, (mode, p)
    # The offset pass is judged against its own path: its rows lie 0.76 m off the forward path's.
    assert by["offset +0.76"]["rows_max_m"] < 0.1
    lines, counts = build_table(m["passes"], m["refused"])
    assert counts == {"passes": 3, "met": 3, "missed": 0, "refused": 0}
    # route-01's -0.76 m and +-3 m offsets were made too (its turns are 3.0 and 2.5 m): widened, said so.
    assert set(m["taught"]["route-01"]["bulbs"]) == {"offset +0.76", "offset +3", "offset -3", "offset -0.76"}
