"""Steering: the tracking law on control ticks, its memory, the rate limits and the speed loop.

A part of the pass (:class:`~teachrepeat.runtime.loop.PassLoop` composes it). On each
control tick the tracker the plan gives (``control/trackers.py``) turns the estimate and
the projection on the path into an articulation target and perhaps a speed; the target
goes into the pot's frame and within the hinge's stops, both are rate-limited, and a
proportional speed loop on the swashplate's feed-forward gives the swashplate command.
The speed loop runs at its own rate, the law's or ``[control] speed_loop_rate_hz``
whichever is faster (:meth:`Steering.regulate`): at the law's 1 Hz (``--tracker paper``)
a P loop on a drive that lags by a second surged 0.84-1.49 m/s against 1.2.
A valve pulse shorter than the control period ends on the sensing tick it is due
(:meth:`Steering.release_due`, :meth:`Steering.hold`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from teachrepeat.control.actuation import rate_limit, speed_command_pct, swash_pct_for_speed_profile
from teachrepeat.control.safety import corrections_speed_cap_mps
from teachrepeat.control.speedlimits import CORRECTIONS_AGE, SpeedLimit, in_force
from teachrepeat.control.trackers import TrackInput, TrackMemory
from teachrepeat.estimate.fusion import RoverEstimator
from teachrepeat.path import Projection, TaughtPath
from teachrepeat.profile import Profile


@dataclass
class Actuation:
    """What the loop is commanding now, sent on every heartbeat (the drive's enable is the link session's)."""

    target_deg: float = 0.0
    swash_pct: float = 0.0
    speed_target_mps: float = 0.0
    goal: tuple[float, float] = (math.nan, math.nan)
    limits: tuple[SpeedLimit, ...] = ()  # the speed limits in force at the speed loop's last step, lowest first


class Steering:
    """Articulation target and swashplate command from the tracking law, on control ticks.

    Parameters
    ----------
    profile : the rover (``[control]`` rate limits and speed gain, ``[controller]`` swashplate range,
        ``[swashplate]`` feed-forward, ``[safety]`` speed cap on old corrections).
    path : the taught path.
    tracker : the tracking law the plan gives (``PassPlan.tracker``): ``track(TrackInput, path, memory)``.
    speed_mps : the pass's target speed, m/s.
    control_rate_hz : the rate the law runs at, Hz; the speed loop runs at it or at
        ``[control] speed_loop_rate_hz``, whichever is faster.
    ekf : the estimator, for the pot line it has learned (:meth:`firmware_target_deg`).

    Attributes
    ----------
    cmd : the command now (:class:`Actuation`).
    next_control : loop time the next control tick is due, s (:meth:`start`).
    next_speed : loop time the speed loop is next due, s (:meth:`regulate`).
    """

    def __init__(self, profile: Profile, path: TaughtPath, tracker, speed_mps: float, control_rate_hz: float,
                 ekf: RoverEstimator) -> None:
        self.p = profile
        self.path = path
        self.tracker = tracker
        self.ekf = ekf
        self.speed_mps = speed_mps
        self.control_period = 1.0 / control_rate_hz
        self.speed_period = 1.0 / max(control_rate_hz, profile.control.speed_loop_rate_hz)
        # The law's own speed limit at its last tick, m/s (None: the law sets none), and its named limits.
        self.law_speed: tuple[float | None, tuple[SpeedLimit, ...]] = (None, ())
        self.memory = TrackMemory()
        self.cmd = Actuation(swash_pct=profile.controller.swash_neutral_pct)
        self.release_at: float | None = None  # when a sub-tick valve pulse ends (pursue), loop time
        self.next_control = self.prev_control_t = 0.0
        self.next_speed = self.prev_speed_t = 0.0

    def start(self, t: float) -> None:
        """The pass starts at ``t``: the first control tick (and speed-loop step) is due at once."""
        self.next_control = self.prev_control_t = t
        self.next_speed = self.prev_speed_t = t

    def see(self, tick) -> None:
        """A step's record (:class:`~teachrepeat.runtime.tick.Tick`) for a law that learns from it: ``repeat --learn``'s
        (:class:`~teachrepeat.runtime.learner.LearningTracker`); the others take nothing from it."""
        see = getattr(self.tracker, "see", None)
        if see is not None:
            see(tick)

    def control_due(self, t: float) -> bool:
        """The tracking law is to run at ``t``."""
        return t + 1e-9 >= self.next_control

    def pursue(self, t: float, est, proj: Projection, yaw_rate_radps: float, corrections_age_s: float | None) -> None:
        """The tracking law: articulation target (and the law's speed limit) for this control tick.

        Parameters
        ----------
        t : loop time, s.
        est : the estimate (``estimate.output.Estimate``).
        proj : the estimate's projection on the path.
        yaw_rate_radps : the gyros' yaw rate, rad/s.
        corrections_age_s : unused here (the speed loop's: :meth:`regulate`); kept for callers.
        """
        p, cmd = self.p, self.cmd
        dt = t - self.prev_control_t
        self.prev_control_t = t
        self.next_control += self.control_period
        inp = TrackInput(est.easting_m, est.northing_m, est.heading_rad, est.speed_mps, est.articulation_rad, proj,
                         est.articulation_rate_radps, yaw_rate_radps, dt)
        out, self.memory = self.tracker.track(inp, self.path, self.memory)
        # A valve pulse shorter than the tick ends on the sensing tick it is due (release_due).
        self.release_at = None if out.release_in_s is None else t + out.release_in_s
        cmd.goal = (out.goal_e, out.goal_n)
        period = max(dt, self.control_period)
        cmd.target_deg = rate_limit(cmd.target_deg, self.firmware_target_deg(out.articulation_rad),
                                    p.control.articulation_rate_limit_dps, period)
        self.law_speed = (out.speed_mps, out.limits)

    def regulate(self, t: float, speed_mps: float, corrections_age_s: float | None) -> bool:
        """The speed loop, when it is due at ``t``: speed target and swashplate command; True if it ran.

        Called on every sensing step after :meth:`pursue`; it runs every ``speed_period``
        (``1 / max(law rate, [control] speed_loop_rate_hz)``), so at the default 10 Hz a 10 Hz
        law's steps and the speed loop's coincide, as when the loop ran inside the law's tick.

        Parameters
        ----------
        t : loop time, s.
        speed_mps : the estimated speed, m/s.
        corrections_age_s : age of the RTK corrections, s (None: unknown): old ones cap the speed.
        """
        if not t + 1e-9 >= self.next_speed:
            return False
        p, c, cmd = self.p, self.p.controller, self.cmd
        dt = t - self.prev_speed_t
        self.prev_speed_t = t
        self.next_speed += self.speed_period
        period = max(dt, self.speed_period)
        law, law_limits = self.law_speed
        cmd.speed_target_mps = self.speed_mps if law is None else min(self.speed_mps, law)
        cap = corrections_speed_cap_mps(corrections_age_s, p.safety)  # old corrections: slow first
        limits = law_limits if law is not None else ()
        if cap is not None:
            cmd.speed_target_mps = min(cmd.speed_target_mps, cap)
            limits += (SpeedLimit(CORRECTIONS_AGE, cap, True, f"older than {p.safety.corrections_slow_age_s:g} s"),)
        # What holds the target below the speed asked, named for the live view (the same values as above).
        cmd.limits = in_force(limits, self.speed_mps)
        wanted = speed_command_pct(cmd.speed_target_mps, speed_mps, p.control.speed_p_gain_pct_per_mps,
                                   self._swash_ff(cmd.speed_target_mps), c.swash_neutral_pct, c.swash_min_pct,
                                   c.swash_max_pct)
        cmd.swash_pct = rate_limit(cmd.swash_pct, wanted, p.control.swash_rate_limit_pct_per_s, period)
        # Leaving neutral, jump straight to the deadband's edge: inside it nothing moves.
        edge = self._swash_ff(1e-6)
        if wanted > edge and cmd.swash_pct < edge:
            cmd.swash_pct = edge
        return True

    def release_due(self, t: float) -> bool:
        """A valve pulse the law asked for ends at ``t`` (off control ticks)."""
        return self.release_at is not None and t + 1e-9 >= self.release_at

    def hold(self, articulation_rad: float) -> None:
        """The pulse's end: the hold target, the angle now (relays off)."""
        self.release_at = None
        self.cmd.target_deg = self.firmware_target_deg(articulation_rad)

    def stop(self) -> None:
        """Swashplate neutral and no speed asked for (the relays hold the target)."""
        self.cmd.speed_target_mps = 0.0
        self.cmd.limits = ()
        self.cmd.swash_pct = self.p.controller.swash_neutral_pct

    def firmware_target_deg(self, articulation_rad: float) -> float:
        """An articulation target (the estimate's) as the firmware must get it, degrees.

        The firmware closes its relay loop on the pot, so the target goes through the pot line
        the estimator has learned (:meth:`RoverEstimator.pot_reading_rad`), then within the
        hinge's stops: the firmware refuses a target beyond them (``FAULT_COMMAND``).
        """
        lim = self.p.rover.max_articulation_deg
        return max(-lim, min(lim, math.degrees(self.ekf.pot_reading_rad(articulation_rad))))

    def _swash_ff(self, speed_mps: float) -> float:
        return swash_pct_for_speed_profile(speed_mps, self.p.swashplate)
