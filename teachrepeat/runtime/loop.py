"""The autonomous pass: sense -> estimate -> pursue -> actuate, at a set rate, every tick logged.

The loop sees three ports (GNSS byte source, controller byte link, clock); it
cannot tell the serial devices from the simulator. It wakes at the sensing
rate to drain the ports into the EKF and to let the safety supervisor look;
the tracking law runs at the control rate (the paper's best: 1 Hz, §3.1);
the last command is re-sent at the heartbeat rate so that the firmware's
500 ms command timeout only fires when the host is really gone.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

from teachrepeat.estimate.heading import imu_heading_deg
from teachrepeat.control.actuation import rate_limit, speed_command_pct, swash_pct_for_speed
from teachrepeat.control.safety import Supervisor, SupervisorInput, is_normal_end
from teachrepeat.control.trackers import TrackInput, TrackMemory
from teachrepeat.devices import link
from teachrepeat.devices.nmea import GnssErrorStats, GnssFix, GnssMotion, NmeaReader, quality_accepted
from teachrepeat.errors import DeviceError, LinkError, TeachRepeatError
from teachrepeat.devices.nmea import seconds_of_day
from teachrepeat.estimate.fusion import RoverEstimator, config_from_profile
from teachrepeat.estimate.models import lever_on_ground
from teachrepeat.geo import UtmZone, heading_from_course_deg, to_utm, wrap_pi
from teachrepeat.logs import CsvWriter
from teachrepeat.path import TaughtPath, project
from teachrepeat.profile import Profile
from teachrepeat.runtime.ports import ByteLink, ByteSource, Clock

RUNLOG_COLUMNS = (
    "t_s", "control_tick", "est_easting_m", "est_northing_m", "est_heading_rad", "est_speed_mps", "est_articulation_deg",
    "est_roll_deg", "est_pitch_deg", "est_position_sd_m", "est_odometry_scale", "est_imu1_heading_bias_deg",
    "est_imu2_heading_bias_deg", "gnss_easting_m", "gnss_northing_m", "fix_quality", "num_sats", "gnss_rejected",
    "path_s_m", "cross_track_m", "segment", "goal_easting_m", "goal_northing_m",
    "articulation_target_deg", "articulation_deg", "relay_left", "relay_right", "speed_target_mps",
    "speed_command", "enc_left_count", "enc_right_count", "imu_heading_deg", "fw_state", "fw_faults",
    "stop_reason", "true_easting_m", "true_northing_m", "true_heading_rad", "true_articulation_deg",
    "true_speed_mps", "true_roll_deg", "true_pitch_deg",
)
RUNLOG_UNITS = ("t_s seconds since pass start; control_tick 1 where the tracking law ran; positions UTM metres at the reference point (front axle centre "
                "on the ground); headings rad ENU CCW from east; articulation degrees positive left; "
                "cross_track_m positive left of path; speed_command swashplate servo % of travel; "
                "imu_heading_deg compass degrees (clockwise from magnetic north); roll degrees positive right side down, pitch "
                "degrees positive nose up; est_odometry_scale ground distance per counted wheel distance, as the filter has it now (1 - slip, and the encoders' own error); "
                "est_imuN_heading_bias_deg what compass N reads clockwise of the truth; gnss_rejected fixes the gate "
                "has rejected so far; gnss_easting_m/northing_m the last fix carried to the reference point through "
                "the estimated heading, roll and pitch")

QUALITY_SD = ("fixed_sd_m", "float_sd_m", "dgps_sd_m", "single_sd_m")


@dataclass
class PassSummary:
    stop_reason: str = ""
    duration_s: float = 0.0
    ticks: int = 0
    distance_to_end_m: float = math.nan
    gnss_rejected: int = 0
    bad_gnss_sentences: int = 0
    bad_link_sentences: int = 0
    log_file: str = ""

    @property
    def completed(self) -> bool:
        return is_normal_end(self.stop_reason)

    @property
    def line(self) -> str:
        return (f"repeat: {self.stop_reason} after {self.duration_s:.1f} s, {self.distance_to_end_m:.2f} m from the "
                f"path's end; {self.ticks} rows logged to {self.log_file}; {self.gnss_rejected} fixes rejected by the gate")


@dataclass
class _Sensors:
    """The latest of everything, as the loop last saw it."""

    last_fix_s: float | None = None
    fix: GnssFix | None = None
    fix_e: float = math.nan
    fix_n: float = math.nan
    gst_sd_m: float | None = None
    gst_time_utc: str = ""
    telemetry: tuple | None = None
    last_telemetry_s: float | None = None
    imu_heading_deg: float = math.nan
    yaw_rate_radps: float = math.nan  # gyros' yaw rate, low-passed over ~0.2 s
    last_heading_update: dict = field(default_factory=dict)
    odo: deque = field(default_factory=lambda: deque(maxlen=12))
    wheel_speed_mps: float = 0.0
    boot: tuple | None = None
    acks: dict = field(default_factory=dict)


def fix_sd_m(profile: Profile, quality: int, gst_sd_m: float | None) -> float:
    """1-sigma for a fix: by fix type, and never below what the receiver's GST says.

    The fix type's figure is a floor because receivers' own estimates are
    optimistic (they ignore the correlation of multipath); a GST above it (a
    float solution still converging, a poor sky) raises it.
    """
    g = profile.gnss
    sd = {4: g.fixed_sd_m, 5: g.float_sd_m, 2: g.dgps_sd_m}.get(quality, g.single_sd_m)
    return max(sd, gst_sd_m) if gst_sd_m is not None and not math.isnan(gst_sd_m) else sd


class PassRunner:
    """One autonomous pass along a taught path."""

    def __init__(self, profile: Profile, path: TaughtPath, zone: UtmZone, gnss: ByteSource, controller: ByteLink,
                 clock: Clock, log_file: str, tracker, rate_hz: float, speed_mps: float,
                 truth: Callable | None = None, progress: Callable | None = None,
                 min_quality: str | None = None, io_rate_hz: float = 50.0, heartbeat_hz: float = 10.0) -> None:
        if not 0.1 <= rate_hz <= 100.0:
            raise TeachRepeatError(f"--rate must be between 0.1 and 100 Hz, got {rate_hz:g}")
        if not 0.05 <= speed_mps <= 5.0:
            raise TeachRepeatError(f"--speed must be between 0.05 and 5 m/s, got {speed_mps:g}")
        self.p = profile
        self.path = path
        self.zone = zone
        self.gnss = gnss
        self.ctrl = controller
        self.clock = clock
        self.log_file = log_file
        self.tracker = tracker
        self.control_period = 1.0 / rate_hz
        self.log_period = 1.0 / profile.control.log_rate_hz
        self.io_period = 1.0 / max(io_rate_hz, rate_hz)
        self.heartbeat_period = 1.0 / heartbeat_hz
        self.speed_mps = speed_mps
        self.truth = truth
        self.progress = progress
        self.min_quality = min_quality or profile.gnss.min_quality
        # The dual EKF (state and parameter filters) and the IMUs' tilt filters (estimate/fusion.py).
        self.ekf = RoverEstimator(config_from_profile(profile))
        self.reader = NmeaReader()
        self.framer = link.LineFramer()
        self.bad_link = 0
        self.sensors = _Sensors()
        self.seq = 0
        self.target_deg = 0.0
        self.swash_pct = profile.controller.swash_neutral_pct
        self.speed_target = 0.0
        self.enable = 0
        self.hint = 0
        self.goal = (math.nan, math.nan)
        self.memory = TrackMemory()
        s = profile.swashplate
        self._ff = lambda v: swash_pct_for_speed(v, s.deg_at_0_pct, s.deg_at_100_pct, s.neutral_deg,
                                                 s.forward_deadband_deg, s.reverse_deadband_deg, s.max_forward_speed_mps)

    # -- I/O -----------------------------------------------------------------
    def _send(self, message) -> None:
        self.ctrl.write(link.encode(message))

    def _send_command(self) -> None:
        self.seq = (self.seq + 1) % 1_000_000
        self._send(link.Command(self.seq, self.target_deg, self.swash_pct,
                                self.p.controller.throttle_run_pct if self.enable else self.p.controller.throttle_min_pct,
                                self.enable))

    def _drain(self, t: float) -> None:
        """Read both ports and feed the EKF with what arrived."""
        sen, p = self.sensors, self.p
        for msg in self.reader.feed(self.gnss.read()):
            if isinstance(msg, GnssErrorStats):
                if not (math.isnan(msg.lat_sd_m) or math.isnan(msg.lon_sd_m)):
                    sen.gst_sd_m = math.hypot(msg.lat_sd_m, msg.lon_sd_m) / math.sqrt(2.0)
                    sen.gst_time_utc = msg.time_utc
            elif isinstance(msg, GnssFix):
                if msg.has_position and quality_accepted(msg.fix_quality, self.min_quality):
                    e, n = to_utm(msg.lat_deg, msg.lon_deg, self.zone)
                    sen.fix, sen.fix_e, sen.fix_n = msg, e, n
                    sen.last_fix_s = t
                    self.ekf.gnss_fix(t, msg.time_utc, e, n, msg.fix_quality,
                                      fix_sd_m(p, msg.fix_quality, self._fresh_gst(msg.time_utc)))
            elif isinstance(msg, GnssMotion):
                # Speed and course belong to the last accepted fix's epoch (RMC follows GGA).
                if sen.fix is not None and sen.last_fix_s is not None and t - sen.last_fix_s < 0.5:
                    self.ekf.gnss_motion(t, msg.time_utc or sen.fix.time_utc, msg.speed_mps,
                                         heading_from_course_deg(msg.course_deg) if not math.isnan(msg.course_deg)
                                         else math.nan)
        for line in self.framer.feed(self.ctrl.read()):
            try:
                msg = link.decode(line)
            except link.LinkDecodeError:
                self.bad_link += 1
                continue
            name = type(msg).__name__
            if name == "PTRTL":
                self._on_telemetry(t, msg)
            elif name == "PTRIM":
                self._on_imu(t, msg)
            elif name == "PTRAK":
                sen.acks[msg.seq] = msg.accepted
            elif name == "PTRBT":
                if sen.boot is not None and self.enable:
                    # A second boot mid-pass: the controller reset under us.
                    sen.telemetry = None
                sen.boot = msg

    def _fresh_gst(self, time_utc: str) -> float | None:
        """The receiver's GST for this epoch (or the one before: receivers send it after or before GGA)."""
        sen = self.sensors
        if sen.gst_sd_m is None:
            return None
        a, b = seconds_of_day(time_utc), seconds_of_day(sen.gst_time_utc)
        if a is None or b is None:
            return sen.gst_sd_m
        return sen.gst_sd_m if abs((a - b + 43200.0) % 86400.0 - 43200.0) <= 1.0 else None

    def _on_telemetry(self, t: float, tl) -> None:
        sen, p = self.sensors, self.p
        sen.telemetry = tl
        sen.last_telemetry_s = t
        dist = 0.5 * (tl.enc_left_count * p.encoders.left_m_per_count + tl.enc_right_count * p.encoders.right_m_per_count)
        sen.odo.append((tl.ms / 1000.0, dist))
        if len(sen.odo) >= 2 and sen.odo[-1][0] - sen.odo[0][0] > 0.05:
            # Speed over the last ~0.2 s (for the supervisor's stall check): a 1.87 mm count
            # over one 20 ms frame would be 0.09 m/s of noise.
            (t0, d0), (t1, d1) = sen.odo[0], sen.odo[-1]
            sen.wheel_speed_mps = (d1 - d0) / (t1 - t0)
        # The filter takes the distances itself, in windows that do not overlap
        # (overlapping ones would count the same counts many times over).
        self.ekf.odometry(t, tl.ms, dist)
        self.ekf.articulation(t, math.radians(tl.articulation_deg))

    def _on_imu(self, t: float, im) -> None:
        sen, p = self.sensors, self.p
        # calibrate (issue 6): from the calibrated magnetometer when [compass] heading_from = "magnetometer".
        tilt = (getattr(self.ekf, "roll_rad", None), getattr(self.ekf, "pitch_rad", None))
        heading_deg = imu_heading_deg(p.compass, im, sen.wheel_speed_mps, None if None in tilt else tilt)
        sen.imu_heading_deg = heading_deg
        rate = math.radians(im.yaw_rate_dps)
        sen.yaw_rate_radps = rate if math.isnan(sen.yaw_rate_radps) else sen.yaw_rate_radps + 0.2 * (rate - sen.yaw_rate_radps)
        yaw = heading_from_course_deg(heading_deg + p.imu.declination_deg)
        d2r = math.pi / 180.0
        self.ekf.imu(t, im.imu_id, im.ms, yaw, (im.gyro_x_dps * d2r, im.gyro_y_dps * d2r, im.gyro_z_dps * d2r),
                     (im.accel_x_mps2, im.accel_y_mps2, im.accel_z_mps2))

    # -- phases ----------------------------------------------------------------
    def _wait(self, until: Callable[[], bool], timeout_s: float, t: float) -> float:
        end = t + timeout_s
        while not until():
            if t >= end:
                return -1.0
            t += self.io_period
            self.clock.sleep_until(t)
            self._drain(t)
        return t

    def _handshake(self, t: float) -> float:
        sen, c = self.sensors, self.p.controller
        t = self._wait(lambda: sen.boot is not None, 5.0, t)
        if t < 0:
            raise LinkError("no boot sentence from the navigation controller within 5 s: is it the right port, "
                            "running teachrepeat firmware at the right baud rate?")
        if sen.boot.protocol_version != link.PROTOCOL_VERSION:
            raise LinkError(f"navigation controller speaks link protocol {sen.boot.protocol_version}, this host "
                            f"speaks {link.PROTOCOL_VERSION}: flash the firmware from this release")
        pot = self.p.pot
        self.seq += 1
        cfg_seq = self.seq
        self._send(link.Config(cfg_seq, pot.centre_count, pot.left_slope_deg_per_count, pot.right_slope_deg_per_count,
                               c.threshold_deg, c.min_switch_interval_ms, c.command_timeout_ms,
                               self.p.rover.max_articulation_deg, c.swash_min_pct, c.swash_neutral_pct,
                               c.swash_max_pct, c.throttle_min_pct, c.throttle_max_pct))
        t2 = self._wait(lambda: cfg_seq in sen.acks, 2.0, t)
        if t2 < 0:
            raise LinkError("the navigation controller did not acknowledge its configuration within 2 s")
        if not sen.acks[cfg_seq]:
            raise LinkError("the navigation controller refused the profile's configuration (check [pot] and [controller])")
        return t2

    def _initialise(self, t: float) -> float:
        sen, p = self.sensors, self.p
        need_imu = p.imu.count > 0
        t2 = self._wait(lambda: sen.fix is not None and sen.telemetry is not None
                        and (not need_imu or not math.isnan(sen.imu_heading_deg)), 10.0, t)
        if t2 < 0:
            what = "an acceptable GNSS fix" if sen.fix is None else "telemetry" if sen.telemetry is None else "an IMU heading"
            raise DeviceError(f"no {what} within 10 s of start; not starting the pass")
        if need_imu:
            # A little longer for the tilt filters and a compass mean: half a second standing.
            t2 = self._settle(t2, 0.5)
            mean = self.ekf.initial_heading()
            yaw = mean[0] if mean else heading_from_course_deg(sen.imu_heading_deg + p.imu.declination_deg)
            # The compasses' biases are not known yet: their prior spread, not their noise.
            sd = math.hypot(math.radians(p.imu.heading_bias_sd_deg), math.radians(p.imu.heading_sd_deg))
        else:
            yaw, sd = float(self.path.heading_rad[0]), math.radians(10.0)
        self.ekf.initialise(t2, sen.fix_e, sen.fix_n, sen.fix.fix_quality,
                            fix_sd_m(p, sen.fix.fix_quality, self._fresh_gst(sen.fix.time_utc)), yaw, sd,
                            math.radians(sen.telemetry.articulation_deg))
        # Let the filter settle on the standing rover before moving off.
        t2 = self._settle(t2, 1.0)
        x = self.ekf.x
        d0 = math.hypot(x[0] - self.path.easting_m[0], x[1] - self.path.northing_m[0])
        dh = abs(math.degrees(wrap_pi(x[2] - self.path.heading_rad[0])))
        if d0 > max(2.0, p.safety.max_cross_track_m):
            raise TeachRepeatError(f"the rover is {d0:.1f} m from the path's start; drive it there before a pass", 1)
        if dh > 45.0:
            raise TeachRepeatError(f"the rover faces {dh:.0f} degrees off the path's start heading; line it up first", 1)
        return t2

    def _settle(self, t: float, duration_s: float) -> float:
        end = t + duration_s
        while t < end:
            t += self.io_period
            self.clock.sleep_until(t)
            self._drain(t)
        return t

    # -- the pass ---------------------------------------------------------------
    def run(self) -> PassSummary:
        summary = PassSummary(log_file=self.log_file)
        t = self.clock.now()
        t = self._handshake(t)
        t = self._initialise(t)
        t_start = t
        path, p = self.path, self.p
        sup = Supervisor(p.safety, p.control.end_tolerance_m)
        writer = CsvWriter(self.log_file, "runlog", RUNLOG_COLUMNS,
                           {"utm_zone": str(self.zone), "profile": p.name, "tracker": type(self.tracker).__name__,
                            "rate_hz": f"{1.0 / self.control_period:g}", "units": RUNLOG_UNITS})
        self.enable = 1
        next_control = t
        next_log = t
        next_heartbeat = t
        reason = ""
        prev_control_t = t
        try:
            while True:
                now = t - t_start
                x = self.ekf.x
                proj = project(path, x[0], x[1], hint_index=self.hint)
                self.hint = proj.index
                control_tick = t + 1e-9 >= next_control
                if control_tick:
                    self._control(TrackInput(x[0], x[1], x[2], x[3], x[4], proj, x[5],
                                             self.sensors.yaw_rate_radps, t - prev_control_t), t - prev_control_t)
                    prev_control_t = t
                    next_control += self.control_period
                    if self.progress is not None:
                        self.progress(now, proj, path.length_m)
                if control_tick or t + 1e-9 >= next_log:
                    self._log(writer, now, proj, "", control_tick)
                    next_log = t + self.log_period
                    summary.ticks += 1
                remaining = path.length_m - proj.s_m
                tl = self.sensors.telemetry
                reason = sup.check(SupervisorInput(
                    t_s=now, last_fix_s=None if self.sensors.last_fix_s is None else self.sensors.last_fix_s - t_start,
                    last_telemetry_s=None if self.sensors.last_telemetry_s is None else self.sensors.last_telemetry_s - t_start,
                    cross_track_m=proj.cross_track_m, position_sd_m=self.ekf.position_sd_m(),
                    fw_faults=tl.faults if tl else 0, articulation_target_deg=self.target_deg,
                    articulation_deg=tl.articulation_deg if tl else 0.0,
                    commanded_forward=self.speed_target > 0.05 and now > 3.0,
                    wheel_speed_mps=self.sensors.wheel_speed_mps, distance_to_end_m=remaining,
                    # The hydrostatic drive coasts for about its lag after neutral.
                    stopping_distance_m=self._stopping_distance(x[3]),
                    past_end=proj.s_m >= path.length_m - 1e-6 and proj.index >= len(path) - 1))
                if reason:
                    break
                if t + 1e-9 >= next_heartbeat:
                    self._send_command()
                    next_heartbeat += self.heartbeat_period
                t += self.io_period
                self.clock.sleep_until(t)
                self._drain(t)
        except KeyboardInterrupt:
            reason = "stopped by the operator (Ctrl-C)"
        except DeviceError as exc:
            reason = f"stopped: {exc}"
        finally:
            self._stop_safely(t)
        x = self.ekf.x
        proj = project(path, x[0], x[1], hint_index=self.hint)
        # Wait for the rover to come to rest, logging, so the log shows where it stopped.
        t = self._coast(writer, t, t_start, proj)
        x = self.ekf.x
        proj = project(path, x[0], x[1], hint_index=self.hint)
        if reason == "end of path":
            summary.distance_to_end_m = math.hypot(x[0] - path.easting_m[-1], x[1] - path.northing_m[-1])
        else:
            # Stopped early: what is left to drive, along the path (a U-turn's end
            # can be close as the crow flies and far along the path).
            summary.distance_to_end_m = max(path.length_m - proj.s_m, 0.0)
        self._log(writer, t - t_start, proj, reason)
        summary.ticks += 1
        writer.close()
        summary.stop_reason = reason
        summary.duration_s = t - t_start
        summary.gnss_rejected = self.ekf.rejected.get("gnss", 0)
        summary.bad_gnss_sentences = self.reader.counts.bad
        summary.bad_link_sentences = self.bad_link
        return summary

    def _stopping_distance(self, v: float) -> float:
        # Distance covered while the drive's speed decays after the swashplate
        # goes to neutral: v * tau for a first-order lag (the profile's nominal).
        return max(v, 0.0) * self.p.control.stop_lag_s

    def _control(self, inp: TrackInput, dt: float) -> None:
        p = self.p
        out, self.memory = self.tracker.track(inp, self.path, self.memory)
        self.goal = (out.goal_e, out.goal_n)
        self.target_deg = rate_limit(self.target_deg, math.degrees(out.articulation_rad),
                                     p.control.articulation_rate_limit_dps, max(dt, self.control_period))
        self.speed_target = self.speed_mps if out.speed_mps is None else min(self.speed_mps, out.speed_mps)
        c = p.controller
        wanted = speed_command_pct(self.speed_target, inp.speed_mps, p.control.speed_p_gain_pct_per_mps,
                                   self._ff(self.speed_target), c.swash_neutral_pct, c.swash_min_pct, c.swash_max_pct)
        # Leaving neutral, jump straight to the deadband's edge: inside it nothing moves.
        self.swash_pct = rate_limit(self.swash_pct, wanted, p.control.swash_rate_limit_pct_per_s,
                                    max(dt, self.control_period))
        edge = self._ff(1e-6)
        if wanted > edge and self.swash_pct < edge:
            self.swash_pct = edge

    def _stop_safely(self, t: float) -> None:
        self.enable = 0
        self.speed_target = 0.0
        self.swash_pct = self.p.controller.swash_neutral_pct
        try:
            self._send_command()
        except DeviceError:
            pass

    def _coast(self, writer, t: float, t_start: float, proj) -> float:
        end = t + 4.0
        next_hb = t
        while t < end:
            if t >= next_hb:
                try:
                    self._send_command()
                except DeviceError:
                    break
                next_hb += self.heartbeat_period
            t += self.io_period
            self.clock.sleep_until(t)
            try:
                self._drain(t)
            except DeviceError:
                break
            if abs(self.sensors.wheel_speed_mps) < 0.01 and t > end - 3.0:
                break
        return t

    def _log(self, writer: CsvWriter, now: float, proj, reason: str, control_tick: bool = True) -> None:
        x, sen, est = self.ekf.x, self.sensors, self.ekf
        c, s = math.cos(x[2]), math.sin(x[2])
        an = self.p.antenna
        # The raw fix carried to the reference point: lever arm through the estimated heading and tilt.
        a, b = lever_on_ground(an.ahead_of_front_axle_m, an.left_of_centre_m, an.height_m, est.roll_rad, est.pitch_rad)
        tl = sen.telemetry
        row = {
            "t_s": round(now, 3), "control_tick": int(control_tick), "est_easting_m": round(x[0], 4), "est_northing_m": round(x[1], 4),
            "est_heading_rad": round(x[2], 5), "est_speed_mps": round(x[3], 4),
            "est_articulation_deg": round(math.degrees(x[4]), 3),
            "est_roll_deg": round(math.degrees(est.roll_rad), 3), "est_pitch_deg": round(math.degrees(est.pitch_rad), 3),
            "est_position_sd_m": round(self.ekf.position_sd_m(), 4),
            "est_odometry_scale": round(est.odometry_scale(), 4),
            "est_imu1_heading_bias_deg": round(est.heading_bias_deg(1), 3) if self.p.imu.count >= 1 else None,
            "est_imu2_heading_bias_deg": round(est.heading_bias_deg(2), 3) if self.p.imu.count >= 2 else None,
            "gnss_easting_m": round(sen.fix_e - c * a + s * b, 4) if sen.fix else None,
            "gnss_northing_m": round(sen.fix_n - s * a - c * b, 4) if sen.fix else None,
            "fix_quality": sen.fix.fix_quality if sen.fix else 0, "num_sats": sen.fix.num_sats if sen.fix else 0,
            "gnss_rejected": self.ekf.rejected.get("gnss", 0),
            "path_s_m": round(proj.s_m, 3), "cross_track_m": round(proj.cross_track_m, 4), "segment": proj.segment,
            "goal_easting_m": round(self.goal[0], 4), "goal_northing_m": round(self.goal[1], 4),
            "articulation_target_deg": round(self.target_deg, 3),
            "articulation_deg": tl.articulation_deg if tl else None,
            "relay_left": tl.relay_left if tl else None, "relay_right": tl.relay_right if tl else None,
            "speed_target_mps": round(self.speed_target, 3), "speed_command": round(self.swash_pct, 2),
            "enc_left_count": tl.enc_left_count if tl else None, "enc_right_count": tl.enc_right_count if tl else None,
            "imu_heading_deg": None if math.isnan(sen.imu_heading_deg) else sen.imu_heading_deg,
            "fw_state": tl.state if tl else None, "fw_faults": tl.faults if tl else None,
            "stop_reason": reason,
        }
        if self.truth is not None:
            tp = self.truth()
            row.update({"true_easting_m": round(tp.easting_m, 4), "true_northing_m": round(tp.northing_m, 4),
                        "true_heading_rad": round(tp.heading_rad, 5),
                        "true_articulation_deg": round(math.degrees(tp.articulation_rad), 3),
                        "true_speed_mps": round(tp.speed_mps, 4),
                        "true_roll_deg": round(math.degrees(tp.roll_rad), 3),
                        "true_pitch_deg": round(math.degrees(tp.pitch_rad), 3)})
        writer.write(row)

