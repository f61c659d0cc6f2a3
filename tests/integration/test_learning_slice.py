"""A slice of the learning benchmark (bench/learning.py, issue 30) in the tests: one field, three passes.

Two 30 m rows across a 10 degree slope with two wet patches (bench.learning.slice_field), rover 1 of the
family, seed 31, --learn. The first pass drives with an empty memory and records its error; the second is the
first driven with the learned offset of the reference (control/learning.py). Measured on branch learn2
(noise_sd_m 0.015): true rows MAE 0.046, 0.028, 0.024 m, turn exit 0.096, 0.040, 0.080 m, the offset at its
5 cm bound from pass 1 on. The same passes without --learn (branch learner, 17e7a63): rows 0.046, 0.047, 0.047, exit 0.096, 0.078,
0.123. The bound here asks for a quarter less on the rows from pass 2 on.
"""

from __future__ import annotations

import math

from bench.learning import run_series, slice_field
from teachrepeat.profile import load_profile


def test_the_learned_passes_beat_the_first_and_the_memory_stays_bounded(tmp_path):
    profile = load_profile()
    (series,) = run_series([slice_field()], (31,), 3, True, tmp_path, workers=1, progress=False, profile=profile)
    p1, p2, p3 = series["passes"]
    assert all(p["completed"] for p in series["passes"]), [p["stop"] for p in series["passes"]]
    for p in (p2, p3):
        assert p["rows_mae_m"] <= 0.75 * p1["rows_mae_m"], (p1["rows_mae_m"], p["rows_mae_m"])
    assert p3["est_rows_mae_m"] != p1["est_rows_mae_m"]  # the memory changed what the rover did
    bound_cm = 100.0 * profile.learn.offset_bound_m
    assert all(0.0 <= p["memory_max_cm"] <= bound_cm + 1e-6 for p in series["passes"])
    assert p1["memory_max_cm"] > 0.5  # the first pass already learned something
    assert all(p["memory_max_deg"] == 0.0 for p in series["passes"])  # the profile learns no feed-forward
    assert p2["learning"].startswith("memory ") and "learned from 2 passes" in p2["learning"]
    assert p3["switches_per_m_rows"] <= 2.0 and not math.isnan(series["ceiling_m"])


def test_a_pair_drives_the_passes_the_learned_and_plain_series_share_once(tmp_path):
    """Pass 1 of --learn drives with a memory holding nothing: the plain series takes it (bench.learning._pair),
    and it is what the plain series driving it itself gives, figure for figure. Pass 2 drives with the offset
    pass 1 learned, so the plain series drives its own pass 2."""
    from bench.learning import _pair, _scenario, _series, _teach
    from bench.families import write_route_file

    profile = load_profile()
    spec = slice_field()
    path = _teach(profile, write_route_file(spec.route, tmp_path / "route.csv"), 31, str(tmp_path / "wp.csv"),
                  str(tmp_path / "path.csv"))
    scenario = _scenario(spec, tmp_path / "slice.toml")
    learned, plain = _pair(profile, "slice", path, scenario, 31, 2, str(tmp_path / "l"), str(tmp_path / "p"))
    alone = _series(profile, "slice", path, scenario, 31, 2, False, str(tmp_path / "alone"))
    assert [p.get("taken_from") for p in plain["passes"]] == ["learned series", None]
    assert learned["passes"][0]["memory_max_cm"] > 0.0 and learned["passes"][1]["learning"].startswith("memory ")
    for a, b in zip(plain["passes"], alone["passes"]):
        assert {k: v for k, v in a.items() if k not in ("wall_s", "taken_from")} == \
            {k: v for k, v in b.items() if k != "wall_s"}
    assert plain["ceiling_m"] == alone["ceiling_m"] and plain["est_ceiling_m"] == alone["est_ceiling_m"]
