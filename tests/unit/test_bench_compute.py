"""bench/compute.py on a slice: the figures it measures are real and within loose bounds (the bench holds the targets)."""

from __future__ import annotations

import json
import math

from bench import compute


def test_a_slice_measures_start_up_memory_and_spline(tmp_path):
    from teachrepeat.profile import load_profile

    from bench.common import teach

    path_file = teach(load_profile(), 1, tmp_path)
    cpu: list[float] = []
    (start,) = compute.startup_s(path_file, tmp_path, runs=1, cpu=cpu)
    assert 0.05 < start < 15.0  # a Python process that imports numpy, reads the path and ticks once
    assert 0.05 < cpu[0] < start + 1.0  # its CPU: one thread (BLAS's may add a little)
    mem = compute.memory_over_pass(tmp_path, (2, 30.0, 6.0), every_s=5.0)
    assert mem["exit"] == 0  # the pass reached the end of its field
    assert 20.0 < mem["peak_rss_mib"] < 400.0
    assert len(mem["samples"]) >= 3 and all(b["t_s"] >= a["t_s"] + 5.0 for a, b in zip(mem["samples"], mem["samples"][1:]))
    s = compute.spline_s(tmp_path, 1000)
    assert s["waypoints"] == 1000 and 0.0 < s["cpu_s"] <= s["wall_s"] + 1.0 < 60.0
    assert 2000 < s["path_rows"] < 2600  # 1000 fixes 0.24 m apart at 0.1 m: ~240 m of path


def test_the_waypoints_are_a_serpentine_a_fix_every_24_cm(tmp_path):
    from teachrepeat.logs import read_table

    t = read_table(compute.serpentine_waypoints(tmp_path / "wp.csv", 900), kind="waypoints")
    e, n = t.floats("easting_m"), t.floats("northing_m")
    steps = [math.hypot(a, b) for a, b in zip(e[1:] - e[:-1], n[1:] - n[:-1])]
    assert len(e) == 900 and 0.2 < sorted(steps)[450] < 0.28
    assert max(e) - min(e) > 6.0 * 1.5  # it turned onto a second row and beyond


def test_the_report_says_what_it_did_not_measure(tmp_path):
    nan = math.nan
    figures = {k: nan for k in compute.BEFORE} | {"startup_to_first_tick_s": 0.5, "peak_rss_mib": 95.0,
                                                  "rss_growth_mib_per_h": 0.1, "spline_1e5_s": 3.0}
    res = {"figures": figures, "startups_s": [0.5], "repeat_help_runs_s": [0.1], "loop_cost": None,
           "families_on": "x", "splines": [], "memory": {"field": [1, 30.0, 6.0], "exit": 0, "pass_s": 7200.0,
                                                         "wall_s": 1.0, "samples": [{"t_s": 0.0, "rss_mib": 95.0}]}}
    assert compute.report(tmp_path, "c", res, 1.0, quick=True) is False  # 95 MiB is over 90
    md = (tmp_path / "c.md").read_text(encoding="utf-8")
    assert "| the loop's CPU per 50 Hz tick | not measured: bench/loop_cost.py missing |" in md
    assert "| peak RSS over a 2-hour pass | 95.00 MiB | <= 90 MiB | **no** | 138 MiB |" in md
    assert "| start-up to the first control tick | 0.50 s | <= 0.8 s | yes | 1.69 s |" in md
    data = json.loads((tmp_path / "c.json").read_text(encoding="utf-8"))
    assert data["holds"]["spline_1e5_s"] is True and data["holds"]["loop_ms_per_tick"] is None
    assert data["figures"]["make_test_min"] is None and data["workers"] == 1
