"""Pot calibration fit: the corrected cosine rule, the joint piecewise fit and its refusals (issue 6)."""

import math

import numpy as np
import pytest

from teachrepeat.calibrate import FitRefused
from teachrepeat.calibrate.pot import (PotPoint, articulation_from_z_deg, fit_pot, z_from_articulation_m)
from teachrepeat.errors import EXIT_FIT

L1 = L2 = 0.91
CENTRE, LEFT, RIGHT = 496.4, 0.1941, 0.1898


def true_angle(adc):
    return -(adc - CENTRE) * (LEFT if adc < CENTRE else RIGHT)


def points(tape_sd=0.0, angle=False, seed=0, sides=("left", "right"), steps=11):
    rng = np.random.default_rng(seed)
    out = [PotPoint("straight", CENTRE + rng.normal(0, 0.2), angle_deg=0.0)]
    for side in sides:
        for k in range(1, steps + 1):
            adc = CENTRE + (-20 * k if side == "left" else 20 * k)
            g = true_angle(adc)
            if abs(g) > 45:
                break
            if angle:
                out.append(PotPoint(side, adc, angle_deg=abs(g) + rng.normal(0, tape_sd)))
            else:
                out.append(PotPoint(side, adc, z_m=float(z_from_articulation_m(g, L1, L2)) + rng.normal(0, tape_sd)))
    return out


def test_cosine_rule_corrected_form():
    # Straight: Z = l1 + l2 -> 0; the paper's misprinted '+' / 'l1^2 l2^2' would not give that.
    assert articulation_from_z_deg(1.82, L1, L2) == pytest.approx(0.0, abs=1e-6)
    # An isosceles hinge: Z = 2 L cos(gamma / 2).
    for g in (5.0, 20.0, 45.0):
        z = 2 * 0.91 * math.cos(math.radians(g) / 2)
        assert articulation_from_z_deg(z, L1, L2) == pytest.approx(g, abs=1e-9)
    # Tape error past straight clips to 0, never NaN.
    assert articulation_from_z_deg(1.83, L1, L2) == 0.0
    # Unequal lengths: the law of cosines directly.
    l1, l2, g = 0.8, 1.1, math.radians(30.0)
    z = math.sqrt(l1 * l1 + l2 * l2 - 2 * l1 * l2 * math.cos(math.pi - g))
    assert articulation_from_z_deg(z, l1, l2) == pytest.approx(30.0, abs=1e-9)


def test_exact_data_recovers_the_answer():
    fit = fit_pot(points(), L1, L2)
    assert fit.centre_count == pytest.approx(CENTRE, abs=0.3)
    assert fit.left_slope_deg_per_count == pytest.approx(LEFT, rel=1e-3)
    assert fit.right_slope_deg_per_count == pytest.approx(RIGHT, rel=1e-3)
    assert fit.rms_deg < 0.2 and fit.n_left >= 10 and fit.n_right >= 10
    assert len(fit.points) == len(points())
    # left is positive and the reading falls turning left
    assert fit.articulation_deg(CENTRE - 100) > 0 > fit.articulation_deg(CENTRE + 100)


def test_angles_with_gauge_noise():
    fit = fit_pot(points(tape_sd=0.2, angle=True, seed=3), L1, L2)
    assert fit.method == "angles"
    assert abs(fit.centre_count - CENTRE) < 2.0
    assert fit.left_slope_deg_per_count == pytest.approx(LEFT, rel=0.01)
    assert fit.right_slope_deg_per_count == pytest.approx(RIGHT, rel=0.01)


def test_tape_noise_within_its_own_uncertainty():
    fit = fit_pot(points(tape_sd=0.0025, seed=5), L1, L2, tape_sd_m=0.0025)
    assert fit.method == "cosine rule"
    assert abs(fit.left_slope_deg_per_count - LEFT) < 3 * fit.left_slope_sd + 1e-4
    assert abs(fit.right_slope_deg_per_count - RIGHT) < 3 * fit.right_slope_sd + 1e-4
    assert abs(fit.centre_count - CENTRE) < 3 * fit.centre_sd_count + 0.5


def test_refuses_one_side_only():
    with pytest.raises(FitRefused, match="left only") as e:
        fit_pot(points(sides=("left",)), L1, L2)
    assert e.value.exit_code == EXIT_FIT


def test_refuses_too_few_points():
    with pytest.raises(FitRefused, match="too few points .*2 right"):
        fit_pot(points(steps=2), L1, L2)


def test_refuses_a_bad_point_and_says_which():
    pts = points(angle=True)
    bad = pts[5]
    pts[5] = PotPoint(bad.side, bad.adc, angle_deg=bad.angle_deg + 6.0)
    with pytest.raises(FitRefused, match="point 6 .*re-measure"):
        fit_pot(pts, L1, L2)


def test_refuses_large_rms():
    # Every reading 1.3 degrees off, alternately: no single point is past 2.5, the whole is past 1 RMS.
    pts = [p if p.side == "straight" else PotPoint(p.side, p.adc, angle_deg=p.angle_deg + 1.3 * (-1) ** i)
           for i, p in enumerate(points(angle=True))]
    with pytest.raises(FitRefused, match="RMS residual 1.[0-9]+ deg is over 1 deg"):
        fit_pot(pts, L1, L2)


def test_refuses_swapped_sides():
    pts = [PotPoint({"left": "right", "right": "left"}.get(p.side, p.side), p.adc, p.z_m, p.angle_deg)
           for p in points(angle=True)]
    with pytest.raises(FitRefused, match="swapped|other side"):
        fit_pot(pts, L1, L2)


# -- every sample range-checked, every gate failing on NaN (probe: one NaN ADC was accepted) -----------------
from hypothesis import given, settings, strategies as st  # noqa: E402

from teachrepeat.calibrate.pot import check_points  # noqa: E402


def test_a_nan_reading_is_refused_naming_the_point():
    pts = points()
    pts[1] = PotPoint("left", math.nan, z_m=pts[1].z_m)  # the probe's pot_bad_nan.csv: row 2's ADC 'nan'
    with pytest.raises(FitRefused) as e:
        fit_pot(pts, L1, L2)
    assert str(e.value) == ("pot fit refused: point 2 (left): ADC nan is not a reading the 10-bit pot ADC gives "
                            "(0-1023); redo that step or drop the row")
    assert e.value.exit_code == EXIT_FIT


@pytest.mark.parametrize("adc, ok", [(0.0, True), (1023.0, True), (-0.1, False), (1023.1, False),
                                     (math.inf, False), (-math.inf, False)])
def test_the_adc_range_is_a_10_bit_adcs(adc, ok):
    pt = [PotPoint("left", adc, z_m=1.8)]
    if ok:
        check_points(pt, L1, L2)
    else:
        with pytest.raises(FitRefused, match=r"point 1 \(left\): ADC .* gives \(0-1023\)"):
            check_points(pt, L1, L2)


def test_a_nan_or_impossible_angle_is_refused():
    pts = points(angle=True)
    for bad in (math.nan, 91.0):
        pts[3] = PotPoint(pts[3].side, pts[3].adc, angle_deg=bad)
        with pytest.raises(FitRefused, match=r"point 4 \(left\): angle .* is not an articulation"):
            fit_pot(pts, L1, L2)


def test_the_residual_gates_fail_on_nan(monkeypatch):
    # A NaN that gets past the input checks (here: planted in the model's Z) must fail the gates,
    # not pass them as `nan > limit` did.
    import teachrepeat.calibrate.pot as pot

    real = pot.dz_dgamma_m_per_deg
    monkeypatch.setattr(pot, "dz_dgamma_m_per_deg", lambda g, l1, l2: real(g, l1, l2) * math.nan)
    with pytest.raises(FitRefused, match=r"pot fit refused: point \d+ .* is \+nan deg off the fit"):
        fit_pot(points(), L1, L2)


@settings(max_examples=60, deadline=None)
@given(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.just(math.nan)))
def test_check_points_passes_only_readings_an_adc_gives(adc):
    try:
        check_points([PotPoint("right", adc, z_m=1.8)], L1, L2)
    except FitRefused as exc:
        assert not (0.0 <= adc <= 1023.0) and "point 1 (right)" in str(exc)
    else:
        assert 0.0 <= adc <= 1023.0
