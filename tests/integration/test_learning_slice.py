"""A slice of the learning benchmark (bench/learning.py, issue 30) in the tests: one field, three passes.

Two 30 m rows across a 10 degree slope with two wet patches (bench.learning.slice_field), rover 1 of the
family, seed 31, --learn. The first pass only records its error and the second agrees with it, so the third
is the first driven with a correction: measured on branch learner (17e7a63), true rows MAE 0.046, 0.047 then
0.028 m, turn exit 0.096, 0.078, 0.083 m (the same passes without --learn: rows 0.046, 0.047, 0.047, exit
0.096, 0.078, 0.123); the bound here asks for a quarter less on the rows.
"""

from __future__ import annotations

import math

from bench.learning import run_series, slice_field
from teachrepeat.profile import load_profile


def test_the_third_learned_pass_beats_the_first_and_the_memory_stays_bounded(tmp_path):
    profile = load_profile()
    (series,) = run_series([slice_field()], (31,), 3, True, tmp_path, workers=1, progress=False, profile=profile)
    p1, p2, p3 = series["passes"]
    assert all(p["completed"] for p in series["passes"]), [p["stop"] for p in series["passes"]]
    assert p3["rows_mae_m"] <= 0.75 * p1["rows_mae_m"], (p1["rows_mae_m"], p3["rows_mae_m"])
    assert p3["est_rows_mae_m"] <= 0.8 * p1["est_rows_mae_m"]  # what the rover itself saw fell too
    bound_deg = profile.learn.bound_share * profile.rover.max_articulation_deg
    assert all(0.0 <= p["memory_max_deg"] <= bound_deg + 1e-6 for p in series["passes"])
    assert p3["memory_max_deg"] > 0.1  # it learned something
    assert p2["learning"].startswith("memory ") and "learned from 2 passes" in p2["learning"]
    assert p3["switches_per_m_rows"] <= 2.0 and not math.isnan(series["ceiling_m"])


def test_a_pair_drives_the_passes_the_learned_and_plain_series_share_once(tmp_path):
    """Passes 1-2 of --learn drive with a memory holding nothing: the plain series takes them (bench.learning._pair),
    and they are what the plain series driving them itself gives, figure for figure."""
    from bench.learning import _pair, _scenario, _series, _teach
    from bench.families import write_route_file

    profile = load_profile()
    spec = slice_field()
    path = _teach(profile, write_route_file(spec.route, tmp_path / "route.csv"), 31, str(tmp_path / "wp.csv"),
                  str(tmp_path / "path.csv"))
    scenario = _scenario(spec, tmp_path / "slice.toml")
    learned, plain = _pair(profile, "slice", path, scenario, 31, 2, str(tmp_path / "l"), str(tmp_path / "p"))
    alone = _series(profile, "slice", path, scenario, 31, 2, False, str(tmp_path / "alone"))
    assert [p["taken_from"] for p in plain["passes"]] == ["learned series"] * 2
    assert learned["passes"][0]["memory_max_deg"] == 0.0 and learned["passes"][1]["learning"].startswith("memory ")
    for a, b in zip(plain["passes"], alone["passes"]):
        assert {k: v for k, v in a.items() if k not in ("wall_s", "taken_from")} == \
            {k: v for k, v in b.items() if k != "wall_s"}
    assert plain["ceiling_m"] == alone["ceiling_m"] and plain["est_ceiling_m"] == alone["est_ceiling_m"]
