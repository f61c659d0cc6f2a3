"""Path-tracking laws behind ``repeat --tracker``: each maps the estimate and the path to an articulation target.

Each tracker is a small frozen object whose parameters are validated once, at
construction, with a pure ``track`` method. :data:`TRACKERS`, the one table of
them, gives each law's name, its parameters (a frozen dataclass of profile keys,
loaded from its own ``[control.<name>]`` table, its ``rate_hz`` the loop rate it
is meant for: the paper's 1 Hz for the paper's laws, 10 Hz for the others), the
factory that builds it and the overrides it takes (``--k`` only where it has a K).

* ``preview`` (the default): articulated pure pursuit on a *predicted* pose, see
  :class:`PreviewPursuit`.
* ``paper``: Eq. 12 then Eq. 10 exactly (look-ahead L, gain K), target speed constant.
* ``pure-pursuit``: the same with K = 0 (the paper's preliminary test 3).
* ``stanley``: Stanley's law at the front axle, its steering angle mapped to the
  articulation that turns the front axle on the same curvature.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np

from teachrepeat.control.pursuit import (articulation_for_front_curvature_rad,
                                         articulation_for_front_curvature_rad_many, goal_in_rover,
                                         modified_goal_left_m, paper_articulation_rad)
from teachrepeat.control.speedlimits import END_APPROACH, LAG, TURN, TURN_EXIT, SpeedLimit
from teachrepeat.errors import ValueRefused
from teachrepeat.estimate.models import yaw_rate
from teachrepeat.geo import wrap_pi
from teachrepeat.keys import key
from teachrepeat.path import Projection, TaughtPath, point_at, project

#: The learned crab's chord, m: at 10 Hz, 3-9 ticks of track between 1.8 and 0.6 m/s. Low-passed
#: over 2 m, the crab learned on straight rows wanders by +-0.15 degrees (family route-18, 1.8 m/s).
CRAB_CHORD_M = 0.5
#: A chord's course off its heading by more than this (5.7 degrees, several times any crab
#: of this class) is the estimate jumping (a fix regained after an outage), not learned, rad.
CRAB_MAX_SAMPLE_RAD = 0.1
#: The rows' recent error is low-passed over this much row, m: a row's dead-band limit cycle is
#: 2-4 m long (a pulse each 1-2 m), so 5 m sees one or two of its swings, not a single one.
ROW_ERROR_DISTANCE_M = 5.0


@dataclass(frozen=True)
class TrackInput:
    """What a tracker sees at one control tick, at the reference point."""

    easting_m: float
    northing_m: float
    heading_rad: float
    speed_mps: float
    articulation_rad: float
    projection: Projection
    articulation_rate_radps: float = 0.0
    yaw_rate_radps: float = math.nan  # measured by the gyros, NaN without IMU
    dt_s: float = 0.0  # since the previous control tick
    feed_forward_rad: float = 0.0  # learned articulation to add where the rover is (repeat --learn, control/learning.py), rad


@dataclass(frozen=True)
class TrackMemory:
    """What a tracker carries from tick to tick; the loop holds it, the laws stay pure.

    integral_m2 : integral of cross-track error over distance on rows, m^2.
    turn_gain : measured yaw rate over the kinematic one in turns (1 on firm ground,
        less when the tyres scrub), learned as the rover drives.
    """

    integral_m2: float = 0.0
    turn_gain: float = 1.0
    pulse_s: float = 0.0  # relay-on time still to run of a timed valve pulse, s
    pulse_dir: float = 0.0  # its direction, +1 left, -1 right
    settle_s: float = 0.0  # time still to wait after a pulse before the next one, s
    coast_s: float | None = None  # learned: how long the joint runs on after a valve release, at the release rate, s
    release_rad: float = 0.0  # a release being watched: the articulation then, rad
    release_rate_radps: float = 0.0  # and its rate then, rad/s (0: none watched)
    release_age_s: float = 0.0  # and how long ago, s
    pulse_rate_radps: float | None = None  # learned: how fast a valve pulse moves the joint, rad/s
    pulse_from_rad: float = 0.0  # the last pulse, to learn from: the articulation when it began, rad
    pulse_len_s: float = 0.0  # and its valve-open time, s (0: nothing to learn from)
    crab_rad: float = 0.0  # learned: the front axle's course over ground less its estimated heading, rad
    chord_e_m: float = math.nan  # the chord it is being measured on: where it began, m (NaN: none yet)
    chord_n_m: float = math.nan
    chord_cos: float = 0.0  # and the sums of the heading's cosine and sine at the ticks along it
    chord_sin: float = 0.0
    row_error_m: float = math.nan  # the rows' recent mean |cross-track| (estimated), low-passed over ROW_ERROR_DISTANCE_M, m (NaN: no row yet)


@dataclass(frozen=True)
class TrackOutput:
    """Articulation target, the goal point (for the log) and, if the law regulates it, a speed."""

    articulation_rad: float
    goal_e: float
    goal_n: float
    speed_mps: float | None = None
    release_in_s: float | None = None  # a valve pulse ends this long after the tick: the loop sends the hold then, s
    limits: tuple = ()  # the law's speed limits below the cruise speed (control.speedlimits.SpeedLimit), named


class NeedAhead(NamedTuple):
    """What the path needs over the 4 m ahead of a point, worked out once per control tick."""

    s_m: np.ndarray  # 17 arc lengths from the point on, m
    curvature_1pm: np.ndarray  # the path's curvature there over the learned turn gain, 1/m
    articulation_rad: np.ndarray  # the articulation that drives it, rad
    changes: bool  # whether the need changes by more than the lag tolerance within 4 m either side
    changes_ahead: bool  # whether the need within the 4 m ahead differs from the need here by more than it


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueRefused(message)


def _frozen_arange(n: int) -> np.ndarray:
    a = np.arange(0, n, dtype=float)
    a.flags.writeable = False
    return a


_ARANGE = {n: _frozen_arange(n) for n in (8, 17)}  # never written: 0 .. n - 1 for the tracker's sample counts


def _linspace(start: float, stop: float, num: int) -> np.ndarray:
    """``np.linspace(start, stop, num)`` for the tracker's counts, its steps on floats: the same doubles.

    numpy 2's: ``arange(num) * step + start`` with ``step = (stop - start) / (num - 1)`` (a zero step:
    ``arange / (num - 1) * delta``), the last set to ``stop``; without its argument conversion and
    dispatch, three times a control tick (``tests/unit/test_fast_paths.py`` compares them).
    """
    delta = stop - start
    step = delta / (num - 1)
    y = _ARANGE[num] / (num - 1) * delta if step == 0 else _ARANGE[num] * step
    y += start
    y[-1] = stop
    return y


def _clamp(x: float, lim: float) -> float:
    return max(-lim, min(lim, x))


@dataclass(frozen=True)
class PaperPursuit:
    """The paper's modified pure pursuit: goal at look-ahead L along the path, Eq. 12 then Eq. 10.

    ``k = 0`` is plain pure pursuit (the paper's preliminary test 3, which never converged).
    """

    lookahead_m: float
    k: float
    half_length_m: float
    max_articulation_rad: float

    def __post_init__(self) -> None:
        _require(self.lookahead_m > 0, f"look-ahead must be > 0 m, got {self.lookahead_m}")
        _require(self.k >= 0, f"K must be >= 0, got {self.k}")

    def track(self, inp: TrackInput, path: TaughtPath, memory: TrackMemory = TrackMemory()) -> tuple[TrackOutput, TrackMemory]:
        ge, gn, _ = point_at(path, inp.projection.s_m + self.lookahead_m)
        _, left = goal_in_rover(inp.easting_m, inp.northing_m, inp.heading_rad, ge, gn)
        # Pe: the path relative to the rover, positive when the path is to the left,
        # i.e. minus the rover's signed cross-track error (positive left of path).
        pe = -inp.projection.cross_track_m
        x = modified_goal_left_m(left, pe, self.k)
        gamma = paper_articulation_rad(x, self.lookahead_m, self.half_length_m, self.max_articulation_rad)
        if inp.feed_forward_rad:
            gamma = _clamp(gamma + inp.feed_forward_rad, self.max_articulation_rad)
        return TrackOutput(gamma, ge, gn), memory


@dataclass(frozen=True)
class Stanley:
    """Stanley's law (Hoffmann et al. 2007) at the front axle, adapted to articulation.

    delta = delta_ff - (theta_e + atan(k e / (v + v_soft))), the steering angle of a car
    whose wheelbase is W = l1 + l2, with the usual feed-forward delta_ff = atan(W kappa)
    of the path's curvature at the nearest point; the articulation is then the one
    that turns the front axle on that car's curvature tan(delta) / W.
    """

    gain_per_s: float
    softening_mps: float
    l1_m: float
    l2_m: float
    max_articulation_rad: float

    def __post_init__(self) -> None:
        _require(self.gain_per_s > 0, f"Stanley gain must be > 0, got {self.gain_per_s}")
        _require(self.softening_mps > 0, "Stanley softening speed must be > 0")

    def track(self, inp: TrackInput, path: TaughtPath, memory: TrackMemory = TrackMemory()) -> tuple[TrackOutput, TrackMemory]:
        pr = inp.projection
        theta_e = wrap_pi(inp.heading_rad - pr.heading_rad)
        wheelbase = self.l1_m + self.l2_m
        delta_ff = math.atan(wheelbase * pr.curvature_1pm)
        delta = delta_ff - (theta_e + math.atan2(self.gain_per_s * pr.cross_track_m, abs(inp.speed_mps) + self.softening_mps))
        delta = _clamp(delta, math.radians(60.0))
        kappa = math.tan(delta) / wheelbase
        gamma = articulation_for_front_curvature_rad(kappa, self.l1_m, self.l2_m)
        if inp.feed_forward_rad:
            gamma += inp.feed_forward_rad
        gamma = _clamp(gamma, self.max_articulation_rad)
        ge, gn, _ = point_at(path, pr.s_m)
        return TrackOutput(gamma, ge, gn), memory


@dataclass(frozen=True)
class PreviewPursuit:
    """Articulated preview pursuit: the default tracker, its parameters its ``[control.preview]`` table.

    What makes this rover hard is that its articulation is slow, switched by
    on/off valves that act after a delay, on a hydrostatic drive that slips in
    turns. So, at each tick (the measurements behind each choice, and the
    alternatives tried, are in docs/history/preview-tuning.md, a dated record):

    1. *Delay compensation.* The pose is predicted ``delay_s`` ahead (valve delay
       plus sensing latency) with the articulated kinematics, the articulation
       carried on at its current rate: the command acts on that pose, not on
       the one already past.
    2. *Valve lead.* When the articulation is moving towards the target and
       would coast onto it within the valve delay, the target sent is the angle
       it has now, so the relay drops early enough for the cylinders to stop on
       the angle wanted (Algorithm 1 alone overshoots by rate x delay).
    3. *Curvature feed-forward.* The taught path's curvature, averaged over the
       distance covered while the articulation swings (``time_s`` at the
       current speed), gives the articulation that turns the front axle on it
       (Eq. 7 inverted). A pure pursuit alone lags every change of curvature.
    4. *Feedback on the residual*, the linearised pure pursuit about the path
       tangent: kappa_fb = -2 e / L^2 - 2 sin(theta_e) / L, with a look-ahead that
       grows with speed (L = L0 + t_L v, clamped), so it is stiff when slow and
       calm when fast. A small integral of the cross-track error on rows takes
       out the steady offset that side slip leaves, and a learned turn gain
       (gyro yaw rate against the geometric one) scales the articulation asked
       for where the tyres scrub and the rover turns wider than its geometry.
       On a row with no change of curvature within 4 m the look-ahead is
       ``row_lookahead_m`` whatever the speed. There the joint moves by timed
       pulses (6), which the valve delay does not destabilise, and the
       look-ahead only sets how much error the pulses' dead band lets through
       (a dead band of delta in the law is a heading error of about
       delta L / (2 (l1 + l2)) and a cross-track error of delta L^2 / (2 (l1 + l2))). Shorter, the law is
       stiffer than a straight row needs and the pulses follow heading noise;
       longer, the rows drift within the dead band. Turns and turn exits keep
       the speed's look-ahead, which the delay needs: a row's short one there is
       unstable at speed.
    5. *Speed regulation.* Slower where the curvature changes faster than the
       articulation can follow (|d gamma/ds| v below a share of the valve rate),
       below a lateral-acceleration limit, and on a braking curve into the
       path's end so that the pass stops on it without overshoot.
       *Creep into the end.* The braking curve reaches the slowest speed
       (``min_speed_mps``) ``end_creep_m`` before the end, so the rover arrives
       at the stop at that speed, settled: the pass ends where the drive's coast
       (speed x ``stop_lag_s``) reaches the end, and every error of that
       prediction (the speed estimate lagging a deceleration, the tick the stop
       falls on, a pump that runs faster than the profile says) scales with the
       speed at the stop. Braked straight into the end, the drive's lag behind
       the curve left every pass stopping fast, with a long coast.
       *Lag rule (turn exits).* The rate rule looks only at the path; at a
       U-turn's exit the articulation is still far from what the row needs and
       the rover, sped back up, leaves the turn off the row. The articulation
       gets to the angle gamma_i the path needs d_i ahead no sooner than
       t_i = delay_s + (|gamma_i - gamma| - lag_tolerance) / (share x rate)
       (gamma predicted delay_s ahead), and the rover is there in d_i / v, so
       v <= min_i d_i / t_i: the speed is held down until the articulation has
       caught up, by the lag itself rather than by a guess of how long the exit
       is. The tolerance keeps a row's ordinary corrections from slowing the
       rover; a wider one lets it speed up with the joint still unwinding.
       Chosen over a longer curvature preview, which cannot help a rover whose
       valves are slower than the profile says: only slowing down buys the time.
       *Faster, less lag* (``lag_tolerance_speed_mps``). A lag of Delta (rad)
       left behind the need is a curvature error of about Delta / (l1 + l2) that
       lasts a time t (the valve delay, the pulses' settle, the unwinding at the
       valves' rate), so it leaves a cross-track error of about
       Delta / (l1 + l2) x (v t)^2 / 2: the same error at a higher speed allows a
       lag smaller by the square of the speeds. Above ``lag_tolerance_speed_mps``
       the tolerance is ``lag_tolerance_deg`` x (that speed / v)^2 (v: the speed
       the other rules allow); below it the rule is unchanged.
    6. *Timed valve pulses on rows (valve chatter).* A valve opened by the
       firmware moves nothing for its delay, so the angle the host sees cannot
       stop a small move: every correction of a few degrees overshoots by about
       rate x delay and the row becomes a limit cycle of several switches per
       metre. On rows, a gap up to ``pulse_max_deg`` is closed open-loop
       instead: the valve is held open (target beyond E_t) for n quanta q,
       n = round(|gap| / (rate q)), which moves rate x n q whatever the delay
       (both edges are delayed alike), then the target is the measured angle
       (relays off) for the pulse settle while the cylinders stop and the
       estimate catches up, and on until the joint has stopped (rate under
       ``still_rate_share`` of the valve rate: a rover whose delay is longer than
       the settle would otherwise be chased mid-coast). Gaps under
       ``pulse_min_deg`` are left alone: chasing the last degree made the rows
       toggle one pulse left, one pulse right. Larger gaps (turn exits) use the
       closed loop with the valve lead above.
       *In turns too* (``pulse_in_turns``). A turn's closed loop limit-cycles
       the same way, about the turn's need rather than about 0. Pulsed, the
       joint steps along the turn's slowly changing need; gaps over
       ``pulse_max_deg`` (a turn's entry, a reversal of curvature) stay the
       closed loop's. That only works with the target reaching the firmware in
       the pot's own frame (``PassLoop._firmware_target_deg``): where the
       estimate's articulation reads under the pot, a pulse beyond the estimate
       may fall inside E_t of the pot and the valve never opens.
       *Pulse length.* A pulse is a whole number of ``pulse_quantum_s`` (the
       loop's sensing step), not of control ticks: one tick of valve is too
       coarse to place the joint within the dead band, so every correction
       would overshoot into the next. A pulse that ends between ticks is ended
       by the loop on its sensing step (``release_in_s``). And it is sized by
       the rate the last pulses actually moved the joint
       (:meth:`_learn_pulse_rate`), not the profile's: rovers of the class
       differ from it, and a faster one overshoots every pulse by the ratio.
       *Pulse size.* Whether to pulse is decided on the law's whole gap, but the
       pulse moves the joint to the path's need (feed-forward and integral) plus
       ``pulse_feedback_share`` of the law's correction. The continuous law's
       correction decays as the error closes, so holding all of it until the
       next pulse over-corrects and the joint hops from one side of the need to
       the other; about the hold's mean of the decaying correction cuts the
       switching without losing the rows, less makes the rows worse.
       *Wider before a turn.* Over the last metres of a row before a turn the
       lag rule has slowed the rover and the law's articulation creeps towards
       the turn's, which the narrow dead band chases step by step. Where the
       need within 4 m ahead differs from the need here by more than the lag
       tolerance, the dead band is ``entry_dead_band_share`` times wider, so the
       joint steps along in fewer pulses, while the rows' recent error
       (:meth:`learn`) is under ``row_error_budget_m``: where the rows have no
       accuracy to spare (at speed, above all) the dead band stays narrow.
    7. *Learned valve lead.* The lead above assumes the profile's valve delay;
       the joint's actual run-on after each release (:meth:`learn_coast_s`)
       replaces it as the pass goes: a rover whose delay is longer than the
       profile's would otherwise keep a limit cycle on a straight row.
    8. *Learned crab* (:meth:`learn_crab`). Articulated, the tyres slide
       outwards and the front axle moves a little off its heading (side slip,
       more at speed), and the heading estimate carries a small bias. Steering
       the heading, the rover goes where the heading points plus the crab,
       which shows most at a U-turn's exit at speed. The course over ground of
       the estimate's own track, over chords of ``CRAB_CHORD_M``, less the mean
       heading along each, is low-passed over ``crab_distance_m``; the pose is
       predicted along heading + crab and the heading error is the course's.
       The price is some switching: the law now corrects what it could not
       see. A longer low-pass, the crab applied only where the need changes, and
       a model of crab against articulation were tried and not kept.
    """

    params: PreviewParams  # its [control.preview] table, --lookahead applied (lookahead_min_m)
    l1_m: float
    l2_m: float
    max_articulation_rad: float
    cruise_speed_mps: float  # the pass's target speed (--speed or [control] target_speed_mps), m/s
    articulation_rate_radps: float  # what the host assumes the valves achieve ([control] articulation_rate_dps), rad/s
    relay_threshold_rad: float = 0.0  # the firmware's E_t ([controller] threshold_deg), rad
    lag_rate_share: float = 0.5  # share of the valve rate the speed rules count on, fraction
    frame_share: float = 1.0  # how much of the articulation's share of the front heading the feedback ignores
    # Worked out from the parameters once, at construction:
    lookahead_max_m: float = field(init=False, repr=False, compare=False)  # never below lookahead_min_m, m
    min_speed_mps: float = field(init=False, repr=False, compare=False)  # never above the cruise speed, m/s
    pulse_settle_s: float = field(init=False, repr=False, compare=False)  # :func:`pulse_settle_s` at the cruise speed, s
    lag_tolerance_rad: float = field(init=False, repr=False, compare=False)
    pulse_max_rad: float = field(init=False, repr=False, compare=False)
    pulse_min_rad: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        p = self.params
        derived = {"lookahead_max_m": max(p.lookahead_min_m, p.lookahead_max_m),
                   "min_speed_mps": min(p.min_speed_mps, self.cruise_speed_mps),
                   "pulse_settle_s": pulse_settle_s(p.pulse_settle_s, p.pulse_spacing_m, self.cruise_speed_mps),
                   "lag_tolerance_rad": math.radians(p.lag_tolerance_deg),
                   "pulse_max_rad": math.radians(p.pulse_max_deg), "pulse_min_rad": math.radians(p.pulse_min_deg)}
        for name, value in derived.items():
            object.__setattr__(self, name, value)
        _require(p.delay_s >= 0, "preview delay must be >= 0 s")
        _require(p.valve_lead_s >= 0, "preview valve lead must be >= 0 s")
        _require(0 < p.lookahead_min_m <= self.lookahead_max_m, "preview look-ahead: need 0 < min <= max")
        _require(self.min_speed_mps > 0 and self.cruise_speed_mps >= self.min_speed_mps,
                 "preview speeds: need 0 < min <= cruise")
        _require(self.articulation_rate_radps > 0, "preview articulation rate must be > 0")
        _require(self.lag_tolerance_rad >= 0, "preview lag tolerance must be >= 0 rad")
        _require(0 < self.lag_rate_share <= 1, "preview lag rate share must be in (0, 1]")
        _require(p.lag_tolerance_speed_mps >= 0, "preview lag tolerance speed must be >= 0 m/s")
        _require(self.relay_threshold_rad >= 0, "preview relay threshold E_t must be >= 0 rad")
        _require(p.pulse_settle_s >= 0 and p.pulse_spacing_m >= 0, "preview pulse settle time and spacing must be >= 0")
        _require(p.pulse_quantum_s >= 0, "preview pulse quantum must be >= 0 s")
        _require(self.pulse_max_rad >= 0, "preview pulse limit must be >= 0 rad")
        _require(0 <= self.pulse_min_rad <= self.pulse_max_rad or self.pulse_max_rad == 0,
                 "preview pulse dead band must be >= 0 and not above the pulse limit")
        _require(0 <= p.still_rate_share <= 1, "preview still-rate share must be in [0, 1]")
        _require(0 <= p.pulse_feedback_share <= 1, "preview pulse feedback share must be in [0, 1]")
        _require(p.row_lookahead_m >= 0, "preview row look-ahead must be >= 0 m")
        _require(p.crab_distance_m >= 0, "preview crab distance must be >= 0 m")
        _require(p.entry_dead_band_share >= 1, "preview entry dead band share must be >= 1")
        _require(p.row_error_budget_m >= 0, "preview row error budget must be >= 0 m")

    def predict(self, inp: TrackInput, crab_rad: float = 0.0) -> tuple[float, float, float, float]:
        """The pose ``delay_s`` ahead: (easting, northing, heading, articulation), moving along heading + ``crab_rad``."""
        x, y, psi, g = inp.easting_m, inp.northing_m, inp.heading_rad, inp.articulation_rad
        gd = inp.articulation_rate_radps
        n = max(1, int(math.ceil(self.params.delay_s / 0.05)))
        dt = self.params.delay_s / n
        for _ in range(n):
            if abs(g) >= self.max_articulation_rad:
                gd = 0.0
            psi += yaw_rate(inp.speed_mps, g, gd, self.l1_m, self.l2_m) * dt
            x += inp.speed_mps * math.cos(psi + crab_rad) * dt
            y += inp.speed_mps * math.sin(psi + crab_rad) * dt
            g = _clamp(g + gd * dt, self.max_articulation_rad)
        return x, y, psi, g

    def _mean_curvature(self, path: TaughtPath, s0: float, s1: float) -> float:
        if s1 <= s0 + path.spacing_m:
            return float(np.interp(s0, path.s_m, path.curvature_1pm))
        ss = _linspace(s0, s1, 8)
        return float(np.interp(ss, path.s_m, path.curvature_1pm).mean())

    def _need_ahead(self, path: TaughtPath, s_m: float, turn_gain: float) -> NeedAhead:
        """The path's need over the 4 m ahead of ``s_m`` (17 points), for the row look-ahead and the speed rules."""
        ahead = _linspace(s_m, min(s_m + 4.0, path.length_m), 17)
        k = np.interp(ahead, path.s_m, path.curvature_1pm) / turn_gain
        g = articulation_for_front_curvature_rad_many(k, self.l1_m, self.l2_m)
        ahead_range = float(np.abs(g - g[0]).max())
        return NeedAhead(ahead, k, g, self._need_changes(path, s_m, g), ahead_range > self.lag_tolerance_rad)

    def speed_limit_mps(self, path: TaughtPath, s_m: float, turn_gain: float = 1.0,
                        articulation_rad: float | None = None,
                        need_ahead: NeedAhead | None = None) -> float:
        """Speed the rover can hold at ``s_m``: articulation rate and lag, lateral acceleration, the path's end.

        The lowest of :meth:`speed_limits` and the cruise speed (the same parameters).

        Returns
        -------
        float : speed target, m/s, between ``min_speed_mps`` and ``cruise_speed_mps``.
        """
        return self.limited_speed_mps(self.speed_limits(path, s_m, turn_gain, articulation_rad, need_ahead))

    def limited_speed_mps(self, limits: tuple[SpeedLimit, ...]) -> float:
        """The speed target under ``limits`` (:meth:`speed_limits`): their lowest, at most the cruise speed, m/s."""
        return min((lim.value_mps for lim in limits), default=self.cruise_speed_mps)

    def speed_limits(self, path: TaughtPath, s_m: float, turn_gain: float = 1.0,
                     articulation_rad: float | None = None,
                     need_ahead: NeedAhead | None = None) -> tuple[SpeedLimit, ...]:
        """Each speed rule's limit at ``s_m``, named (``control.speedlimits``), each at least ``min_speed_mps``.

        Parameters
        ----------
        path : the taught path.
        s_m : arc length of the reference point, m.
        turn_gain : learned share of the geometric turn the ground delivers (:meth:`learn`).
        articulation_rad : the articulation, rad (``track`` passes the one predicted ``delay_s`` ahead);
            None leaves out the lag rule (class docstring, 5).
        need_ahead : :meth:`_need_ahead` at ``s_m`` if already worked out this tick.

        Returns
        -------
        tuple of SpeedLimit : the rules that bind below the cruise speed, in the order they are
            applied: articulation rate and lateral acceleration and a turn near full lock (``turn``),
            the lag rule (``turn exit`` while the joint unwinds, ``lag`` while it has still to swing
            further), the braking into the end (``end approach``). Their lowest, or the cruise
            speed when there is none, is the speed target (:meth:`limited_speed_mps`).
        """
        ahead, k, g, changes, _ = self._need_ahead(path, s_m, turn_gain) if need_ahead is None else need_ahead
        dg_ds = np.abs(np.diff(g)) / max(ahead[1] - ahead[0], 1e-6) if len(g) > 1 else np.zeros(1)
        cruise = self.cruise_speed_mps
        floor = self.min_speed_mps
        limits: list[SpeedLimit] = []

        def limit(cause: str, value_mps: float, detail: str) -> None:
            # The floor applies to each rule as to their lowest: max(m, min(a, b)) = min(max(m, a), max(m, b)).
            if value_mps < cruise:
                limits.append(SpeedLimit(cause, max(floor, value_mps), False, detail))

        v = cruise
        worst = float(dg_ds.max()) if dg_ds.size else 0.0
        rate = self.lag_rate_share * self.articulation_rate_radps
        if worst > 1e-6:
            limit(TURN, rate / worst, "valve rate")
            v = min(v, rate / worst)
        if articulation_rad is not None and len(g) > 1 and changes:
            # Lag rule: the articulation reaches the angle the path needs at d_i ahead no
            # sooner than t_i = delay + (|gamma_i - gamma| - tolerance) / rate; the rover
            # gets there in d_i / v, so v <= d_i / t_i (d_i > 0). Holds the speed down at a
            # turn's exit while the articulation is still unwinding.
            late = np.maximum(np.abs(g[1:] - articulation_rad) - self.lag_tolerance_at_rad(v), 0.0)
            d = ahead[1:] - s_m
            busy = late > 0.0
            if np.any(busy):
                allowed = d[busy] / (self.params.delay_s + late[busy] / rate)
                i = int(np.argmin(allowed))
                # Unwinding (the need there smaller than the angle now) is a turn's exit; else the
                # joint has still to swing into what the path asks.
                unwinding = abs(float(g[1:][busy][i])) < abs(articulation_rad)
                limit(TURN_EXIT if unwinding else LAG, float(allowed[i]),
                      "joint still unwinding" if unwinding else "joint behind the path")
        kmax = float(np.abs(k).max())
        if kmax > 1e-6:
            limit(TURN, math.sqrt(self.params.max_lateral_accel_mps2 / kmax), "lateral accel")
        # Keep articulation in hand: a turn that needs nearly full lock leaves no
        # room to correct, and scrub (which grows with speed) takes more of it.
        need = float(np.abs(g).max()) / self.max_articulation_rad
        if need > 0.6:
            limit(TURN, cruise * max(0.35, 1.0 - 3.0 * (need - 0.6)), "near full lock")
        remaining = max(path.length_m - s_m, 0.0)
        # Brake into a creep at the slowest speed over the last end_creep_m (class docstring, 5).
        limit(END_APPROACH, floor + math.sqrt(2.0 * self.params.end_decel_mps2
                                              * max(remaining - self.params.end_creep_m, 0.0)), "braking")
        return tuple(limits)

    def lag_tolerance_at_rad(self, speed_mps: float) -> float:
        """The lag rule's tolerance at ``speed_mps`` (class docstring, 5): ``lag_tolerance_rad`` up to
        ``lag_tolerance_speed_mps``, shrinking as the inverse square of the speed above it, rad."""
        ref = self.params.lag_tolerance_speed_mps
        if ref > 0.0 and speed_mps > ref:
            return self.lag_tolerance_rad * (ref / speed_mps) ** 2
        return self.lag_tolerance_rad

    def _need_changes(self, path: TaughtPath, s_m: float, need_ahead: np.ndarray) -> bool:
        """Whether the path's articulation need changes by more than the lag tolerance within 4 m either side.

        The lag rule (class docstring, 5) is for turn exits and changes of curvature. On a row
        of steady curvature the articulation's own corrections, carried ``delay_s`` ahead at
        their rate (a 0.3 s pulse at 25 deg/s reads as 9 degrees), would otherwise trip it and
        hold the rover far below the speed asked (route-04 of the family: 0.61 m/s median on
        rows at 1.2 asked). 4 m behind: the unwinding at a turn's exit is still covered.

        Parameters
        ----------
        path : the taught path.
        s_m : arc length of the reference point, m.
        need_ahead : the articulation the path needs over the 4 m ahead, rad.

        Returns
        -------
        bool : True where the need's range over [s - 4 m, s + 4 m] exceeds ``lag_tolerance_rad``.
        """
        behind = _linspace(max(s_m - 4.0, 0.0), s_m, 17)
        k = np.interp(behind, path.s_m, path.curvature_1pm)
        need = np.concatenate([need_ahead, articulation_for_front_curvature_rad_many(k, self.l1_m, self.l2_m)])
        return float(need.max() - need.min()) > self.lag_tolerance_rad

    def learn(self, inp: TrackInput, memory: TrackMemory) -> TrackMemory:
        """Update the integral and the turn gain from this tick's measurements.

        Turn gain: in a steady turn (articulation still) the gyro reads
        psi_dot = g v sin(gamma) / D (D = l1 cos gamma + l2); solving for g and
        low-passing it over ~2 s gives how much of the geometric turn the ground
        actually delivers.

        Row error: the estimate's |cross-track| on rows, low-passed over
        ``ROW_ERROR_DISTANCE_M`` of row (kept through the turns), for the entry dead
        band (class docstring, 6).
        """
        integral, row_error = 0.0, memory.row_error_m
        if inp.projection.segment.startswith("row"):
            # Rows only: a turn's error is transient, a row's steady offset is side slip.
            ds = max(inp.speed_mps, 0.0) * max(inp.dt_s, 0.0)
            integral = max(-0.5, min(0.5, memory.integral_m2 + inp.projection.cross_track_m * ds))
            e = abs(inp.projection.cross_track_m)
            row_error = e if math.isnan(row_error) else row_error + min(1.0, ds / ROW_ERROR_DISTANCE_M) * (e - row_error)
        gain = memory.turn_gain
        g, v = inp.articulation_rad, inp.speed_mps
        steady = abs(inp.articulation_rate_radps) < math.radians(3.0)
        if not math.isnan(inp.yaw_rate_radps) and abs(g) > math.radians(8.0) and v > 0.3 and steady:
            d = self.l1_m * math.cos(g) + self.l2_m
            ratio = inp.yaw_rate_radps * d / (v * math.sin(g))
            alpha = min(1.0, max(inp.dt_s, 0.0) / 2.0)
            gain = min(1.1, max(0.4, gain + alpha * (ratio - gain)))
        return self.learn_crab(inp, replace(memory, integral_m2=integral, turn_gain=gain, row_error_m=row_error))

    def learn_crab(self, inp: TrackInput, memory: TrackMemory) -> TrackMemory:
        """Learn the crab: the course over ground of the estimate's track less its heading (class docstring, 8).

        Each chord of the track ``CRAB_CHORD_M`` long gives a sample, the chord's direction
        less the mean of the headings at the ticks along it, both ends included (the chord's
        direction is the heading at its middle); a sample is low-passed in with gain
        chord / ``crab_distance_m``. Below ``min_speed_mps`` (a stop, the start) the chord is
        dropped: the track's direction is noise there. A sample over ``CRAB_MAX_SAMPLE_RAD``
        is a jump of the estimate (a fix regained), not a crab, and is not learned.

        Parameters
        ----------
        inp : this tick's estimate (position, heading, speed).
        memory : the chord being measured and the crab learned so far.

        Returns
        -------
        TrackMemory : with the chord and ``crab_rad`` updated.
        """
        if self.params.crab_distance_m <= 0.0:
            return memory
        x, y, psi = inp.easting_m, inp.northing_m, inp.heading_rad
        if inp.speed_mps < self.min_speed_mps:
            return replace(memory, chord_e_m=math.nan, chord_n_m=math.nan)
        if math.isnan(memory.chord_e_m):
            return _new_chord(memory, x, y, psi)
        c, sn = memory.chord_cos + math.cos(psi), memory.chord_sin + math.sin(psi)
        d = math.hypot(x - memory.chord_e_m, y - memory.chord_n_m)
        if d < CRAB_CHORD_M:
            return replace(memory, chord_cos=c, chord_sin=sn)
        sample = wrap_pi(math.atan2(y - memory.chord_n_m, x - memory.chord_e_m) - math.atan2(sn, c))
        crab = memory.crab_rad
        if abs(sample) < CRAB_MAX_SAMPLE_RAD:
            crab += min(1.0, d / self.params.crab_distance_m) * (sample - crab)
        return _new_chord(replace(memory, crab_rad=crab), x, y, psi)

    def learn_coast_s(self, inp: TrackInput, memory: TrackMemory, released: bool) -> TrackMemory:
        """Learn the valve lead: how far the joint runs on after the valve lead releases it.

        The profile's lead assumes one valve delay; a rover's own (0.1-0.4 s on this class, and
        the flow's decay after it) differs, and a lead too short leaves every move overshooting
        by rate x (delay - lead): on a 0.39 s rover that was a +-14 degree limit cycle on rows.
        At a release at angle g0 and rate r, the joint stops at g1; the coast time is
        (g1 - g0) / r, low-passed over releases (gain 0.3) and kept within 0.05-0.8 s.

        Parameters
        ----------
        inp : this tick's input (measured articulation and its rate, the tick's length).
        memory : the release being watched, if any, and the coast learned so far.
        released : whether this tick's target releases a moving joint (the valve lead).

        Returns
        -------
        TrackMemory : with the watch and ``coast_s`` updated.
        """
        g, gd, dt = inp.articulation_rad, inp.articulation_rate_radps, max(inp.dt_s, 0.0)
        r = memory.release_rate_radps
        if r != 0.0:
            age = memory.release_age_s + dt
            stopped = gd * r <= 0.0 or abs(gd) < 0.1 * abs(r)
            if not stopped and age <= 1.5:
                return replace(memory, release_age_s=age)
            memory = replace(memory, release_rate_radps=0.0, release_age_s=0.0)
            if not stopped:
                return memory  # ran on past any valve's delay: something else moved it, learn nothing
            sample = min(max((g - memory.release_rad) / r, 0.05), 0.8)
            coast = sample if memory.coast_s is None else memory.coast_s + 0.3 * (sample - memory.coast_s)
            return replace(memory, coast_s=coast)
        if released and abs(gd) > 0.3 * self.articulation_rate_radps:
            return replace(memory, release_rad=g, release_rate_radps=gd, release_age_s=0.0)
        return memory

    def _pulse(self, inp: TrackInput, gamma: float, memory: TrackMemory,
               need: float | None = None, dead_band_rad: float | None = None) -> tuple[float, TrackMemory, float | None]:
        """Move the articulation by timed valve pulses (class docstring, 6), not by chasing the measured angle.

        Parameters
        ----------
        inp : this tick's input (measured articulation, its rate, the tick's length).
        gamma : articulation wanted by the law, rad.
        memory : the pulse in progress, if any.
        need : articulation the path needs without the law's correction (feed-forward and
            integral), rad; a pulse moves the joint to it plus ``pulse_feedback_share`` of the
            correction. None: to ``gamma``.
        dead_band_rad : gaps under this are left alone, rad; None: ``pulse_min_rad``.

        Returns
        -------
        (float, TrackMemory, float or None) : the articulation target to send, rad, the pulse state,
        and when the pulse ends if that is before the next tick, s from now (the loop sends the hold then).
        """
        g, dt = inp.articulation_rad, max(inp.dt_s, 0.0)
        tick = dt if dt > 1e-6 else 0.1
        # 1.5 degrees beyond E_t: the firmware opens the valve whatever the pot's noise.
        on = self.relay_threshold_rad + math.radians(1.5)
        if memory.pulse_s > 1e-9:
            left = memory.pulse_s - dt
            if left > 1e-9:
                return g + memory.pulse_dir * on, replace(memory, pulse_s=left), self._ends_in(left, tick)
            return g, replace(memory, pulse_s=0.0, pulse_dir=0.0, settle_s=self.pulse_settle_s), None
        gap = gamma - g
        # Large gaps are the closed loop's (valve lead), whatever is going on.
        if abs(gap) > self.pulse_max_rad:
            return gamma, replace(memory, settle_s=0.0, pulse_len_s=0.0), None
        if memory.settle_s > 1e-9:
            return g, replace(memory, settle_s=max(memory.settle_s - dt, 0.0)), None
        # Still coasting (a valve delay longer than the settle, or the end of a closed-loop
        # move): hold, relays off, rather than chase the coast and overshoot the other way.
        moving = abs(inp.articulation_rate_radps) > self.params.still_rate_share * self.articulation_rate_radps
        if self.params.still_rate_share > 0.0 and moving:
            return g, memory, None
        if self.params.still_rate_share == 0.0 and abs(inp.articulation_rate_radps) > 0.5 * self.articulation_rate_radps:
            return gamma, memory, None
        if self.params.pulse_learn_rate:
            memory = self._learn_pulse_rate(g, memory)
        rate = self.articulation_rate_radps if memory.pulse_rate_radps is None else memory.pulse_rate_radps
        q = self.params.pulse_quantum_s if 0.0 < self.params.pulse_quantum_s < tick else tick
        if abs(gap) < (self.pulse_min_rad if dead_band_rad is None else dead_band_rad):
            return g, memory, None
        # The move: to the need plus a share of the law's correction (class docstring, 6: pulse size).
        move = gap if need is None else need + self.params.pulse_feedback_share * (gamma - need) - g
        n = round(abs(move) / rate / q)
        if n < 1:
            return g, memory, None
        pulse_s = n * q
        direction = math.copysign(1.0, move)
        return (g + direction * on, replace(memory, pulse_s=pulse_s, pulse_dir=direction, pulse_from_rad=g,
                                            pulse_len_s=pulse_s * direction), self._ends_in(pulse_s, tick))

    def _dead_band_rad(self, on_row: bool, ahead: NeedAhead, memory: TrackMemory) -> float:
        """The pulses' dead band here: wider on a row before a turn while the rows have error to spare (class docstring, 6).

        Parameters
        ----------
        on_row : whether the predicted pose is on a row.
        ahead : the path's need over the 4 m ahead (:meth:`_need_ahead`).
        memory : the rows' recent error (:meth:`learn`).

        Returns
        -------
        float : ``pulse_min_rad``, or ``entry_dead_band_share`` times it where the need within 4 m
        ahead differs from the need here by more than ``lag_tolerance_rad`` and the rows' recent
        error is under ``row_error_budget_m``, rad.
        """
        if on_row and ahead.changes_ahead and memory.row_error_m < self.params.row_error_budget_m:  # NaN (no row yet) compares False
            return self.params.entry_dead_band_share * self.pulse_min_rad
        return self.pulse_min_rad

    def _learn_pulse_rate(self, g: float, memory: TrackMemory) -> TrackMemory:
        """The last pulse's move over its open time, low-passed (gain 0.3) into the rate pulses are sized by.

        Called once the joint is still after a pulse and nothing else moved it since (a
        closed-loop move clears the pulse). Rovers differ from the profile's rate (15-35 deg/s
        against 20): a 33 deg/s rover overshot every pulse by 65 %. Samples beyond 0.3-3 x
        the profile's rate (a pulse the firmware cut short, a bump) are not learned.
        """
        if memory.pulse_len_s == 0.0:
            return memory
        sample = (g - memory.pulse_from_rad) / memory.pulse_len_s
        memory = replace(memory, pulse_len_s=0.0)
        if not 0.3 * self.articulation_rate_radps <= sample <= 3.0 * self.articulation_rate_radps:
            return memory
        old = memory.pulse_rate_radps
        return replace(memory, pulse_rate_radps=sample if old is None else old + 0.3 * (sample - old))

    def _ends_in(self, left_s: float, tick_s: float) -> float | None:
        """When a pulse with ``left_s`` to run ends, if before the next tick and pulses are finer than ticks."""
        if 0.0 < self.params.pulse_quantum_s < tick_s and left_s < tick_s - 1e-9:
            return left_s
        return None

    def track(self, inp: TrackInput, path: TaughtPath, memory: TrackMemory = TrackMemory()) -> tuple[TrackOutput, TrackMemory]:
        memory = self.learn(inp, memory)
        x, y, psi, g = self.predict(inp, memory.crab_rad)
        pr = project(path, x, y, hint_index=inp.projection.index)
        v = max(abs(inp.speed_mps), self.min_speed_mps)
        kappa_ff = self._mean_curvature(path, pr.s_m, pr.s_m + v * self.params.time_s)
        L = min(self.lookahead_max_m, max(self.params.lookahead_min_m, self.params.lookahead_min_m + self.params.lookahead_time_s * v))
        ahead = self._need_ahead(path, pr.s_m, memory.turn_gain)
        on_row = pr.segment.startswith("row")
        if on_row and self.params.row_lookahead_m > 0.0 and not ahead.changes:
            # A steady row (class docstring, 4): the profile speed's look-ahead, at any speed.
            L = self.params.row_lookahead_m
        # Heading error of the articulated frame, not of the front body alone:
        # swinging the articulation turns the front body by about half the swing
        # at once (the l2 gamma_dot term), and feeding that straight back makes the
        # valves chatter. The frame's heading (front body less its share of the
        # articulation) moves only as the rover drives, so the loop sees motion,
        # not its own actuation; the curvature term steers the front body.
        frame = psi - self.frame_share * g * self.l2_m / (self.l1_m + self.l2_m)
        path_frame = pr.heading_rad - self.frame_share * articulation_for_front_curvature_rad(
            pr.curvature_1pm / memory.turn_gain, self.l1_m, self.l2_m) * self.l2_m / (self.l1_m + self.l2_m)
        # The course's error, not the heading's (class docstring, 8).
        theta_e = wrap_pi(frame + memory.crab_rad - path_frame)
        kappa = kappa_ff - 2.0 * pr.cross_track_m / (L * L) - 2.0 * math.sin(theta_e) / L
        kappa_integral = self.params.integral_gain_1pm2 * memory.integral_m2
        kappa -= kappa_integral
        # Ask for more articulation where the ground delivers less of the turn.
        gamma = articulation_for_front_curvature_rad(kappa / memory.turn_gain, self.l1_m, self.l2_m)
        if inp.feed_forward_rad:
            # The learned feed-forward (repeat --learn): part of what the path needs here, like the curvature's.
            gamma += inp.feed_forward_rad
        gamma = _clamp(gamma, self.max_articulation_rad)
        # Valve lead: the firmware's relay drops when the measured angle is within
        # E_t of the target, and the cylinders run on for the valve delay. When the
        # articulation is already moving towards the target and would coast onto it
        # within the lead, the target sent is the angle it has now: the relay
        # drops at once and the cylinders coast the rest of the way.
        gd = inp.articulation_rate_radps
        gap = gamma - inp.articulation_rad
        gamma_cmd = gamma
        lead_s = self.params.valve_lead_s if memory.coast_s is None else memory.coast_s
        released = gd * gap > 0.0 and abs(gap) < abs(gd) * lead_s
        if released:
            gamma_cmd = inp.articulation_rad
        release_in_s = None
        if (on_row or self.params.pulse_in_turns) and self.pulse_max_rad > 0.0:
            # What the path needs without the law's correction (class docstring, 6: pulse size);
            # the integral is 0 off rows.
            need = articulation_for_front_curvature_rad((kappa_ff - kappa_integral) / memory.turn_gain,
                                                        self.l1_m, self.l2_m)
            if inp.feed_forward_rad:
                need += inp.feed_forward_rad
            gamma_cmd, memory, release_in_s = self._pulse(inp, gamma, memory, need,
                                                          self._dead_band_rad(on_row, ahead, memory))
        if self.params.learn_coast:
            memory = self.learn_coast_s(inp, memory, released)
        ge, gn, _ = point_at(path, pr.s_m + L)
        limits = self.speed_limits(path, pr.s_m, memory.turn_gain, g, ahead)
        return TrackOutput(gamma_cmd, ge, gn, self.limited_speed_mps(limits), release_in_s, limits), memory



def pulse_settle_s(settle_s: float, spacing_m: float, cruise_mps: float) -> float:
    """The wait after a row pulse: the joint's settle, or the pulses' spacing at the pass's speed if longer, s.

    The cross-track answers a pulse over distance (the heading turns by the curvature times
    the distance driven), the joint over time. At 0.6 m/s a 0.35 s settle let the next pulse
    go before the last one showed in the cross-track: 2.3 relay switches per metre on the
    family's route 1 against 1.2 at 1.2 m/s; waiting 0.4 m, 1.6 (bench/results/families.md).
    """
    return max(settle_s, spacing_m / cruise_mps)


def _new_chord(memory: TrackMemory, x_m: float, y_m: float, psi_rad: float) -> TrackMemory:
    """A crab chord begun here (:meth:`PreviewPursuit.learn_crab`): its start and its first heading."""
    return replace(memory, chord_e_m=x_m, chord_n_m=y_m, chord_cos=math.cos(psi_rad), chord_sin=math.sin(psi_rad))


@dataclass(frozen=True)
class PaperParams:
    """``[control.paper]``: the paper's modified pure pursuit (Eq. 12 then Eq. 10)."""

    rate_hz: float = key(1.0, "control rate, Hz (paper's best: 1)", 0.1, 100.0)
    lookahead_m: float = key(3.0, "L: look-ahead distance, m (paper's best: 3)", 0.2, 20.0)
    k_path_error: float = key(1.5, "K: gain on the path error added to the goal's lateral offset (Eq. 12), dimensionless", 0.0, 10.0)


@dataclass(frozen=True)
class PurePursuitParams:
    """``[control.pure-pursuit]``: the paper's law with K = 0 (its preliminary test 3)."""

    rate_hz: float = key(1.0, "control rate, Hz (the paper's 1)", 0.1, 100.0)
    lookahead_m: float = key(3.0, "L: look-ahead distance, m", 0.2, 20.0)


@dataclass(frozen=True)
class StanleyParams:
    """``[control.stanley]``: Stanley's law at the front axle."""

    rate_hz: float = key(10.0, "control rate, Hz", 0.1, 100.0)
    gain_per_s: float = key(1.0, "gain k on the cross-track error, 1/s", 0.01, 20.0)
    softening_mps: float = key(0.3, "speed added in atan(k e / (v + v0)), m/s", 0.01, 5.0)


@dataclass(frozen=True)
class PreviewParams:
    """``[control.preview]``: the articulated preview pursuit (:class:`PreviewPursuit`), the default."""

    rate_hz: float = key(10.0, "control rate, Hz", 0.1, 100.0)
    delay_s: float = key(0.35, "pose predicted this far ahead (valve delay + latency), s", 0.0, 3.0)
    valve_lead_s: float = key(0.25, "release the valve this long before the articulation would reach its target, s", 0.0, 2.0)
    time_s: float = key(0.6, "curvature feed-forward averaged over this much travel time ahead, s", 0.0, 5.0)
    lookahead_min_m: float = key(1.2, "look-ahead at standstill, m (repeat --lookahead sets it)", 0.2, 20.0)
    lookahead_time_s: float = key(1.2, "look-ahead growth with speed, s (L = L0 + t v)", 0.0, 10.0)
    lookahead_max_m: float = key(4.0, "longest look-ahead, m", 0.2, 20.0)
    row_lookahead_m: float = key(2.64, "on a row with no change of curvature within 4 m, the look-ahead whatever the speed, m (the 1.2 m/s one; 0: the speed's, L = L0 + t v): there the pulses' dead band lets through an error that grows with L, slower the law only turns heading noise into valve pulses", 0.0, 20.0)
    integral_gain_1pm2: float = key(0.02, "curvature per metre-metre of integrated cross-track error on rows, 1/m^2", 0.0, 1.0)
    min_speed_mps: float = key(0.3, "slowest regulated speed, m/s", 0.05, 5.0)
    max_lateral_accel_mps2: float = key(0.25, "lateral acceleration limit in turns, m/s^2", 0.05, 5.0)
    end_decel_mps2: float = key(0.25, "braking towards the path's end, m/s^2", 0.01, 5.0)
    crab_distance_m: float = key(2.0, "the course over ground less the heading (side slip, a heading bias) is learned, low-passed over this distance, and steered out, m (0: not learned, the heading steered)", 0.0, 100.0)
    end_creep_m: float = key(1.0, "the braking reaches min_speed_mps this far before the path's end and creeps the rest, so the stop's coast is short and settled at any speed, m", 0.0, 10.0)
    lag_tolerance_deg: float = key(7.0, "articulation lag behind the path's need allowed before the speed is held down (turn exits), degrees", 0.0, 90.0)
    lag_tolerance_speed_mps: float = key(1.2, "above this speed the lag tolerance shrinks as the square of this over the speed (a lag's error grows with the square of the speed), m/s (0: never)", 0.0, 10.0)
    pulse_max_deg: float = key(12.0, "on rows (and in turns, with pulse_in_turns), articulation gaps up to this are closed by timed valve pulses (0: never), degrees", 0.0, 45.0)
    pulse_settle_s: float = key(0.35, "wait after a valve pulse before the next, s", 0.0, 5.0)
    pulse_spacing_m: float = key(0.4, "least distance between valve pulses at the pass's speed, m (the wait is the longer of this and pulse_settle_s)", 0.0, 10.0)
    pulse_min_deg: float = key(2.0, "where pulses apply, articulation gaps under this are left alone (the pulses' dead band), degrees", 0.0, 45.0)
    entry_dead_band_share: float = key(2.0, "on a row before a turn (the path's need changes by more than lag_tolerance_deg within 4 m ahead), the pulses' dead band is this multiple of pulse_min_deg while the rows' recent error is under row_error_budget_m, fraction (1: no wider)", 1.0, 5.0)
    row_error_budget_m: float = key(0.012, "the rows' recent mean cross-track error (estimated, over the last 5 m of row) under which a turn's entry may use the wider dead band, m (0: never)", 0.0, 1.0)
    pulse_feedback_share: float = key(0.75, "a valve pulse moves the joint to the path's need plus this share of the law's correction (1: all of it), fraction", 0.0, 1.0)
    pulse_in_turns: bool = key(True, "true closes small articulation gaps by timed valve pulses in turns as on rows (the closed loop limit-cycles about a turn's need); false leaves turns to the closed loop", None, None)
    pulse_quantum_s: float = key(0.02, "valve pulses are whole multiples of this, s (0: of the control tick; under a tick the loop ends them at its 50 Hz sensing rate)", 0.0, 1.0)
    pulse_learn_rate: bool = key(True, "true sizes valve pulses by the rate the last ones moved the joint (rovers differ from [control] articulation_rate_dps); false by articulation_rate_dps", None, None)
    still_rate_share: float = key(0.1, "a valve pulse waits until the articulation moves slower than this share of the valve rate (0: the closed loop takes a moving joint), fraction", 0.0, 1.0)
    learn_coast: bool = key(True, "true learns the valve lead from how far the joint runs on after each release (rovers differ from valve_lead_s); false keeps valve_lead_s", None, None)


@dataclass(frozen=True)
class Chassis:
    """What every law needs of the rover beside its own table: geometry, the valves, the firmware's dead band."""

    l1_m: float  # hinge to front axle, m
    l2_m: float  # hinge to rear axle, m
    max_articulation_rad: float
    articulation_rate_radps: float  # what the host assumes the valves achieve, rad/s
    relay_threshold_rad: float  # the firmware's E_t, rad


def chassis_of(profile) -> Chassis:
    """The :class:`Chassis` of a :class:`~teachrepeat.profile.Profile`."""
    r = profile.rover
    return Chassis(r.front_hinge_to_axle_m, r.rear_hinge_to_axle_m, math.radians(r.max_articulation_deg),
                   math.radians(profile.control.articulation_rate_dps), math.radians(profile.controller.threshold_deg))


def _paper(p: PaperParams, c: Chassis, cruise_mps: float) -> PaperPursuit:
    return PaperPursuit(p.lookahead_m, p.k_path_error, 0.5 * (c.l1_m + c.l2_m), c.max_articulation_rad)


def _pure_pursuit(p: PurePursuitParams, c: Chassis, cruise_mps: float) -> PaperPursuit:
    return PaperPursuit(p.lookahead_m, 0.0, 0.5 * (c.l1_m + c.l2_m), c.max_articulation_rad)


def _stanley(p: StanleyParams, c: Chassis, cruise_mps: float) -> Stanley:
    return Stanley(p.gain_per_s, p.softening_mps, c.l1_m, c.l2_m, c.max_articulation_rad)


def _preview(p: PreviewParams, c: Chassis, cruise_mps: float) -> PreviewPursuit:
    return PreviewPursuit(p, c.l1_m, c.l2_m, c.max_articulation_rad, cruise_mps, c.articulation_rate_radps,
                          c.relay_threshold_rad)


@dataclass(frozen=True)
class TrackerKind:
    """One row of :data:`TRACKERS`: a law's name, its parameters and how to build it.

    name : as ``repeat --tracker`` and ``[control] tracker`` spell it; its table is ``[control.<name>]``.
    params : the table's frozen dataclass (keys declared with ``teachrepeat.keys.key``); every
        parameter has a ``rate_hz``, the loop rate the law is meant for.
    build : ``(params, chassis, cruise speed m/s) -> tracker``, a frozen object with ``track``.
    takes : the pass's overrides the law takes, each to the parameter it sets (``rate`` for every law;
        ``lookahead`` and ``k`` where the law has one); any other is refused, never ignored.
    summary : one line for the help and the design doc.
    """

    name: str
    params: type
    build: Callable[[Any, Chassis, float], Any]
    takes: Mapping[str, str]
    summary: str

    def rate_hz(self, params) -> float:
        return params.rate_hz


#: The tracker table: every law ``repeat`` can drive with, the default first ([control] tracker).
TRACKERS: dict[str, TrackerKind] = {k.name: k for k in (
    TrackerKind("preview", PreviewParams, _preview, {"rate": "rate_hz", "lookahead": "lookahead_min_m"},
                "articulated preview pursuit on a predicted pose (the default)"),
    TrackerKind("paper", PaperParams, _paper, {"rate": "rate_hz", "lookahead": "lookahead_m", "k": "k_path_error"},
                "the paper's modified pure pursuit, Eq. 12 then Eq. 10"),
    TrackerKind("pure-pursuit", PurePursuitParams, _pure_pursuit, {"rate": "rate_hz", "lookahead": "lookahead_m"},
                "the paper's law with K = 0"),
    TrackerKind("stanley", StanleyParams, _stanley, {"rate": "rate_hz"},
                "Stanley's law at the front axle, mapped to articulation"),
)}


def with_overrides(name: str, params, overrides: Mapping[str, float]):
    """``params`` of tracker ``name`` with each override (``{"lookahead": 2.5}``) set on the parameter it names.

    Raises
    ------
    KeyError
        an override the law does not take (the caller, which knows the flag, words the refusal).
    """
    takes = TRACKERS[name].takes
    return replace(params, **{takes[o]: v for o, v in overrides.items()}) if overrides else params


def make_tracker(name: str, params, chassis: Chassis, cruise_mps: float):
    """The tracker ``name`` built from its parameters (its ``[control.<name>]`` table, overrides applied)."""
    return TRACKERS[name].build(params, chassis, cruise_mps)


def parameter_text(params) -> str:
    """Every parameter of a law's table as TOML writes it, ``key = value, ...`` (the run log's header)."""
    def text(v) -> str:
        return ("true" if v else "false") if isinstance(v, bool) else repr(v)

    return ", ".join(f"{f.name} = {text(getattr(params, f.name))}" for f in fields(params))
