"""bench/loop_cost.py: the figures of a quick measurement are all there, add up, and are within loose bounds.

The targets (a sensing tick of the loop <= 0.35 ms, a pass >= 40x real time) are the benchmark's to hold on
the machine it names; this only checks that the measurement measures (bounds a shared, loaded 2-core machine
meets with room: a tenth of the target speed, ten times the target cost).
"""

from __future__ import annotations

import math

import pytest

from bench import loop_cost

PARTS = ("estimator", "projection", "tracker", "codec", "runlog", "sim_split", "other")


@pytest.fixture(scope="module")
def quick():
    return loop_cost.measure(quick=True)


def test_every_key_is_a_finite_float_with_its_unit(quick):
    keys = {"loop_ms_per_tick", "sim_ms_per_tick", "sim_speed_x_realtime", "ticks", "sim_s", "pass_cpu_s",
            "timing_overhead_ms_per_tick"} | {f"{p}_ms_per_tick" for p in PARTS}
    assert set(quick) == keys
    assert all(isinstance(v, float) and math.isfinite(v) for v in quick.values())


def test_the_pass_is_the_demo_pass_and_its_figures_are_within_loose_bounds(quick):
    # The demo route (56 m) at 1.2 m/s with its turn: 80-95 s simulated, 50 sensing ticks a second.
    assert 80.0 < quick["sim_s"] < 95.0
    assert 45.0 < quick["ticks"] / quick["sim_s"] < 52.0
    assert 0.01 < quick["loop_ms_per_tick"] < 3.5
    assert 0.01 < quick["sim_ms_per_tick"] < 2.0
    assert quick["sim_speed_x_realtime"] > 4.0
    assert all(quick[f"{p}_ms_per_tick"] >= 0.0 for p in PARTS if p != "other")
    assert quick["estimator_ms_per_tick"] > 0.0 and quick["codec_ms_per_tick"] > 0.0


def test_the_split_adds_up_to_the_pass(quick):
    """With one pass the split is of the same CPU time: loop plus simulator, per tick, times the ticks."""
    total_ms = sum(quick[f"{p}_ms_per_tick"] for p in PARTS) * quick["ticks"]
    assert total_ms == pytest.approx(quick["pass_cpu_s"] * 1000.0, rel=1e-6)
    assert quick["loop_ms_per_tick"] + quick["sim_ms_per_tick"] == pytest.approx(
        quick["pass_cpu_s"] * 1000.0 / quick["ticks"], rel=1e-6)
    assert quick["sim_speed_x_realtime"] == pytest.approx(quick["sim_s"] / quick["pass_cpu_s"], rel=1e-9)
