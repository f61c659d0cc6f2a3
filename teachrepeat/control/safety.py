"""The safety supervisor: every reason an autonomous pass stops (DESIGN §8). Pure logic, no I/O.

An autonomous hydraulic machine stops on any doubt and says why. The
supervisor is fed at the sensing rate and returns the first reason that
holds, or "" to carry on.
"""

from __future__ import annotations

from dataclasses import dataclass

from teachrepeat.devices.link import FAULT_ESTOP, FAULT_TIMEOUT, FAULT_WATCHDOG


@dataclass
class SupervisorInput:
    t_s: float
    last_fix_s: float | None
    last_telemetry_s: float | None
    cross_track_m: float
    position_sd_m: float
    fw_faults: int
    articulation_target_deg: float
    articulation_deg: float
    commanded_forward: bool
    wheel_speed_mps: float
    distance_to_end_m: float
    stopping_distance_m: float
    past_end: bool


class Supervisor:
    """Timers for the slow faults (stuck articulation, stall) and the checks, in order of urgency."""

    def __init__(self, safety, end_tolerance_m: float) -> None:
        self.s = safety
        self.end_tolerance_m = end_tolerance_m
        self._stuck_since: float | None = None
        self._stuck_ref = 0.0
        self._stall_since: float | None = None

    def check(self, inp: SupervisorInput) -> str:
        s = self.s
        if inp.fw_faults & FAULT_ESTOP:
            return "e-stop pressed on the rover"
        if inp.fw_faults & FAULT_TIMEOUT:
            return "navigation controller timed out waiting for commands"
        if inp.fw_faults & FAULT_WATCHDOG:
            return "navigation controller reset by its watchdog"
        if inp.last_telemetry_s is None or inp.t_s - inp.last_telemetry_s > s.controller_timeout_s:
            return f"no telemetry from the navigation controller for more than {s.controller_timeout_s:g} s"
        # GNSS: an outage is dead-reckoned (encoders, IMUs) and the pass stops when the
        # estimate's own uncertainty passes the limit, however long that takes; the
        # fix timeout is only a backstop for a covariance that fails to grow.
        if inp.position_sd_m > s.max_position_sd_m:
            return f"position uncertainty {inp.position_sd_m:.2f} m exceeds {s.max_position_sd_m:g} m"
        if inp.last_fix_s is None or inp.t_s - inp.last_fix_s > s.gnss_timeout_s:
            return f"no acceptable GNSS fix for more than {s.gnss_timeout_s:g} s"
        if abs(inp.cross_track_m) > s.max_cross_track_m:
            return f"cross-track error {inp.cross_track_m:+.2f} m exceeds {s.max_cross_track_m:g} m"
        if inp.distance_to_end_m <= max(self.end_tolerance_m * 0.5, inp.stopping_distance_m) or inp.past_end:
            return "end of path"
        # Stuck articulation: far from target and not closing on it.
        gap = abs(inp.articulation_target_deg - inp.articulation_deg)
        if gap > 5.0:
            if self._stuck_since is None or gap < self._stuck_ref - 1.0:
                self._stuck_since, self._stuck_ref = inp.t_s, gap
            elif inp.t_s - self._stuck_since > s.stuck_articulation_s:
                return f"articulation stuck {gap:.0f} degrees from its target for {s.stuck_articulation_s:g} s"
        else:
            self._stuck_since = None
        if inp.commanded_forward and abs(inp.wheel_speed_mps) < 0.02:
            if self._stall_since is None:
                self._stall_since = inp.t_s
            elif inp.t_s - self._stall_since > s.stall_s:
                return f"stalled: commanded forward but no wheel motion for {s.stall_s:g} s"
        else:
            self._stall_since = None
        if inp.t_s > s.max_pass_s:
            return f"pass ran longer than {s.max_pass_s:g} s"
        return ""


def is_normal_end(reason: str) -> bool:
    return reason == "end of path"


