"""Truth model of the centre-articulated, hydrostatic-drive rover (docs/design.md §5.4, §7.1-7.4).

What makes the real rover hard is modelled here and nowhere made easier:
on/off hydraulic valves that move the articulation at a limited rate after a
delay; a hydrostatic drive with a swashplate deadband (paper §2.7: no motion
between 80 and 108 degrees) and a speed lag; wheel slip that grows in turns
and wanders; a rolling field that tilts the 2.46 m antenna mast.

Kinematics (Corke & Ridley 2001, paper ref. 45) for front-axle ground speed
``v`` and articulation rate ``gamma_dot`` (articulation positive LEFT)::

    psi_dot_front = (v sin(gamma) + l2 gamma_dot) / (l1 cos(gamma) + l2)

which at constant gamma turns the front axle on r1 = (l1 cos g + l2)/sin g (Eq. 7).

A scenario's ``[field]`` (:class:`Field`, issue 30) adds ground fixed in place: a plane
cross-slope whose gravity pushes the rover sideways (side-hill creep) and tilts it, and
patches of lower traction that scale the slip, the understeer and the creep where they lie.
Without a field none of it runs and the truth is what it was, step for step.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from teachrepeat.fastnp import dot
from teachrepeat.profile import Profile


#: The slip walk's normals drawn at a time (:meth:`RoverPhysics.step`): 1.3 s of 200 Hz steps.
_NORMALS_BLOCK = 256


@dataclass
class TruePose:
    """Where the rover really is: front axle centre on the ground, ENU metres."""

    t_s: float
    easting_m: float
    northing_m: float
    heading_rad: float  # front body yaw, CCW from east
    articulation_rad: float  # positive left
    articulation_rate_radps: float
    speed_mps: float  # front axle ground speed, forward positive
    yaw_rate_radps: float
    roll_rad: float  # positive: right side down
    pitch_rad: float  # positive: nose up
    wheel_left_m: float  # distance rolled by each front wheel's tread (slip included)
    wheel_right_m: float
    slip_frac: float


#: Mass of the rover as it drives, kg. The paper gives no weight; the rover is a 3.4 m by 2.1 m steel
#: frame on four 0.61 m tyres with a 20 hp Kohler engine, two hydraulic pumps, four wheel motors
#: (Parker 2090B, 238 cc/rev) and oil: about 900 kg, the weight of small cotton rovers of its kind.
#: The side-hill creep depends on the mass only through the ratio of side force to cornering
#: stiffness, both proportional to the weight on the tyres, so the figure matters little.
ROVER_MASS_KG = 900.0
#: Cornering stiffness of one of the rover's tyres on field soil, N/rad: the side force per radian of
#: slip angle. Agricultural tyres on soil give a cornering coefficient of about 4 per radian (side force
#: per unit load; 8-12 on a hard road): 4/rad times the 2210 N each of the four tyres carries
#: (900 kg x 9.81 / 4) is 8800 N/rad.
TYRE_CORNERING_STIFFNESS_N_PER_RAD = 8800.0
#: Largest slip angle the tyres hold before they slide, rad (about 12 degrees: past it the side force
#: no longer grows on soil). A slope steep enough to need more slides the rover downhill at this angle.
MAX_CREEP_SLIP_ANGLE_RAD = 0.2
GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True)
class Patch:
    """A round patch of lower traction (wet, sandy ground), fixed in the field.

    Attributes
    ----------
    east_m, north_m : its centre from the field's origin (the path's first point), m.
    radius_m : its radius, m.
    traction : the grip there as a fraction of nominal, (0, 1].
    """

    east_m: float
    north_m: float
    radius_m: float
    traction: float


@dataclass(frozen=True)
class Field:
    """Ground fixed in place (a scenario's ``[field]``): a plane cross-slope and patches of lower traction.

    Attributes
    ----------
    cross_slope_deg : the plane's slope, degrees (0: level).
    downhill_heading_deg : the compass heading of the fall line (the way water runs), degrees
        clockwise from north.
    patches : the patches of lower traction; where two overlap the lower traction holds.
    """

    cross_slope_deg: float = 0.0
    downhill_heading_deg: float = 0.0
    patches: tuple[Patch, ...] = ()


def side_hill_creep_mps(speed_mps: float, lateral_slope_rad: float, traction: float = 1.0) -> float:
    """Sideways speed of the rover rolling across a slope, m/s, towards the slope's low side.

    Gravity's component along the ground across the rover, ``m g sin(theta_lat)``, is held by the
    four tyres' side forces; a rolling tyre makes side force only by running at a slip angle,
    ``F = C alpha`` per tyre (cornering stiffness ``C``, :data:`TYRE_CORNERING_STIFFNESS_N_PER_RAD`),
    so the rover crabs downhill at ``alpha = m g sin(theta_lat) / (4 C traction)`` and creeps
    sideways at ``|v| tan(alpha)``. With the default 900 kg and 8800 N/rad, 5 degrees across the
    rover give ``alpha`` = 1.26 degrees and, at 1.2 m/s, 2.6 cm/s downhill: the few cm/s real
    tractors show on such a side hill. Lower traction (a wet patch: ``traction`` < 1) lowers the
    stiffness in proportion and the creep grows with it, up to the slip angle the tyres can hold
    (:data:`MAX_CREEP_SLIP_ANGLE_RAD`). Standing still there is no creep: a parked tyre holds by
    friction, not by slip angle.

    The track width (1.82 m) moves load from the uphill tyres to the downhill ones,
    ``m g sin(theta) h / track``, but with side force proportional to load the four tyres' total is
    unchanged, and the rover tips only past ``atan(track / 2 h)``, about 55 degrees for its centre of
    mass ~0.6 m up: neither enters below 10 degrees.

    Parameters
    ----------
    speed_mps : the rover's ground speed, m/s (either direction).
    lateral_slope_rad : the slope across the rover, rad (the sign says which side is low; the result
        carries it: positive for a positive slope).
    traction : the ground's grip, fraction of nominal.
    """
    side_force_n = ROVER_MASS_KG * GRAVITY_MPS2 * math.sin(lateral_slope_rad)
    alpha = side_force_n / (4.0 * TYRE_CORNERING_STIFFNESS_N_PER_RAD * traction)
    alpha = max(-MAX_CREEP_SLIP_ANGLE_RAD, min(MAX_CREEP_SLIP_ANGLE_RAD, alpha))
    return abs(speed_mps) * math.tan(alpha)


def swash_deg_from_pct(profile: Profile, pct: float) -> float:
    """Swashplate lever angle for a servo position in % of travel (linear servo, paper §2.7)."""
    s = profile.swashplate
    return s.deg_at_0_pct + (s.deg_at_100_pct - s.deg_at_0_pct) * pct / 100.0


def wheel_speed_from_swash(profile: Profile, swash_deg: float, deadband_shift_deg: float = 0.0) -> float:
    """Steady wheel speed for a swashplate angle: zero inside the deadband (paper §2.7).

    Parameters
    ----------
    profile : its ``[swashplate]`` section gives the deadband edges and the full-travel speeds.
    swash_deg : the lever's angle, degrees.
    deadband_shift_deg : both deadband edges moved by this much, degrees: the pump the simulator
        drives may differ from the one the profile describes (``[sim] pump_deadband_shift_deg``).
        Full travel still gives full speed, so the slope beyond each edge changes with it.
    """
    s = profile.swashplate
    forward_deg = s.forward_deadband_deg + deadband_shift_deg
    reverse_deg = s.reverse_deadband_deg + deadband_shift_deg
    if swash_deg > forward_deg:
        span = max(s.deg_at_100_pct - forward_deg, 1e-9)
        return s.max_forward_speed_mps * (swash_deg - forward_deg) / span
    if swash_deg < reverse_deg:
        span = max(reverse_deg - s.deg_at_0_pct, 1e-9)
        return -0.5 * s.max_forward_speed_mps * (reverse_deg - swash_deg) / span
    return 0.0


def lever_pct_for_speed(profile: Profile, speed_mps: float) -> float:
    """The servo position (% of travel) whose steady wheel speed is ``speed_mps`` on the profile's pump.

    :func:`wheel_speed_from_swash` (no deadband shift) after :func:`swash_deg_from_pct`, turned
    round: where a person who knows the lever's marks puts it. Beyond the deadband's edge the
    speed grows linearly to full travel's, so the lever stands that fraction of the way from the
    edge to the end of its travel, forward or back. At 0 m/s it is at ``neutral_deg`` (anywhere
    in the deadband stops the wheels).
    """
    s = profile.swashplate
    if speed_mps > 0:
        edge, end, end_speed = s.forward_deadband_deg, s.deg_at_100_pct, s.max_forward_speed_mps
    elif speed_mps < 0:
        edge, end, end_speed = s.reverse_deadband_deg, s.deg_at_0_pct, -0.5 * s.max_forward_speed_mps
    else:
        edge, end, end_speed = s.neutral_deg, s.neutral_deg, 1.0
    deg = edge + (end - edge) * (speed_mps / end_speed)
    return 100.0 * (deg - s.deg_at_0_pct) / (s.deg_at_100_pct - s.deg_at_0_pct)


_EYE3 = np.eye(3)  # copied, never written (np.eye anew is 7 copies' time; three a simulated IMU sample)
_EYE3.flags.writeable = False


def rotation(axis: int, angle_rad: float) -> np.ndarray:
    """The right-handed rotation by ``angle_rad`` about axis 0 (x), 1 (y) or 2 (z), turning a vector."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    r = _EYE3.copy()
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def body_to_world(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Body (x forward, y left, z up) to ENU: ``Rz(yaw) (Ry(-pitch) Rx(roll))``.

    Roll about the body's x axis lifts the left side (right side down positive); a nose-up pitch is a
    turn about y by minus the pitch; then the yaw. The simulator's own composition of the three turns:
    ``estimate.heading.level_matrix`` writes the tilt part out in closed form, and
    tests/unit/test_sim_truth.py holds one against the other.
    """
    # dot: np.dot without its dispatch (fastnp), ``@``'s BLAS call and doubles (tests/unit/test_fast_paths.py)
    return dot(rotation(2, yaw_rad), dot(rotation(1, -pitch_rad), rotation(0, roll_rad)))


def axle_distance_m(articulation_rad: float, l1_m: float, l2_m: float) -> float:
    """Distance between the axle centres (what a tape between them reads) at an articulation.

    The linkage triangle drawn in the front body's frame: the hinge at the origin, the front axle
    ``l1`` ahead of it, the rear axle ``l2`` behind it along the rear body, which is turned by the
    articulation. The host's calibration uses the cosine rule of the paper's Eq. 1
    (``calibrate.pot``); this is the same triangle by coordinates.
    """
    return math.hypot(l1_m + l2_m * math.cos(articulation_rad), l2_m * math.sin(articulation_rad))


class RoverPhysics:
    """Integrates the truth at a fixed step from relay states and the swashplate servo.

    Parameters
    ----------
    profile : the rover profile; ``[rover]``, ``[swashplate]`` and ``[sim]`` are used.
    rng : seeded generator, this component's own.
    start : (easting_m, northing_m, heading_rad) of the front axle centre.
    field : position-fixed ground (:class:`Field`), None for the level field of the rolling waves alone.
    field_origin : (easting_m, northing_m) the field's patches are placed from: the path's first point
        (the route's first point at a teach), so the ground is the same at the teach and every pass.
    """

    def __init__(self, profile: Profile, rng: np.random.Generator, start: tuple[float, float, float],
                 field: Field | None = None, field_origin: tuple[float, float] = (0.0, 0.0)) -> None:
        self.p = profile
        sim = profile.sim
        self.rng = rng
        self.dt = 1.0 / sim.physics_rate_hz
        self.l1 = profile.rover.front_hinge_to_axle_m
        self.l2 = profile.rover.rear_hinge_to_axle_m
        self.max_gamma = math.radians(profile.rover.max_articulation_deg)
        # The valve rate differs from pass to pass (oil temperature, engine load).
        self.valve_rate_radps = math.radians(sim.articulation_rate_dps) * max(
            0.3, 1.0 + sim.articulation_rate_sd_frac * rng.standard_normal())
        delay_steps = int(round(sim.valve_delay_s / self.dt))
        self._valve_queue: deque[int] = deque([0] * delay_steps, maxlen=delay_steps) if delay_steps else deque()
        self._delay_steps = delay_steps
        # The ground is the field's, not the run's: the same place tilts the rover
        # the same way when it is taught and when it repeats.
        self.terrain_phase = np.random.default_rng(profile.sim.terrain_seed).uniform(0.0, 2.0 * math.pi, size=2)
        self.field = field
        if field is not None:
            # Precomputed once: the plane's slope along east and north as angles, as the waves' are (the
            # fall line is downhill, so the ground rises the other way), and the patches' absolute centres.
            th, hd = math.radians(field.cross_slope_deg), math.radians(field.downhill_heading_deg)
            self._plane_ge = -th * math.sin(hd)
            self._plane_gn = -th * math.cos(hd)
            # The downhill unit vector along the ground, for gravity's push: sin(theta) of g along it.
            self._fall_e, self._fall_n = math.sin(th) * math.sin(hd), math.sin(th) * math.cos(hd)
            self._patches = tuple((field_origin[0] + q.east_m, field_origin[1] + q.north_m, q.radius_m ** 2,
                                   q.traction) for q in field.patches)
        self.creep_e = self.creep_n = 0.0  # the side-hill creep's velocity now, ENU m/s
        self.traction = 1.0
        self.slip_walk = 0.0
        self._normals: list[float] = []  # the slip walk's next normals, the next one last (step)
        self.extra_slip = 0.0  # set by scenario events (mud)
        self.stuck_valve = 0  # set by scenario events: +1 the left valve stuck open, -1 the right
        self.t = 0.0
        self.x, self.y, self.psi = start
        self.gamma = 0.0
        self.gamma_rate = 0.0
        self.v_wheel = 0.0
        self.v = 0.0
        self.psi_rate = 0.0
        self.travel_m = 0.0
        self.wheel_left_m = 0.0
        self.wheel_right_m = 0.0
        self.relay_left = 0
        self.relay_right = 0
        self.swash_pct = profile.controller.swash_neutral_pct
        self._step_constants()

    def _step_constants(self) -> None:
        """What :meth:`step` and :meth:`ground_slope` would otherwise compute on every call from fixed numbers.

        Each is the very sub-expression the step evaluates (the same operands in the same order),
        so the doubles are those of computing it each time; the profile and ``dt`` never change
        after construction.
        """
        sim, dt = self.p.sim, self.dt
        self._k_north = 2.0 * math.pi / sim.terrain_wavelength_m
        self._k_east = 0.8 * self._k_north  # ``0.8 * k * e`` is ``(0.8 * k) * e``
        self._roll_amp_rad = math.radians(sim.terrain_roll_deg)
        self._pitch_amp_rad = math.radians(sim.terrain_pitch_deg)
        self._phase = (float(self.terrain_phase[0]), float(self.terrain_phase[1]))
        self._cyl_gain = min(1.0, dt / 0.1)
        self._drive_gain = min(1.0, dt / sim.speed_lag_s)
        self._slip_kick = sim.slip_noise_frac * math.sqrt(dt)
        self._slip_decay = math.exp(-dt / 5.0)
        self._side_slip_rad_per_rad = math.radians(sim.side_slip_deg_per_rad)
        self._half_track_m = 0.5 * self.p.rover.track_width_m
        self._swash_memo = (None, 0.0)  # (swash_pct, its steady wheel speed): the servo holds for many steps

    def set_inputs(self, relay_left: int, relay_right: int, swash_pct: float) -> None:
        """What the firmware (or the person at the levers) drives: two relays and the servo."""
        self.relay_left, self.relay_right, self.swash_pct = int(relay_left), int(relay_right), float(swash_pct)

    def ground_slope(self, easting_m: float, northing_m: float) -> tuple[float, float]:
        """Slope of the field (rise per metre east, per metre north) at a place: two rolling waves."""
        phase = self._phase
        ge = self._roll_amp_rad * math.sin(self._k_north * northing_m + phase[0])
        gn = self._pitch_amp_rad * math.sin(self._k_east * easting_m + phase[1])
        if self.field is not None:
            # A [field]'s plane added to the waves: across the fall line the roll is the slope itself,
            # along it the pitch; between, terrain() splits it by the heading as it does the waves.
            ge += self._plane_ge
            gn += self._plane_gn
        return ge, gn

    def traction_at(self, easting_m: float, northing_m: float) -> float:
        """The ground's grip at a place, fraction of nominal: the lowest of the patches it lies in, else 1.

        Fixed in the field: the same place gives the same grip at every time and on every pass.
        """
        grip = 1.0
        if self.field is not None:
            for ce, cn, r2, traction in self._patches:
                if (easting_m - ce) ** 2 + (northing_m - cn) ** 2 <= r2 and traction < grip:
                    grip = traction
        return grip

    def terrain(self) -> tuple[float, float]:
        """Roll (right side down positive) and pitch (nose up positive) of the rover where it stands."""
        ge, gn = self.ground_slope(self.x, self.y)
        c, s = math.cos(self.psi), math.sin(self.psi)
        roll = -s * ge + c * gn  # the ground rising to the left lifts the left side
        pitch = c * ge + s * gn
        return roll, pitch

    def step(self) -> None:
        """Advance the truth by one physics step.

        The state is read into locals and written back once (200 Hz in every simulated pass);
        each expression is the one it always was, in the same order, so the doubles are too.
        """
        sim, dt = self.p.sim, self.dt
        # Valves: the relay state reaches the cylinders after the valve delay.
        command = (1 if self.relay_left else 0) - (1 if self.relay_right else 0)
        if self._delay_steps:
            effective = self._valve_queue[0]
            self._valve_queue.append(command)
        else:
            effective = command
        if self.stuck_valve:
            # A spool stuck open (dirt in the valve, a welded relay contact): oil flows that way
            # whatever the relays say, until the cylinder reaches the mechanical stop.
            effective = self.stuck_valve
        # Cylinder flow builds up over ~0.1 s rather than instantly.
        target_rate = effective * self.valve_rate_radps
        gamma_rate = self.gamma_rate
        gamma_rate += (target_rate - gamma_rate) * self._cyl_gain
        gamma = self.gamma
        new_gamma = gamma + gamma_rate * dt
        if abs(new_gamma) >= self.max_gamma:
            new_gamma = math.copysign(self.max_gamma, new_gamma)
            gamma_rate = 0.0
        gamma_dot = (new_gamma - gamma) / dt
        self.gamma = gamma = new_gamma
        self.gamma_rate = gamma_rate
        # Hydrostatic drive: first-order lag towards the swashplate's steady speed.
        memo_pct, v_cmd = self._swash_memo
        if memo_pct != self.swash_pct:
            v_cmd = wheel_speed_from_swash(self.p, swash_deg_from_pct(self.p, self.swash_pct),
                                           sim.pump_deadband_shift_deg)
            self._swash_memo = (self.swash_pct, v_cmd)
        v_wheel = self.v_wheel
        v_wheel += (v_cmd - v_wheel) * self._drive_gain
        self.v_wheel = v_wheel
        # Slip: worse in turns and in mud, and wandering with the ground.
        normals = self._normals
        if not normals:
            # The slip walk's normals a block at a time, taken in order (popped from the reversed block):
            # a Generator's array of normals is its scalar draws one after another, so each step's
            # value is the one a draw per step gave (this generator has no other use after __init__).
            normals += reversed(self.rng.standard_normal(_NORMALS_BLOCK).tolist())
        slip_walk = self.slip_walk + self._slip_kick * normals.pop()
        slip_walk *= self._slip_decay
        self.slip_walk = slip_walk
        slip = sim.slip_base_frac + sim.slip_turn_frac_per_rad * abs(gamma) + slip_walk + self.extra_slip
        field = self.field
        if field is not None:
            # Lower traction: the soil's shear strength sets the slope of the tyre's slip-traction curve,
            # so the slip needed for the same drive force (rolling resistance, the turn's scrub) grows as
            # the grip falls. The ground's slip is divided by the traction; a mud event's stays its own.
            self.traction = self.traction_at(self.x, self.y)
            slip = (slip - self.extra_slip) / self.traction + self.extra_slip
        # min(max(slip, 0.0), 0.9) as the comparisons min and max make (the same value, a NaN's and -0.0's
        # included), without two builtin calls at 200 Hz; the same below.
        slip = 0.0 if 0.0 > slip else slip
        slip = 0.9 if 0.9 < slip else slip
        self.v = v = v_wheel * (1.0 - slip)
        # Heading from the articulated kinematics; the front body also slides
        # outwards in turns (side slip grows with articulation and speed).
        denom = self.l1 * math.cos(gamma) + self.l2
        # On soil the tyres scrub sideways in a turn and the rover turns wider than
        # its geometry says (understeer): more the harder it is articulated, and
        # growing with the side force, i.e. with the square of speed.
        understeer = sim.turn_understeer_frac_per_rad * abs(gamma) * (v / 1.2) ** 2
        if field is not None:
            # The scrub angle for the same side force grows as the cornering stiffness falls with the grip.
            understeer /= self.traction
        understeer = understeer if understeer < 0.8 else 0.8  # min(0.8, understeer)
        self.psi_rate = psi_rate = (v * math.sin(gamma) * (1.0 - understeer) + self.l2 * gamma_dot) / denom
        av = abs(v) / 1.2
        beta = -self._side_slip_rad_per_rad * gamma * (av if av < 1.0 else 1.0)  # min(1.0, |v| / 1.2)
        self.psi = psi = self.psi + psi_rate * dt
        self.x += v * math.cos(psi + beta) * dt
        self.y += v * math.sin(psi + beta) * dt
        if field is not None:
            # Side-hill creep (side_hill_creep_mps): gravity across the rover's left axis, which is
            # (-sin psi, cos psi); a positive lateral component pushes it left.
            c, s = math.cos(psi), math.sin(psi)
            lateral = -s * self._fall_e + c * self._fall_n  # sin of the slope across the rover, left low positive
            creep = side_hill_creep_mps(v, math.asin(max(-1.0, min(1.0, lateral))), self.traction)
            self.creep_e, self.creep_n = -s * creep, c * creep
            self.x += self.creep_e * dt
            self.y += self.creep_n * dt
        self.travel_m += abs(v) * dt
        # Each front wheel's tread turns at its own ground speed plus slip.
        half_track = self._half_track_m
        scale = 1.0 / (1.0 - slip) if slip < 0.9 else 10.0
        self.wheel_left_m += (v - psi_rate * half_track) * scale * dt
        self.wheel_right_m += (v + psi_rate * half_track) * scale * dt
        self.slip = slip
        self.t += dt

    def pose(self) -> TruePose:
        roll, pitch = self.terrain()
        return TruePose(self.t, self.x, self.y, self.psi, self.gamma, self.gamma_rate, self.v, self.psi_rate,
                        roll, pitch, self.wheel_left_m, self.wheel_right_m, getattr(self, "slip", 0.0))

    def antenna_position(self) -> tuple[float, float]:
        """Antenna phase centre projected on the ground plane: lever arm plus mast tilt."""
        a = self.p.antenna
        roll, pitch = self.terrain()
        # Tilt moves the top of the 2.46 m mast: roll right-side-down moves it right,
        # pitch nose-up moves it back.
        fwd = a.ahead_of_front_axle_m - a.height_m * math.sin(pitch)
        left = a.left_of_centre_m - a.height_m * math.sin(roll)
        c, s = math.cos(self.psi), math.sin(self.psi)
        return self.x + c * fwd - s * left, self.y + s * fwd + c * left
