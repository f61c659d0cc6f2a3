"""The simulated calibration rig (sim/calibration.py): the truth judge, the lifted wheel's counts, the rig itself."""

import pytest

from teachrepeat.calibrate.flows import CalIO
from teachrepeat.profile import load_profile
from teachrepeat.sim.calibration import ScriptedCalibrator, SimTruth, sim_rig
from teachrepeat.sim.routes import PAPER_FIELD_LAT_DEG, PAPER_FIELD_LON_DEG
from teachrepeat.sim.world import SimTruthCalibration


class PotFit:
    centre_count = 492.0
    left_slope_deg_per_count = 0.1919
    right_slope_deg_per_count = 0.198


class EncoderFit:
    left_m_per_count = 0.0018887
    right_m_per_count = 0.0018513


TRUTH = SimTruthCalibration(490.0, 0.19, 0.2, 0.00187, 0.00187)


def test_pot_judged_against_the_simulated_rover():
    j = SimTruth(TRUTH).judge("pot", PotFit())
    # 492 - 490 = +2 counts; 0.1919 / 0.19 - 1 = +1 %; 0.198 / 0.2 - 1 = -1 %
    assert j.error["centre_count"] == pytest.approx(2.0)
    assert j.error["left_slope_frac"] == pytest.approx(0.01)
    assert j.error["right_slope_frac"] == pytest.approx(-0.01)
    assert j.truth == {"centre_count": 490.0, "left_slope_deg_per_count": 0.19, "right_slope_deg_per_count": 0.2}
    assert j.line == "sim truth: centre off by +2.00 counts, slopes by +1.00 % / -1.00 %"


def test_encoders_judged_and_compass_left_to_its_heading_check():
    j = SimTruth(TRUTH).judge("encoders", EncoderFit())
    # 1.8887 / 1.87 - 1 = +1.00 %; 1.8513 / 1.87 - 1 = -1.00 %
    assert j.error["left_frac"] == pytest.approx(0.01) and j.error["right_frac"] == pytest.approx(-0.01)
    assert j.line == "sim truth: off by +1.00 % / -1.00 %"
    assert SimTruth(TRUTH).judge("compass", object()) is None


def test_sim_rig_gives_the_truth_the_site_and_a_scripted_person():
    profile = load_profile()
    with sim_rig(profile, 3, surface="field") as rig:
        assert rig.site_deg == (PAPER_FIELD_LAT_DEG, PAPER_FIELD_LON_DEG)
        assert rig.reference_declination_deg == profile.imu.declination_deg
        io = CalIO(rig.ctrl, rig.clock, rig.gnss, rig.reference_heading_rad)
        assert isinstance(rig.person(io, None), ScriptedCalibrator)
        assert isinstance(rig.truth, SimTruth)
        io.wait_for_controller()
        # standing straight: the pot reads the simulated rover's own centre, give or take its noise
        assert io.telemetry.pot_adc_count == pytest.approx(rig.ctrl.world.truth_cal.pot_centre_count, abs=3.0)


def test_a_lifted_wheel_turned_by_hand_is_counted_by_the_firmware_without_patching_it():
    profile = load_profile()
    with sim_rig(profile, 1) as rig:
        fw = rig.ctrl.world.firmware
        assert fw.inner._enc_counts == fw.encoder_counts  # given at construction, not patched in
        io = CalIO(rig.ctrl, rig.clock)
        io.wait_for_controller()
        left0, right0 = io.counts()
        fw.extra_counts[0] += 1024  # one revolution of the left wheel, by hand, rover standing
        left1, right1 = io.counts()
        assert (left1 - left0, right1 - right0) == (1024, 0)
