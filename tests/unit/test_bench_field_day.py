"""bench/field_day.py's table (issue 29): each mode beside forward on its route and seed, refusals counted,
whatever order the passes finished in."""

from __future__ import annotations

import math

from bench.field_day import build_table, misses


def _pass(route, mode, rows, turns, completed=True, seed=21):
    return {"route": route, "seed": seed, "mode": mode, "completed": completed, "rows_mae_m": rows, "turns_mae_m": turns,
            "rows_max_m": 3 * rows, "turns_max_m": 3 * turns, "switches_per_m": 1.25, "stop": "end of path"}


def test_the_table_puts_each_mode_beside_forward_and_counts_refusals():
    passes = [_pass("route-02", "join", 0.011, 0.020), _pass("route-01", "reverse", 0.015, 0.011),
              _pass("route-01", "forward", 0.012, 0.009), _pass("route-02", "forward", 0.010, 0.030),
              _pass("route-01", "offset +0.76", 0.025, 0.012), _pass("route-02", "resume", 0.011, 0.06, completed=False)]
    refused = {("route-01", 21, "offset -3"): "wp.csv: offset path not drivable: ... (turn-2) ..."}
    lines, counts = build_table(passes, refused)
    assert counts == {"passes": 6, "met": 4, "missed": 2, "refused": 1}
    body = lines[2:]
    assert [ln.split(" | ")[2] for ln in body] == ["forward", "reverse", "offset +0.76", "offset -3", "forward",
                                                   "resume", "join"]
    # reverse beside route-01's forward: rows 0.015 (forward 0.012), turns 0.011 (forward 0.009)
    assert body[1] == ("| route-01 | 21 | reverse | 0.015 | 0.012 | 0.011 | 0.009 | 0.045 | 0.033 | 1.25 | 1.25 | met |")
    assert body[2].endswith("| rows MAE <= 0.02 m |")
    assert body[3].startswith("| route-01 | 21 | offset -3 | refused: wp.csv: offset path not drivable")
    assert body[5].endswith("| turns MAE <= 0.05 m, stopped early |")
    # The same passes in any other order give the same table.
    assert build_table(passes[::-1], refused) == (lines, counts)


def test_a_figure_a_pass_could_not_give_is_a_miss():
    assert misses(_pass("r", "join", math.nan, 0.01)) == ["rows MAE <= 0.02 m"]
    assert misses(_pass("r", "join", 0.02, 0.05)) == []
