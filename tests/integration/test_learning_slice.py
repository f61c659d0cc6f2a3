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
