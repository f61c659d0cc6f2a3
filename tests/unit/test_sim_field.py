"""Position-fixed ground in the simulator (issue 30 item 1): the side-hill creep, the patches of lower
traction, the plane's tilt, and the ``[field]`` table's checks. Hand-worked numbers throughout."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from teachrepeat.errors import ProfileError
from teachrepeat.profile import load_profile
from teachrepeat.sim.physics import Field, Patch, RoverPhysics, side_hill_creep_mps
from teachrepeat.sim.session import load_scenario

NORTH = math.pi / 2  # ENU heading of a rover driving north


def _profile(**sim):
    """The shipped profile with the rolling waves and the slip's wander off, so the field's terms stand alone."""
    p = load_profile()
    return dataclasses.replace(p, sim=dataclasses.replace(
        p.sim, terrain_roll_deg=0.0, terrain_pitch_deg=0.0, slip_noise_frac=0.0, **sim))


def _rover(field, start=(0.0, 0.0, NORTH), origin=(0.0, 0.0), **sim):
    return RoverPhysics(_profile(**sim), np.random.default_rng(0), start, field, origin)


# -- side-hill creep ------------------------------------------------------------------------------
def test_the_creeps_steady_speed_on_5_degrees_is_the_tyres_slip_angle_by_hand():
    # 900 kg x 9.80665 x sin 5 deg = 769.24 N across the rover, held by 4 x 8800 N/rad:
    # alpha = 0.021853 rad; at 1.2 m/s the rover creeps 1.2 tan(alpha) = 0.026229 m/s downhill.
    assert side_hill_creep_mps(1.2, math.radians(5.0)) == pytest.approx(0.026229, abs=2e-6)
    # Half the grip: half the cornering stiffness, twice the slip angle (0.043706 rad).
    assert side_hill_creep_mps(1.2, math.radians(5.0), traction=0.5) == pytest.approx(0.052480, abs=2e-6)
    assert side_hill_creep_mps(0.0, math.radians(5.0)) == 0.0  # parked, the tyres hold by friction
    assert side_hill_creep_mps(-1.2, math.radians(-5.0)) == pytest.approx(-0.026229, abs=2e-6)  # towards the low side
    # Past the slip angle the tyres can hold (0.2 rad), the rover slides at that angle.
    assert side_hill_creep_mps(1.0, math.radians(60.0), traction=0.1) == pytest.approx(math.tan(0.2))


def test_a_rover_driving_north_across_a_slope_falling_east_creeps_east_at_that_speed():
    rover = _rover(Field(5.0, 90.0))
    rover.set_inputs(0, 0, 90.0)  # straight, swashplate well forward
    for _ in range(2000):  # 10 s: the drive's 0.8 s lag long settled
        rover.step()
    x0, y0 = rover.x, rover.y
    for _ in range(200):
        rover.step()
    v = rover.v
    assert v > 0.5
    alpha = 900.0 * 9.80665 * math.sin(math.radians(5.0)) / (4 * 8800.0)
    assert (rover.x - x0) / 1.0 == pytest.approx(v * math.tan(alpha), rel=1e-5)  # east: downhill, to its right
    assert rover.creep_n == pytest.approx(0.0, abs=1e-15)
    assert (rover.y - y0) == pytest.approx(v * 1.0, rel=1e-5)  # along the row, as on the flat


def test_driving_down_the_fall_line_there_is_no_creep():
    rover = _rover(Field(8.0, 0.0), start=(0.0, 0.0, -NORTH))  # facing south, the fall line is south
    rover.set_inputs(0, 0, 90.0)
    for _ in range(1000):
        rover.step()
    assert rover.creep_e == pytest.approx(0.0, abs=1e-15) and rover.creep_n == pytest.approx(0.0, abs=1e-15)
    assert rover.x == pytest.approx(0.0, abs=1e-9)


# -- the plane's tilt -------------------------------------------------------------------------
def test_the_plane_tilts_the_rover_by_its_slope_across_and_along():
    field = Field(6.0, 90.0)  # falling east
    north = _rover(field)
    assert north.terrain() == pytest.approx((math.radians(6.0), 0.0), abs=1e-12)  # right (east) side down
    east = _rover(field, start=(0.0, 0.0, 0.0))
    assert east.terrain() == pytest.approx((0.0, -math.radians(6.0)), abs=1e-12)  # nose down, downhill
    # The waves add to the plane: with them on, the roll is the plane's plus the waves' at that place.
    p = load_profile()
    waves = RoverPhysics(p, np.random.default_rng(0), (3.0, 7.0, NORTH))
    both = RoverPhysics(p, np.random.default_rng(0), (3.0, 7.0, NORTH), field)
    assert both.terrain()[0] == pytest.approx(waves.terrain()[0] + math.radians(6.0), abs=1e-12)


# -- patches of lower traction ------------------------------------------------------------------------
def test_a_patch_doubles_the_slip_at_half_traction_and_only_inside_it():
    field = Field(0.0, 0.0, (Patch(east_m=0.0, north_m=10.0, radius_m=1.5, traction=0.5),))
    outside, inside = _rover(field), _rover(field, start=(0.0, 10.0, NORTH))
    for r in (outside, inside):
        r.set_inputs(0, 0, 90.0)
        r.step()
    # Straight ahead on firm ground the slip is slip_base_frac, 0.03; at half the grip twice that.
    assert outside.slip == pytest.approx(0.03, abs=1e-12) and outside.traction == 1.0
    assert inside.slip == pytest.approx(0.06, abs=1e-12) and inside.traction == 0.5


def test_a_patch_raises_the_understeer_in_a_turn():
    field = Field(0.0, 0.0, (Patch(0.0, 0.0, 50.0, 0.5),))
    firm, soft = _rover(None), _rover(field)
    for r in (firm, soft):
        r.gamma, r.v_wheel = math.radians(20.0), 1.2  # articulated 20 deg at speed, valves shut
        r.set_inputs(0, 0, 90.0)
        r.step()
    # turning-rate loss 0.3/rad x 0.349 rad x (v/1.2)^2 on firm ground, twice it at half the grip
    loss_firm = 0.3 * math.radians(20.0) * (firm.v / 1.2) ** 2
    loss_soft = 0.3 * math.radians(20.0) * (soft.v / 1.2) ** 2 / 0.5
    denom = firm.l1 * math.cos(firm.gamma) + firm.l2
    assert firm.psi_rate == pytest.approx(firm.v * math.sin(firm.gamma) * (1 - loss_firm) / denom, rel=1e-9)
    assert soft.psi_rate == pytest.approx(soft.v * math.sin(soft.gamma) * (1 - loss_soft) / denom, rel=1e-9)
    assert soft.psi_rate < firm.psi_rate


def test_a_patch_is_fixed_in_place_the_same_at_every_time_and_from_any_start():
    field = Field(0.0, 0.0, (Patch(2.0, 10.0, 1.5, 0.6), Patch(2.5, 10.0, 1.0, 0.4)))
    origin = (500000.0, 3480000.0)
    a = _rover(field, start=(origin[0], origin[1], NORTH), origin=origin)
    b = _rover(field, start=(origin[0] + 30.0, origin[1] - 4.0, 0.0), origin=origin)  # elsewhere, same field
    places = [(origin[0] + e, origin[1] + n) for e, n in ((2.0, 10.0), (0.6, 10.0), (0.4, 10.0), (3.4, 10.0),
                                                          (2.0, 11.6), (0.0, 0.0))]
    before = [a.traction_at(*q) for q in places]
    assert before == [0.4, 0.6, 1.0, 0.4, 1.0, 1.0]  # the overlap takes the lower grip; 1.6 m off is outside
    a.set_inputs(1, 0, 90.0)
    for _ in range(4000):  # 20 s of driving and turning
        a.step()
    assert [a.traction_at(*q) for q in places] == before == [b.traction_at(*q) for q in places]


def test_without_a_field_the_truth_is_as_before_step_for_step():
    p = load_profile()
    plain = RoverPhysics(p, np.random.default_rng(5), (0.0, 0.0, NORTH))
    none = RoverPhysics(p, np.random.default_rng(5), (0.0, 0.0, NORTH), None, (10.0, 10.0))
    level = RoverPhysics(p, np.random.default_rng(5), (0.0, 0.0, NORTH), Field(), (10.0, 10.0))
    for r in (plain, none, level):
        r.set_inputs(1, 0, 85.0)
        for _ in range(600):
            r.step()
    assert (plain.x, plain.y, plain.psi, plain.slip) == (none.x, none.y, none.psi, none.slip)
    # A level [field] with no patch is the same ground (to rounding: its terms are added, zero).
    assert (level.x, level.y, level.psi) == pytest.approx((plain.x, plain.y, plain.psi), abs=1e-12)


# -- the [field] table's checks ---------------------------------------------------------------------
def test_the_shipped_side_hill_scenario_loads_its_field():
    from pathlib import Path

    sc = load_scenario(Path(__file__).resolve().parents[2] / "profiles" / "scenarios" / "side-hill-6deg.toml")
    assert sc.events == () and sc.sim_overlay == {}
    assert sc.field == Field(6.0, 90.0, (Patch(0.0, 9.0, 1.5, 0.5), Patch(1.8, 20.5, 2.0, 0.7)))


def test_a_field_beside_events_loads_both(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[[events]]\nkind = "gnss_outage"\nstart_s = 5.0\nduration_s = 10.0\n\n'
                 '[field]\n[[field.patch]]\neast_m = -1\nnorth_m = 4\nradius_m = 2\ntraction = 1\n', encoding="utf-8")
    sc = load_scenario(f)
    assert len(sc.events) == 1 and sc.field == Field(0.0, 0.0, (Patch(-1.0, 4.0, 2.0, 1.0),))


def test_every_field_problem_is_one_line_with_its_unit_all_at_once(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[sim]\nwarp_drive = 1\n\n[field]\ncross_slope_deg = 35.0\nslope_dir = 3\n\n'
                 '[[field.patch]]\neast_m = "here"\nnorth_m = 1e9\nradius_m = 0\ntraction = 1.5\nwet = true\n\n'
                 '[[field.patch]]\neast_m = 0\nnorth_m = 0\nradius_m = 1\ntraction = 0\n', encoding="utf-8")
    with pytest.raises(ProfileError) as ei:
        load_scenario(f)
    assert ei.value.exit_code == 2
    assert str(ei.value).splitlines() == [f"{f}: {line}" for line in (
        "[sim] unknown key 'warp_drive'",
        "field: unknown key 'slope_dir' (expected cross_slope_deg, downhill_heading_deg, patch)",
        "field: cross_slope_deg must be a number of degrees in [0, 20]",
        "field: downhill_heading_deg (compass heading of the fall line, degrees clockwise from north) is needed "
        "with a cross_slope_deg above 0",
        "field.patch[0]: unknown key 'wet' (expected east_m, north_m, radius_m, traction)",
        "field.patch[0]: east_m must be a number of metres from the path's first point, within +-5000",
        "field.patch[0]: north_m must be a number of metres from the path's first point, within +-5000",
        "field.patch[0]: radius_m must be a number of metres in (0, 500]",
        "field.patch[0]: traction must be a fraction of nominal grip in [0.05, 1]",
        "field.patch[1]: traction must be a fraction of nominal grip in [0.05, 1]",
    )]


def test_a_slope_without_its_fall_line_and_a_field_that_is_no_table_are_refused(tmp_path):
    f = tmp_path / "a.toml"
    f.write_text('[field]\ncross_slope_deg = 4.0\n', encoding="utf-8")
    with pytest.raises(ProfileError, match=r"downhill_heading_deg \(compass heading of the fall line, degrees "
                                           r"clockwise from north\) is needed"):
        load_scenario(f)
    g = tmp_path / "b.toml"
    g.write_text('field = 3\n', encoding="utf-8")
    with pytest.raises(ProfileError, match=r"\[field\] must be a table"):
        load_scenario(g)
    h = tmp_path / "c.toml"
    h.write_text('[field]\ncross_slope_deg = 4.0\ndownhill_heading_deg = 360\n', encoding="utf-8")
    with pytest.raises(ProfileError, match=r"downhill_heading_deg must be a compass heading in degrees, \[0, 360\)"):
        load_scenario(h)
