"""The sensor hub: both ports drained into the latest values and the estimator, every frame checked.

A part of the pass (:class:`~teachrepeat.runtime.loop.PassLoop` composes it): the GNSS
receiver's NMEA and the navigation controller's link are read on each sensing step;
fixes are gated by quality and carried into the path's UTM zone, telemetry is range-
and continuity-checked (``devices/telemetry.py``), the IMUs' millisecond clocks are
unwrapped, and each message goes to the estimator. What makes the pass stop (a frame
that fails its checks, a refusal, a reboot mid-pass) is kept as :attr:`SensorHub.fault`,
the supervisor's first answer on the tick it is found. Each step ends in a frozen
:class:`Sensed` record, the sensing part of the tick's record (``runtime/tick.py``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

from teachrepeat.control.safety import StopCode, StopReason
from teachrepeat.devices import link
from teachrepeat.devices.nmea import GnssErrorStats, GnssFix, GnssMotion, NmeaReader, quality_accepted, seconds_of_day
from teachrepeat.devices.telemetry import MsUnwrap, TelemetryCheck, limits_from_profile
from teachrepeat.errors import InputFileError
from teachrepeat.estimate.config import config_from_profile
from teachrepeat.estimate.fusion import RoverEstimator
from teachrepeat.estimate.heading import imu_heading_deg
from teachrepeat.geo import UtmZone, heading_from_course_deg, to_utm, utm_zone_for
from teachrepeat.profile import Profile
from teachrepeat.runtime.checklist import Checklist
from teachrepeat.runtime.ports import step
from teachrepeat.runtime.rig import Rig
from teachrepeat.runtime.signals import asked

#: The stop for each kind of telemetry problem (devices/telemetry.py).
_TELEMETRY_STOPS = {"pot": StopCode.POT_FAULT, "encoder": StopCode.ENCODER_FAULT,
                    "restart": StopCode.CONTROLLER_RESTARTED, "invalid": StopCode.TELEMETRY_INVALID}


def fix_sd_m(profile: Profile, quality: int, gst_sd_m: float | None) -> float:
    """1-sigma for a fix: by fix type, and never below what the receiver's GST says.

    The fix type's figure is a floor because receivers' own estimates are
    optimistic (they ignore the correlation of multipath); a GST above it (a
    float solution still converging, a poor sky) raises it.
    """
    sd = profile.gnss.sd_m_for(quality)
    return max(sd, gst_sd_m) if gst_sd_m is not None and not math.isnan(gst_sd_m) else sd


@dataclass
class Sensors:
    """The latest of everything, as the hub last sensed it (its working state; :class:`Sensed` is the record)."""

    last_fix_s: float | None = None
    fix: GnssFix | None = None
    fix_e: float = math.nan
    fix_n: float = math.nan
    fixes: int = 0  # fixes accepted so far: a new one since a row was logged shows as a larger count
    gst_sd_m: float | None = None
    gst_time_utc: str = ""
    telemetry: tuple | None = None
    last_telemetry_s: float | None = None
    imu_heading_deg: float = math.nan
    yaw_rate_radps: float = math.nan  # gyros' yaw rate, low-passed over ~0.2 s
    odo: deque = field(default_factory=lambda: deque(maxlen=12))
    wheel_speed_mps: float = 0.0
    boot: tuple | None = None
    # sequence number awaited -> its link.Ack (None until it comes): only the start-up waits read acks, so the
    # heartbeats' (one a command, 50 a second) are not kept, and a wait takes its ack out (session.py)
    acks: dict = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Sensed:
    """What one sensing step left: the latest fix, telemetry and headings at loop time ``t``.

    Attributes
    ----------
    t : loop time of the step, s (the rig's clock).
    fix : the last accepted fix (``devices.nmea.GnssFix``), None before the first.
    fix_e, fix_n : that fix at the antenna in the path's UTM zone, m.
    fixes : how many fixes have been accepted so far.
    last_fix_s : loop time the last fix was accepted, s (None: none yet).
    telemetry : the last telemetry frame that passed its checks (``devices.link.Telemetry``), None: none
        (or the controller rebooted since).
    last_telemetry_s : loop time of that frame, s.
    imu_heading_deg : compass heading, degrees clockwise from magnetic north (NaN: no IMU sample yet).
    yaw_rate_radps : the gyros' yaw rate, low-passed over ~0.2 s, rad/s.
    wheel_speed_mps : the encoders' speed over the last ~0.2 s, m/s.
    """

    t: float
    fix: GnssFix | None
    fix_e: float
    fix_n: float
    fixes: int
    last_fix_s: float | None
    telemetry: tuple | None
    last_telemetry_s: float | None
    imu_heading_deg: float
    yaw_rate_radps: float
    wheel_speed_mps: float


@dataclass(frozen=True)
class ZoneCheck:
    """The path's UTM zone and its file, and the check that the receiver's fixes lie in it."""

    zone: UtmZone
    source: str = ""

    def check(self, fix: GnssFix, checks: Checklist) -> None:
        """The path's zone must be the receiver's (checked on the first fix, before anything moves).

        UTM is usable a little beyond a zone's edge, so a field on the border may lie in the
        neighbour: refused only more than 1 degree of longitude outside the path's zone.
        """
        z = self.zone
        theirs = utm_zone_for(fix.lat_deg, fix.lon_deg)
        west = -180.0 + 6.0 * (z.number - 1)
        outside = 0.0 if theirs == z else max(west - fix.lon_deg, fix.lon_deg - (west + 6.0), 0.0)
        ok = theirs == z or not (outside > 1.0 or (fix.lat_deg >= 0) != (z.hemisphere == "N"))
        checks.report("zone", ok, f"fixes in UTM {theirs}", f"the path's UTM {z}, or within 1 degree of it",
                      InputFileError(f"{self.source}: the path is in UTM {z}, but the receiver's fixes are in "
                                     f"{theirs} ({fix.lat_deg:.6f}, {fix.lon_deg:.6f}): "
                                     "the wrong path, or a wrong utm_zone line in its header"))


class AskedDuringStartUp(Exception):
    """A signal noted before the drive was enabled, at run time ``t_s``: the pass ends before it moved."""

    def __init__(self, t_s: float) -> None:
        super().__init__(t_s)
        self.t_s = t_s


class SensorHub:
    """The GNSS receiver's and the navigation controller's bytes, as latest values and estimator inputs.

    Parameters
    ----------
    profile : the rover.
    rig : the ports (``gnss``, ``controller``, ``clock``; ``corrections_age_s`` when the rig relays NTRIP).
    zone : the path's UTM zone; the first fix must lie in it (or within 1 degree of longitude).
    source : the path's file, named when the fixes are in another zone.
    io_period_s : the sensing step of :meth:`wait` and :meth:`settle`, s.
    ekf : the estimator fed; a new one from the profile when None (:attr:`ekf`).
    driving : tells whether the drive is enabled: then a refused command or a second boot
        sentence is a fault (:attr:`fault`). None: never.
    observer : called with the :class:`Sensed` record after every sensing step (tests, benchmarks).
    checks : where every start-up check reports (``runtime/checklist.py``: the zone here, the handshake,
        the base, the start): a new one that refuses at the first failure when None.

    Attributes
    ----------
    ekf : the estimator (``estimate.fusion.RoverEstimator``) every message goes to.
    sensors : the latest values (:class:`Sensors`).
    fault : the first reason to stop found while sensing (or by :meth:`found_fault`), None: none.
    nmea, link : the readers, with their counts of bad sentences and the receiver's identity.
    """

    def __init__(self, profile: Profile, rig: Rig, zone: UtmZone, source: str = "", io_period_s: float = 0.02,
                 ekf: RoverEstimator | None = None, driving: Callable[[], bool] | None = None,
                 observer: Callable[[Sensed], None] | None = None, checks: Checklist | None = None) -> None:
        self.p = profile
        self.checks = checks if checks is not None else Checklist()
        self.rig = rig
        self.zone_check = ZoneCheck(zone, source)
        self.io_period = io_period_s
        # The dual EKF (state and parameter filters) and the IMUs' tilt filters (estimate/fusion.py).
        self.ekf = ekf if ekf is not None else RoverEstimator(config_from_profile(profile))
        self.driving = driving if driving is not None else (lambda: False)
        self.observer = observer
        self.nmea = NmeaReader()
        self.link = link.LinkReader()
        self.telemetry_check = TelemetryCheck(limits_from_profile(profile))
        self.imu_ms = {1: MsUnwrap(), 2: MsUnwrap()}
        self.sensors = Sensors()
        self.gga_diff_age: tuple[float, float] | None = None  # (run time, GGA's age of differential) of the last GGA
        # A reason to stop found while sensing (a frame that fails its checks, a reboot):
        # the supervisor's first answer on the tick it is found.
        self.fault: StopReason | None = None

    @property
    def zone(self) -> UtmZone:
        """The path's UTM zone: every fix is carried into it."""
        return self.zone_check.zone

    # -- one step ---------------------------------------------------------------------------
    def sense(self, t: float) -> Sensed:
        """Drain both ports at loop time ``t``; every message goes to the latest values and the estimator.

        Returns
        -------
        Sensed
            The record of the step, also given to the observer.
        """
        # Each sentence is judged on the host's clock at its arrival (docs/design.md §8.4: the receiver's time is evidence).
        for msg in self.nmea.feed(self.rig.gnss.read(), t):
            if isinstance(msg, GnssErrorStats):
                self._on_gst(msg)
            elif isinstance(msg, GnssFix):
                self._on_fix(t, msg)
            elif isinstance(msg, GnssMotion):
                self._on_motion(t, msg)
        for msg in self.link.feed(self.rig.controller.read()):
            if isinstance(msg, link.Telemetry):
                self._on_telemetry(t, msg)
            elif isinstance(msg, link.Imu):
                self._on_imu(t, msg)
            elif isinstance(msg, link.Ack):
                if msg.seq in self.sensors.acks:
                    self.sensors.acks[msg.seq] = msg
                if not msg.accepted and self.driving():
                    self.found_fault(StopCode.COMMAND_REFUSED,
                                     f"navigation controller refused command {msg.seq} ({link.refusal(msg.code)})")
            elif isinstance(msg, link.Boot):
                self._on_boot(msg)
        sensed = self.snapshot(t)
        if self.observer is not None:
            self.observer(sensed)
        return sensed

    def snapshot(self, t: float) -> Sensed:
        """The latest values as a record at loop time ``t``."""
        s = self.sensors
        return Sensed(t, s.fix, s.fix_e, s.fix_n, s.fixes, s.last_fix_s, s.telemetry, s.last_telemetry_s,
                      s.imu_heading_deg, s.yaw_rate_radps, s.wheel_speed_mps)

    def found_fault(self, code: StopCode, text: str) -> None:
        """Keep a reason to stop (the first one found stands)."""
        if self.fault is None:
            self.fault = StopReason(code, text)

    # -- start-up: sensing on the rig's clock with the drive off ------------------------------
    def wait(self, until: Callable[[], bool], timeout_s: float, t: float) -> float:
        """Sense until ``until()`` holds; -1 when ``timeout_s`` passes first.

        Raises
        ------
        AskedDuringStartUp
            A signal was noted (``runtime/signals.py``): start-up ends, the drive never enabled.
        """
        end = t + timeout_s
        while not until():
            if t >= end:
                return -1.0
            t = step(self.rig.clock, t, self.io_period)
            self.sense(t)
            stop_if_asked(t)
        return t

    def settle(self, t: float, duration_s: float) -> float:
        """Sense for ``duration_s`` (the rover standing); returns the loop time at the end.

        Raises
        ------
        AskedDuringStartUp
            As :meth:`wait`.
        """
        end = t + duration_s
        while t < end:
            t = step(self.rig.clock, t, self.io_period)
            self.sense(t)
            stop_if_asked(t)
        return t

    # -- derived -------------------------------------------------------------------------
    def corrections_age_s(self, t: float) -> float | None:
        """Age of the RTK corrections at ``t``, s: the rig's NTRIP relay's, else the last GGA's age of differential."""
        if self.rig.corrections_age_s is not None:
            return self.rig.corrections_age_s()
        if self.gga_diff_age is None:
            return None
        at, age = self.gga_diff_age
        return age + max(t - at, 0.0)

    def fresh_gst(self, time_utc: str) -> float | None:
        """The receiver's GST for this epoch (or the one before: receivers send it after or before GGA)."""
        sen = self.sensors
        if sen.gst_sd_m is None:
            return None
        a, b = seconds_of_day(time_utc), seconds_of_day(sen.gst_time_utc)
        if a is None or b is None:
            return sen.gst_sd_m
        return sen.gst_sd_m if abs((a - b + 43200.0) % 86400.0 - 43200.0) <= 1.0 else None

    # -- each message --------------------------------------------------------------------
    def _on_gst(self, msg: GnssErrorStats) -> None:
        if not (math.isnan(msg.lat_sd_m) or math.isnan(msg.lon_sd_m)):
            self.sensors.gst_sd_m = math.hypot(msg.lat_sd_m, msg.lon_sd_m) / math.sqrt(2.0)
            self.sensors.gst_time_utc = msg.time_utc

    def _on_fix(self, t: float, msg: GnssFix) -> None:
        sen = self.sensors
        # Any GGA, accepted or not, says how old its corrections are; one without the field
        # (no fix, or a fix without corrections) leaves the age unknown, so nothing is checked.
        self.gga_diff_age = None if math.isnan(msg.diff_age_s) else (t, msg.diff_age_s)
        if msg.has_position and quality_accepted(msg.fix_quality, self.p.gnss.min_quality):
            if sen.fix is None:
                self.zone_check.check(msg, self.checks)
            e, n = to_utm(msg.lat_deg, msg.lon_deg, self.zone)
            sen.fix, sen.fix_e, sen.fix_n = msg, e, n
            sen.last_fix_s = t
            sen.fixes += 1
            self.ekf.gnss_fix(t, seconds_of_day(msg.time_utc), e, n, msg.fix_quality,
                              fix_sd_m(self.p, msg.fix_quality, self.fresh_gst(msg.time_utc)))

    def _on_motion(self, t: float, msg: GnssMotion) -> None:
        sen = self.sensors
        # Speed and course belong to the last accepted fix's epoch (RMC follows GGA); a void RMC has neither.
        if msg.status == "A" and sen.fix is not None and sen.last_fix_s is not None and t - sen.last_fix_s < 0.5:
            course = heading_from_course_deg(msg.course_deg) if not math.isnan(msg.course_deg) else math.nan
            self.ekf.gnss_motion(t, seconds_of_day(msg.time_utc or sen.fix.time_utc), msg.speed_mps, course)

    def _on_telemetry(self, t: float, tl) -> None:
        sen, enc = self.sensors, self.p.encoders
        # Range and continuity first (devices/telemetry.py): a bad frame reaches neither the filter nor the log.
        checked, problem = self.telemetry_check.check(tl)
        if checked is None:
            if problem:
                self.found_fault(_TELEMETRY_STOPS[self.telemetry_check.kind], problem)
            return
        sen.telemetry = tl
        sen.last_telemetry_s = t
        dist = 0.5 * (checked.enc_left_count * enc.left_m_per_count + checked.enc_right_count * enc.right_m_per_count)
        sen.odo.append((checked.ms / 1000.0, dist))
        if len(sen.odo) >= 2 and sen.odo[-1][0] - sen.odo[0][0] > 0.05:
            # Speed over the last ~0.2 s (for the supervisor's stall check): a 1.87 mm count
            # over one 20 ms frame would be 0.09 m/s of noise.
            (t0, d0), (t1, d1) = sen.odo[0], sen.odo[-1]
            sen.wheel_speed_mps = (d1 - d0) / (t1 - t0)
        # The filter takes the distances itself, in windows that do not overlap
        # (overlapping ones would count the same counts many times over).
        self.ekf.odometry(t, checked.ms, dist)
        self.ekf.articulation(t, math.radians(tl.articulation_deg))

    def _on_imu(self, t: float, im) -> None:
        sen, p = self.sensors, self.p
        # From the calibrated magnetometer when [compass] heading_from = "magnetometer" (estimate/heading.py).
        heading_deg = imu_heading_deg(p.compass, im, sen.wheel_speed_mps, self.ekf.tilt_rad)
        sen.imu_heading_deg = heading_deg
        rate = math.radians(im.yaw_rate_dps)
        sen.yaw_rate_radps = rate if math.isnan(sen.yaw_rate_radps) else sen.yaw_rate_radps + 0.2 * (rate - sen.yaw_rate_radps)
        yaw = heading_from_course_deg(heading_deg + p.imu.declination_deg)
        d2r = math.pi / 180.0
        self.ekf.imu(t, im.imu_id, self.imu_ms[im.imu_id](im.ms), yaw, (im.gyro_x_dps * d2r, im.gyro_y_dps * d2r, im.gyro_z_dps * d2r),
                     (im.accel_x_mps2, im.accel_y_mps2, im.accel_z_mps2))

    def _on_boot(self, msg) -> None:
        sen = self.sensors
        if sen.boot is not None and self.driving():
            # A second boot mid-pass: the controller reset under us (power, brown-out, watchdog)
            # and is unconfigured; it will refuse every command, so say so now, not 8 s later.
            sen.telemetry = None
            self.found_fault(StopCode.CONTROLLER_RESTARTED,
                             f"navigation controller restarted mid-pass (boot sentence, reset cause {msg.reset_cause})")
        sen.boot = msg


def stop_if_asked(t: float) -> None:
    """During start-up (the drive not enabled yet): a signal noted ends it (``PassLoop.stopped_before_moving``)."""
    if asked() is not None:
        raise AskedDuringStartUp(t)
