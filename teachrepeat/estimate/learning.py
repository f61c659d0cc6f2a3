"""The dual EKF's learning rules: when, and from what, the parameter filter learns. Pure.

The parameter filter (:mod:`.params`) must learn a parameter only where
something independent pins it, or it learns that a sensor agrees with itself.
Four rules, one method each:

==================== ============================================== =============================
parameter            learnt from                                    only while
==================== ============================================== =============================
odometry scale       the state filter's scale ``s (1 + d)``;        moving (> 0.3 m/s) on fixes
                     widened when the ground changes
compass bias, IMU i  the compass-versus-state heading innovation    moving (> 0.5 m/s) on fixes,
                     (through :func:`~.routing.dual_update`)        the heading known well
gyro bias, IMU i     the z gyro itself                              standing, valves shut
pot offset and gains the articulation the gyros imply               moving steadily on RTK fixed,
                                                                    articulation still
==================== ============================================== =============================

``counts`` says how often each rule fired (the benchmark reports it).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from teachrepeat.estimate import models as m
from teachrepeat.estimate.config import FusionConfig
from teachrepeat.estimate.ekf import RoverEkf
from teachrepeat.estimate.params import ParamFilter
from teachrepeat.estimate.tilt import Tilt

RTK_FIXED = 4  # GGA fix quality of an RTK fixed solution


class Learning:
    """The four rules of the module docstring, on the state and parameter filters they are given."""

    def __init__(self, cfg: FusionConfig, state: RoverEkf, params: ParamFilter) -> None:
        self.cfg = cfg
        self.state = state
        self.params = params
        self.counts = {"scale": 0, "ground_change": 0, "heading": 0, "gyro": 0, "pot": 0}
        self._scale_t: float | None = None
        self._pot_t: float | None = None
        self._pot_hist: deque = deque(maxlen=25)  # (t, pot reading rad), the last ~0.5 s
        self._scale_hist: deque = deque()  # (t, the parameter's scale after each update), the last tau_d and one

    def _speed_mps(self) -> float:
        return float(self.state.x[m.IV])

    # -- odometry scale ------------------------------------------------------------------
    def odometry_scale(self, t: float, fix_recent: bool) -> None:
        """After a wheel-speed update: the parameter filter takes the slow part of the odometry scale.

        The state filter knows the scale as ``s (1 + d)``: the parameter's mean ``s`` times
        its fast deviation ``d`` (state ``IODO``), which fixes pin down through the speed.
        Once a second the parameter filter observes that product, ``z = s (1 + d) - s``
        against ``H_s = 1 - k |gamma|``; its noise is the deviation's wander over the
        samples independent within a correlation time, ``sigma_d^2 2 tau_d / 1 s``, plus
        the state filter's own ``s^2 P_dd``. The deviation is then re-expressed about the
        new mean so that the product, and the state filter's speed, do not move.

        New ground (a wet patch, a headland): the state filter's deviation ``d`` is the
        slip's wander about the mean, ``N(0, sigma_d^2)`` give or take its own ``P_dd`` and,
        articulated by ``gamma``, the unlearnt turn slip's ``var(k) gamma^2``: ``v_d``.
        When the fixes hold it beyond that, ``d^2 > chi2 v_d`` (``chi2``:
        ``[estimate] ground_change_chi2``), the wheels are turning more (or less) than the
        ground moves by more than a wander explains: the mean itself has moved, by about
        ``s d``. The random walk allows 0.2 % in a second, and learnt at its pace the
        scale takes half a minute to follow a 15 % step while the state filter pulls
        ``d`` back to the old mean: what the fixes pinned lags, and a dead reckoning
        starting then reads the wheels with a scale several 1-sigmas off. So, covariance
        matching (Mehra 1972): the excess of the seen over the expected,
        ``q = d^2 - v_d``, is taken as process noise the model did not
        foresee, ``s^2 q`` added to the scale's variance and ``q`` to the deviation's
        (the present scale is as unsure as the step). The update then learns most of the
        step, and the variance left says how far it may still be off, which the consider
        covariance (:class:`~teachrepeat.estimate.output.ConsiderCovariance`) carries into
        a dead reckoning. On firm ground ``|d|`` stays within about 2 ``sigma_d`` and
        nothing is added. Each update's mean is kept for :meth:`scale_moved`.
        """
        if not (fix_recent and self._speed_mps() > 0.3):
            return
        if self._scale_t is not None and t - self._scale_t < 1.0:
            return
        self._scale_t = t
        pf, st = self.params, self.state
        e = self.cfg.ekf
        gamma = float(st.x[m.IG])
        s0 = pf.odometry_scale(gamma)
        total = s0 * (1.0 + st.x[m.IODO])
        dev = float(st.x[m.IODO])
        # What the model allows the deviation: the wander, the state filter's own doubt, and in a turn the turn
        # slip's (not learnt, k = 0 +- its prior: a turn's extra slip is no new ground).
        var_w = e.odo_dev_sd ** 2 + float(st.P[m.IODO, m.IODO]) + pf.var(pf.i_turn_slip()) * gamma * gamma
        if dev * dev > self.cfg.ground_change_chi2 * var_w:
            pf.widen(pf.i_scale(), s0 * s0 * (dev * dev - var_w))
            st.P[m.IODO, m.IODO] += dev * dev - var_w
            self.counts["ground_change"] += 1
        R = (e.odo_dev_sd ** 2) * 2.0 * e.odo_dev_tau_s / 1.0 + s0 * s0 * st.P[m.IODO, m.IODO]
        H_s = pf.row(pf.i_scale(), 1.0 - pf.turn_slip * abs(gamma))
        pf.update(t, total - s0, H_s, np.array([[R]]))
        s1 = pf.odometry_scale(gamma)
        st.x[m.IODO] = total / s1 - 1.0
        self.counts["scale"] += 1
        self._scale_hist.append((t, pf.scale))
        while len(self._scale_hist) > 1 and self._scale_hist[1][0] <= t - e.odo_dev_tau_s:
            self._scale_hist.popleft()

    def scale_moved(self, t: float) -> float:
        """How far the odometry scale's mean moved over the last slip-wander correlation time, a fraction of it.

        ``m = |s(t) - s(t - tau_d)| / s(t)`` (Eq. S1), ``tau_d`` = ``[estimate] slip_wander_tau_s``, ``s(t - tau_d)``
        the mean then (the prior's before the first update). The mean moves only at the updates above, by the gain
        times what the fixes demand; a filter that has converged moves it by a fraction of its own 1-sigma, and
        one still catching up with new ground by a share of the distance left. Learning a step from evidence
        that lags it (the state filter's deviation is pulled back towards the old mean while the scale follows),
        each update covers a share of the remainder, so the remainder after a window in which the mean moved by
        ``m`` is of the order of ``m`` itself, whatever the filter's variance says: the consider covariance
        (:class:`~teachrepeat.estimate.output.ConsiderCovariance`) takes ``m^2`` as a variance of the scale that
        the dead reckoning must carry. Zero before the scale is first learnt.
        """
        h = self._scale_hist
        if not h:
            return 0.0
        start = t - self.cfg.ekf.odo_dev_tau_s
        then = self.cfg.priors.scale  # the mean stands between updates: s(t - tau_d) is the last one's before it
        for tu, su in h:
            if tu > start:
                break
            then = su
        return abs(h[-1][1] - then) / max(h[-1][1], 0.1)

    # -- compass bias --------------------------------------------------------------------
    def compass_bias(self, t: float, fix_recent: bool) -> bool:
        """Whether this compass mean may teach its IMU's bias (and count it if so).

        Only while something else carries the heading: moving on fixes (whose
        positions turn into a heading at speed), the state's heading 1-sigma under
        half a compass's. Standing, the state's heading is the compasses' own, and
        the bias would be learnt from itself.
        """
        st = self.state
        learn = (fix_recent and self._speed_mps() > 0.5
                 and math.sqrt(st.P[m.IPSI, m.IPSI]) < 0.5 * self.cfg.heading_sd_rad)
        if learn:
            self.counts["heading"] += 1
        return learn

    # -- gyro bias -----------------------------------------------------------------------
    def gyro_bias(self, t: float, imu: int, gyro_z_radps: float, tilt: Tilt) -> None:
        """Standing still, valves shut: the body does not turn, so IMU ``imu``'s z gyro reads its bias.

        ``z = r_z - pitch_rate sin(roll)`` (the part of a pitching motion a rolled z
        axis sees) against ``H_w = 1`` in the bias's column. While moving, the state
        filter explains the gyro through the articulation rate and speed as readily
        as through a bias: learning it there learns the model's errors, and a biased
        yaw rate drags the heading.
        """
        pf = self.params
        pf.update(t, gyro_z_radps - tilt.pitch_rate_radps * math.sin(tilt.roll_rad) - pf.gyro_bias(imu),
                  pf.row(pf.i_gyro(imu)), np.array([[self.cfg.yaw_rate_sd_radps ** 2]]))
        self.counts["gyro"] += 1

    # -- pot offset and gains ------------------------------------------------------------
    def pot(self, t: float, pot_rad: float, fix_recent: bool, gyro_rates_radps: list[float], gyro_hist,
            tilt: Tilt) -> None:
        """After a pot reading: learn the pot's offset and gains from the articulation the gyros imply.

        Moving steadily, the kinematics turned round give the articulation that makes
        the front body turn as fast as the (bias-corrected) gyros say it does:
        ``sin(gamma) v = psi_dot (l1 cos(gamma) + l2) - l2 gamma_dot``, with
        ``psi_dot`` the gyros' mean over ``cos(roll) cos(pitch)``. Against that, the
        pot's reading is a straight line, ``z = g_side gamma + o``: a regression the
        parameter filter solves as it goes. The articulation rate comes from the pot's
        own readings over the last half second (an offset does not change a rate), not
        from the state filter, which would have bent its rate to fit the very offset
        being looked for.

        ``gyro_rates_radps``: each IMU's latest bias-corrected z rate; ``gyro_hist``:
        the last ~0.25 s of them (steadiness check).
        """
        self._pot_hist.append((t, pot_rad))
        if not gyro_rates_radps or self._speed_mps() < 0.3 or len(self._pot_hist) < 10:
            return
        # The inferred articulation divides by the speed, and the speed is only as good as
        # the fixes that scale the odometry: learn on RTK fixed only.
        if not fix_recent or self.state.gnss_quality != RTK_FIXED:
            return
        if self._pot_t is not None and t - self._pot_t < 0.1:
            return
        # The checks that need no regression first (each only returns, so their order is free): a
        # reading beyond 35 degrees or gyros that are not steady end 70 % of the calls that get this
        # far (the seed-1 demo pass: 1330 of 1890) before the arrays below are made.
        if abs(pot_rad) > math.radians(35.0):
            return
        if len(gyro_hist) < 5 or np.ptp(gyro_hist) > math.radians(1.0):
            return
        pf, e = self.params, self.cfg.ekf
        ts = np.array([p[0] for p in self._pot_hist])
        zs = np.array([p[1] for p in self._pot_hist])
        if ts[-1] - ts[0] < 0.3:
            return
        tc = ts - ts.mean()
        gd = float(tc @ (zs - zs.mean()) / (tc @ tc)) / pf.pot_gain(1.0 if pot_rad >= pf.pot_offset() else -1.0)
        # Only a still articulation: the valves move it at 25 deg/s, and a move hidden at
        # the end of the window would be a 20 degree error in the articulation inferred.
        if abs(gd) > math.radians(1.5) or np.max(np.abs(zs - zs.mean() - gd * tc)) > math.radians(0.3):
            return
        self._pot_t = t
        rates = gyro_rates_radps
        psi_dot = float(np.mean(rates)) / (math.cos(tilt.roll_rad) * math.cos(tilt.pitch_rad))
        v = self._speed_mps()
        g0 = pot_rad - pf.pot_offset()
        s = (psi_dot * (e.l1_m * math.cos(g0) + e.l2_m) - e.l2_m * gd) / v
        if abs(s) >= 0.7:
            return
        gamma = math.asin(s)
        side = 1.0 if gamma >= 0.0 else -1.0
        H_w = np.zeros((1, pf.dim))
        H_w[0, pf.i_pot_offset()] = 1.0
        H_w[0, pf.i_pot_gain(side)] = gamma
        # Noise of that articulation: the gyros' (two averaged), the articulation rate's, over the speed.
        d = e.l1_m * math.cos(gamma) + e.l2_m
        sd_gyro = self.cfg.yaw_rate_sd_radps / math.sqrt(max(len(rates), 1))
        var_gd = 12.0 * self.cfg.articulation_sd_rad ** 2 / (len(ts) * (ts[-1] - ts[0]) ** 2)
        var = ((d * sd_gyro) ** 2 + (e.l2_m ** 2) * var_gd) / (v * v) + self.cfg.articulation_sd_rad ** 2
        hx = pf.pot_reading_rad(gamma)
        S = (H_w @ pf.P @ H_w.T).item() + var
        if (pot_rad - hx) ** 2 > 9.0 * S:  # a 3-sigma gate: a turn the checks above missed
            return
        pf.update(t, pot_rad - hx, H_w, np.array([[var]]))
        self.counts["pot"] += 1
