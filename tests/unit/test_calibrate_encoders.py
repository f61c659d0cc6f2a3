"""Encoder calibration: one revolution and measured-distance methods, with uncertainty and refusals (issue 6)."""

import numpy as np
import pytest

from teachrepeat.calibrate import FitRefused
from teachrepeat.calibrate.encoders import EncoderRun, fit_distance, fit_revolution

TRUE_L, TRUE_R = 1.9151 / 1024 * 1.012, 1.9151 / 1024 * 0.993


def runs(n=3, d=20.0, tape_sd=0.0, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        true_d = d + rng.normal(0, 0.3)  # nobody stops exactly on the mark
        out.append(EncoderRun(round(true_d + rng.normal(0, tape_sd), 3), int(true_d / TRUE_L), int(true_d / TRUE_R)))
    return out


def test_distance_recovers_each_wheel():
    fit = fit_distance(runs(tape_sd=0.005, seed=2), distance_sd_m=0.01)
    assert fit.left_m_per_count == pytest.approx(TRUE_L, rel=0.002)
    assert fit.right_m_per_count == pytest.approx(TRUE_R, rel=0.002)
    assert fit.left_m_per_count != fit.right_m_per_count
    assert 0 < fit.left_sd_frac < 0.005 and 0 < fit.right_sd_frac < 0.005
    assert len(fit.per_run_left) == 3 and fit.method == "distance"


def test_revolution_is_circumference_over_counts():
    fit = fit_revolution([EncoderRun(1.9151, 1024, 1024, 1.0), EncoderRun(1.9151, 2049, 2047, 2.0)], 1.9151)
    assert fit.left_m_per_count == pytest.approx(1.9151 / 1024, rel=1e-3)
    assert fit.right_m_per_count == pytest.approx(1.9151 / 1024, rel=1e-3)
    assert fit.left_sd_frac >= 0.01  # the circumference is taken on trust
    assert "on trust" in fit.notes[0]


def test_refuses_one_run():
    with pytest.raises(FitRefused, match="at least two"):
        fit_distance(runs(n=1))


def test_refuses_short_runs():
    with pytest.raises(FitRefused, match="shorter than 5 m"):
        fit_distance(runs(d=2.0))


def test_refuses_a_dead_and_a_backwards_encoder():
    r = runs()
    with pytest.raises(FitRefused, match="right encoder did not count"):
        fit_distance([EncoderRun(x.distance_m, x.left_counts, 0) for x in r])
    with pytest.raises(FitRefused, match="left encoder counted backwards.*swap its A and B"):
        fit_distance([EncoderRun(x.distance_m, -x.left_counts, x.right_counts) for x in r])


def test_refuses_runs_that_disagree():
    r = runs()
    r[1] = EncoderRun(r[1].distance_m * 1.05, r[1].left_counts, r[1].right_counts)
    with pytest.raises(FitRefused, match="runs disagree .*run 2"):
        fit_distance(r)


# -- every run range-checked, every gate failing on NaN (probe: a NaN distance passed every check) -----------
import math  # noqa: E402

from teachrepeat.calibrate.flows import count_change  # noqa: E402


def test_a_nan_distance_is_refused_naming_the_run():
    rs = runs()
    rs[1] = EncoderRun(math.nan, rs[1].left_counts, rs[1].right_counts)
    with pytest.raises(FitRefused, match=r"^encoder fit refused: run 2: distance nan m is not a run's length"):
        fit_distance(rs)


@pytest.mark.parametrize("bad", [math.inf, 0.0, -20.0, 501.0])
def test_an_impossible_distance_is_refused(bad):
    rs = runs()
    rs[0] = EncoderRun(bad, rs[0].left_counts, rs[0].right_counts)
    with pytest.raises(FitRefused, match=r"run 1: distance .* is not a run's length"):
        fit_distance(rs)


def test_counts_must_be_whole_and_turns_finite():
    with pytest.raises(FitRefused, match=r"run 1: left counts 10652.7 is not a whole number"):
        fit_distance([EncoderRun(20.0, 10652.7, 10638), EncoderRun(20.0, 10651, 10637)])
    with pytest.raises(FitRefused, match=r"run 1: nan revolutions"):
        fit_revolution([EncoderRun(1.9151, 1024, 1024, math.nan)], 1.9151)


def test_a_count_change_across_the_int32_wrap():
    # 2^31 - 3 -> -2^31 + 7 on the wire is 10 counts forward, not -4294967286.
    assert count_change(-(2**31) + 7, 2**31 - 3) == 10
    assert count_change(2**31 - 3, -(2**31) + 7) == -10
    assert count_change(10652, 0) == 10652
