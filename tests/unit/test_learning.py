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


# -- the learned offset of the reference ------------------------------------------------------

#: The offset alone (no articulation learned), no filter, no lead, no decay: each bin by hand. One standard
#: error asked of the first pass as of every later one (the profile's first_pass_se is tested on its own below).
OFFSET = replace(PLAIN, gain=0.0, offset_bound_m=0.05, window_passes=4.0, noise_sd_m=0.01, acted_m=0.005,
                 first_pass_se=1.0)


def test_the_first_pass_alone_must_stand_out_of_two_standard_errors():
    # The prior's 1 cm the only spread after one pass, its mean's variance 1e-4 m^2. Asked to stand out of 2
    # standard errors: 3 cm is kept 1 - 4 * 1e-4 / 0.03^2 = 5/9 of it (the reference moves 1.667 cm right, not
    # the 2.667 cm of one standard error); 2 cm is kept 1 - 4e-4 / 4e-4 = 0 (with one standard error 3/4).
    params = replace(OFFSET, first_pass_se=2.0)
    m0 = empty_memory(10.0, 1.0)
    e1 = np.where(np.arange(10) < 5, 0.03, 0.02)
    up = learn(m0, _errors(m0, e1), params, L1, L2, MAX_RAD)
    assert np.allclose(up.memory.offset_m[:5], -0.03 * 5.0 / 9.0, atol=1e-12)
    assert np.allclose(up.memory.offset_m[5:], 0.0, atol=1e-12)
    assert np.allclose(learn(m0, _errors(m0, e1), OFFSET, L1, L2, MAX_RAD).memory.offset_m[5:], -0.015, atol=1e-12)
    # From the second pass on (weight 2) one standard error again: the hand-worked second pass below, with the
    # first pass's 3 cm learned at 5/9 and pass 2 driven 1.667 cm right of the path and 1.333 cm left of it:
    # d2 = 0.01333 + 0.01667 = 0.03, the mean 0.03, no spread, the mean's variance 1e-4 / 4: kept 1 - 2.5e-5 / 9e-4.
    m1 = replace(up.memory, offset_m=np.full(10, -0.03 * 5.0 / 9.0), disturbance_m=np.full(10, 0.03))
    m2 = learn(m1, _errors(m1, np.full(10, 0.03) + m1.offset_m), params, L1, L2, MAX_RAD).memory
    assert np.allclose(m2.offset_m, -0.03 * (1.0 - 2.5e-5 / 9e-4), atol=1e-12) and np.allclose(m2.weight, 2.0)
    # A weight of 1.5 (a forgotten bin learning again) asks 1 + 3 * 0.5 = 2.5 variances of the mean.
    m_half = replace(m0, passes=1, disturbance_m=np.full(10, 0.03), weight=np.full(10, 0.5))
    up = learn(m_half, _errors(m_half, np.full(10, 0.03)), params, L1, L2, MAX_RAD)
    var_mean = (1e-4 + 1.5 * 0.0) / 1.5 / 1.5  # the mean unmoved, so no spread: the prior's over 1.5 passes, / 1.5
    assert np.allclose(up.memory.offset_m, -0.03 * (1.0 - 2.5 * var_mean / 0.03 ** 2), atol=1e-12)


def test_one_pass_of_a_steady_offset_is_learned_as_far_as_it_stands_out_of_the_noise():
    # 3 cm left, the prior's 1 cm of noise as the only spread after one pass: the mean 0.03 m has a
    # variance of 0.01^2 / 1; kept 1 - 1e-4 / 0.03^2 = 8/9 of it, so the reference moves 2.667 cm right.
    m0 = empty_memory(10.0, 1.0)
    up = learn(m0, _errors(m0, np.full(10, 0.03)), OFFSET, L1, L2, MAX_RAD)
    assert np.allclose(up.memory.offset_m, -0.03 * 8.0 / 9.0, atol=1e-12)
    assert np.allclose(up.memory.disturbance_m, 0.03) and np.allclose(up.memory.weight, 1.0)
    assert np.all(up.memory.articulation_rad == 0.0) and up.largest_offset_m == pytest.approx(0.026667, abs=1e-6)
    # A centimetre, no more than the noise: nothing stands out of it, nothing is learned.
    up = learn(m0, _errors(m0, np.full(10, 0.01)), OFFSET, L1, L2, MAX_RAD)
    assert np.all(up.memory.offset_m == 0.0)


def test_the_second_pass_averages_what_the_first_saw_with_what_it_would_have_had_without_the_offset():
    m0 = empty_memory(10.0, 1.0)
    m1 = learn(m0, _errors(m0, np.full(10, 0.03)), OFFSET, L1, L2, MAX_RAD).memory
    # Pass 2, driven 2.667 cm right of the path, is 0.5 cm left: without the offset it would have been
    # d2 = 0.005 + 0.026667 = 0.031667. Mean of 2 passes 0.030833; their spread (biased) 0.5 * 0.5 * (d2 - 0.03)^2
    # = 6.944e-7; one pass's variance (1e-4 + 2 * 6.944e-7) / 2 = 5.0694e-5, the mean's half of it, 2.5347e-5:
    # kept 1 - 2.5347e-5 / 0.030833^2 = 0.973338, the offset -0.030011 m.
    up = learn(m1, _errors(m1, np.full(10, 0.005)), OFFSET, L1, L2, MAX_RAD)
    d2 = 0.005 + 0.03 * 8.0 / 9.0
    mean = 0.5 * (0.03 + d2)
    var_mean = (1e-4 + 2.0 * 0.25 * (d2 - 0.03) ** 2) / 4.0
    want = -mean * (1.0 - var_mean / mean ** 2)
    assert want == pytest.approx(-0.030011, abs=1e-6)
    assert np.allclose(up.memory.offset_m, want, atol=1e-12) and np.allclose(up.memory.weight, 2.0)


def test_errors_that_change_sign_from_pass_to_pass_are_not_learned():
    # The row limit cycle: another phase every pass. +2 cm then -2 cm without the offset: the mean is 0,
    # nothing is learned. (Driven 1.5 cm right of the path, pass 2 is 3.5 cm right: worse than pass 1's 2 cm;
    # the margin is opened here so that the average, not the forgetting, is what is tested.)
    params = replace(OFFSET, worse_margin_m=1.0)
    m0 = empty_memory(10.0, 1.0)
    m1 = learn(m0, _errors(m0, np.full(10, 0.02)), params, L1, L2, MAX_RAD).memory
    assert np.allclose(m1.offset_m, -0.015)
    up = learn(m1, _errors(m1, np.full(10, -0.02) + m1.offset_m), params, L1, L2, MAX_RAD)
    assert np.allclose(up.memory.disturbance_m, 0.0, atol=1e-15) and np.allclose(up.memory.offset_m, 0.0, atol=1e-15)


def test_the_offset_s_bound_is_never_exceeded():
    m = empty_memory(10.0, 1.0)
    for _ in range(6):
        m = learn(m, _errors(m, np.full(10, 0.4) + m.offset_m), OFFSET, L1, L2, MAX_RAD).memory
        assert np.max(np.abs(m.offset_m)) <= OFFSET.offset_bound_m
    assert np.allclose(m.offset_m, -OFFSET.offset_bound_m)


def test_a_disturbance_that_has_gone_is_forgotten():
    # Four passes of 3 cm left (the window's 4), then the patch dries: the pass driven ~2.9 cm right of the
    # path is that far right, worse than the last pass's ~0.1 cm: the offset, the mean and their weight halve.
    m = empty_memory(10.0, 1.0)
    for _ in range(4):
        m = learn(m, _errors(m, np.full(10, 0.03) + m.offset_m), OFFSET, L1, L2, MAX_RAD).memory
    assert np.allclose(m.disturbance_m, 0.03) and np.allclose(m.weight, 4.0) and np.all(m.offset_m < -0.028)
    o4 = m.offset_m.copy()
    m = learn(m, _errors(m, m.offset_m), OFFSET, L1, L2, MAX_RAD).memory  # d = 0 now
    assert np.allclose(m.offset_m, 0.5 * o4) and np.allclose(m.disturbance_m, 0.015) and np.allclose(m.weight, 2.0)
    # The next pass, better than that one, is learned from: d = 0 weighs a third beside the halved mean.
    m = learn(m, _errors(m, m.offset_m), OFFSET, L1, L2, MAX_RAD).memory
    assert np.allclose(m.disturbance_m, 0.01) and np.allclose(m.weight, 3.0)


def test_where_the_offset_acted_and_the_pass_got_worse_it_shrinks():
    m0 = empty_memory(10.0, 1.0)
    m1 = learn(m0, _errors(m0, np.full(10, 0.03)), OFFSET, L1, L2, MAX_RAD).memory
    # Bins 0-4 4 cm worse than pass 1's 3 cm (beyond the 5 mm margin), bins 5-9 better.
    e2 = np.where(np.arange(10) < 5, 0.07, 0.005)
    up = learn(m1, _errors(m1, e2), OFFSET, L1, L2, MAX_RAD)
    assert up.forgotten_bins == 5
    assert np.allclose(up.memory.offset_m[:5], 0.5 * m1.offset_m[:5])  # forget_share 0.5 of it
    assert np.allclose(up.memory.weight[:5], 0.5) and np.allclose(up.memory.disturbance_m[:5], 0.015)
    assert np.all(np.abs(up.memory.offset_m[5:]) > np.abs(m1.offset_m[5:]))  # the rest learned on


def test_the_tracker_is_shown_the_rover_moved_right_by_the_offset():
    # The path heading north (pi/2 from east): its left is west. An offset of 2 cm left shows the law the
    # rover 2 cm east (right) of where it is, and 2 cm further right of the path.
    from teachrepeat.control.trackers import TrackInput
    from teachrepeat.path import Projection
    from teachrepeat.runtime.learner import LearningTracker, PassLearner

    seen = []

    class Law:
        def track(self, inp, path, memory):
            seen.append(inp)
            return None, memory

    m = replace(empty_memory(10.0, 1.0), passes=1, offset_m=np.full(10, 0.02))
    tracker = LearningTracker(Law(), PassLearner(m, OFFSET, L1, L2, MAX_RAD, None))
    pr = Projection(3, 5.0, 0.01, math.pi / 2, 0.0, "row-1")
    tracker.track(TrackInput(100.0, 200.0, math.pi / 2, 1.0, 0.0, pr), None, None)
    inp = seen[0]
    assert inp.easting_m == pytest.approx(100.02) and inp.northing_m == pytest.approx(200.0)
    assert inp.projection.cross_track_m == pytest.approx(-0.01) and inp.feed_forward_rad == 0.0
