"""The safety supervisor: every reason an autonomous pass stops (docs/design.md §8.3). Pure logic, no I/O.

An autonomous hydraulic machine stops on any doubt and says why. The
supervisor is fed at the sensing rate and returns the first reason that
holds, or ``None`` to carry on. A reason is a :class:`StopReason`: a code a
program can branch on and the sentence the operator reads (``str(reason)``,
the words that go into the run log and on screen).
"""

from __future__ import annotations

from bisect import bisect_left
from collections import deque
import enum
from itertools import islice
from dataclasses import dataclass

from teachrepeat.devices.link import (FAULT_COMMAND, FAULT_CONFIG, FAULT_ENCODER, FAULT_ESTOP, FAULT_POT, FAULT_TIMEOUT,
                                      FAULT_WATCHDOG)


class StopCode(enum.Enum):
    """Why a pass stopped, as a program sees it; only :attr:`END_OF_PATH` is a normal end."""

    END_OF_PATH = "end-of-path"
    OPERATOR = "operator"
    ESTOP = "estop"
    CONTROLLER_TIMEOUT = "controller-timeout"
    WATCHDOG = "watchdog"
    POT_FAULT = "pot-fault"
    ENCODER_FAULT = "encoder-fault"
    COMMAND_REFUSED = "command-refused"
    CONTROLLER_RESTARTED = "controller-restarted"
    NO_TELEMETRY = "no-telemetry"
    POSITION_UNCERTAIN = "position-uncertain"
    NO_FIX = "no-fix"
    CROSS_TRACK = "cross-track"
    STUCK_ARTICULATION = "stuck-articulation"
    STALL = "stall"
    PASS_TOO_LONG = "pass-too-long"
    DEVICE_LOST = "device-lost"
    TELEMETRY_INVALID = "telemetry-invalid"
    ESTIMATE_JUMPED = "estimate-jumped"
    LOG_UNWRITABLE = "log-unwritable"
    VALVE_STUCK = "valve-stuck"
    CORRECTIONS_STALE = "corrections-stale"


@dataclass(frozen=True)
class StopReason:
    """Why a pass stopped.

    Attributes
    ----------
    code : what kind of stop, for programs (never compare ``text``).
    text : the sentence for the operator and the run log; ``str(reason)`` is this.
    """

    code: StopCode
    text: str

    @property
    def normal(self) -> bool:
        """True only for the end of the path: every other stop is a fault or an interruption."""
        return self.code is StopCode.END_OF_PATH

    def __str__(self) -> str:
        return self.text


END_OF_PATH = StopReason(StopCode.END_OF_PATH, "end of path")

#: Firmware fault bits that stop a pass, in order of urgency, with what the operator is told.
#: The firmware has already gone to its safe state for each; the host stops so that it says why.
_FAULT_STOPS = (
    (FAULT_ESTOP, StopReason(StopCode.ESTOP, "e-stop pressed on the rover")),
    (FAULT_TIMEOUT, StopReason(StopCode.CONTROLLER_TIMEOUT, "navigation controller timed out waiting for commands")),
    (FAULT_WATCHDOG, StopReason(StopCode.WATCHDOG, "navigation controller reset by its watchdog")),
    (FAULT_POT, StopReason(StopCode.POT_FAULT, "articulation potentiometer out of its calibrated range or moving "
                                               "faster than the valves can (wire off?)")),
    (FAULT_ENCODER, StopReason(StopCode.ENCODER_FAULT, "a wheel encoder jumped further than the wheels can turn "
                                                       "(cable or noise?)")),
    (FAULT_COMMAND, StopReason(StopCode.COMMAND_REFUSED, "navigation controller refused an out-of-range command")),
    # The configuration is sent and acknowledged before the pass starts, so
    # during a pass this bit means the controller booted again under us.
    (FAULT_CONFIG, StopReason(StopCode.CONTROLLER_RESTARTED,
                              "navigation controller lost its configuration (did it restart?)")),
)

#: Articulation further than this from its target may be stuck, degrees; closing by
#: more than STUCK_PROGRESS_DEG restarts the stuck timer.
STUCK_GAP_DEG = 5.0
STUCK_PROGRESS_DEG = 1.0
#: Wheel speed below this, m/s, is "no wheel motion" for the stall check.
STALL_SPEED_MPS = 0.02
# A valve stuck open turns the rover whatever the relays say (the firmware cannot see it: its
# relays are not the cause). Each side is watched on its own: once that side's relay has been
# off for the valve's delay (0.1-0.4 s on this class of rover) and one time constant of the
# flow's decay (~0.1 s: what is left to coast is rate x 0.1 s x e^-1, 1.3 degrees at 35 deg/s,
# under the drift limit), its circuit is hydraulically locked and the joint may no longer move
# its way. More than VALVE_DRIFT_DEG its way within
# VALVE_WINDOW_S is a stuck valve (a full-rate 15-35 deg/s, seen in about 0.2 s), while a leak
# creeping under 3 deg/s is left to the cross-track and stuck-articulation checks.
# Watching each side alone (not "since the relays last changed") matters: the tracker answers
# a stuck valve by opening the other one and flipping the relays, which restarted the old
# single watch each time and let the rover turn at full rate for 0.7 s (make faults).
VALVE_SETTLE_S = 0.5
VALVE_DRIFT_DEG = 3.0
VALVE_WINDOW_S = 1.0
# A valve that sticks while its relay is on (or just after) is seen sooner by how far the joint
# moved than by when: with first-order flow, a valve open for T seconds moves the joint by
# rate x T in all, whatever its delay (the pulse response's integral is the pulse's), so a
# side may not move its way by more than VALVE_RATE_MAX_DPS x (its relay's on-time in the
# episode) + VALVE_PULSE_MARGIN_DEG. 45 deg/s is the class's fastest valve (35 deg/s) on a hot
# day (+30 %, three of the simulator's pass-to-pass sigmas); the margin covers the pot's noise and
# counts. An episode runs from the relay's first on until it has been off for VALVE_EPISODE_S,
# the longest delay (0.4 s) and four flow time constants: what is left to coast is under 0.1 deg.
# A valve stuck during a 0.1 s row pulse is then seen ~0.35 s sooner than by the settle above
# (make faults: the stuck-valve sweep), which matters because the joint keeps swinging to its
# stop while the rover brakes.
VALVE_RATE_MAX_DPS = 45.0
VALVE_PULSE_MARGIN_DEG = 1.5
VALVE_EPISODE_S = 0.8
#: A side (+1 left, -1 right) and the other one, by name.
_SIDES = {1: ("left", "right"), -1: ("right", "left")}


class _ValveWindow:
    """The last second's (time, articulation) samples, and the lowest ``side * articulation`` since a time.

    :meth:`lowest` is ``min(side * a for t, a in samples if t >= since)``: with the times in order
    (a pass's ticks) the samples since a time are a tail, found by bisection, whose minimum
    ``min()`` takes over the stored values (``side * a`` kept for both sides: the very products),
    a tick's 50-sample scan in C rather than in a generator. Samples out of order (only a caller
    feeding its own times) take the generator itself.
    """

    def __init__(self) -> None:
        self.times: deque[float] = deque()
        self.scaled: dict[int, deque[float]] = {1: deque(), -1: deque()}
        self.ordered = True

    def clear(self) -> None:
        self.times.clear()
        for values in self.scaled.values():
            values.clear()
        self.ordered = True

    def append(self, t: float, articulation_deg: float) -> None:
        if t != t or (self.times and not t >= self.times[-1]):
            self.ordered = False
        self.times.append(t)
        for side, values in self.scaled.items():
            values.append(side * articulation_deg)

    def drop_before(self, t: float) -> None:
        """Drop the samples at the head older than ``t`` (as many as are, in arrival order)."""
        times = self.times
        while times[0] < t:
            times.popleft()
            for values in self.scaled.values():
                values.popleft()

    def lowest(self, side: int, since: float) -> float:
        values = self.scaled[side]
        if not self.ordered or since != since:
            return min(v for t, v in zip(self.times, values) if t >= since)
        start = bisect_left(self.times, since)
        return min(islice(values, start, None))


@dataclass
class SupervisorInput:
    """What the supervisor looks at on one tick; times in seconds since the pass started.

    Attributes
    ----------
    fw_faults : telemetry ``faults``, the firmware's fault causes present now (devices/link.py bits).
    fw_latched_faults : telemetry ``latched_faults``, every cause seen since the pass's re-arm:
        an e-stop pressed for less than a telemetry period shows only here.
    """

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
    fw_latched_faults: int = 0
    valve: int | None = None  # telemetry's articulation relays: +1 left on, -1 right on, 0 both off; None unknown
    corrections_age_s: float | None = None  # age of the RTK corrections, s; None when unknown (no check)


class Supervisor:
    """Timers for the slow faults (stuck articulation, stall) and the checks, in order of urgency."""

    def __init__(self, safety, end_tolerance_m: float, max_pass_s: float) -> None:
        self.s = safety
        self.end_tolerance_m = end_tolerance_m
        self.max_pass_s = max_pass_s
        self._stuck_since: float | None = None
        # For each side (+1 left, -1 right): when its relay was last seen on (the first
        # telemetry counts as on: nothing is known before it); and the recent articulation.
        self._valve_on_s: dict[int, float] | None = None
        self._valve_samples = _ValveWindow()
        # Each side's episode of valve pulses: its on-time so far, s, and its furthest point
        # the other way, side x degrees (None: no episode); and the previous tick's relays.
        self._episode: dict[int, list[float] | None] = {1: None, -1: None}
        self._valve_prev: tuple[float, int] | None = None
        self._stuck_ref = 0.0
        self._stall_since: float | None = None

    def check(self, inp: SupervisorInput) -> StopReason | None:
        """The first reason to stop that holds on this tick, or None to carry on."""
        s = self.s
        faults = inp.fw_faults | inp.fw_latched_faults
        for bit, reason in _FAULT_STOPS:
            if faults & bit:
                return reason
        if inp.last_telemetry_s is None or inp.t_s - inp.last_telemetry_s > s.controller_timeout_s:
            return StopReason(StopCode.NO_TELEMETRY,
                              f"no telemetry from the navigation controller for more than {s.controller_timeout_s:g} s")
        # GNSS: an outage is dead-reckoned (encoders, IMUs) and the pass stops when the
        # estimate's own uncertainty passes the limit, however long that takes; the
        # fix timeout is only a backstop for a covariance that fails to grow.
        if inp.position_sd_m > s.max_position_sd_m:
            return StopReason(StopCode.POSITION_UNCERTAIN,
                              f"position uncertainty {inp.position_sd_m:.2f} m exceeds {s.max_position_sd_m:g} m")
        if inp.last_fix_s is None or inp.t_s - inp.last_fix_s > s.gnss_timeout_s:
            return StopReason(StopCode.NO_FIX, f"no acceptable GNSS fix for more than {s.gnss_timeout_s:g} s")
        # Old corrections: the receiver still says RTK fixed for a while, then falls to float
        # and the rover leaves the row by decimetres; stop while the fix is still good.
        if inp.corrections_age_s is not None and inp.corrections_age_s > s.corrections_stop_age_s:
            return StopReason(StopCode.CORRECTIONS_STALE,
                              f"RTK corrections {inp.corrections_age_s:.1f} s old (limit "
                              f"{s.corrections_stop_age_s:g} s): caster or radio or mobile link down?")
        if abs(inp.cross_track_m) > s.max_cross_track_m:
            return StopReason(StopCode.CROSS_TRACK,
                              f"cross-track error {inp.cross_track_m:+.2f} m exceeds {s.max_cross_track_m:g} m")
        if inp.distance_to_end_m <= max(self.end_tolerance_m * 0.5, inp.stopping_distance_m) or inp.past_end:
            return END_OF_PATH
        stuck = self._stuck_valve(inp)
        if stuck is not None:
            return stuck
        # Stuck articulation: far from target and not closing on it.
        gap = abs(inp.articulation_target_deg - inp.articulation_deg)
        if gap > STUCK_GAP_DEG:
            if self._stuck_since is None or gap < self._stuck_ref - STUCK_PROGRESS_DEG:
                self._stuck_since, self._stuck_ref = inp.t_s, gap
            elif inp.t_s - self._stuck_since > s.stuck_articulation_s:
                return StopReason(StopCode.STUCK_ARTICULATION,
                                  f"articulation stuck {gap:.0f} degrees from its target for {s.stuck_articulation_s:g} s")
        else:
            self._stuck_since = None
        if inp.commanded_forward and abs(inp.wheel_speed_mps) < STALL_SPEED_MPS:
            if self._stall_since is None:
                self._stall_since = inp.t_s
            elif inp.t_s - self._stall_since > s.stall_s:
                return StopReason(StopCode.STALL, f"stalled: commanded forward but no wheel motion for {s.stall_s:g} s")
        else:
            self._stall_since = None
        if inp.t_s > self.max_pass_s:
            return StopReason(StopCode.PASS_TOO_LONG, f"pass ran longer than {self.max_pass_s:.0f} s")
        return None


    def _stuck_valve(self, inp: SupervisorInput) -> StopReason | None:
        """A valve stuck open: a side moving its way further than its pulses allow, or after it settled.

        Left (+1) adds degrees, right (-1) takes them away. Two checks, the first to fire wins:
        by amount (:meth:`_pulse_overrun`, while the side's pulses may still be coasting) and by
        time (below: the side's relay off past VALVE_SETTLE_S). The motion is measured from the
        furthest point the other way, so a correction by the other valve (or noise) does not
        mask a turn back.
        """
        if inp.valve is None:
            self._valve_on_s = None
            self._valve_samples.clear()
            self._episode = {1: None, -1: None}
            self._valve_prev = None
            return None
        if self._valve_on_s is None:
            self._valve_on_s = {1: inp.t_s, -1: inp.t_s}
        if inp.valve:
            self._valve_on_s[inp.valve] = inp.t_s
        pulse = self._pulse_overrun(inp)
        if pulse is not None:
            return pulse
        samples = self._valve_samples
        samples.append(inp.t_s, inp.articulation_deg)
        samples.drop_before(inp.t_s - VALVE_WINDOW_S - 1e-9)
        for side in (1, -1):
            settled_s = self._valve_on_s[side] + VALVE_SETTLE_S - 1e-9
            if inp.t_s < settled_s:
                continue
            low = samples.lowest(side, settled_s)
            toward = side * inp.articulation_deg - low
            if toward > VALVE_DRIFT_DEG:
                name, other = _SIDES[side]
                how = f"against the open {other} valve" if inp.valve == -side else "with both valves closed"
                return StopReason(StopCode.VALVE_STUCK,
                                  f"articulation moved {side * toward:+.1f} degrees {name} {how} "
                                  f"(the {name} valve stuck open?)")
        return None


    def _pulse_overrun(self, inp: SupervisorInput) -> StopReason | None:
        """A side moving its way further than its relay's on-time allows (VALVE_RATE_MAX_DPS).

        The on-time counts every interval between two ticks on which the relay was seen on at
        either end, so a telemetry frame lost or late makes the allowance larger, never smaller.
        """
        prev = self._valve_prev
        self._valve_prev = (inp.t_s, inp.valve)
        for side in (1, -1):
            ep = self._episode[side]
            on_now = inp.valve == side
            if ep is None:
                if on_now:  # on since some time after the previous tick: count all of it
                    self._episode[side] = [inp.t_s - prev[0] if prev else 0.0, side * inp.articulation_deg]
                continue
            if prev is not None and (on_now or prev[1] == side):
                ep[0] += inp.t_s - prev[0]
            if not on_now and inp.t_s - self._valve_on_s[side] > VALVE_EPISODE_S:
                self._episode[side] = None
                continue
            ep[1] = min(ep[1], side * inp.articulation_deg)
            toward = side * inp.articulation_deg - ep[1]
            allowed = VALVE_RATE_MAX_DPS * ep[0] + VALVE_PULSE_MARGIN_DEG
            if toward > allowed + 1e-9:  # the on-time is a float sum of tick lengths
                name = _SIDES[side][0]
                return StopReason(StopCode.VALVE_STUCK,
                                  f"articulation moved {side * toward:+.1f} degrees {name}, more than its valve's "
                                  f"{ep[0]:.2f} s open can move it (the {name} valve stuck open?)")
        return None


def corrections_speed_cap_mps(corrections_age_s: float | None, safety) -> float | None:
    """The speed target's cap for corrections this old, m/s; None for no cap (fresh or unknown age).

    Slowing first gives the corrections time to come back and shortens the distance driven on
    a fix that may be about to degrade; the stop (:class:`Supervisor`) follows at ``corrections_stop_age_s``.
    """
    if corrections_age_s is None or corrections_age_s <= safety.corrections_slow_age_s:
        return None
    return safety.corrections_slow_speed_mps


def pass_time_limit_s(length_m: float, speed_mps: float, safety) -> float:
    """How long a pass along ``length_m`` at ``speed_mps`` may take before the supervisor calls it stuck.

    Relative to the path, not a fixed time: a 10 km serpentine at 1.2 m/s takes
    2.3 h and must not be stopped at 10 min, and a 20 m row should not be left
    driving for an hour. ``pass_time_factor * length / speed + pass_time_margin_s``.
    """
    return safety.pass_time_factor * length_m / speed_mps + safety.pass_time_margin_s


def operator_stop(how: str, before_moving: bool = False) -> StopReason:
    """The operator stopped the pass (``how``: "Ctrl-C", "SIGTERM"...); ``before_moving``: during its start-up."""
    return StopReason(StopCode.OPERATOR,
                      f"stopped by the operator ({how})" + (" before the pass moved" if before_moving else ""))


def device_lost(message: str) -> StopReason:
    """A port failed mid-pass (``message``: the DeviceError's sentence)."""
    return StopReason(StopCode.DEVICE_LOST, f"stopped: {message}")
