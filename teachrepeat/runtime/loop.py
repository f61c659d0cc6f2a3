"""The autonomous pass: one ``tick`` = sense -> estimate -> pursue -> supervise -> actuate -> log.

The loop sees a :class:`~teachrepeat.runtime.rig.Rig`: a GNSS byte source, the
controller's byte link and a clock (and, in simulation only, a function that
gives the truth's log columns). It cannot tell the serial devices from the
simulator. It ticks at the sensing rate (50 Hz) to drain the ports into the
EKF and let the supervisor look; the tracking law runs on control ticks (the
paper's best: 1 Hz, §3.1); the last command is re-sent at the heartbeat rate
so that the firmware's command timeout fires only when the host is really
gone. The supervisor looks before the command goes out, so a tick that
decides to stop never sends an enable first.

:class:`PassLoop` only composes the parts (docs/design.md §2.3): the sensor hub
(``sensing.py``), the link session (``session.py``), steering (``steering.py``), the
progress along the path (``progress.py``), the base station check (``basecheck.py``)
and the run log (``runlog.py``). Each step builds one frozen record
(:class:`~teachrepeat.runtime.tick.Tick`); the supervisor's input, the live view's
status and the log row are pure functions of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

from teachrepeat.control.safety import (StopCode, StopReason, Supervisor, device_lost, operator_stop,
                                       pass_time_limit_s)
from teachrepeat.devices.nmea import FixQuality
from teachrepeat.errors import DeviceError, StoppedError, TeachRepeatError, ValueRefused
from teachrepeat.estimate.models import lever_on_ground
from teachrepeat.geo import UtmZone, heading_from_course_deg, wrap_pi
from teachrepeat.live.status import STATUS_PERIOD_S, CorrectionsLink, PassStatus, switch_rate_per_m
from teachrepeat.logs import provenance
from teachrepeat.path import Projection, TaughtPath, project
from teachrepeat.profile import Profile
from teachrepeat.runtime.basecheck import BaseCheck
from teachrepeat.runtime.checklist import Checklist
from teachrepeat.runtime.join import JoinRequest, find_join
from teachrepeat.runtime.options import PassPlan
from teachrepeat.runtime.ports import step
from teachrepeat.runtime.progress import PathProgress
from teachrepeat.runtime.rig import Rig, corrections_link
from teachrepeat.runtime.runlog import RunLog, before_moving_row
from teachrepeat.runtime.sensing import AskedDuringStartUp, Sensed, SensorHub, fix_sd_m, stop_if_asked
from teachrepeat.runtime.session import LinkSession
from teachrepeat.runtime.signals import asked, heard, how_interrupted, polled
from teachrepeat.runtime.steering import Steering
from teachrepeat.runtime.tick import Commanded, Learned, Tick, live_status, supervisor_input

__all__ = ["PassLoop", "PassSummary", "PathFile", "fix_sd_m"]


@dataclass(frozen=True)
class PathFile:
    """A taught path as a pass uses it: the path, its UTM zone, the file it came from and that file's SHA-256,
    the base station it was taught on (``teachrepeat.devices.ntrip.BaseStation``; None when unknown)
    and the file's seal (``services.check_pass_path`` refuses a path without an intact one)."""

    path: TaughtPath
    zone: UtmZone
    file: str
    sha256: str = ""
    base: Any = None
    seal: Any = None  # teachrepeat.pathio.PathSeal: whether the file is what spline wrote (None: not read from one)


@dataclass
class PassSummary:
    stop_reason: str = ""  # str(stop), the sentence the log and the screen show
    stop: StopReason | None = None
    duration_s: float = 0.0
    ticks: int = 0
    distance_to_end_m: float = math.nan
    gnss_rejected: int = 0
    bad_gnss_sentences: int = 0
    bad_link_sentences: int = 0
    log_file: str = ""
    outages: list = field(default_factory=list)  # report.metrics.Outage, each GNSS outage of the pass
    relay_switches: int | None = None  # the controller's relay switches this pass (None: no telemetry)
    driven_m: float = math.nan  # the path's arc length driven this pass, m
    warnings: list = field(default_factory=list)  # what the operator was warned of (a base station check set aside)
    learning: str = ""  # what a --learn pass did to its memory (runtime/services.py), "" for a pass that does not learn

    @property
    def completed(self) -> bool:
        return self.stop is not None and self.stop.normal

    @property
    def line(self) -> str:
        line = (f"repeat: {self.stop_reason} after {self.duration_s:.1f} s, {self.distance_to_end_m:.2f} m from the "
                f"path's end; {self.ticks} rows logged to {self.log_file}; {self.gnss_rejected} fixes rejected by the gate")
        if self.relay_switches is not None:
            rate = switch_rate_per_m(self.relay_switches, self.driven_m)
            line += f"; {self.relay_switches} relay switches" + ("" if math.isnan(rate) else f" ({rate:.2f} per metre)")
        if self.outages:
            line += f"; {len(self.outages)} GNSS outage{'s' if len(self.outages) > 1 else ''}: " + "; ".join(
                o.text for o in self.outages)
        if self.learning:
            line += f"; {self.learning}"
        for text in self.warnings:
            line += f"; warning: {text}"
        return line


class PassLoop:
    """One autonomous pass along a taught path, on the ports of one rig: the parts composed.

    Parameters
    ----------
    profile : the rover.
    taught : the path, its zone and its file.
    plan : tracker, control rate and speed (:meth:`~teachrepeat.runtime.options.PassOptions.resolve`).
    rig : the ports; ``rig.truth_row`` adds the simulator's truth to the log.
    log_file : the run log to write.
    observer : called after every sensing step with (:class:`~teachrepeat.runtime.sensing.Sensed`, loop),
        for tests and benchmarks (from the handshake to the coast's end).
    status_sink : called with a :class:`PassStatus` every 0.2 s of the run's clock, at once when a stop
        is decided, and once more with the stop at the end (the live view).
    io_rate_hz : sensing rate (drain the ports, supervise), Hz.
    heartbeat_hz : rate the command is re-sent at, Hz.
    header : run-log header lines about the job (profile file and SHA-256, overrides), from the service.
    accept_base_shift : start although the day's base station is not the teach's
        (``repeat --accept-base-shift``); ``warn``, the run log's header and the summary say so.
    warn : told each warning for the operator the moment it arises (the CLI prints it on stderr).
    join : start wherever the rover stands near the path (``repeat --join nearest``, ``--resume LOG``:
        :mod:`~teachrepeat.runtime.join`) instead of at the path's start; None: at the start.
    checks : where every start-up check reports (:class:`~teachrepeat.runtime.checklist.Checklist`): a pass's
        refuses at the first failure; ``repeat --check``'s collects (:meth:`check`). None: a pass's.

    Attributes
    ----------
    p : the profile.
    taught : the path file (:class:`PathFile`).
    rig : the ports.
    hub : the sensor hub (:class:`~teachrepeat.runtime.sensing.SensorHub`): latest values, the estimator, faults.
    session : the link session (:class:`~teachrepeat.runtime.session.LinkSession`): handshake, heartbeat.
    steering : the tracking law and the command (:class:`~teachrepeat.runtime.steering.Steering`).
    progress : the projection on the path and the valves' work (:class:`~teachrepeat.runtime.progress.PathProgress`).
    runlog : the run log (:class:`~teachrepeat.runtime.runlog.RunLog`; ``runlog.fileno()`` once the pass started).
    base_check : the base station check (:class:`~teachrepeat.runtime.basecheck.BaseCheck`).
    supervisor : the supervisor, from the pass's start (``control.safety.Supervisor``).
    t_start : loop time the pass started (the drive enabled), s.
    pose : where the loop takes its pose from, a function returning an ``estimate.output.Estimate``
        (``hub.ekf.estimate``; a benchmark steering by the simulator's truth replaces it, bench/families.py).
    """

    def __init__(self, profile: Profile, taught: PathFile, plan: PassPlan, rig: Rig, log_file: str,
                 observer: Callable[[Sensed, "PassLoop"], None] | None = None,
                 io_rate_hz: float = 50.0, heartbeat_hz: float = 10.0, header: dict | None = None,
                 status_sink: Callable[[PassStatus], None] | None = None,
                 accept_base_shift: bool = False, warn: Callable[[str], None] | None = None,
                 join: JoinRequest | None = None, checks: Checklist | None = None) -> None:
        if rig.controller is None:
            raise ValueRefused("a pass needs the navigation controller's link")
        self.p = profile
        self.taught = taught
        self.rig = rig
        io_period = 1.0 / max(io_rate_hz, plan.control_rate_hz)
        self.hub = SensorHub(profile, rig, taught.zone, taught.file, io_period, driving=lambda: self.session.enabled,
                             observer=None if observer is None else (lambda sensed: observer(sensed, self)),
                             checks=checks)
        self.session = LinkSession(profile, self.hub, heartbeat_hz)
        self.steering = Steering(profile, taught.path, plan.tracker, plan.speed_mps, plan.control_rate_hz, self.hub.ekf)
        # Largest believable change of the path position in one sensing step: the wheels'
        # limit over the step plus room for a fix's correction; more is a jumped estimate.
        self.progress = PathProgress(taught.path, 2.0 * profile.swashplate.max_forward_speed_mps * io_period + 0.5)
        # The law that drives and every parameter it uses go into the run log's header after the job's lines.
        self.runlog = RunLog(log_file, profile.control.log_rate_hz, rig.truth_row, {**(header or {}), **plan.tracker_header()})
        self.base_check = BaseCheck(taught, rig, profile.safety.max_base_shift_m, accept_base_shift, warn)
        self.supervisor: Supervisor | None = None  # its timers start with the pass (run)
        self.status_sink = status_sink
        self.next_status = 0.0  # run time the live view's next snapshot is due
        self.t_start = 0.0
        self.pose: Callable[[], Any] = self.hub.ekf.estimate
        self.join = join

    @property
    def checks(self) -> Checklist:
        """Where every start-up check reports (the hub's, :class:`~teachrepeat.runtime.checklist.Checklist`)."""
        return self.hub.checks

    @property
    def ekf(self):
        """The estimator (``estimate.fusion.RoverEstimator``; the hub's)."""
        return self.hub.ekf

    # -- the step's parts --------------------------------------------------------------------
    def sense(self, t: float) -> Sensed:
        """Drain both ports (:meth:`SensorHub.sense`); the observer is told."""
        return self.hub.sense(t)

    def estimate(self):
        """The pose now, by name (easting_m, northing_m, heading_rad, speed_mps, ...): :attr:`pose`'s."""
        return self.pose()

    def project(self, est) -> Projection:
        """``est`` on the path, the search hint moved on; a jump along it while driving is a fault."""
        proj, jumped = self.progress.project(est, self.session.enabled)
        if jumped is not None:
            self.hub.found_fault(jumped.code, jumped.text)
        return proj

    def commanded(self) -> Commanded:
        """The command now, as a record."""
        cmd = self.steering.cmd
        return Commanded(cmd.target_deg, cmd.swash_pct, cmd.speed_target_mps, int(self.session.enabled), cmd.goal,
                         cmd.limits)

    def record(self, sensed: Sensed, est, proj: Projection, control_tick: bool,
               corrections_age_s: float | None) -> Tick:
        """The step's record, from the parts as they are now (after the command for the step is set)."""
        p, ekf, path = self.p, self.hub.ekf, self.taught.path
        at_ref = None
        if self.runlog.new_fix(sensed):
            # The raw fix carried to the reference point: lever arm through the estimated heading and tilt.
            an = p.antenna
            c, s = math.cos(est.heading_rad), math.sin(est.heading_rad)
            a, b = lever_on_ground(an.ahead_of_front_axle_m, an.left_of_centre_m, an.height_m, est.roll_rad, est.pitch_rad)
            at_ref = (sensed.fix_e - c * a + s * b, sensed.fix_n - s * a - c * b)
        learned = Learned(ekf.odometry_scale(), tuple(ekf.heading_bias_deg(i) for i in range(1, min(p.imu.count, 2) + 1)),
                          ekf.rejected.get("gnss", 0))
        return Tick(sensed.t, self.t_start, control_tick, sensed, est, proj, self.commanded(), corrections_age_s,
                    learned, at_ref, self.progress.valves(proj.s_m, sensed.telemetry), path.length_m,
                    proj.s_m >= path.length_m - 1e-6 and proj.index >= len(path) - 1, self.hub.fault)

    def supervise(self, tick: Tick) -> StopReason | None:
        """The first reason to stop that holds now, or None (a fault found while sensing first; control/safety.py)."""
        if tick.fault is not None:
            return tick.fault
        return self.supervisor.check(supervisor_input(tick, self.p.control.stop_lag_s))

    def operator_asked(self) -> StopReason | None:
        """The operator's stop once a signal asked for one (noted by runtime/signals.py, never raised in a pass)."""
        how = asked()
        return operator_stop(how) if how is not None else None

    def status(self, tick: Tick, stop: StopReason | None = None) -> PassStatus:
        """A snapshot of the pass for the live view (:func:`~teachrepeat.runtime.tick.live_status`)."""
        return live_status(tick, self.p.safety, self.p.gnss.rate_hz, stop, self.corrections())

    def corrections(self) -> CorrectionsLink:
        """Where the corrections come from and their link now (``runtime.rig.corrections_link``)."""
        return corrections_link(self.rig, self.hub.gga_diff_age is not None)

    def log(self, tick: Tick, stop: StopReason | None = None) -> None:
        """The step's row; a write that fails is a reason to stop (``LOG_UNWRITABLE``)."""
        failed = self.runlog.write(tick, stop)
        if failed is not None:
            self.hub.found_fault(failed.code, failed.text)

    def actuate(self, t: float) -> None:
        """Send the command when the heartbeat is due (the firmware drops to safe without it)."""
        if self.session.heartbeat_due(t):
            cmd = self.steering.cmd
            self.session.heartbeat(cmd.target_deg, cmd.swash_pct)

    def send_command(self) -> None:
        cmd = self.steering.cmd
        self.session.send(cmd.target_deg, cmd.swash_pct)

    def stop_command(self) -> None:
        """Swashplate neutral, relays held, throttle idle: sent first on every way a pass ends."""
        self.session.enabled = False
        self.steering.stop()
        try:
            self.send_command()
        except DeviceError:
            pass

    # -- the tick ------------------------------------------------------------------------
    def tick(self, t: float) -> StopReason | None:
        """One step of the pass at time ``t``: sense, estimate, pursue, supervise, actuate, log.

        Returns the reason to stop, or None to carry on.
        """
        steering = self.steering
        sensed = self.sense(t)
        est = self.estimate()
        proj = self.project(est)
        corrections_age_s = self.hub.corrections_age_s(t)
        control_tick = steering.control_due(t)
        if control_tick:
            steering.pursue(t, est, proj, sensed.yaw_rate_radps, corrections_age_s)
        steering.regulate(t, est.speed_mps, corrections_age_s)  # the speed loop at its own rate
        release = not control_tick and steering.release_due(t)
        if release:
            # The pulse's end: the hold target (the angle now: relays off), sent at once below.
            steering.hold(est.articulation_rad)
        tick = self.record(sensed, est, proj, control_tick, corrections_age_s)
        # A signal noted since the last step (runtime/signals.py) stops the pass here, before
        # this tick actuates: the stop command is the first the controller gets after it.
        reason = self.supervise(tick) or self.operator_asked()
        if not reason:
            steering.see(tick)  # a law that learns (repeat --learn) reads the step's record
        if self.status_sink is not None and (reason or t + 1e-9 >= self.next_status):
            self.next_status = t + STATUS_PERIOD_S
            self.status_sink(self.status(tick, reason))
        if not reason:
            if release and not self.session.heartbeat_due(t):
                self.send_command()
            self.actuate(t)
        if control_tick or self.runlog.log_due(t):
            self.log(tick)
        return reason

    # -- phases before and after -------------------------------------------------------------
    def handshake(self, t: float) -> float:
        """Boot sentence, protocol version, the profile's configuration acknowledged, re-armed (:class:`LinkSession`)."""
        return self.session.handshake(t)

    def initialise(self, t: float) -> float:
        """First fix, telemetry and heading; the base checked; the filter started and settled on the standing rover."""
        hub, sen, p, path = self.hub, self.hub.sensors, self.p, self.taught.path
        need_imu = p.imu.count > 0
        t2 = hub.wait(lambda: sen.fix is not None and sen.telemetry is not None
                      and (not need_imu or not math.isnan(sen.imu_heading_deg)), 10.0, t)
        what = "an acceptable GNSS fix" if sen.fix is None else "telemetry" if sen.telemetry is None else "an IMU heading"
        missing = DeviceError(f"no {what} within 10 s of start; not starting the pass")
        checks = self.checks
        checks.report("fix", sen.fix is not None, "no acceptable fix" if sen.fix is None else
                      f"{FixQuality(sen.fix.fix_quality).label}, {sen.fixes} accepted",
                      f"{p.gnss.min_quality} or better within 10 s", missing, fatal=True)
        checks.report("telemetry", t2 >= 0, f"no {what}" if t2 < 0 else "telemetry" + (" and IMU heading" if need_imu else ""),
                      "within 10 s", missing, fatal=True)
        t2 = self.base_check.check(t2, hub, self.runlog.header)
        if need_imu:
            # A little longer for the tilt filters and a compass mean: half a second standing.
            t2 = hub.settle(t2, 0.5)
            mean = self.ekf.initial_heading()
            yaw = mean[0] if mean else heading_from_course_deg(sen.imu_heading_deg + p.imu.declination_deg)
            # The compasses' biases are not known yet: their prior spread, not their noise.
            sd = math.hypot(math.radians(p.imu.heading_bias_sd_deg), math.radians(p.imu.heading_sd_deg))
        elif self.join is not None:
            # No compass: the rover is taken to face along the path where it stands, as at the start, with
            # the spread a join allows (the heading check below cannot see more than that without one).
            near = project(path, sen.fix_e, sen.fix_n)
            yaw, sd = near.heading_rad, math.radians(max(10.0, p.safety.join_max_heading_deg / 2.0))
        else:
            yaw, sd = float(path.heading_rad[0]), math.radians(10.0)
        self.ekf.initialise(t2, sen.fix_e, sen.fix_n, sen.fix.fix_quality,
                            fix_sd_m(p, sen.fix.fix_quality, hub.fresh_gst(sen.fix.time_utc)), yaw, sd,
                            math.radians(sen.telemetry.articulation_deg))
        # Let the filter settle on the standing rover before moving off.
        t2 = hub.settle(t2, 1.0)
        est = self.estimate()
        if self.join is not None:
            self._join(est)
            return t2
        d0 = math.hypot(est.easting_m - path.easting_m[0], est.northing_m - path.northing_m[0])
        dh = abs(math.degrees(wrap_pi(est.heading_rad - path.heading_rad[0])))
        d_max = max(2.0, p.safety.max_cross_track_m)
        checks.report("start", d0 <= d_max, f"{d0:.2f} m from the path's start", f"{d_max:g} m",
                      StoppedError(f"the rover is {d0:.1f} m from the path's start; drive it there before a pass"))
        checks.report("heading", dh <= 45.0, f"{dh:.0f} degrees off the path's start heading", "45 degrees",
                      StoppedError(f"the rover faces {dh:.0f} degrees off the path's start heading; line it up first"))
        return t2

    def _join(self, est) -> None:
        """Where the pass joins the path (:func:`~teachrepeat.runtime.join.find_join`): refused in one line, exit 2,
        before the drive is enabled; else the projection starts there and the run log's header says so."""
        sf = self.p.safety
        joined = find_join(self.taught.path, est.easting_m, est.northing_m, est.heading_rad, self.join.s_min_m,
                           sf.join_max_offset_m, sf.join_max_heading_deg, self.checks)
        self.progress.hint = joined.index
        self.runlog.header["join"] = joined.header_text()
        if self.join.continues:
            self.runlog.header["continues"] = self.join.continues

    def coast(self, t: float, reason: StopReason) -> float:
        """After the stop: keep the heartbeat (enable 0) while the drive's lag runs out, until at rest.

        Logged at the log rate with the stop's reason, so the log shows how far the
        rover went after the stop was decided and where it came to rest.
        """
        hub, runlog = self.hub, self.runlog
        end = t + 4.0
        next_hb = t
        runlog.next_log = t + runlog.period
        next_status = t  # the stop on the screen at once (a signal or a lost device decide it outside tick)
        heard_at_stop = heard()
        while t < end:
            if heard() != heard_at_stop:
                break  # a signal again (a second Ctrl-C): the stop is out and kept up; no more coasting
            if self.status_sink is not None and t + 1e-9 >= next_status:
                est = self.estimate()
                # A projection that leaves the hint alone: the log is the same with a live view or without.
                self.status_sink(self.status(self.record(hub.snapshot(t), est, self.progress.peek(est), False,
                                                         hub.corrections_age_s(t)), reason))
                next_status = t + STATUS_PERIOD_S
            if t >= next_hb:
                try:
                    self.send_command()
                except DeviceError:
                    break
                next_hb += self.session.heartbeat_period
            t = step(self.rig.clock, t, hub.io_period)
            try:
                sensed = self.sense(t)
            except DeviceError:
                break
            if abs(sensed.wheel_speed_mps) < 0.01 and t > end - 3.0:
                break
            if runlog.log_due(t):
                est = self.estimate()
                self.log(self.record(sensed, est, self.project(est), False, hub.corrections_age_s(t)), reason)
        return t

    # -- the pass ----------------------------------------------------------------------------
    def run(self) -> PassSummary:
        """The pass from the handshake to the summary; a signal within it is polled for, never raised.

        Raised, a second signal within microseconds of the first (SIGTERM as the ssh session
        drops) interrupted the stop the first had started: no summary, and in 4 of 10 runs no
        stop command at all (issue 27 item 4). Polled, each step looks (:meth:`operator_asked`,
        :func:`~teachrepeat.runtime.sensing.stop_if_asked`) and the stop sequence runs to its end
        however many come.
        """
        with polled():
            return self._run()

    def check(self) -> Checklist:
        """``repeat --check``: the start-up of :meth:`run` up to (not including) enabling the drive, its checks
        collected in :attr:`checks` (give a collecting one), then the supervisor's look at the standing rover as
        the first tick's would be. Never sends a command (so never ``enable=1``) and writes nothing.

        A failure nothing can be checked after (no boot sentence, no fix) ends the sequence there: the
        checks not reached stay not checked.
        """
        with polled():
            try:
                t = self.handshake(self.rig.clock.now())
                t = self.initialise(t)
                self._first_look(t)
            except AskedDuringStartUp:
                self.checks.ended_by(StoppedError("interrupted by the operator"))
            except TeachRepeatError as exc:
                self.checks.ended_by(exc)
        return self.checks

    #: The check each of the supervisor's stops on the standing rover belongs to; the rest: ``supervisor``.
    _LOOK_CHECKS = {StopCode.NO_FIX: "fix", StopCode.POSITION_UNCERTAIN: "fix", StopCode.NO_TELEMETRY: "telemetry",
                    StopCode.CORRECTIONS_STALE: "corrections", StopCode.CROSS_TRACK: "start"}

    def _first_look(self, t: float) -> None:
        """What the first tick's supervisor would say of the rover standing at ``t`` (:meth:`supervise`)."""
        path, sf = self.taught.path, self.p.safety
        self.t_start = t
        self.supervisor = Supervisor(sf, self.p.control.end_tolerance_m,
                                     pass_time_limit_s(path.length_m, self.steering.speed_mps, sf))
        est = self.estimate()
        age = self.hub.corrections_age_s(t)
        reason = self.supervise(self.record(self.hub.snapshot(t), est, self.progress.peek(est), False, age))
        code = reason.code if reason is not None else None
        self.checks.report("corrections", code is not StopCode.CORRECTIONS_STALE,
                           "age unknown (no age of differential)" if age is None else f"{age:.1f} s old",
                           f"{sf.corrections_stop_age_s:g} s")
        if code in self._LOOK_CHECKS:
            self.checks.report(self._LOOK_CHECKS[code], False, str(reason))
        self.checks.report("supervisor", reason is None, "no reason to stop" if reason is None else str(reason),
                           "no stop on the first tick")

    def _run(self) -> PassSummary:
        summary = PassSummary(log_file=self.runlog.file)
        try:
            t = self.handshake(self.rig.clock.now())
            t = self.initialise(t)
            stop_if_asked(t)  # the last moment the drive is still off
        except AskedDuringStartUp as stop:
            return self.stopped_before_moving(stop.t_s, summary)
        self.t_start = self.runlog.next_log = t
        self.steering.start(t)
        self.session.start(t)
        est = self.estimate()  # where the valves' work is counted from (a projection that leaves the hint alone)
        self.progress.valves(self.progress.peek(est).s_m, self.hub.sensors.telemetry)
        path = self.taught.path
        self.supervisor = Supervisor(self.p.safety, self.p.control.end_tolerance_m,
                                     pass_time_limit_s(path.length_m, self.steering.speed_mps, self.p.safety))
        self.runlog.open(self._log_header())
        self.session.enabled = True
        reason: StopReason | None = None
        try:
            while True:
                reason = self.tick(t)
                if reason:
                    break
                t = step(self.rig.clock, t, self.hub.io_period)
        except KeyboardInterrupt as exc:  # Ctrl-C under Python's own handler (an embedding program: nothing polled)
            reason = operator_stop(how_interrupted(exc))
        except DeviceError as exc:
            reason = device_lost(str(exc))
        finally:
            self.stop_command()
        try:
            t = self.coast(t, reason)
        except KeyboardInterrupt:  # a second Ctrl-C: the stop again, and no more coasting
            self.stop_command()
        est = self.estimate()
        last = self.record(self.hub.snapshot(t), est, self.project(est), False, self.hub.corrections_age_s(t))
        if reason.normal:
            summary.distance_to_end_m = math.hypot(est.easting_m - path.easting_m[-1], est.northing_m - path.northing_m[-1])
        else:
            # Stopped early: what is left to drive, along the path (a U-turn's end
            # can be close as the crow flies and far along the path).
            summary.distance_to_end_m = max(path.length_m - last.proj.s_m, 0.0)
        self.log(last, reason)  # after the coast: the law did not run
        self.runlog.close()
        self._summarise(summary, reason, t - self.t_start)
        summary.outages = self.runlog.outages()
        summary.relay_switches, summary.driven_m = last.valves
        if self.status_sink is not None:
            self.status_sink(self.status(last, reason))
        return summary

    def _log_header(self) -> dict:
        """The run log's header lines but ``units``: the path, the profile, the job's lines, the law, the rig."""
        boot, nmea = self.hub.sensors.boot, self.hub.nmea
        return {"utm_zone": str(self.taught.zone),
                **provenance(self.taught.file, source_sha256=self.taught.sha256 or None),
                "profile": self.p.name, **self.runlog.header,
                "rate_hz": f"{1.0 / self.steering.control_period:g}", "rig": self.rig.kind,
                # The caster and mountpoint (never the user or password), a radio, none, or the simulator.
                "corrections": self.corrections().source,
                **({"receiver": "; ".join(nmea.identity)} if nmea.identity else {}),
                "firmware": f"{boot.fw_major}.{boot.fw_minor}.{boot.fw_patch}, link protocol "
                            f"{boot.protocol_version}, reset cause {boot.reset_cause}" if boot else "unknown"}

    def _summarise(self, summary: PassSummary, reason: StopReason, duration_s: float) -> None:
        """What every way a pass ends puts in its summary: the stop, the rows, the counts, the warnings."""
        summary.ticks = self.runlog.rows_written  # the rows in the file: none counted that a full disk refused
        summary.stop, summary.stop_reason = reason, str(reason)
        summary.duration_s = duration_s
        summary.gnss_rejected = self.ekf.rejected.get("gnss", 0)
        summary.bad_gnss_sentences = self.hub.nmea.counts.bad
        summary.bad_link_sentences = self.hub.link.bad_sentences
        summary.warnings = list(self.base_check.warnings)

    def stopped_before_moving(self, t: float, summary: PassSummary) -> PassSummary:
        """A signal during start-up: the stop command, one row saying so, the summary; the drive never enabled.

        The run log has the one row, so that a pass that never moved still says why it
        ended and where it stood (the estimate's cells empty: the filter may not have
        started yet), and the summary is printed and the exit is 1 as for any other stop.
        """
        reason = operator_stop(asked(), before_moving=True)
        self.stop_command()  # first, as on every way a pass ends: whatever the controller was told, it holds
        self.t_start = t
        self.runlog.open(self._log_header())
        self.runlog.write_row(before_moving_row(self.hub.snapshot(t), self.commanded(), reason))
        self._summarise(summary, reason, 0.0)
        summary.distance_to_end_m = self.taught.path.length_m  # it stands at the start: the whole path is left
        summary.driven_m = 0.0
        return summary
