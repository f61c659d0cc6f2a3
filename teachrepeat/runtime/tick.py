"""The tick record: one frozen record per step of the pass, and what the supervisor and the live view see of it.

Every step of the pass (:meth:`PassLoop.tick <teachrepeat.runtime.loop.PassLoop.tick>`, and the
coast after a stop) builds one :class:`Tick` from its parts' state once the command for the step is
known. The supervisor's input (:func:`supervisor_input`), the live view's snapshot
(:func:`live_status`) and the run log's row (:func:`teachrepeat.runtime.runlog.runlog_row`) are pure
functions of it (and of the profile's constants), so the three can never tell different stories
about the same step.
"""

from __future__ import annotations

from dataclasses import dataclass

from teachrepeat.control.safety import StopReason, SupervisorInput
from teachrepeat.devices.link import fault_names
from teachrepeat.estimate.output import Estimate
from teachrepeat.live.status import CorrectionsLink, PassStatus, fix_missing
from teachrepeat.path import Projection
from teachrepeat.profile import Safety
from teachrepeat.runtime.sensing import Sensed


@dataclass(frozen=True, slots=True)
class Commanded:
    """The command of the step, as the next heartbeat sends it.

    Attributes
    ----------
    target_deg : articulation target in the pot's frame, degrees positive left.
    swash_pct : swashplate servo, % of travel.
    speed_target_mps : the speed the speed loop aims for, m/s.
    enable : 1 while the drive is enabled, else 0.
    goal : the tracking law's goal point (easting, northing), m (NaN before the first control tick).
    limits : the speed limits holding ``speed_target_mps`` below the pass's speed, lowest first
        (``control.speedlimits.SpeedLimit``: cause, value, safety or not); () when none.
    """

    target_deg: float
    swash_pct: float
    speed_target_mps: float
    enable: int
    goal: tuple[float, float]
    limits: tuple = ()


@dataclass(frozen=True, slots=True)
class Learned:
    """What the estimator has learned so far, for the run log.

    Attributes
    ----------
    odometry_scale : ground distance per counted wheel distance now.
    heading_bias_deg : each compass's bias, degrees clockwise (one per IMU of the profile).
    gnss_rejected : fixes the gate has rejected so far.
    """

    odometry_scale: float
    heading_bias_deg: tuple[float, ...]
    gnss_rejected: int


@dataclass(frozen=True, slots=True)
class Tick:
    """One step of the pass, as its parts left it.

    Attributes
    ----------
    t : loop time, s (the rig's clock).
    t0 : loop time the pass started (the drive was enabled), s.
    control_tick : the tracking law ran on this step.
    sensed : the sensor hub's record of the step (``runtime.sensing.Sensed``).
    est : the estimate the step steered by (``estimate.output.Estimate``).
    proj : ``est`` projected on the path.
    command : the command of the step (:class:`Commanded`).
    corrections_age_s : age of the RTK corrections, s (None: unknown).
    learned : the estimator's learned figures (:class:`Learned`).
    fix_at_ref : a fix new since the last row logged, carried to the reference point through the
        estimated heading, roll and pitch (easting, northing), m; None when no new fix.
    valves : this pass's relay switches (None: no telemetry) and the path driven, m.
    length_m : the path's length, m.
    past_end : the projection is at the path's last point.
    fault : the first reason to stop found while sensing (or by the run log, or a jumped estimate).
    """

    t: float
    t0: float
    control_tick: bool
    sensed: Sensed
    est: Estimate
    proj: Projection
    command: Commanded
    corrections_age_s: float | None
    learned: Learned
    fix_at_ref: tuple[float, float] | None
    valves: tuple[int | None, float]
    length_m: float
    past_end: bool
    fault: StopReason | None

    @property
    def fix_age_s(self) -> float | None:
        """Seconds since the last accepted fix (None: none yet)."""
        last = self.sensed.last_fix_s
        return None if last is None else self.t - last


def supervisor_input(tick: Tick, stop_lag_s: float) -> SupervisorInput:
    """What the supervisor judges (``control/safety.py``), from the step's record.

    Parameters
    ----------
    tick : the step.
    stop_lag_s : the hydrostatic drive's lag after neutral (``[control] stop_lag_s``), s.
    """
    sen, est, proj, cmd, t0 = tick.sensed, tick.est, tick.proj, tick.command, tick.t0
    tl = sen.telemetry
    now = tick.t - t0
    return SupervisorInput(
        t_s=now, last_fix_s=None if sen.last_fix_s is None else sen.last_fix_s - t0,
        last_telemetry_s=None if sen.last_telemetry_s is None else sen.last_telemetry_s - t0,
        cross_track_m=proj.cross_track_m, position_sd_m=est.position_sd_m,
        # Latched too: an e-stop press shorter than the telemetry period shows only there.
        fw_faults=tl.faults if tl else 0, fw_latched_faults=tl.latched_faults if tl else 0,
        valve=(tl.relay_left - tl.relay_right) if tl else None, articulation_target_deg=cmd.target_deg,
        articulation_deg=tl.articulation_deg if tl else 0.0,
        commanded_forward=cmd.speed_target_mps > 0.05 and now > 3.0,
        wheel_speed_mps=sen.wheel_speed_mps, distance_to_end_m=tick.length_m - proj.s_m,
        # The hydrostatic drive coasts for about its lag after neutral: v * tau.
        stopping_distance_m=max(est.speed_mps, 0.0) * stop_lag_s,
        past_end=tick.past_end, corrections_age_s=tick.corrections_age_s)


def live_status(tick: Tick, safety: Safety, gnss_rate_hz: float, stop: StopReason | None = None,
                corrections: CorrectionsLink | None = None) -> PassStatus:
    """A snapshot of the pass for the live view, from the step's record.

    Parameters
    ----------
    tick : the step.
    safety : the profile's ``[safety]`` (the limits the view shows beside the values).
    gnss_rate_hz : the receiver's fix rate, Hz (a fix older than its period is dead reckoning).
    stop : the stop decided, if any.
    corrections : the corrections' source and link (the rig's), None when not known.
    """
    sen, est, proj, cmd = tick.sensed, tick.est, tick.proj, tick.command
    tl = sen.telemetry
    age = tick.fix_age_s
    faults = (tl.faults | tl.latched_faults) if tl else 0
    switches, driven_m = tick.valves
    return PassStatus(
        t_s=tick.t - tick.t0, segment=proj.segment, s_m=proj.s_m, length_m=tick.length_m,
        cross_track_m=proj.cross_track_m, cross_track_limit_m=safety.max_cross_track_m,
        speed_target_mps=cmd.speed_target_mps, speed_mps=est.speed_mps,
        articulation_target_deg=cmd.target_deg, articulation_deg=tl.articulation_deg if tl else None,
        relay_left=bool(tl.relay_left) if tl else None, relay_right=bool(tl.relay_right) if tl else None,
        fix_quality=sen.fix.fix_quality if sen.fix else None, fix_age_s=age,
        corrections_age_s=tick.corrections_age_s,
        position_sd_m=est.position_sd_m, position_sd_limit_m=safety.max_position_sd_m,
        dead_reckoning=fix_missing(age, 1.0 / gnss_rate_hz), enabled=bool(cmd.enable),
        fw_state=tl.state if tl else None, fw_faults=faults, fault_text=fault_names(faults) if faults else "",
        stop=stop, relay_switches=switches, driven_m=driven_m, speed_limits=cmd.limits,
        corrections=corrections)
