"""The learning law of ``repeat --learn`` (control/learning.py) against hand-worked updates, its bound, its
forgetting, and the memory file (learnio.py): the round trip and the refusal of another's memory."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from teachrepeat.control.learning import (LearnParams, Memory, PassErrors, agree, ahead_error_m, binned,
                                          empty_memory, learn, q_filter, shrink)
from teachrepeat.errors import InputFileError, OutputRefused
from teachrepeat.learnio import Owner, check_memory_output, memory_file, read_memory, start_memory, write_memory

L1 = L2 = 0.91
MAX_RAD = math.radians(45.0)
#: No filter, no lead, no decay, no dead zone: each bin learns from its own error alone (hand-workable).
PLAIN = LearnParams(gain=0.5, q_filter_m=0.05, lookahead_m=2.0, lead_m=0.0, bound_share=0.15, bin_m=1.0,
                    decay=0.0, forget_share=0.5, acted_deg=0.2, worse_margin_m=0.005, dead_zone_m=0.0)


def _errors(memory: Memory, e_m: np.ndarray, stopped_at_m=None) -> PassErrors:
    """One sample at each bin's centre."""
    return PassErrors(memory.s_m.copy(), np.asarray(e_m, dtype=float), stopped_at_m)


def _two_passes(e1, e2, params=PLAIN, n=10):
    m0 = empty_memory(n * params.bin_m, params.bin_m)
    m1 = learn(m0, _errors(m0, e1), params, L1, L2, MAX_RAD).memory
    return m1, learn(m1, _errors(m1, e2), params, L1, L2, MAX_RAD)


def test_the_first_pass_only_records_its_error():
    m0 = empty_memory(10.0, 1.0)
    up = learn(m0, _errors(m0, np.full(10, 0.04)), PLAIN, L1, L2, MAX_RAD)
    assert np.all(up.memory.articulation_rad == 0.0)  # nothing two passes agree on yet
    assert np.allclose(up.memory.error_m, 0.04) and up.memory.passes == 1


def test_one_iteration_on_a_steady_offset_by_hand():
    # A steady 4 cm left, then 3 cm left: they agree on 3 cm; slope 0, so the error L ahead is 3 cm.
    # kappa = -2 * 0.03 / 2^2 = -0.015 1/m; for l1 = l2 = 0.91 the articulation is 2 atan(0.91 kappa)
    # = -0.027298 rad; half of it (gain 0.5) = -0.013649 rad (-0.782 degrees), to the right.
    _, up = _two_passes(np.full(10, 0.04), np.full(10, 0.03))
    want = 0.5 * 2.0 * math.atan(0.91 * -0.015)
    assert want == pytest.approx(-0.013649, abs=1e-6)
    assert np.allclose(up.memory.articulation_rad, want, atol=1e-9)
    assert up.memory.passes == 2 and up.learned_bins == 10 and up.forgotten_bins == 0


def test_errors_that_disagree_are_not_learned():
    # The row limit cycle: another phase every pass. Left then right: nothing learned.
    _, up = _two_passes(np.full(10, 0.04), np.full(10, -0.04))
    assert np.all(up.memory.articulation_rad == 0.0)


def test_the_dead_zone_keeps_a_centimetre_out():
    params = replace(PLAIN, dead_zone_m=0.01)
    _, up = _two_passes(np.full(10, 0.008), np.full(10, 0.009), params)
    assert np.all(up.memory.articulation_rad == 0.0)
    _, up = _two_passes(np.full(10, 0.04), np.full(10, 0.03), params)  # 3 cm less 1: 2 cm learned
    assert np.allclose(up.memory.articulation_rad, 0.5 * 2.0 * math.atan(0.91 * -2.0 * 0.02 / 4.0), atol=1e-9)


def test_the_slope_term_and_the_lead_by_hand():
    # e rising 1 cm per metre: e + L de/ds at s is e(s) + 2 * 0.01. With lead 2 m, bin i learns from bin i + 2.
    e = 0.01 * np.arange(10.0)
    p = ahead_error_m(e, 1.0, 2.0)
    assert p[4] == pytest.approx(0.04 + 0.02)
    params = replace(PLAIN, lead_m=2.0)
    _, up = _two_passes(e, e, params)
    ahead = 0.06 + 0.02  # p at bin 6 (= 4 + 2)
    assert up.memory.articulation_rad[4] == pytest.approx(0.5 * 2.0 * math.atan(0.91 * -2.0 * ahead / 4.0), abs=1e-9)


def test_the_bound_is_never_exceeded():
    # A huge repeated error, many passes: the memory saturates at bound_share of the hinge's range, no more.
    params = replace(PLAIN, gain=1.0)
    m = empty_memory(10.0, 1.0)
    bound = params.bound_share * MAX_RAD
    for _ in range(8):
        up = learn(m, _errors(m, np.full(10, 0.9)), params, L1, L2, MAX_RAD)
        m = up.memory
        assert np.max(np.abs(m.articulation_rad)) <= bound + 1e-12
    assert np.max(np.abs(m.articulation_rad)) == pytest.approx(bound)
    assert up.bound_rad == pytest.approx(math.radians(6.75))


def test_a_pass_worse_where_the_memory_acted_shrinks_that_part():
    m1, up = _two_passes(np.full(10, 0.04), np.full(10, 0.03))
    u2 = up.memory.articulation_rad.copy()
    # Pass 3: bins 0-4 got worse (3 cm -> 5 cm, more than the 5 mm margin), bins 5-9 better.
    e3 = np.where(np.arange(10) < 5, 0.05, 0.02)
    up3 = learn(up.memory, _errors(up.memory, e3), PLAIN, L1, L2, MAX_RAD)
    u3 = up3.memory.articulation_rad
    assert up3.forgotten_bins == 5
    assert np.allclose(u3[:5], 0.5 * u2[:5], atol=1e-9)  # shrunk by forget_share, not learned from
    # Bin 5's error L ahead turns negative with the step down beside it (the slope term): it disagrees with
    # the pass before and is left as it was; bins 6-9 learned on.
    assert u3[5] == u2[5] and np.all(np.abs(u3[6:]) > np.abs(u2[6:]))


def test_decay_forgets_slowly_where_nothing_more_is_learned():
    params = replace(PLAIN, decay=0.1)
    m1, up = _two_passes(np.full(10, 0.04), np.full(10, 0.03), params)
    up3 = learn(up.memory, _errors(up.memory, np.full(10, -0.02)), params, L1, L2, MAX_RAD)  # disagrees: no learning
    assert np.allclose(up3.memory.articulation_rad, 0.9 * up.memory.articulation_rad, atol=1e-12)


def test_a_stopped_pass_learns_only_what_it_drove_before_the_stop():
    params = replace(PLAIN, lead_m=1.0, q_filter_m=0.5)
    m = empty_memory(20.0, 1.0)
    m = replace(m, error_m=np.full(20, 0.04))
    up = learn(m, PassErrors(m.s_m[:12].copy(), np.full(12, 0.04), stopped_at_m=11.5), params, L1, L2, MAX_RAD)
    # Driven up to s + w/2 <= 11.5 - 2 * 0.5 = 10.5 (bins 0-9), and learnable where the bin lead_m = 1 m
    # ahead was driven too: bins 0-8.
    changed = up.memory.articulation_rad != 0.0
    assert changed[:9].all() and not changed[9:].any()
    assert np.allclose(up.memory.error_m[12:], 0.04)  # not driven: the last learned error kept


def test_q_filter_is_a_normalised_gaussian_over_what_was_driven():
    x = np.array([1.0, 1.0, 1.0, 0.0, 0.0])
    valid = np.array([True, True, True, False, False])
    y = q_filter(x, valid, 1.0)
    assert np.allclose(y[:3], 1.0)  # an edge of what was driven is not pulled to 0 by what was not
    assert np.isnan(q_filter(x, np.zeros(5, bool), 1.0)).all()
    assert agree(np.array([0.03, 0.03, -0.02]), np.array([0.05, -0.01, -0.04])).tolist() == [0.03, 0.0, -0.02]
    assert shrink(np.array([0.03, -0.005]), 0.01).tolist() == pytest.approx([0.02, 0.0])


def test_binning_averages_each_bin():
    m = empty_memory(3.0, 1.0)
    e, driven = binned(m, PassErrors(np.array([0.2, 0.7, 2.5]), np.array([0.01, 0.03, -0.02])))
    assert e[0] == pytest.approx(0.02) and math.isnan(e[1]) and e[2] == pytest.approx(-0.02)
    assert driven.tolist() == [True, False, True]


# -- the memory's file ----------------------------------------------------------------------

OWNER = Owner("field.csv", "a" * 64, "forward", "mpr", "b" * 64, "preview")


def test_the_memory_file_round_trip(tmp_path):
    _, up = _two_passes(np.full(10, 0.04), np.full(10, 0.03))
    f = tmp_path / "field.learned.csv"
    write_memory(f, up.memory, OWNER, (("run1.csv", "c" * 64), ("run2.csv", "d" * 64)), PLAIN, up.bound_rad)
    stored = read_memory(f, OWNER, 10.0)
    assert stored.memory.passes == 2 and stored.learned_from == (("run1.csv", "c" * 64), ("run2.csv", "d" * 64))
    assert np.allclose(stored.memory.articulation_rad, up.memory.articulation_rad, atol=1e-8)
    assert np.allclose(stored.memory.error_m, up.memory.error_m, atol=1e-6)
    text = f.read_text()
    assert text.startswith("# teachrepeat learned v1\n") and "# path_sha256: " + "a" * 64 in text
    assert "# bound_deg: 6.75" in text and "# parameters: [learn] gain = 0.5" in text  # PLAIN's gain


@pytest.mark.parametrize("field,value,what", [("path_sha256", "e" * 64, "another path"),
                                              ("direction", "reverse", "the path driven the other way"),
                                              ("rover_sha256", "f" * 64, "another rover"),
                                              ("tracker", "paper", "another tracking law")])
def test_another_path_s_or_rover_s_memory_is_refused_in_one_line(tmp_path, field, value, what):
    m = empty_memory(10.0, 1.0)
    f = tmp_path / "field.learned.csv"
    write_memory(f, m, replace(OWNER, **{field: value}), (), PLAIN, 0.1)
    with pytest.raises(InputFileError) as ei:
        read_memory(f, OWNER, 10.0)
    msg = str(ei.value)
    assert "\n" not in msg and f"a memory of {what}" in msg and "--forget" in msg
    assert ei.value.exit_code == 2
    # --forget starts a new one, whoever's the file is.
    assert start_memory(f, OWNER, 10.0, PLAIN, forget=True).memory.passes == 0


def test_a_file_that_is_not_a_memory_is_never_written_over_without_force(tmp_path):
    f = tmp_path / "field.learned.csv"
    f.write_text("my notes\n")
    with pytest.raises(OutputRefused) as ei:
        check_memory_output(f, force=False)
    assert "is not a field memory" in str(ei.value) and ei.value.exit_code == 2
    check_memory_output(f, force=True)
    write_memory(f, empty_memory(10.0, 1.0), OWNER, (), PLAIN, 0.1)
    check_memory_output(f, force=False)  # a memory: the pass may update it


def test_the_memory_lives_beside_the_path_one_per_direction():
    assert memory_file("x/field.csv").as_posix() == "x/field.learned.csv"
    assert memory_file("x/field.csv", reverse=True).as_posix() == "x/field.reverse.learned.csv"


def test_the_report_s_turn_exit_maximum_by_hand():
    from teachrepeat.report.passes import exit_max_m

    s = np.array([0.0, 5.0, 10.0, 11.0, 12.0, 14.0, 15.5, 20.0])
    e = np.array([0.50, 0.01, 0.02, 0.03, 0.04, 0.06, 0.30, 0.02])
    seg = ["row-1", "row-1", "turn-1", "turn-1", "row-2", "row-2", "row-2", "row-2"]
    # The turn ends at s = 11 (its farthest sample): rows within (11, 16] are 12, 14, 15.5 -> 0.30.
    assert exit_max_m(s, e, seg) == pytest.approx(0.30)
    assert exit_max_m(s, e, seg, window_m=3.0) == pytest.approx(0.06)
    assert math.isnan(exit_max_m(s[:2], e[:2], seg[:2]))
