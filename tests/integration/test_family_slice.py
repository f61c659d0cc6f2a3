"""A short slice of the route x rover family benchmark (bench/families.py, issue 13) in the tests.

Route 1 of the family (two rows joined by a 3.0 m and a 2.3 m semicircle, an arc and an S row)
driven by rover 1 (valves 23.8 deg/s against the profile's 20, 0.22 s delay, 5.5 % slip),
the default tracker at 1.2 m/s, seed 21. `make bench` measured 0.012 m rows, 0.031 m p95,
0.009 m turns, 0.028 m exit, 1.21 relay switches per metre, 0.030 m at the end (this pass, seed 21,
on a1d397c); the bounds here are looser so that CI fails on a regression, not on noise.
"""

from __future__ import annotations

from bench.families import run_slice


def test_default_tracker_on_a_family_route_and_rover(tmp_path):
    (r,) = run_slice(1, (21,), 1.2, trackers=("preview",), work=tmp_path)
    assert r["completed"], r["stop"]
    assert r["rows_mae_m"] <= 0.025 and r["rows_p95_m"] <= 0.06
    assert r["turns_mae_m"] <= 0.04
    assert r["exit_max_m"] <= 0.08  # the first 5 m after each U-turn
    assert r["switches_per_m_rows"] <= 2.0  # valve switching on rows (target 1, not met here: families.md)
    assert r["end_true_m"] <= 0.08
