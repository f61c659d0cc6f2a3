"""The estimator on the simulated rover: whole passes through the loop, errors against the simulator's truth
(since issue 3).

Looser versions of the benchmark's targets (bench/estimate.py holds the exact
ones), so that a regression fails CI. One taught path for the module; each
pass is recorded at every loop tick (50 Hz) beside the true pose.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from teachrepeat.logs import RUNLOG_COLUMNS, read_table
from teachrepeat.profile import load_profile
from teachrepeat.sim.session import load_scenario
from sim_passes import sim_pass, teach_on_sim

SCENARIOS = Path(__file__).resolve().parents[2] / "profiles" / "scenarios"


@pytest.fixture(scope="module")
def taught(tmp_path_factory, shared_dir):
    work = tmp_path_factory.mktemp("estimate")
    profile = load_profile()
    return profile, work, teach_on_sim(profile, work, 2, shared_dir=shared_dir)


class Pass:
    """A pass with the estimate and the truth recorded at every sense step (50 Hz)."""

    def __init__(self, profile, path_file, log_file, seed, scenario_file=None):
        self.rows = []

        def record(_sensed, loop):
            self.runner, est = loop, loop.ekf
            self.world = world = loop.rig.world
            if est.initialised:
                x, tp = est.x, world.truth()
                self.rows.append((world.t, x[0], x[1], x[2], est.position_sd_m(), tp.easting_m, tp.northing_m,
                                  tp.heading_rad, tp.speed_mps, tp.slip_frac, est.odometry_scale()))

        self.summary = sim_pass(profile, path_file, log_file, seed, scenario_file=scenario_file, observer=record)
        a = np.array(self.rows)
        self.t, self.sd, self.v, self.slip, self.scale = a[:, 0], a[:, 4], a[:, 8], a[:, 9], a[:, 10]
        self.err_vec = a[:, 1:3] - a[:, 5:7]
        self.err = np.hypot(self.err_vec[:, 0], self.err_vec[:, 1])
        self.heading_err_deg = np.degrees(np.angle(np.exp(1j * (a[:, 3] - a[:, 7]))))
        self.moving = self.v > 0.5
        self.log = read_table(log_file)


def rmse(x):
    return float(np.sqrt(np.mean(np.asarray(x) ** 2)))


@pytest.fixture(scope="module")
def fixed(taught):
    profile, work, path = taught
    return Pass(profile, path, str(work / "fixed.csv"), 3)


def test_rtk_fixed_pass_knows_where_it_is(fixed):
    p = fixed
    assert p.summary.completed, p.summary.stop_reason
    assert rmse(p.err[p.moving]) <= 0.025
    assert rmse(p.heading_err_deg[p.moving]) <= 1.5
    # better than the fix carried to the reference point, as the log shows it
    log = p.log
    raw = np.hypot(log.floats("gnss_easting_m") - log.floats("true_easting_m"),
                   log.floats("gnss_northing_m") - log.floats("true_northing_m"))
    mv = (log.floats("true_speed_mps") > 0.5) & np.isfinite(raw)  # GNSS cells only on rows with a new fix
    assert rmse(p.err[p.moving]) < rmse(raw[mv])


def test_run_log_has_the_estimate_columns(fixed):
    log = fixed.log
    for c in ("est_roll_deg", "est_pitch_deg", "est_position_sd_m", "gnss_rejected", "est_odometry_scale"):
        assert c in log.columns and c in RUNLOG_COLUMNS
    mv = log.floats("true_speed_mps") > 0.5
    roll_err = log.floats("est_roll_deg") - log.floats("true_roll_deg")
    pitch_err = log.floats("est_pitch_deg") - log.floats("true_pitch_deg")
    assert rmse(roll_err[mv]) < 0.4 and rmse(pitch_err[mv]) < 0.4
    sd = log.floats("est_position_sd_m")
    assert np.all(sd > 0) and np.nanmax(sd[mv]) < 0.1


def test_parameters_converge_towards_the_simulated_truth(fixed):
    p = fixed
    est, world = p.runner.ekf, p.world
    # each compass's bias, learnt while fixes carried the heading
    for i in (1, 2):
        assert est.heading_bias_deg(i) == pytest.approx(world.imu_heading_bias_deg[i - 1], abs=0.5)
    # the odometry scale: the simulated slip and the simulated rover's own encoder error
    tc, enc = world.truth_cal, p.runner.p.encoders
    enc_factor = 0.5 * (tc.left_m_per_count / enc.left_m_per_count + tc.right_m_per_count / enc.right_m_per_count)
    truth = (1.0 - p.slip[p.moving]) * enc_factor
    assert np.mean(p.scale[p.moving]) == pytest.approx(np.mean(truth), abs=0.01)
    # the pot's straight reading, a count or so off what the profile says
    pot = p.runner.p.pot
    dc = tc.pot_centre_count - pot.centre_count
    offset = -dc * (pot.right_slope_deg_per_count if dc > 0 else pot.left_slope_deg_per_count)
    assert math.degrees(est.params.pot_offset()) == pytest.approx(offset, abs=0.15)


def test_ten_second_outage_is_dead_reckoned(taught):
    profile, work, path = taught
    p = Pass(profile, path, str(work / "outage.csv"), 4, str(SCENARIOS / "outage-10s.toml"))
    ev = load_scenario(SCENARIOS / "outage-10s.toml").events[0]
    inside = (p.t >= ev.start_s) & (p.t <= ev.start_s + ev.duration_s)
    assert p.summary.completed, p.summary.stop_reason
    assert p.err[inside].max() < 0.4
    # honest covariance: it grew, and the error stayed within about two sigma of it
    assert p.sd[inside].max() > 0.08
    assert np.max(p.err[inside] / p.sd[inside]) < 2.5
    after = np.interp(ev.start_s + ev.duration_s + 3.0, p.t, p.err)
    assert after < 0.05


def test_long_outage_stops_on_position_uncertainty(taught, tmp_path):
    """The uncertainty check on its own: the fix timeout (15 s by default, which stops a long outage
    first) moved out of the way to 60 s, the estimate's 1-sigma must pass its limit and stop the pass."""
    import dataclasses

    profile, work, path = taught
    profile = dataclasses.replace(profile, safety=dataclasses.replace(profile.safety, gnss_timeout_s=60.0))
    scenario = tmp_path / "outage-90s.toml"
    scenario.write_text('[[events]]\nkind = "gnss_outage"\nstart_s = 4.0\nduration_s = 90.0\n', encoding="utf-8")
    p = Pass(profile, path, str(work / "long.csv"), 4, str(scenario))
    reason = p.summary.stop_reason
    assert reason.startswith("position uncertainty"), reason
    # it stopped because the uncertainty grew past the limit, before the fix timeout's backstop
    stopped_world_s = p.t[-1]
    assert stopped_world_s - 4.0 < profile.safety.gnss_timeout_s
    assert p.sd.max() > profile.safety.max_position_sd_m


def test_float_jumps_do_not_jump_the_estimate(taught):
    profile, work, path = taught
    p = Pass(profile, path, str(work / "jumps.csv"), 5, str(SCENARIOS / "float-jumps.toml"))
    assert p.summary.completed, p.summary.stop_reason
    steps = np.hypot(*np.diff(p.err_vec, axis=0).T)
    assert steps.max() < 0.15
    assert rmse(p.err[p.moving]) < 0.05


def test_rolling_field_is_tilt_compensated(taught):
    profile, work, path = taught
    p = Pass(profile, path, str(work / "rolling.csv"), 6, str(SCENARIOS / "rolling-5deg.toml"))
    log = p.log
    mv = log.floats("true_speed_mps") > 0.5
    raw = np.hypot(log.floats("gnss_easting_m") - log.floats("true_easting_m"),
                   log.floats("gnss_northing_m") - log.floats("true_northing_m"))
    # the log's raw column is carried with the estimated tilt; the antenna itself swings 0.2 m
    assert rmse(p.err[p.moving]) < 0.05
    assert np.nanmax(np.abs(log.floats("true_roll_deg")[mv])) > 3.0
    assert rmse(log.floats("est_roll_deg")[mv] - log.floats("true_roll_deg")[mv]) < 0.5
    assert raw[mv].size


def test_mud_lowers_the_odometry_scale(taught):
    profile, work, path = taught
    p = Pass(profile, path, str(work / "mud.csv"), 7, str(SCENARIOS / "mud-slip.toml"))
    ev = load_scenario(SCENARIOS / "mud-slip.toml").events[0]
    tc, enc = p.world.truth_cal, profile.encoders
    enc_factor = 0.5 * (tc.left_m_per_count / enc.left_m_per_count + tc.right_m_per_count / enc.right_m_per_count)
    late = (p.t > ev.start_s + 8.0) & (p.t < ev.start_s + ev.duration_s) & p.moving
    assert late.any()
    truth = (1.0 - p.slip[late]) * enc_factor
    assert np.mean(truth) < 0.85  # 15 % more slip in the mud
    assert np.mean(p.scale[late]) == pytest.approx(np.mean(truth), abs=0.03)
