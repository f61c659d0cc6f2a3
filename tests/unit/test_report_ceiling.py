"""The learnable ceiling (issue 30): what repeats across passes, against a hand-worked case."""

from __future__ import annotations

import numpy as np
import pytest

from teachrepeat.report.ceiling import exit_mask, learnable_ceiling, resample

# A path of 10 grid points 1 m apart: row-1 at s = 0..2, turn-1 at 3..4, row-2 at 5..9.
GRID = np.arange(10.0)
SEG = ["row-1"] * 3 + ["turn-1"] * 2 + ["row-2"] * 5


def test_resample_interpolates_in_s_order_and_leaves_what_was_not_driven_nan():
    got = resample([2.0, 0.0, 1.0, 1.0], [0.2, 0.0, 0.05, 0.1], [0.0, 0.5, 1.0, 1.5, 3.0])
    np.testing.assert_allclose(got[:4], [0.0, 0.05, 0.1, 0.15])  # the later of the two at s = 1 counts
    assert np.isnan(got[4])


def test_the_exits_are_the_first_metres_of_a_row_after_a_turn():
    np.testing.assert_array_equal(np.flatnonzero(exit_mask(GRID, SEG, 2.0)), [5, 6])  # row-1 follows no turn


def test_two_passes_by_hand():
    # Pass A: +0.02 everywhere on the rows, +0.10 at the turn's exit (s = 5);
    # pass B: +0.04 on row-1, 0.00 on row-2, -0.02 at the exit.
    a = np.array([0.02, 0.02, 0.02, 0.0, 0.0, 0.10, 0.02, 0.02, 0.02, 0.02])
    b = np.array([0.04, 0.04, 0.04, 0.0, 0.0, -0.02, 0.00, 0.00, 0.00, 0.00])
    c = learnable_ceiling([(GRID, a), (GRID, b)], GRID, SEG, exit_m=2.0)
    # Rows: |a| sums 0.06 + 0.10 + 0.08 = 0.24, |b| 0.12 + 0.02 = 0.14, over 16 points: 0.02375.
    assert c.rows_mae_m == pytest.approx(0.38 / 16)
    # The mean: 0.03 on row-1, 0.04 at s = 5, 0.01 on s = 6..9; residuals +-0.01 on rows except +-0.06 at s = 5:
    # (14 x 0.01 + 2 x 0.06) / 16 = 0.01625.
    np.testing.assert_allclose(c.repeated_m[[0, 5, 6]], [0.03, 0.04, 0.01])
    assert c.ceiling_rows_mae_m == pytest.approx(0.26 / 16)
    assert c.exit_max_m == pytest.approx(0.10) and c.ceiling_exit_max_m == pytest.approx(0.06)
    assert c.repeated_fraction == pytest.approx(1.0 - 0.26 / 0.38)


def test_an_error_the_same_on_every_pass_is_all_learnable_and_points_not_all_reached_do_not_count():
    e = 0.05 * np.sin(GRID)
    short_s = GRID[:8]  # the third pass stopped at s = 7
    c = learnable_ceiling([(GRID, e), (GRID, e), (short_s, e[:8])], GRID, SEG)
    assert c.ceiling_rows_mae_m == pytest.approx(0.0, abs=1e-15) and c.repeated_fraction == pytest.approx(1.0)
    assert c.rows_mae_m == pytest.approx(np.mean(np.abs(e[[0, 1, 2, 5, 6, 7]])))
    assert np.isnan(c.repeated_m[8])


def test_one_pass_is_refused():
    with pytest.raises(ValueError, match="at least two passes"):
        learnable_ceiling([(GRID, GRID)], GRID, SEG)
