"""Rover profile: frozen dataclasses loaded from TOML and validated at load.

Every key is declared once, here, with its unit and meaning (``doc``) and its
allowed range; ``profiles/mpr.toml`` carries the same words as comments.
Loading reports every problem at once, one line each (unknown key, wrong type,
out of range, cross-field rule), as a :class:`~teachrepeat.errors.ProfileError`.

Conventions: lengths in metres, angles in degrees unless ``_rad``, articulation
positive to the LEFT (counter-clockwise from above), times in seconds unless
``_ms``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, get_type_hints

from teachrepeat.control.trackers import TRACKERS
from teachrepeat.control.learning import LearnParams
from teachrepeat.devices.nmea import MIN_QUALITY_NAMES, FixQuality
from teachrepeat.errors import ProfileError
from teachrepeat.keys import key

DEFAULT_PROFILE = Path(__file__).resolve().parent.parent / "profiles" / "mpr.toml"

#: The pot's 10-bit ADC: its largest reading, and how near either rail the firmware takes an average
#: for a broken or shorted wire (firmware/teachrepeat_nav/controller.h kPotRailCounts).
ADC_MAX_COUNT = 1023
POT_RAIL_COUNTS = 8


def _by_quality(quality: FixQuality, fixed: float, float_: float, dgps: float, single: float) -> float:
    """One of four per-quality values: RTK fixed, RTK float, DGPS, else single."""
    return {FixQuality.RTK_FIXED: fixed, FixQuality.RTK_FLOAT: float_, FixQuality.DGPS: dgps}.get(quality, single)


@dataclass(frozen=True)
class SubTables:
    """The tables inside a section, by name (``[control.preview]``, ...), each a frozen dataclass of keys."""

    tables: tuple[tuple[str, Any], ...]

    def __getitem__(self, name: str) -> Any:
        for n, table in self.tables:
            if n == name:
                return table
        raise KeyError(name)

    @classmethod
    def defaults(cls, types: dict[str, type]) -> "SubTables":
        return cls(tuple((name, t()) for name, t in types.items()))


#: The sub-tables of [control]: each tracker's parameters (``[control.preview]``, ...).
TRACKER_TABLES: dict[str, type] = {name: kind.params for name, kind in TRACKERS.items()}


@dataclass(frozen=True)
class Rover:
    """Geometry of the centre-articulated rover (paper §2.1, docs/design.md §6)."""

    front_hinge_to_axle_m: float = key(0.91, "l1: hinge to front axle centre, m", 0.1, 5.0)
    rear_hinge_to_axle_m: float = key(0.91, "l2: hinge to rear axle centre, m", 0.1, 5.0)
    front_axle_to_front_edge_m: float = key(0.54, "front axle to the front edge of the body, m", 0.0, 3.0)
    track_width_m: float = key(1.82, "centre-to-centre distance of the left and right tyres, m", 0.3, 5.0)
    wheel_radius_m: float = key(0.3048, "tyre rolling radius, m", 0.05, 2.0)
    max_articulation_deg: float = key(45.0, "largest articulation either way, degrees", 5.0, 60.0)


@dataclass(frozen=True)
class Antenna:
    """GNSS antenna position on the front body (paper §2.1: 2.46 m up, 0.30 m behind the front edge)."""

    height_m: float = key(2.46, "antenna phase centre above the ground, m", 0.0, 6.0)
    ahead_of_front_axle_m: float = key(0.24, "antenna ahead of the front axle centre, m (negative: behind)", -5.0, 5.0)
    left_of_centre_m: float = key(0.0, "antenna left of the body centre line, m", -3.0, 3.0)


@dataclass(frozen=True)
class Pot:
    """Articulation potentiometer on a 10-bit ADC (paper §2.3, Fig. 5)."""

    # The ranges: what the firmware's PTRCF accepts (controller.h config_valid), or tighter where the
    # rover is: so that the handshake never refuses a profile that loaded.
    centre_count: float = key(493.0, "ADC reading with the rover straight, counts; 8..1015: the firmware takes an average within 8 counts of either rail of the 10-bit ADC for a broken or shorted wire (and refuses 0 and 1023 at the handshake)", 8.0, 1015.0)
    left_slope_deg_per_count: float = key(0.190225, "articulation per count below centre (turning left), deg/count; 0.01..1: the firmware refuses over 1 at the handshake, and under 0.01 the 1023 counts span under 10 degrees", 0.01, 1.0)
    right_slope_deg_per_count: float = key(0.1932075, "articulation per count above centre (turning right), deg/count; 0.01..1 as left_slope_deg_per_count", 0.01, 1.0)
    samples_averaged: int = key(20, "ADC samples averaged per reading (Algorithm 1), count", 1, 256)


@dataclass(frozen=True)
class Encoders:
    """Quadrature encoders on both front wheels (Koyo TRDA-20R1N1024VD)."""

    counts_per_rev: int = key(1024, "counts per wheel revolution, counts", 1, 1_000_000)
    left_m_per_count: float = key(1.9151 / 1024, "left front wheel travel per count, m/count", 1e-5, 0.1)
    right_m_per_count: float = key(1.9151 / 1024, "right front wheel travel per count, m/count", 1e-5, 0.1)


@dataclass(frozen=True)
class Imu:
    """The IMUs forwarded by the navigation controller (paper §2.1: two Phidget 1044)."""

    count: int = key(2, "IMUs fitted, count", 0, 2)
    heading_sd_deg: float = key(1.5, "1-sigma noise of an IMU heading, degrees (filter's measurement noise)", 0.01, 45.0)
    yaw_rate_sd_dps: float = key(0.3, "1-sigma noise of an IMU yaw rate, deg/s (filter's measurement noise)", 0.001, 10.0)
    declination_deg: float = key(-5.0, "magnetic declination at the field, degrees east-positive (Tifton 2019: about -5)", -90.0, 90.0)
    field_gauss: float = key(0.47459, "local geomagnetic field strength, gauss (paper: Tifton)", 0.1, 1.0)
    imu1_height_m: float = key(0.95, "IMU 1 above the ground, m (paper: 95 cm)", 0.0, 5.0)
    imu1_ahead_of_front_axle_m: float = key(0.23, "IMU 1 ahead of the front axle centre, m (paper: 31 cm behind the front edge)", -5.0, 5.0)
    imu2_height_m: float = key(1.32, "IMU 2 above the ground, m (paper: 132 cm)", 0.0, 5.0)
    imu2_ahead_of_front_axle_m: float = key(0.08, "IMU 2 ahead of the front axle centre, m (paper: 46 cm behind the front edge)", -5.0, 5.0)
    gyro_noise_sd_dps: float = key(0.1, "1-sigma white noise of one gyro sample, deg/s (Phidget 1044 datasheet: 0.095); the tilt filter integrates the gyros with it", 0.001, 10.0)
    accel_sd_mps2: float = key(0.3, "1-sigma noise of one accelerometer sample on the running rover, engine and ground vibration included, m/s^2 (filter's measurement noise)", 0.001, 10.0)
    heading_bias_sd_deg: float = key(3.0, "prior 1-sigma of each compass's heading bias, before the filter has learnt it, degrees", 0.01, 45.0)
    gyro_bias_sd_dps: float = key(0.1, "prior 1-sigma of each gyro axis's bias, before the filter has learnt it, deg/s", 0.0001, 10.0)
    heading_interval_s: float = key(1.0, "compass headings are averaged over this long and fused as one: compass errors are slow, not white, s", 0.04, 10.0)


@dataclass(frozen=True)
class Gnss:
    """The RTK-GNSS receiver (Emlid Reach RS in the paper)."""

    port: str = key("/dev/ttyACM0", "serial device of the receiver")
    baud: int = key(115200, "receiver baud rate, bit/s", 1200, 921600)
    rate_hz: float = key(5.0, "fix rate the receiver is set to, Hz", 0.5, 50.0)
    min_quality: str = key("rtk-float", "lowest fix accepted by record and repeat", choices=MIN_QUALITY_NAMES)
    latency_s: float = key(0.08, "time from a fix's epoch to its arrival at the host, s (the filter compensates)", 0.0, 2.0)
    fixed_sd_m: float = key(0.015, "assumed 1-sigma horizontal error of an RTK fixed fix, m", 0.001, 10.0)
    float_sd_m: float = key(0.25, "assumed 1-sigma horizontal error of an RTK float fix, m", 0.001, 10.0)
    dgps_sd_m: float = key(0.6, "assumed 1-sigma horizontal error of a DGPS fix, m", 0.001, 50.0)
    single_sd_m: float = key(2.0, "assumed 1-sigma horizontal error of a single fix, m", 0.001, 100.0)
    error_tau_s: float = key(8.0, "correlation time of the receiver's position error (multipath, atmosphere), s: measure it from a static log", 0.1, 600.0)
    white_frac: float = key(0.4, "share of a fix's error variance that is white from fix to fix (the rest is correlated over error_tau_s), fraction", 0.01, 1.0)
    velocity_sd_mps: float = key(0.05, "1-sigma of the receiver's speed over ground per axis (RMC, VTG), m/s (u-blox M8 class: 0.05)", 0.001, 5.0)
    velocity_lag_s: float = key(0.1, "how much older the receiver's velocity is than its position fix: 0 for Doppler, half the fix interval for time-differenced positions, s", 0.0, 2.0)
    course_min_speed_mps: float = key(0.5, "course over ground is used only above this speed, m/s", 0.05, 5.0)

    def sd_m_for(self, quality: FixQuality) -> float:
        """The assumed 1-sigma horizontal error of a fix of this quality (a FixQuality or its GGA code), m; PPS and the rest: single's."""
        return _by_quality(quality, self.fixed_sd_m, self.float_sd_m, self.dgps_sd_m, self.single_sd_m)


@dataclass(frozen=True)
class Estimate:
    """The dual EKF's own beliefs about the rover (estimate/): process noise, slip, gating."""

    position_psd_m2ps: float = key(1e-5, "position random walk for bumps and unmodelled motion, m^2/s", 1e-8, 1.0)
    side_slip_deg_per_rad: float = key(3.0, "lateral slip angle of the front body per radian of articulation at 1.2 m/s: position noise across the body in turns, degrees/rad", 0.0, 30.0)
    heading_psd_deg2ps: float = key(0.04, "heading random walk beyond the articulated kinematics, deg^2/s", 1e-6, 100.0)
    accel_psd_m2ps3: float = key(0.02, "speed random walk beyond the acceleration state, (m/s^2)^2 s", 1e-6, 100.0)
    accel_sd_mps2: float = key(0.5, "1-sigma of the front axle's longitudinal acceleration, m/s^2", 0.01, 10.0)
    accel_tau_s: float = key(0.8, "correlation time of that acceleration: the hydrostatic drive settles with its speed lag, s", 0.05, 10.0)
    articulation_psd_deg2ps: float = key(0.04, "articulation random walk beyond its rate, deg^2/s", 1e-6, 100.0)
    articulation_accel_psd_deg2ps3: float = key(3600.0, "articulation-rate random walk: on/off valves switch the rate abruptly, (deg/s^2)^2 s", 1.0, 1e6)
    yaw_rate_error_sd_dps: float = key(0.3, "1-sigma of what the articulated kinematics miss of the front body's yaw rate (pot a little off, slip in turns), deg/s: the gyros correct it", 0.01, 20.0)
    yaw_rate_error_tau_s: float = key(10.0, "correlation time of that yaw-rate error, s", 0.05, 60.0)
    articulation_sd_deg: float = key(0.4, "1-sigma noise of the pot's articulation reading, degrees", 0.01, 10.0)
    odometry_sd_mps: float = key(0.01, "1-sigma noise of the encoders' mean speed over one odometry window (counts quantised), m/s", 0.0001, 1.0)
    odometry_window_s: float = key(0.1, "wheel speed is fused once per window of this length, windows not overlapping, s", 0.02, 2.0)
    slip_wander_frac: float = key(0.02, "1-sigma wander of the slip about its mean (patchy ground), fraction", 0.0001, 0.5)
    slip_wander_tau_s: float = key(5.0, "correlation time of that wander, s", 0.1, 600.0)
    odometry_scale_prior: float = key(0.97, "odometry scale (ground distance per wheel distance, 1 - slip) before it is learnt, fraction", 0.3, 1.2)
    odometry_scale_prior_sd: float = key(0.05, "prior 1-sigma of the odometry scale, fraction", 0.0001, 0.5)
    odometry_scale_walk_per_sqrt_s: float = key(0.002, "random walk of the mean odometry scale (the ground changes), fraction per sqrt(s)", 0.0, 0.1)
    ground_change_chi2: float = key(6.6, "the wheels' slip deviation the fixes demand, squared over its wander's variance (slip_wander_frac), beyond which the ground has changed (a wet patch), not the slip wandered: the odometry scale's variance and the deviation's are raised by the excess, so the scale is learnt in seconds and doubted as much as it moved (chi-square, 1 degree of freedom; 6.6 = 99 %)", 1.0, 1000.0)
    heading_bias_walk_deg_per_sqrt_s: float = key(0.01, "random walk of each compass's bias, degrees per sqrt(s)", 0.0, 10.0)
    gyro_bias_walk_dps_per_sqrt_s: float = key(0.0005, "random walk of each gyro's bias (Phidget 1044: 0.0042 deg/s bias instability), deg/s per sqrt(s)", 0.0, 1.0)
    gate_chi2_2dof: float = key(13.8, "Mahalanobis gate for a GNSS position (chi-square, 2 degrees of freedom; 13.8 = 99.9 %)", 1.0, 1000.0)
    gate_chi2_1dof: float = key(10.8, "Mahalanobis gate for one-dimensional measurements (10.8 = 99.9 %)", 1.0, 1000.0)
    max_consecutive_rejections: int = key(5, "after this many fixes rejected in a row the filter, not the receiver, is taken to be wrong: re-widen and accept, count", 1, 1000)
    max_step_m: float = key(0.05, "largest correction of the position passed on at once; the estimate glides through the rest, m", 0.001, 10.0)
    glide_mps: float = key(0.25, "how fast the estimate closes on a correction larger than max_step_m, m/s", 0.01, 10.0)


@dataclass(frozen=True)
class Controller:
    """The navigation controller (Arduino Mega 2560, firmware/)."""

    port: str = key("/dev/ttyUSB0", "serial device of the navigation controller")
    baud: int = key(115200, "link baud rate, bit/s", 9600, 1_000_000)
    command_timeout_ms: int = key(500, "firmware drops to the safe state after this long without a valid command (firmware hard maximum 1000), ms", 50, 1000)
    threshold_deg: float = key(3.5, "E_t: relay dead band around the articulation target (Algorithm 1), degrees; keep above half of valve rate x valve delay or the relays limit-cycle", 0.05, 10.0)
    min_switch_interval_ms: int = key(60, "shortest time between relay changes, against chatter, ms", 0, 2000)
    swash_min_pct: float = key(0.0, "lowest swashplate servo position allowed, % of travel", 0.0, 100.0)
    swash_neutral_pct: float = key(50.0, "swashplate servo position at neutral (90 degrees), % of travel; 45..55: what the firmware accepts at the handshake (compiled in, controller.h: 87..93 degrees on the reference linkage, at least 7 degrees inside the pump's 80..108 degree deadband, so that its safe state cannot drive)", 45.0, 55.0)
    swash_max_pct: float = key(100.0, "highest swashplate servo position allowed, % of travel", 0.0, 100.0)
    throttle_min_pct: float = key(0.0, "throttle servo at idle, % of travel", 0.0, 100.0)
    throttle_max_pct: float = key(100.0, "throttle servo at full, % of travel", 0.0, 100.0)
    throttle_run_pct: float = key(80.0, "throttle held during a pass (paper: about 2200 of 2500 rpm), % of travel", 0.0, 100.0)


@dataclass(frozen=True)
class Swashplate:
    """The hydrostatic pump's swashplate lever on a linear servo (paper §2.7, Fig. 12)."""

    deg_at_0_pct: float = key(60.0, "swashplate angle at servo 0 %, degrees (full reverse)", 0.0, 180.0)
    deg_at_100_pct: float = key(120.0, "swashplate angle at servo 100 %, degrees (full forward)", 0.0, 180.0)
    neutral_deg: float = key(90.0, "swashplate angle with the rover stationary, degrees", 0.0, 180.0)
    forward_deadband_deg: float = key(108.0, "the rover moves forward only beyond this angle, degrees", 0.0, 180.0)
    reverse_deadband_deg: float = key(80.0, "the rover moves backward only below this angle, degrees", 0.0, 180.0)
    max_forward_speed_mps: float = key(1.8, "nominal ground speed at full forward swashplate, m/s", 0.1, 10.0)


@dataclass(frozen=True)
class Control:
    """Path tracking and speed control (paper §2.5–2.7)."""

    tracker: str = key(next(iter(TRACKERS)), "path-tracking law used by repeat (its parameters: [control.<name>]; "
                       "control/trackers.py TRACKERS)", choices=tuple(TRACKERS))
    log_rate_hz: float = key(5.0, "run-log rows per second (at least one per control tick; 5 = the GNSS trace the paper measured)", 0.1, 100.0)
    articulation_rate_dps: float = key(20.0, "what the host assumes the valves achieve, deg/s (measure it: calibrate)", 0.5, 200.0)
    target_speed_mps: float = key(1.2, "speed along the path, m/s (paper: 1.2)", 0.05, 5.0)
    speed_p_gain_pct_per_mps: float = key(22.0, "P gain of the speed loop (paper: 22), swashplate % per m/s of error", 0.0, 200.0)
    speed_loop_rate_hz: float = key(10.0, "rate the speed loop runs at when the tracking law runs slower, Hz (it runs at the law's rate or this, whichever is faster; at the paper's 1 Hz alone a P loop on a drive that lags by a second surges)", 0.1, 100.0)
    swash_rate_limit_pct_per_s: float = key(40.0, "largest change of the swashplate command, %/s", 1.0, 1000.0)
    articulation_rate_limit_dps: float = key(60.0, "largest change of the articulation target, deg/s", 1.0, 1000.0)
    stop_lag_s: float = key(0.8, "time constant of the drive's slowdown at neutral, used to stop on the path's end, s", 0.0, 10.0)
    end_tolerance_m: float = key(0.3, "the pass ends when the reference point is this close to the path's end, m", 0.01, 5.0)
    # One table per law, [control.<name>], its keys declared by the law (control/trackers.py TRACKERS).
    trackers: SubTables = field(default_factory=lambda: SubTables.defaults(TRACKER_TABLES),
                                metadata={"subtables": TRACKER_TABLES})

    def params(self, tracker: str | None = None):
        """The parameters of ``tracker`` (default: ``tracker``), its ``[control.<name>]`` table."""
        return self.trackers[tracker or self.tracker]


@dataclass(frozen=True)
class Safety:
    """Reasons to stop an autonomous pass (docs/design.md §8.3)."""

    max_cross_track_m: float = key(1.0, "stop when the cross-track error exceeds this, m", 0.05, 20.0)
    gnss_timeout_s: float = key(15.0, "stop when no acceptable fix has arrived for this long, s: outages are dead-reckoned and the pass stops on max_position_sd_m, or here, whichever comes first (make faults: 30 s blind ended 0.42 m off the path while the 1-sigma still read under 0.3 m); 0.1..60: over a minute blind the dead-reckoned rover is past half the 0.9144 m row spacing, whatever its 1-sigma says", 0.1, 60.0)
    controller_timeout_s: float = key(1.0, "stop when no telemetry has arrived for this long, s; 0.05..5: telemetry comes at 50 Hz, and 5 s is 6 m at 1.2 m/s driven without the host seeing the articulation, the e-stop or the firmware's faults", 0.05, 5.0)
    max_position_sd_m: float = key(0.3, "stop when the estimate's 1-sigma position uncertainty exceeds this, m", 0.01, 10.0)
    stuck_articulation_s: float = key(6.0, "stop when articulation has not moved towards a target more than 5 degrees away for this long, s", 0.5, 120.0)
    stall_s: float = key(5.0, "stop when commanded forward but no wheel motion for this long, s", 0.5, 120.0)
    pass_time_factor: float = key(3.0, "stop a pass that has taken this many times its path's length at the target speed (turns are slower, starts take time)", 1.1, 100.0)
    pass_time_margin_s: float = key(120.0, "added to that limit, for the start and short paths, s", 0.0, 86400.0)
    corrections_slow_age_s: float = key(5.0, "cap the speed target at corrections_slow_speed_mps while the RTK corrections are older than this, s (from the NTRIP stream, else GGA's age of differential); 0.5..60: less than corrections_stop_age_s", 0.5, 60.0)
    corrections_slow_speed_mps: float = key(0.5, "speed target cap while the corrections are older than corrections_slow_age_s, m/s", 0.05, 5.0)
    corrections_stop_age_s: float = key(15.0, "stop the pass when the RTK corrections are older than this, s: before the receiver gives up RTK fixed (tens of seconds on a u-blox F9P); more than corrections_slow_age_s; 1..60: by a minute the receiver has left RTK fixed and the pass would drive on float", 1.0, 60.0)
    max_base_shift_m: float = key(0.02, "largest distance the base station's antenna reference point (RTCM 1005/1006) may have moved since the teach before repeat refuses to start, m (every taught row moves with the base); 0..0.5: over half the 0.9144 m row spacing the wheels run on the next row", 0.0, 0.5)
    max_path_gap_m: float = key(5.0, "longest step between taught waypoints repeat drives, whatever flag it is given, m (across a gap the spline invents the way; spline refuses over 3 m without --accept-undrivable); 1..10: a fix or two lost at teaching speed is under 1 m, and over 10 m a 3-degree heading error at the gap's ends is half a row off", 1.0, 10.0)
    join_max_offset_m: float = key(1.0, "farthest the rover may stand from the path for repeat --join nearest or --resume to start there, m (farther, repeat refuses, saying how far and which way); 0.05..5 and at most max_cross_track_m: the tracker converges from it (the simulated rover joining 0.8 m left of the paper's field at s = 20 m, facing 20 degrees further left, came within 0.87 m of the path at worst), and a join beyond the cross-track stop would stop the pass at once", 0.05, 5.0)
    join_max_heading_deg: float = key(30.0, "largest angle between the rover and the path's direction at the join point for repeat --join nearest or --resume to start there, degrees; 1..60: the paper's and the pure-pursuit laws steer back from it within the hinge's stops, and beyond 60 the nearest point may be on the return row of a U-turn", 1.0, 60.0)


@dataclass(frozen=True)
class Sim:
    """The simulated rover (docs/design.md §7): what makes the real one hard. Truth, not the filter's beliefs."""

    physics_rate_hz: float = key(200.0, "integration rate of the simulated rover, Hz", 20.0, 5000.0)
    articulation_rate_dps: float = key(25.0, "articulation rate with a valve open, deg/s (paper: the rover turns slowly)", 0.5, 200.0)
    articulation_rate_sd_frac: float = key(0.1, "pass-to-pass spread of the valve rate (oil temperature, engine load), fraction", 0.0, 0.5)
    valve_delay_s: float = key(0.25, "relay-to-cylinder-motion delay of the hydraulic valves, s", 0.0, 2.0)
    speed_lag_s: float = key(0.8, "first-order time constant of the hydrostatic drive's speed, s", 0.01, 10.0)
    pump_deadband_shift_deg: float = key(0.0, "the simulated pump's forward and reverse deadband edges moved by this much from the profile's [swashplate] ones, degrees (a worn or differently set pump; the host keeps the profile's)", -5.0, 5.0)
    slip_base_frac: float = key(0.03, "longitudinal wheel slip on firm ground, fraction of wheel speed", 0.0, 0.5)
    slip_turn_frac_per_rad: float = key(0.08, "extra longitudinal slip per radian of articulation, fraction/rad", 0.0, 1.0)
    turn_understeer_frac_per_rad: float = key(0.3, "turning-rate loss to tyre scrub on soil per radian of articulation at 1.2 m/s (scales with speed squared), fraction/rad (paper §3.2: the wheels slipped in turns)", 0.0, 1.5)
    side_slip_deg_per_rad: float = key(3.0, "lateral slip angle of the front body per radian of articulation at speed, degrees/rad", 0.0, 30.0)
    slip_noise_frac: float = key(0.01, "random walk of the slip (patchy ground), fraction", 0.0, 0.5)
    gnss_rate_hz: float = key(5.0, "fix rate of the simulated receiver, Hz", 0.5, 50.0)
    gnss_latency_s: float = key(0.08, "time from fix epoch to the last byte of its GGA, s", 0.0, 1.0)
    rtk_fixed_sd_m: float = key(0.010, "1-sigma horizontal error of an RTK fixed fix, m", 0.0, 1.0)
    rtk_float_sd_m: float = key(0.20, "1-sigma horizontal error of an RTK float fix, m", 0.0, 10.0)
    dgps_sd_m: float = key(0.5, "1-sigma horizontal error of a DGPS fix, m", 0.0, 20.0)
    single_sd_m: float = key(1.5, "1-sigma horizontal error of a single fix, m", 0.0, 50.0)
    gnss_error_tau_s: float = key(5.0, "correlation time of the GNSS error (multipath, atmosphere), s", 0.01, 600.0)
    gnss_white_frac: float = key(0.5, "share of the GNSS error variance that is white from fix to fix, fraction", 0.0, 1.0)
    fix_quality: str = key("rtk-fixed", "fix type the simulated receiver reports", choices=MIN_QUALITY_NAMES)
    field_declination_deg: float = key(-5.47, "true magnetic declination at the simulated field, degrees east-positive (WMM2015v2, Tifton, Oct 2019)", -90.0, 90.0)
    field_dip_deg: float = key(60.16, "true magnetic dip (inclination) at the simulated field, degrees down (WMM2015v2, Tifton, Oct 2019)", -90.0, 90.0)
    field_strength_gauss: float = key(0.4749, "true field strength at the simulated field, gauss (WMM2015v2; paper: 0.47459)", 0.1, 1.0)
    terrain_roll_deg: float = key(1.0, "amplitude of the field's east-west slope (roll on north-south rows), degrees", 0.0, 20.0)
    terrain_pitch_deg: float = key(0.5, "amplitude of the field's north-south slope, degrees", 0.0, 20.0)
    terrain_wavelength_m: float = key(12.0, "wavelength of the rolling field, m", 0.5, 1000.0)
    terrain_seed: int = key(0, "which field: the ground's phase (the same in teach and repeat)", 0, 2**31 - 1)
    pot_noise_count: float = key(1.0, "1-sigma electrical noise of one pot ADC sample, counts", 0.0, 50.0)
    imu_heading_sd_deg: float = key(1.0, "1-sigma noise of an IMU heading, degrees", 0.0, 45.0)
    imu_heading_bias_deg: float = key(1.5, "1-sigma of each IMU's constant heading bias (residual compass error), degrees", 0.0, 45.0)
    gyro_noise_dps: float = key(0.1, "1-sigma white noise of each IMU gyro axis per sample, deg/s (Phidget 1044: 0.095)", 0.0, 10.0)
    gyro_bias_dps: float = key(0.05, "1-sigma of each gyro axis's constant bias, deg/s", 0.0, 10.0)
    accel_noise_mps2: float = key(0.15, "1-sigma noise of each accelerometer axis per sample on the running rover, engine and ground vibration included, m/s^2 (sensor alone, Phidget 1044: 0.0027)", 0.0, 10.0)
    accel_bias_mps2: float = key(0.01, "1-sigma of each accelerometer axis's constant bias after the installer levels the IMU, m/s^2 (0.01 = 0.06 degrees of tilt)", 0.0, 1.0)
    gnss_gst: int = key(1, "1: the simulated receiver sends GST (its own error estimate) each epoch; 0: it does not", 0, 1)
    gst_sd_ratio: float = key(0.7, "what the receiver's GST reports over its true error: below 1, receivers are optimistic, fraction", 0.01, 10.0)
    rtk_hold_s: float = key(30.0, "how long the simulated receiver keeps RTK fixed once corrections stop (a corrections_outage event), then RTK float, s", 0.0, 3600.0)
    base_station_id: int = key(0, "reference station id the simulated base sends (GGA's last field)", 0, 4095)
    base_lat_deg: float = key(31.4725, "latitude of the simulated base station's antenna, degrees north (beside the paper's field)", -90.0, 90.0)
    base_lon_deg: float = key(-83.5325, "longitude of the simulated base station's antenna, degrees east", -180.0, 180.0)
    base_height_m: float = key(80.0, "ellipsoidal height of the simulated base station's antenna, m", -500.0, 9000.0)
    telemetry_rate_hz: float = key(50.0, "telemetry rate of the simulated navigation controller, Hz", 1.0, 500.0)
    imu_rate_hz: float = key(25.0, "IMU sentence rate, Hz", 1.0, 500.0)
    operator_lookahead_m: float = key(2.5, "how far ahead the simulated person looks when steering, m", 0.5, 20.0)
    operator_reaction_s: float = key(0.4, "reaction time of the simulated person, s", 0.0, 3.0)
    operator_wobble_m: float = key(0.03, "amplitude of the person's weave about the intended line, m", 0.0, 1.0)
    operator_row_speed_mps: float = key(1.2, "speed the person drives along a row, m/s", 0.1, 5.0)
    operator_turn_speed_mps: float = key(0.5, "speed the person slows to in a tight turn, m/s", 0.05, 5.0)
    rover_seed: int = key(1, "which physical rover: seeds how its true pot, encoders and magnetometers differ from the nominal (paper) values; the same in teach, repeat and calibrate, not the run's --seed", 0, 2**31 - 1)
    calibration_error: bool = key(True, "true: the simulated rover's pot centre and slopes, encoder scales and magnetometer hard/soft iron differ from the nominal by realistic amounts (rover_seed), so calibration has something to find; false: it is exactly what this profile says", None, None)
    mag_noise_gauss: float = key(0.001, "1-sigma noise of each magnetometer axis per sample, gauss", 0.0, 0.1)

    def sd_m_for(self, quality: FixQuality) -> float:
        """The simulated receiver's 1-sigma horizontal error for a fix of this quality, m (PPS and the rest: single's)."""
        return _by_quality(quality, self.rtk_fixed_sd_m, self.rtk_float_sd_m, self.dgps_sd_m, self.single_sd_m)


_IDENTITY3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class Compass:
    """Magnetometer calibration per IMU (teachrepeat calibrate compass): corrected = soft_iron . (raw - hard_iron)."""

    heading_from: str = key("imu", "heading the host uses: imu (the heading each IMU reports) or magnetometer (computed on the host from the raw field with the calibration below, tilt-compensated); calibrate compass sets it",
                            choices=("imu", "magnetometer"))
    imu1_hard_iron: tuple = key((0.0, 0.0, 0.0), "IMU 1 hard-iron offset [x, y, z] (x forward, y left, z up), raw magnetometer units (gauss)", -1.0e4, 1.0e4, shape=(3,))
    imu1_soft_iron: tuple = key(_IDENTITY3, "IMU 1 soft-iron matrix, 3 rows of 3, gauss per raw unit", -10.0, 10.0, shape=(3, 3))
    imu2_hard_iron: tuple = key((0.0, 0.0, 0.0), "IMU 2 hard-iron offset [x, y, z], raw magnetometer units (gauss)", -1.0e4, 1.0e4, shape=(3,))
    imu2_soft_iron: tuple = key(_IDENTITY3, "IMU 2 soft-iron matrix, 3 rows of 3, gauss per raw unit", -10.0, 10.0, shape=(3, 3))

    def hard_iron(self, imu_id: int) -> tuple:
        return self.imu1_hard_iron if imu_id == 1 else self.imu2_hard_iron

    def soft_iron(self, imu_id: int) -> tuple:
        return self.imu1_soft_iron if imu_id == 1 else self.imu2_soft_iron


@dataclass(frozen=True)
class Profile:
    """The whole rover profile: one section per table of the TOML file."""

    name: str = key("rover", "a name for this rover, shown in logs")
    rover: Rover = field(default_factory=Rover)
    antenna: Antenna = field(default_factory=Antenna)
    pot: Pot = field(default_factory=Pot)
    encoders: Encoders = field(default_factory=Encoders)
    imu: Imu = field(default_factory=Imu)
    gnss: Gnss = field(default_factory=Gnss)
    estimate: Estimate = field(default_factory=Estimate)
    controller: Controller = field(default_factory=Controller)
    swashplate: Swashplate = field(default_factory=Swashplate)
    control: Control = field(default_factory=Control)
    safety: Safety = field(default_factory=Safety)
    learn: LearnParams = field(default_factory=LearnParams)
    compass: Compass = field(default_factory=Compass)
    sim: Sim = field(default_factory=Sim)


SECTIONS: dict[str, type] = {f.name: f.default_factory for f in fields(Profile) if f.name != "name"}  # type: ignore[misc]

#: Sections a profile may leave out, or leave keys out of: the simulated rover's (its defaults are
#: the simulator's own, and a real rover never reads them). Every other key must be in the file: an
#: absent one would take the paper rover's value without a word (a half-copied profile drove on the
#: paper's pot, encoders and compass, exit 0), and an autonomous machine stops on any doubt.
OPTIONAL_SECTIONS = frozenset({"sim"})


def _missing_keys(data: dict) -> list[str]:
    """The sections the document lacks (one line), and the keys each present one lacks (a line each).

    ``OPTIONAL_SECTIONS`` may be absent or partial. A key of the old layout (:data:`MOVED_KEYS`)
    has its own line naming its new place; the keys it stands for are not reported missing too.
    """
    lines, gone = [], []
    for name, cls in SECTIONS.items():
        if name in OPTIONAL_SECTIONS:
            continue
        table = data.get(name)
        if table is None:
            gone.append(f"[{name}]")
        elif isinstance(table, dict):  # not a table at all is its own problem
            moved = {new for (sec, k), places in MOVED_KEYS.items() if sec == name and k in table for new in places}
            lines += _missing_in(cls, table, name, moved)
    if gone:
        lines.insert(0, f"missing section{'s' if len(gone) > 1 else ''} {', '.join(gone)}: a profile sets every key "
                        f"of every section but [sim] (copy profiles/mpr.toml, then set this rover's values; "
                        f"calibrate writes [pot], [encoders] and [compass])")
    return lines


def _missing_in(cls: type, table: dict, section: str, moved: set[tuple[str, str]]) -> list[str]:
    """The keys a present table lacks, then its sub-tables' (one line each), but for those in ``moved``."""
    lines = []
    absent = [f.name for f in _keys(cls) if f.name not in table and (section, f.name) not in moved]
    if absent:
        lines.append(f"[{section}] missing key{'s' if len(absent) > 1 else ''} {', '.join(absent)} "
                     f"(profiles/mpr.toml has each, documented; an absent key is never filled in)")
    for tables in _subtables(cls).values():
        for name, t in tables.items():
            sub = table.get(name, {})
            if isinstance(sub, dict):  # not a table at all is its own problem
                lines += _missing_in(t, sub, f"{section}.{name}", moved)
    return lines


def _check_value(where: str, ftype: Any, meta: dict, value: Any, problems: list[str]) -> Any:
    """Type- and range-check one value; return it converted (int -> float)."""
    if meta.get("shape"):
        return _check_array(where, meta, value, problems)
    if ftype is bool:
        if not isinstance(value, bool):
            problems.append(f"{where}: expected true or false, got {value!r}")
            return None
        return value
    if ftype is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            problems.append(f"{where}: expected a number, got {value!r}")
            return None
        value = float(value)
        if not math.isfinite(value):
            # TOML allows nan and inf; a NaN limit would pass every comparison and disarm a check.
            problems.append(f"{where}: expected a finite number, got {value!r}")
            return None
    elif ftype is int:
        if isinstance(value, bool) or not isinstance(value, int):
            problems.append(f"{where}: expected a whole number, got {value!r}")
            return None
    elif ftype is str:
        if not isinstance(value, str):
            problems.append(f"{where}: expected a string, got {value!r}")
            return None
        if meta.get("choices") and value not in meta["choices"]:
            problems.append(f"{where}: {value!r} is not one of {', '.join(meta['choices'])}")
            return None
        return value
    lo, hi = meta.get("lo"), meta.get("hi")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        problems.append(f"{where}: {value} is outside [{lo}, {hi}] ({meta['doc']})")
        return None
    return value


def _check_array(where: str, meta: dict, value: Any, problems: list[str]) -> Any:
    """An array key: nested lists of finite numbers of the declared shape, each within [lo, hi]."""
    shape = meta["shape"]

    def conv(v, dims):
        if not dims:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"expected a finite number, got {v!r}")
            lo, hi = meta.get("lo"), meta.get("hi")
            if (lo is not None and v < lo) or (hi is not None and v > hi):
                raise ValueError(f"{v} is outside [{lo}, {hi}]")
            return float(v)
        if not isinstance(v, (list, tuple)) or len(v) != dims[0]:
            raise ValueError(f"expected a list of {dims[0]}, got {v!r}")
        return tuple(conv(x, dims[1:]) for x in v)

    try:
        return conv(value, tuple(shape))
    except ValueError as exc:
        what = " x ".join(map(str, shape))
        problems.append(f"{where}: {exc} (an array of {what} numbers: {meta['doc']})")
        return None


# Keys that were renamed: an old profile gets the new name in its error line, not only "unknown".
RENAMED_KEYS = {
    ("control", "preview_row_lookahead_min_m"): "preview_row_lookahead_m (the look-ahead on steady rows at any "
                                                "speed, no longer a floor; profiles/mpr.toml has 2.64)",
}

#: The [control] keys of the layout before each tracker had its own table (issue 28), each to its new
#: places, ``(section, key)``: an old profile gets one line per key naming them, all at once.
_OLD_PREVIEW_KEYS = ("delay_s", "valve_lead_s", "time_s", "lookahead_min_m", "lookahead_time_s", "lookahead_max_m",
                     "row_lookahead_m", "integral_gain_1pm2", "min_speed_mps", "max_lateral_accel_mps2",
                     "end_decel_mps2", "crab_distance_m", "end_creep_m", "lag_tolerance_deg",
                     "lag_tolerance_speed_mps", "pulse_max_deg", "pulse_settle_s", "pulse_spacing_m", "pulse_min_deg",
                     "entry_dead_band_share", "row_error_budget_m", "pulse_feedback_share", "pulse_in_turns",
                     "pulse_quantum_s", "pulse_learn_rate", "still_rate_share", "learn_coast")
MOVED_KEYS: dict[tuple[str, str], tuple[tuple[str, str], ...]] = {
    ("control", "loop_rate_hz"): (("control.paper", "rate_hz"), ("control.pure-pursuit", "rate_hz")),
    ("control", "fast_loop_rate_hz"): (("control.preview", "rate_hz"), ("control.stanley", "rate_hz")),
    ("control", "lookahead_m"): (("control.paper", "lookahead_m"), ("control.pure-pursuit", "lookahead_m")),
    ("control", "k_path_error"): (("control.paper", "k_path_error"),),
    ("control", "stanley_gain_per_s"): (("control.stanley", "gain_per_s"),),
    ("control", "stanley_softening_mps"): (("control.stanley", "softening_mps"),),
    **{("control", f"preview_{k}"): (("control.preview", k),) for k in _OLD_PREVIEW_KEYS},
}


def _moved_line(section: str, k: str) -> str:
    places = " and ".join(f"[{s}] {n}" for s, n in MOVED_KEYS[(section, k)])
    return f"[{section}] {k} is now {places}"


def _subtables(cls: type) -> dict[str, dict[str, type]]:
    """``{field name: {table name: type}}`` of a section's fields that hold sub-tables (``[control.<name>]``)."""
    return {f.name: f.metadata["subtables"] for f in fields(cls) if "subtables" in f.metadata}


def _keys(cls: type) -> list:
    """A section's own keys: its fields but those holding sub-tables."""
    return [f for f in fields(cls) if "subtables" not in f.metadata]


def section_types(cls: type, section: str) -> dict[str, type]:
    """``{section name: type}`` of a section and of each of its sub-tables (``control``, ``control.preview``, ...)."""
    out = {section: cls}
    for tables in _subtables(cls).values():
        for name, t in tables.items():
            out.update(section_types(t, f"{section}.{name}"))
    return out


def build_section(cls: type, table: dict, section: str, problems: list[str],
                  invalid: set[tuple[str, str]] | None = None) -> Any:
    """Build one section dataclass from a TOML table, collecting problems.

    Parameters
    ----------
    cls : the section's dataclass.
    table : the TOML table as parsed.
    section : the section's name, for the problem lines.
    problems : each problem is appended here, one line each.
    invalid : if given, ``(section, key)`` is added for every key that failed its own check;
        the section then holds that key's default, which the cross-field rules must not judge.

    Returns
    -------
    The section, with the default in place of each key that failed.
    """
    hints = get_type_hints(cls)
    known = {f.name: f for f in _keys(cls)}
    holders = _subtables(cls)
    sub_of = {name: (holder, t) for holder, tables in holders.items() for name, t in tables.items()}
    built: dict[str, Any] = {}
    kwargs = {}
    for k, v in table.items():
        if k in sub_of:
            where = f"{section}.{k}"
            if not isinstance(v, dict):
                problems.append(f"[{where}] must be a table")
                if invalid is not None:
                    invalid.update(all_keys(sub_of[k][1], where))
                continue
            built[k] = build_section(sub_of[k][1], v, where, problems, invalid)
            continue
        if k not in known:
            if (section, k) in MOVED_KEYS:
                problems.append(_moved_line(section, k))
                continue
            renamed = RENAMED_KEYS.get((section, k))
            problems.append(f"[{section}] unknown key {k!r}" + (f"; renamed {renamed}" if renamed else ""))
            continue
        checked = _check_value(f"[{section}] {k}", hints[k], known[k].metadata, v, problems)
        if checked is not None:
            kwargs[k] = checked
        elif invalid is not None:
            invalid.add((section, k))
    for holder, tables in holders.items():
        kwargs[holder] = SubTables(tuple((name, built[name] if name in built else t()) for name, t in tables.items()))
    return cls(**kwargs)


def all_keys(cls: type, section: str) -> set[tuple[str, str]]:
    """``(section, key)`` of every key of a section and of its sub-tables."""
    return {(name, f.name) for name, t in section_types(cls, section).items() for f in _keys(t)}


#: ``(section, key)`` of every key a profile declares, sub-tables' too.
_ALL_KEYS: frozenset[tuple[str, str]] = frozenset().union(*(all_keys(cls, name) for name, cls in SECTIONS.items()))


@dataclass(frozen=True)
class _CrossRule:
    """One rule over several keys: the keys it reads, whether it holds, and its problem line."""

    keys: tuple[tuple[str, str], ...]  # (section, key) of every key the rule reads
    holds: Callable[[Profile], bool]
    message: Callable[[Profile], str]


def _rule(keys: str, holds: Callable[[Profile], bool], message: str | Callable[[Profile], str]) -> _CrossRule:
    """A :class:`_CrossRule` from ``"section.key section.key ..."``; ``message`` a fixed line or one built from the profile."""
    pairs = tuple(tuple(k.rsplit(".", 1)) for k in keys.split())
    for section, name in pairs:
        # A misspelt key would never match a failed one, and the rule would judge a default: refuse it at import.
        if (section, name) not in _ALL_KEYS:
            raise ValueError(f"cross-field rule reads {section}.{name}, which the profile does not declare")
    return _CrossRule(pairs, holds, message if callable(message) else (lambda p, m=message: m))  # type: ignore[arg-type]


#: Rules that involve more than one key, in the order their lines are reported.
_CROSS_RULES: tuple[_CrossRule, ...] = (
    # The pass slows on old corrections to give them time to come back; stopping first would skip that.
    _rule("safety.corrections_slow_age_s safety.corrections_stop_age_s",
          lambda p: p.safety.corrections_slow_age_s < p.safety.corrections_stop_age_s,
          "[safety] corrections_slow_age_s must be less than corrections_stop_age_s (slow first, then stop)"),
    # A join farther off than the cross-track stop would stop the pass on its first tick.
    _rule("safety.join_max_offset_m safety.max_cross_track_m",
          lambda p: p.safety.join_max_offset_m <= p.safety.max_cross_track_m,
          lambda p: (f"[safety] join_max_offset_m ({p.safety.join_max_offset_m:g} m) must not exceed "
                     f"max_cross_track_m ({p.safety.max_cross_track_m:g} m): a join there would stop at once")),
    _rule("controller.swash_min_pct controller.swash_neutral_pct controller.swash_max_pct",
          lambda p: p.controller.swash_min_pct <= p.controller.swash_neutral_pct <= p.controller.swash_max_pct,
          "[controller] swash_neutral_pct must lie between swash_min_pct and swash_max_pct"),
    # The firmware takes a pot average within 8 counts of a rail for a broken wire (controller.h
    # kPotRailCounts): a calibration that puts full lock there stops every tight turn on FAULT_POT.
    _rule("pot.centre_count pot.left_slope_deg_per_count pot.right_slope_deg_per_count rover.max_articulation_deg",
          lambda p: (p.pot.centre_count - p.rover.max_articulation_deg / p.pot.left_slope_deg_per_count >= POT_RAIL_COUNTS
                     and p.pot.centre_count + p.rover.max_articulation_deg / p.pot.right_slope_deg_per_count
                     <= ADC_MAX_COUNT - POT_RAIL_COUNTS),
          lambda p: (f"[pot] full lock ({p.rover.max_articulation_deg:g} degrees, [rover] max_articulation_deg) reads "
                     f"{p.pot.centre_count - p.rover.max_articulation_deg / p.pot.left_slope_deg_per_count:.0f} counts "
                     f"left and {p.pot.centre_count + p.rover.max_articulation_deg / p.pot.right_slope_deg_per_count:.0f}"
                     f" right: both must lie within {POT_RAIL_COUNTS}..{ADC_MAX_COUNT - POT_RAIL_COUNTS}, else the "
                     "firmware takes it for a broken pot wire (check centre_count and the slopes: calibrate pot)")),
    _rule("controller.throttle_min_pct controller.throttle_max_pct",
          lambda p: p.controller.throttle_min_pct <= p.controller.throttle_max_pct,
          "[controller] throttle_min_pct must not exceed throttle_max_pct"),
    _rule("controller.throttle_min_pct controller.throttle_run_pct controller.throttle_max_pct",
          lambda p: p.controller.throttle_min_pct <= p.controller.throttle_run_pct <= p.controller.throttle_max_pct,
          "[controller] throttle_run_pct must lie between throttle_min_pct and throttle_max_pct"),
    _rule("swashplate.deg_at_0_pct swashplate.deg_at_100_pct swashplate.reverse_deadband_deg "
          "swashplate.neutral_deg swashplate.forward_deadband_deg",
          lambda p: (min(p.swashplate.deg_at_0_pct, p.swashplate.deg_at_100_pct) <= p.swashplate.reverse_deadband_deg
                     <= p.swashplate.neutral_deg <= p.swashplate.forward_deadband_deg
                     <= max(p.swashplate.deg_at_0_pct, p.swashplate.deg_at_100_pct)),
          "[swashplate] need deg_at_0_pct <= reverse_deadband_deg <= neutral_deg <= forward_deadband_deg <= deg_at_100_pct"),
    # The paper's goal is L ahead along the path: it must lie beyond the end's tolerance.
    *(_rule(f"control.end_tolerance_m control.{law}.lookahead_m",
            lambda p, law=law: p.control.end_tolerance_m < p.control.params(law).lookahead_m,
            f"[control] end_tolerance_m must be shorter than [control.{law}] lookahead_m")
      for law in ("paper", "pure-pursuit")),
    # The swashplate is at full stroke at max_forward_speed_mps: a faster target can be asked for,
    # never driven, and the speed loop would sit at full swashplate the whole pass. The same bound,
    # slack and wording as repeat's --speed (runtime/options.py PassOptions.resolve), so both refuse alike.
    _rule("control.target_speed_mps swashplate.max_forward_speed_mps",
          lambda p: p.control.target_speed_mps <= p.swashplate.max_forward_speed_mps + 1e-9,
          lambda p: (f"[control] target_speed_mps must be at most {p.swashplate.max_forward_speed_mps:g} m/s, "
                     f"[swashplate] max_forward_speed_mps; got {p.control.target_speed_mps:g}")),
    # L = L0 + t v grows from the standstill look-ahead to the longest: a longest shorter than the
    # standstill one is a contradiction (the preview tracker would quietly hold L at the standstill one).
    _rule("control.preview.lookahead_min_m control.preview.lookahead_max_m",
          lambda p: p.control.params("preview").lookahead_min_m <= p.control.params("preview").lookahead_max_m,
          lambda p: (f"[control.preview] lookahead_min_m ({p.control.params('preview').lookahead_min_m:g} m) must "
                     f"not exceed lookahead_max_m ({p.control.params('preview').lookahead_max_m:g} m): the look-ahead "
                     f"grows from the first to the second")),
    # Gaps under the dead band are left alone, gaps up to the limit pulsed: a dead band above the
    # limit leaves nothing to pulse, and the preview tracker refuses it only when a pass starts.
    # A limit of 0 means no pulses at all, whatever the dead band.
    _rule("control.preview.pulse_min_deg control.preview.pulse_max_deg",
          lambda p: p.control.params("preview").pulse_max_deg == 0
          or p.control.params("preview").pulse_min_deg <= p.control.params("preview").pulse_max_deg,
          lambda p: (f"[control.preview] pulse_min_deg ({p.control.params('preview').pulse_min_deg:g} degrees) must "
                     f"not exceed pulse_max_deg ({p.control.params('preview').pulse_max_deg:g} degrees; 0 for no "
                     f"pulses)")),
)


def _cross_checks(p: Profile, invalid: frozenset[tuple[str, str]] | set[tuple[str, str]] = frozenset()) -> list[str]:
    """Problem lines of the rules that involve more than one key.

    Parameters
    ----------
    p : the profile as built.
    invalid : ``(section, key)`` of every key that failed its own check. A rule that reads one is
        skipped: ``p`` holds the default in its place, not the user's value, and a line about the
        default would be nonsense. Every other rule runs, so that one load lists every problem.

    Returns
    -------
    One line per broken rule, in :data:`_CROSS_RULES` order.
    """
    return [rule.message(p) for rule in _CROSS_RULES if invalid.isdisjoint(rule.keys) and not rule.holds(p)]


def profile_from_dict(data: dict, source: str = "profile") -> Profile:
    """Validate a parsed TOML document and build the :class:`Profile`.

    Every key is checked on its own (known, type, range), then every cross-field rule whose keys
    all passed, so that one load reports every problem.

    Raises
    ------
    ProfileError
        listing every problem found, one per line.
    """
    problems: list[str] = []
    invalid: set[tuple[str, str]] = set()
    kwargs: dict[str, Any] = {}
    for k, v in data.items():
        if k == "name":
            if isinstance(v, str):
                kwargs["name"] = v
            else:
                problems.append(f"name: expected a string, got {v!r}")
        elif k in SECTIONS:
            if not isinstance(v, dict):
                problems.append(f"[{k}] must be a table")
                # Its keys are all the defaults now, not what the user meant: keep them out of the rules.
                invalid.update(all_keys(SECTIONS[k], k))
                continue
            kwargs[k] = build_section(SECTIONS[k], v, k, problems, invalid)
        else:
            problems.append(f"unknown section or key {k!r}")
    problems += _missing_keys(data)
    profile = Profile(**kwargs)
    problems += _cross_checks(profile, invalid)
    if problems:
        raise ProfileError(problems, source)
    return profile


def load_profile(path: str | Path | None = None) -> Profile:
    """Load and validate a rover profile from TOML (default ``profiles/mpr.toml``)."""
    path = Path(path) if path is not None else DEFAULT_PROFILE
    try:
        # utf-8-sig: an editor on Windows (Notepad) starts the file with a byte-order mark, which
        # TOML does not allow; it is no part of the profile.
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ProfileError([f"no such file: {path}"], str(path)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProfileError([f"cannot read: {exc}"], str(path)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        other = file_kind(text)
        raise ProfileError([f"this is {other}, expected a rover profile (TOML, as profiles/mpr.toml)" if other
                            else f"not valid TOML: {exc}"], str(path)) from None
    if toml_kind(data) == "scenario":
        raise ProfileError(["this is a scenario (its [[events]]), expected a rover profile (as profiles/mpr.toml)"],
                           str(path))
    return profile_from_dict(data, str(path))


def toml_kind(data: dict) -> str:
    """What a TOML document of this project is: "rover profile" (a section of one beside [sim]),
    "scenario" (``[[events]]``), or "" (neither is certain: a [sim] overlay alone may be either)."""
    if any(k in SECTIONS and k not in OPTIONAL_SECTIONS for k in data):
        return "rover profile"
    return "scenario" if "events" in data else ""


def file_kind(text: str) -> str:
    """What a file that is not TOML is, when its first line says (``# teachrepeat path v1``): "a path file (CSV)"."""
    first = text.lstrip().split("\n", 1)[0].lstrip("#").split()
    return f"a {first[1]} file (CSV)" if len(first) > 1 and first[0] == "teachrepeat" else ""


def with_sim_overlay(profile: Profile, table: dict, source: str) -> Profile:
    """Return the profile with its ``[sim]`` keys overlaid by ``table``, validated."""
    problems: list[str] = []
    base = dataclasses.asdict(profile.sim)
    base.update(table)
    sim = build_section(Sim, base, "sim", problems)
    if problems:
        raise ProfileError(problems, source)
    return dataclasses.replace(profile, sim=sim)


def documented_keys() -> list[tuple[str, str, str]]:
    """(section, key, doc) for every key, sub-tables' too (section ``control.preview``), to check the shipped profile's comments."""
    out = []
    for section, cls in SECTIONS.items():
        for name, t in section_types(cls, section).items():
            for f in _keys(t):
                out.append((name, f.name, f.metadata["doc"]))
    return out


def section_of(profile: Profile, name: str) -> Any:
    """The section or sub-table ``name`` of ``profile`` (``controller``, ``control.preview``); None if it has none."""
    first, *rest = name.split(".")
    obj = getattr(profile, first, None) if first in SECTIONS else None
    for sub in rest:
        holders = [getattr(obj, h) for h in _subtables(type(obj))] if dataclasses.is_dataclass(obj) else []
        obj = next((t for h in holders for n, t in h.tables if n == sub), None)
    return obj


def profile_to_dict(profile: Profile) -> dict:
    """The profile as the TOML document that loads to it (``profile_from_dict`` of it is ``profile``)."""
    def table(obj) -> dict:
        out = {}
        for f in fields(obj):
            v = getattr(obj, f.name)
            if "subtables" in f.metadata:
                out.update({name: table(t) for name, t in v.tables})
            else:
                out[f.name] = [list(r) if isinstance(r, tuple) else r for r in v] if isinstance(v, tuple) else v
        return out

    return {"name": profile.name, **{name: table(getattr(profile, name)) for name in SECTIONS}}
