"""The estimation benchmark's report pieces (bench/estimate.py), on hand-worked values. No sim passes."""

import pytest

from bench.estimate import _limits


def test_what_limits_the_rtk_fixed_figure_by_hand():
    res = {"receiver": {"rtk_fixed_sd_m": 0.01, "white_frac": 0.5, "error_tau_s": 5.0, "antenna_height_m": 2.46},
           "scenarios": {"rtk-fixed": {"tilt_rmse_deg": 0.12, "full": {"rmse_m": 0.0122}}}}
    text = "\n".join(_limits(res))
    # correlated part: 0.01 * sqrt(2 * 0.5) = 0.0100 m; tilt: 2.46 m * 0.12 deg = 2.46 * 0.0020944 = 0.00515 m;
    # together sqrt(0.0100^2 + 0.00515^2) = 0.01125 m
    assert "(0.0141 m radial RMS), 50% of its variance correlated over 5 s: that part alone is 0.0100 m" in text
    assert "moves the 2.46 m antenna by 0.0052 m. These two alone are 0.0112 m; the full filter reaches 0.0122 m." \
        in text
    assert _limits({"scenarios": {}}) == [] and _limits({**res, "scenarios": {}}) == []
