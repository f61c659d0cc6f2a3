"""The learning benchmark's summaries (bench/learning.py): the plain series on one seed, read like with like.

Hand-made series, no pass driven: per_field's median over seeds, the 'worse than pass 1' counts of the learned
series over every seed and over the plain seeds alone, and the honest ceiling over the plain series' own pass 1.
"""

from __future__ import annotations

import pytest

from bench.learning import PLAIN_SEEDS, SEEDS, _targets, per_field, summarise


def _series(field: str, seed: int, learn: bool, rows, exits, ceiling=0.01) -> dict:
    passes = [{"pass": k + 1, "completed": True, "stop": "", "rows_mae_m": r, "exit_max_m": x, "turns_mae_m": r,
               "rows_p95_m": r, "switches_per_m_rows": 0.5, "end_true_m": 0.1, "est_rows_mae_m": r,
               "est_exit_max_m": x, "memory_max_deg": 0.0, "memory_max_cm": 1.0 if learn else 0.0}
              for k, (r, x) in enumerate(zip(rows, exits))]
    return {"field": field, "seed": seed, "learn": learn, "passes": passes, "ceiling_m": ceiling,
            "ceiling_exit_m": 2 * ceiling, "est_ceiling_m": ceiling}


def test_the_plain_series_drive_the_first_seed_alone_by_default():
    assert PLAIN_SEEDS == 1 and SEEDS[:PLAIN_SEEDS] == (31,)


def test_the_worse_count_of_the_learned_series_on_the_plain_seed_alone_stands_beside_the_plain_count():
    # Seed 31's pass 2 is 10 % worse than its pass 1 (0.022 / 0.020); seeds 32 and 33 are better, so the median
    # over the three seeds (0.020, 0.018, 0.016 at pass 2: 0.018 over 0.020) is not worse: 0 of 1 over every seed,
    # 1 of 1 on seed 31 alone, like the plain series of seed 31 (0.021 / 0.020 = 1.05 is not beyond 5 %, its exit
    # 0.050 / 0.040 = 1.25 is).
    learned = [_series("f", 31, True, [0.020, 0.022, 0.015], [0.04, 0.03, 0.02]),
               _series("f", 32, True, [0.020, 0.018, 0.014], [0.04, 0.03, 0.02]),
               _series("f", 33, True, [0.020, 0.016, 0.013], [0.04, 0.03, 0.02])]
    plain = [_series("f", 31, False, [0.020, 0.021, 0.020], [0.04, 0.05, 0.04], ceiling=0.012)]
    fields = per_field(learned, 3)
    assert fields[0]["rows_mae_m"] == [0.020, 0.018, 0.014] and fields[0]["worst_later"] == pytest.approx(0.9)
    same = per_field([r for r in learned if r["seed"] == 31], 3)
    s = summarise(fields, [], per_field(plain, 3), same)
    assert s["fields_worse_than_pass1"] == 0 and s["same_seeds_fields_worse_than_pass1"] == 1
    assert s["plain_fields_worse_than_pass1"] == 1
    # The ceiling over the plain series' own pass 1: 0.012 / 0.020 (rows), 0.024 / 0.04 (exit).
    assert s["median_ceiling_rows_ratio"] == pytest.approx(0.6) and s["median_ceiling_exit_ratio"] == pytest.approx(0.6)
    row = [t for t in _targets(s, (31,)) if "worse" in t[0]][0]
    assert row[1] and row[2] == "0 of 1 fields; on seed 31 alone 1 of 1" and row[3] == "1 of 1 fields (on seed 31)"


@pytest.mark.parametrize("argv, says", [(["--passes", "1"], "--passes 1: at least 2"),
                                        (["--workers", "0"], "must be at least 1, got 0"),
                                        (["--nominal", "-1"], "0 or more")])
def test_a_bench_that_could_not_give_its_figures_is_refused_before_any_pass(argv, says, capsys):
    from bench.learning import main

    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2 and says in capsys.readouterr().err
