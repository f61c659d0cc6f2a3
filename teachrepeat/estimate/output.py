"""What the estimator hands out: the named estimate, the glide through large corrections, the consider covariance. Pure.

* :class:`Estimate` is the one thing the loop reads: a frozen pose with units
  in its field names (never ``x[i]``).
* :class:`OutputGlide`: the state filter takes every correction in full; the
  estimate handed out passes a correction larger than ``max_step_m`` (a fix
  back after an outage, a fix-type change) on at ``glide_mps``, so that what
  the controller steers by never jumps.
* :class:`ConsiderCovariance`: the dual EKF's state filter treats the
  parameters as known; what their own uncertainty adds to a dead-reckoned
  position is kept here and added back ("consider" covariance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from teachrepeat.estimate.params import ParamFilter


@dataclass(frozen=True)
class Estimate:
    """The rover's pose as the controller steers by it (reference point: the front axle centre on the ground)."""

    easting_m: float  # UTM, glided (see OutputGlide)
    northing_m: float
    heading_rad: float  # front body yaw, counter-clockwise from east
    speed_mps: float  # front axle ground speed
    articulation_rad: float  # positive left
    articulation_rate_radps: float
    position_sd_m: float  # 1-sigma, larger axis, consider covariance included
    roll_rad: float  # front body, positive right side down
    pitch_rad: float  # front body, positive nose up


class OutputGlide:
    """How far the output trails the state filter after a large correction.

    ``offset_m`` (east, north) is added to the filter's position. A correction
    ``c`` larger than ``max_step_m`` leaves ``-c (1 - max_step_m / |c|)`` of
    itself in the offset (the output moves ``max_step_m`` at once); the offset
    then shrinks towards zero at ``glide_mps``.
    """

    def __init__(self, max_step_m: float, glide_mps: float) -> None:
        self.max_step_m = max_step_m
        self.glide_mps = glide_mps
        self.offset_m = np.zeros(2)
        self._t: float | None = None

    def take(self, correction_m) -> None:
        """The state filter moved its position by ``correction_m`` (east, north): pass at most ``max_step_m`` of it
        on now."""
        step = math.hypot(correction_m[0], correction_m[1])
        if step > self.max_step_m:
            self.offset_m -= np.asarray(correction_m, dtype=float) * (1.0 - self.max_step_m / step)

    def step(self, t: float) -> None:
        """Close on the filter by ``glide_mps`` times the time since the last step."""
        if self._t is not None and t > self._t:
            g = math.hypot(*self.offset_m)
            if g > 0.0:
                d = self.glide_mps * (t - self._t)
                self.offset_m *= max(0.0, g - d) / g
        self._t = t


class ConsiderCovariance:
    """What the parameters' own uncertainty has added to the position since the last fix.

    Dead-reckoning on the parameters, a constant error in each builds a
    position error along the way:

    * a turn-slip error ``dk`` gives ``dk g``, with ``g`` the displacement since
      the last fix weighted by ``|gamma|`` (the articulation);
    * a compass-bias error ``db`` (the compasses hold the heading) gives ``db``
      times ``d``, the displacement, turned a right angle (the compasses'
      errors averaged: variance ``sum var(b_i) / n^2``).

    * an odometry-scale error ``ds`` (the parameter's mean ``s``, what the wheels
      are scaled by once the fixes are gone) gives ``ds / s`` times ``h``, the
      displacement weighted by ``1 - exp(-t / tau_d)``, ``t`` the time since the
      last fix and ``tau_d`` the slip wander's correlation time
      (``[estimate] slip_wander_tau_s``). Its variance (Eq. C1) is the
      parameter's, ``var(s) / s^2``, plus how far its learning may still have
      to go, in two parts taken when the dead reckoning began (the mean's
      error is ``e_s = e_tot - s d0``: the gap to what the fixes pinned, and
      how far that lags the ground): what the deviation ``d0`` the fixes left
      (state ``IODO``) has beyond the wander's own ``sigma_d^2``
      (``[estimate] slip_wander_frac``), and ``m^2``, ``m`` how far the mean
      moved over the last ``tau_d``
      (:meth:`~teachrepeat.estimate.learning.Learning.scale_moved`):
      ``v_s = var(s) / s^2 + max(0, d0^2 - sigma_d^2) + m^2``.

    Their covariance, ``var(k) g g^T + var(b) d_perp d_perp^T + v_s h h^T``,
    is added to what the supervisor sees, and into the filter when the next fix
    comes.

    Why the scale's term: while fixes come they pin the scale the wheels are
    read with, ``s (1 + d)``, through the state filter's fast deviation ``d``
    (state ``IODO``), to a few parts in a thousand. Once they stop, ``d`` is the
    slip's wander about its mean and decays to zero over ``tau_d``: within a
    few seconds the wheels are read with the parameter filter's ``s`` alone,
    and that is known only to its own 1-sigma (about 1 % on a field after a
    minute of fixes, more early in a pass or on new ground such as mud). A
    scale error is slip the filter does not know of: a share of the distance
    travelled, the same share on every metre, so it grows with the displacement
    (a U-turn and the row back undo it, as they do the compass bias's). The
    state filter cannot carry it itself: the parameter's uncertainty reaches it
    only as wheel-speed noise (:func:`~teachrepeat.estimate.routing.dual_update`),
    white from one 0.1 s window to the next, and averages away. Without this
    term the pass's 1-sigma grew slower than the dead reckoning's true error
    (``python -m bench.estimate consistency``).

    Why ``d0``: the state filter expects the deviation to wander back to the
    mean over ``tau_d``, by ``sigma_d`` or so. One of several ``sigma_d`` when the
    fixes stop is not that wander but new ground (mud, a headland) that the
    parameter's mean, learnt once a second and slowly, has not caught up with:
    whether the wheels will keep slipping as they did or as ``s`` says, the
    filter cannot tell, and the difference beyond ordinary wander is doubt of
    the scale for the whole dead reckoning. On firm ground ``|d0|`` is within
    ``sigma_d`` and the term is zero.

    Why ``m``: ``d0`` says what the fixes demand beyond the mean at the moment they
    stop, not ``e_tot``, how far that is itself off: the state filter's deviation
    is pulled back towards the mean (it expects the wander to decay), so on new
    ground it lags the ground as the mean lags it, both on the same side of the
    truth: on a wet patch
    met 6 s before the fixes went, the mean at 0.867 had moved 12 % in its last
    5 s, ``d0`` put the wheels 4 % under it, and the ground was 6 % under it
    (``python -m bench.estimate consistency``, outage-30s-mud seed 2). Each
    update covers a share of what is left, so a mean that has just moved by ``m``
    is not known better than ``m``, whatever its variance says (its updates
    counted a lagging deviation as fresh evidence each second). A converged
    scale moves by a fraction of its own 1-sigma in ``tau_d`` (under 0.5 % on
    firm ground), and the term adds next to nothing there.
    """

    def __init__(self, scale_tau_s: float = 5.0, wander_sd: float = 0.02) -> None:
        self.scale_tau_s = scale_tau_s  # the slip wander's correlation time, s
        self.wander_sd = wander_sd  # the slip wander's 1-sigma, fraction
        self.dev0: float | None = None  # the odometry deviation when the dead reckoning began, fraction
        self.moved0 = 0.0  # how far the scale's mean moved over tau_d before it, fraction (Learning.scale_moved)
        self.d_m = np.zeros(2)  # displacement since the last fix
        self.g_m = np.zeros(2)  # the same, each step weighted by |articulation| (rad)
        self.h_m = np.zeros(2)  # the same, each step weighted by 1 - exp(-t / tau_d): the scale's share
        self._last_m: np.ndarray | None = None
        self.empty = True  # nothing added since the last fix: cov() is exactly zero

    def track(self, position_m: np.ndarray, articulation_rad: float, dead_reckoning: bool,
              since_fix_s: float = math.inf, odometry_dev: float = 0.0, scale_moved: float = 0.0) -> None:
        """Add the step since the last call, if it was dead-reckoned (no recent fix), ``since_fix_s`` after the last
        fix, the state filter's odometry deviation (``IODO``) ``odometry_dev`` now and the scale's mean's recent
        move ``scale_moved`` (:meth:`~teachrepeat.estimate.learning.Learning.scale_moved`)."""
        if dead_reckoning and self.dev0 is None:
            self.dev0 = odometry_dev
            self.moved0 = scale_moved
        if self._last_m is not None and dead_reckoning:
            dp = position_m - self._last_m
            self.d_m += dp
            self.g_m += abs(articulation_rad) * dp
            self.h_m += -math.expm1(-since_fix_s / self.scale_tau_s) * dp
            self.empty = False
        self._last_m = position_m

    def restart(self) -> None:
        """A fix has come: its share is in the filter now (see :meth:`cov`)."""
        self.d_m = np.zeros(2)
        self.g_m = np.zeros(2)
        self.h_m = np.zeros(2)
        self.dev0 = None
        self.moved0 = 0.0
        self.empty = True

    def cov(self, params: ParamFilter) -> np.ndarray:
        """The 2 x 2 east-north covariance of the class docstring, with the parameter filter's variances."""
        d, g, h = self.d_m, self.g_m, self.h_m
        perp = np.array([-d[1], d[0]])
        n_imu = params.n_imu
        n = max(n_imu, 1)
        pb = sum(params.var(params.i_heading(i)) for i in range(1, n_imu + 1)) / (n * n) if n_imu else 0.0
        d0 = self.dev0 or 0.0
        vs = (params.var(params.i_scale()) / max(params.scale, 0.1) ** 2 + max(0.0, d0 * d0 - self.wander_sd ** 2)
              + self.moved0 ** 2)
        return params.var(params.i_turn_slip()) * np.outer(g, g) + pb * np.outer(perp, perp) + vs * np.outer(h, h)
