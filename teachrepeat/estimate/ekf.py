"""The state filter of the dual EKF: pose, speed and articulation of the rover.

Filter core only: no I/O, no clock. State (:mod:`.models`, ``N_FULL``):
easting, northing, heading, speed, articulation, articulation rate; the
correlated part of the GNSS error (east, north); the fast part of the
odometry-scale error; the longitudinal acceleration; what the kinematics miss
of the yaw rate. The error states are what keep the covariance honest:

* an RTK solution's error is not white: multipath and atmosphere give it a
  correlation time of seconds. Treated as white, ten fixes would look ten
  times better than one. As a Gauss-Markov state it is averaged no further
  than it really can be, and when the fix type changes (the receiver lost or
  regained its ambiguities) the state is redrawn, which is what a fix jump is;
* slip wanders with the ground. Treated as white odometry noise, a
  dead-reckoned position would look far better than it is; as a Gauss-Markov
  state its uncertainty integrates into the position the way slip does;
* the kinematics' yaw rate is only as good as the pot and the speed; the
  yaw-rate error state lets the gyros, which see the turn directly, carry the
  heading.

Every update is gated by its Mahalanobis distance (rejections counted by
kind); a run of rejected fixes means the filter, not the receiver, is wrong,
and re-widens the position. The filter itself takes every correction in
full; :class:`~teachrepeat.estimate.output.OutputGlide` glides the output
to it, so the estimate the controller steers by never jumps.

The filter's equations are filterpy's ``ExtendedKalmanFilter`` in plain numpy
(:mod:`.kalman`: the same operations in the same order; the 50 Hz scalar update
:func:`kalman_update_scalar` on single multiplications), not filterpy itself: its
import is 0.43 s of the 0.8 s start-up budget (:mod:`.kalman`'s docstring).
filterpy is the tests' oracle (``tests/unit/test_estimate_plain.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from teachrepeat.estimate import models as m
from teachrepeat.estimate.kalman import KalmanState, ekf_update
from teachrepeat.fastnp import dot
from teachrepeat.geo import PI, TWO_PI, wrap_pi


@dataclass(frozen=True)
class EkfParams:
    """Geometry, process noise and gating of the state filter, every one with its unit.

    Process noise is given as spectral densities (variance per second): over a
    prediction of ``dt`` a random walk's variance grows by ``psd dt``; a
    first-order Gauss-Markov state of 1-sigma ``sigma`` and correlation time
    ``tau`` decays by ``a = exp(-dt / tau)`` and gains ``(1 - a^2) sigma^2``.
    The profile key each comes from is in brackets
    (:func:`~teachrepeat.estimate.config.config_from_profile`).
    """

    l1_m: float
    """Hinge to front axle, m (``[rover] front_hinge_to_axle_m``): the articulated kinematics
    ``psi_dot = (v sin(gamma) + l2 gamma_dot) / (l1 cos(gamma) + l2)``."""
    l2_m: float
    """Hinge to rear axle, m (``[rover] rear_hinge_to_axle_m``)."""
    antenna_ahead_m: float
    """Antenna ahead of the front axle centre, m (``[antenna] ahead_of_front_axle_m``): the lever arm."""
    antenna_left_m: float
    """Antenna left of the centre line, m (``[antenna] left_of_centre_m``)."""
    antenna_height_m: float = 2.46
    """Antenna above the ground, m (``[antenna] height_m``): roll and pitch move the antenna by this
    times their sine (1 degree: 4.3 cm)."""
    gnss_latency_s: float = 0.08
    """A fix's age when no better one is given, s (``[gnss] latency_s``)."""
    pos_psd_m2ps: float = 1e-4
    """Position random walk for bumps and unmodelled motion, m^2/s (``[estimate] position_psd_m2ps``).
    Larger: fixes pull harder, the dead reckoning is trusted less."""
    side_slip_rad_per_rad: float = math.radians(3.0)
    """Lateral slip angle per radian of articulation, rad/rad (``[estimate] side_slip_deg_per_rad``): adds
    ``(k gamma v)^2 dt`` of position variance across the body in turns."""
    heading_psd_rad2ps: float = math.radians(0.2) ** 2
    """Heading random walk beyond the kinematics, rad^2/s (``[estimate] heading_psd_deg2ps``)."""
    accel_psd_m2ps3: float = 0.02
    """Speed random walk beyond the acceleration state, (m/s^2)^2 s (``[estimate] accel_psd_m2ps3``)."""
    accel_sd_mps2: float = 0.5
    """1-sigma of the longitudinal acceleration state (Gauss-Markov), m/s^2 (``[estimate] accel_sd_mps2``)."""
    accel_tau_s: float = 0.8
    """Its correlation time, s (``[estimate] accel_tau_s``): the hydrostatic drive's speed lag."""
    yaw_rate_error_sd_radps: float = math.radians(0.3)
    """1-sigma of what the kinematics miss of the yaw rate (Gauss-Markov), rad/s
    (``[estimate] yaw_rate_error_sd_dps``). Larger: the gyros, not the pot and speed, carry the heading."""
    yaw_rate_error_tau_s: float = 10.0
    """Its correlation time, s (``[estimate] yaw_rate_error_tau_s``)."""
    articulation_psd_rad2ps: float = math.radians(0.2) ** 2
    """Articulation random walk beyond its rate, rad^2/s (``[estimate] articulation_psd_deg2ps``)."""
    articulation_accel_psd_rad2ps3: float = math.radians(60.0) ** 2
    """Articulation-rate random walk, (rad/s^2)^2 s (``[estimate] articulation_accel_psd_deg2ps3``): the
    valves switch on and off, so the rate jumps."""
    gnss_error_tau_s: float = 8.0
    """Correlation time of the receiver's position error (Gauss-Markov states IBE, IBN), s
    (``[gnss] error_tau_s``). Longer: successive fixes are averaged less."""
    gnss_white_frac: float = 0.4
    """Share of a fix's error variance that is white, fraction (``[gnss] white_frac``); the rest,
    ``(1 - f) sd^2``, is the correlated state's 1-sigma squared."""
    odo_dev_sd: float = 0.02
    """1-sigma of the slip's wander about its mean (Gauss-Markov state IODO), fraction of the speed
    (``[estimate] slip_wander_frac``): what makes a dead-reckoned position's covariance grow."""
    odo_dev_tau_s: float = 5.0
    """Its correlation time, s (``[estimate] slip_wander_tau_s``)."""
    gate_chi2_2dof: float = 13.8
    """Mahalanobis gate of a 2-D measurement (a fix, speed and course): chi-square, 2 degrees of freedom,
    13.8 = 99.9 % (``[estimate] gate_chi2_2dof``). Smaller: more fixes rejected."""
    gate_chi2_1dof: float = 10.8
    """The same for 1-D measurements (gyro, compass), 10.8 = 99.9 % (``[estimate] gate_chi2_1dof``)."""
    max_consecutive_rejections: int = 5
    """After this many rejections of one kind in a row the filter, not the sensor, is taken to be wrong:
    it re-widens what that sensor measures and accepts (``[estimate] max_consecutive_rejections``)."""
    max_articulation_rad: float = math.radians(45.0)
    """The hinge's stops, rad (``[rover] max_articulation_deg``): the articulation is clamped to them."""
    max_articulation_rate_radps: float = math.radians(40.0)
    """Clamp of the articulation rate, rad/s: twice what the valves achieve
    (``[control] articulation_rate_dps``)."""


class RoverEkf:
    """The state filter: filterpy's extended Kalman filter equations (:mod:`.kalman`) with the articulated model."""

    def __init__(self, params: EkfParams) -> None:
        self.p = params
        self.kf = KalmanState(m.N_FULL)
        self.t: float | None = None
        self.rejected = {"gnss": 0, "heading": 0, "other": 0}
        self._consecutive: dict[str, int] = {}
        self.gnss_sd_m = 0.02  # current fix type's total 1-sigma
        self.gnss_quality: int | None = None
        # Position corrections (east, north, m) since the owner last took them: plain floats, summed in
        # the order the updates made them (what a 2-element array's += would give, for less).
        self._corr_e = self._corr_n = 0.0
        self._I = np.eye(m.N_FULL)
        self._Q = np.zeros((m.N_FULL, m.N_FULL))

    # -- views -------------------------------------------------------------------
    @property
    def initialised(self) -> bool:
        return self.t is not None

    @property
    def x(self) -> np.ndarray:
        return self.kf.x

    @property
    def P(self) -> np.ndarray:
        return self.kf.P

    # -- set-up --------------------------------------------------------------------
    def initialise(self, t: float, e: float, n: float, heading_rad: float, pos_sd_m: float, heading_sd_rad: float,
                   articulation_rad: float = 0.0, gnss_sd_m: float | None = None, quality: int | None = None) -> None:
        """Start at a reference-point position and a heading (the caller takes the lever arm off)."""
        self.kf.x = np.array([e, n, heading_rad, 0.0, articulation_rad, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        self.kf.P = np.diag([pos_sd_m ** 2, pos_sd_m ** 2, heading_sd_rad ** 2, 0.1 ** 2, math.radians(2.0) ** 2,
                             math.radians(5.0) ** 2, 0.0, 0.0, self.p.odo_dev_sd ** 2, 0.2 ** 2,
                             self.p.yaw_rate_error_sd_radps ** 2])
        self.t = t
        self.gnss_quality = -1  # forces the reset of the GNSS error state
        self.set_gnss_quality(quality, gnss_sd_m if gnss_sd_m is not None else pos_sd_m)

    def _corr_var(self, sd_m: float) -> float:
        return (1.0 - self.p.gnss_white_frac) * sd_m ** 2

    def set_gnss_quality(self, quality: int | None, sd_m: float) -> None:
        """A new fix type redraws the receiver's correlated error: reset that state, keep the rest."""
        if quality != self.gnss_quality:
            P = self.kf.P
            for i in (m.IBE, m.IBN):
                P[i, :] = 0.0
                P[:, i] = 0.0
                P[i, i] = self._corr_var(sd_m)
                self.kf.x[i] = 0.0
            self.gnss_quality = quality
        self.gnss_sd_m = sd_m

    # -- prediction ------------------------------------------------------------------
    def predict_to(self, t: float) -> None:
        """Predict forward to ``t``; a measurement older than the filter is used as if now.

        The model is :func:`~.models.predict_full` and its Jacobian, evaluated on plain floats
        (:func:`~.models.predict_full_floats`, :func:`~.models.predict_full_jacobian_into`: the same
        operations in the same order, so the same doubles); the covariance ``F P F^T + Q`` stays numpy.
        """
        if self.t is None or t <= self.t:
            return
        dt = t - self.t
        p = self.p
        x = self.kf.x.tolist()
        a_g = m.gauss_markov_factor(dt, p.gnss_error_tau_s)
        a_o = m.gauss_markov_factor(dt, p.odo_dev_tau_s)
        a_a = m.gauss_markov_factor(dt, p.accel_tau_s)
        a_w = m.gauss_markov_factor(dt, p.yaw_rate_error_tau_s)
        F = self._I.copy()
        m.predict_full_jacobian_into(F, x, dt, p.l1_m, p.l2_m, a_g, a_o, a_a, a_w)
        new = m.predict_full_floats(x, dt, p.l1_m, p.l2_m, a_g, a_o, a_a, a_w)
        new[m.IPSI] = wrap_pi(new[m.IPSI])
        Q = self._Q  # zero but for the entries set here, every time
        # Position: a floor for bumps, plus side slip across the body in turns.
        psi, v, g = x[m.IPSI], x[m.IV], x[m.IG]
        lat = p.side_slip_rad_per_rad * g * v
        c, s = math.cos(psi), math.sin(psi)
        floor = p.pos_psd_m2ps * dt
        Q[0, 0] = floor + (-s) * (-s) * lat * lat * dt
        Q[0, 1] = Q[1, 0] = 0.0 + (-s) * c * lat * lat * dt
        Q[1, 1] = floor + c * c * lat * lat * dt
        Q[m.IPSI, m.IPSI] = p.heading_psd_rad2ps * dt
        Q[m.IV, m.IV] = p.accel_psd_m2ps3 * dt
        Q[m.IACC, m.IACC] = (1.0 - a_a * a_a) * p.accel_sd_mps2 ** 2
        Q[m.IW, m.IW] = (1.0 - a_w * a_w) * p.yaw_rate_error_sd_radps ** 2
        Q[m.IG, m.IG] = p.articulation_psd_rad2ps * dt
        Q[m.IGD, m.IGD] = p.articulation_accel_psd_rad2ps3 * dt
        Q[m.IBE, m.IBE] = Q[m.IBN, m.IBN] = (1.0 - a_g * a_g) * self._corr_var(self.gnss_sd_m)
        Q[m.IODO, m.IODO] = (1.0 - a_o * a_o) * p.odo_dev_sd ** 2
        self.kf.P = dot(dot(F, self.kf.P), F.T) + Q  # np.dot (fastnp.dot): ``@``'s BLAS calls and doubles, for less
        self.kf.x = np.array(new)
        self._clamp()
        self.t = t

    def pop_correction(self) -> tuple[float, float]:
        """The position corrections (east, north, m) the updates made since the last call; starts again."""
        c = (self._corr_e, self._corr_n)
        self._corr_e = self._corr_n = 0.0
        return c

    def _clamp(self) -> None:
        """The hinge has stops and the valves a top rate: an estimate beyond them is not the rover."""
        x, p = self.kf.x, self.p
        g, gd = x.item(m.IG), x.item(m.IGD)
        if not -p.max_articulation_rad <= g <= p.max_articulation_rad:
            x[m.IG] = min(max(g, -p.max_articulation_rad), p.max_articulation_rad)
        if not -p.max_articulation_rate_radps <= gd <= p.max_articulation_rate_radps:
            x[m.IGD] = min(max(gd, -p.max_articulation_rate_radps), p.max_articulation_rate_radps)

    # -- updates -----------------------------------------------------------------------
    def innovation(self, z, hx, angle_index: int | None = None) -> np.ndarray:
        """``y = z - h(x)``, the angle at ``angle_index`` (if any) wrapped to (-pi, pi]."""
        y = np.atleast_1d(np.asarray(z, dtype=float) - hx)
        if angle_index is not None:
            y[angle_index] = wrap_pi(y[angle_index])
        return y

    def mahalanobis2(self, y: np.ndarray, H: np.ndarray, R: np.ndarray) -> float:
        S = H @ self.kf.P @ H.T + R
        return float(y @ np.linalg.solve(S, y))

    def gate(self, y: np.ndarray, H: np.ndarray, R: np.ndarray, kind: str) -> bool:
        """True to use the measurement. Counts rejections; after a run of them, re-widens and accepts."""
        gate = self.p.gate_chi2_2dof if y.size == 2 else self.p.gate_chi2_1dof
        if self.mahalanobis2(y, H, R) <= gate:
            self._consecutive[kind] = 0
            return True
        self._consecutive[kind] = self._consecutive.get(kind, 0) + 1
        if self._consecutive[kind] <= self.p.max_consecutive_rejections:
            self.rejected[kind] = self.rejected.get(kind, 0) + 1
            return False
        # A run of rejections: the prediction has drifted (slip, a missed turn),
        # not the measurements. Widen what this measures and take it.
        self._consecutive[kind] = 0
        if kind == "gnss":
            self.kf.P[0, 0] += y[0] ** 2
            self.kf.P[1, 1] += y[1] ** 2
        elif kind == "heading":
            self.kf.P[m.IPSI, m.IPSI] += y[0] ** 2
        return True

    def apply(self, z, H: np.ndarray, hx, R: np.ndarray, angle_index: int | None = None) -> None:
        """filterpy's EKF update (:func:`.kalman.ekf_update`); the position correction it made is kept for
        :meth:`pop_correction`."""
        x0 = self.kf.x.copy()
        residual = np.subtract if angle_index is None else (lambda a, b: self.innovation(a, b, angle_index))
        self.kf.x, self.kf.P = ekf_update(self.kf.x, self.kf.P, np.atleast_1d(np.asarray(z, dtype=float)), H,
                                          np.atleast_1d(hx), R, residual, self._I)
        self._add_correction(x0)
        self.kf.x[m.IPSI] = wrap_pi(self.kf.x[m.IPSI])
        self._clamp()

    def update_gnss(self, t: float, antenna_e: float, antenna_n: float, sd_m: float, quality: int | None = None,
                    latency_s: float | None = None, roll_rad: float = 0.0, pitch_rad: float = 0.0,
                    tilt_var=(0.0, 0.0)) -> bool:
        """A fix at the antenna: lever arm through heading, roll and pitch; latency through the model."""
        self.predict_to(t)
        self.set_gnss_quality(quality, sd_m)
        p = self.p
        tau = p.gnss_latency_s if latency_s is None else latency_s
        args = (p.antenna_ahead_m, p.antenna_left_m, p.antenna_height_m, roll_rad, pitch_rad, tau, p.l1_m, p.l2_m)
        hx = m.antenna_position_full(self.kf.x, *args)
        H = m.antenna_position_full_jacobian(self.kf.x, *args)
        J = m.antenna_tilt_jacobian(self.kf.x, p.antenna_height_m, roll_rad, pitch_rad, tau, p.l1_m, p.l2_m)
        R = np.eye(2) * p.gnss_white_frac * sd_m ** 2 + J @ np.diag(tilt_var) @ J.T
        z = np.array([antenna_e, antenna_n])
        y = self.innovation(z, hx)
        if not self.gate(y, H, R, "gnss"):
            return False
        self.apply(z, H, hx, R)
        return True

    def update_gnss_velocity(self, t: float, speed_mps: float, course_rad: float, sd_mps: float, latency_s: float,
                             fwd_m: float, lft_m: float, fwd_rate_mps: float = 0.0, lft_rate_mps: float = 0.0) -> bool:
        """RMC / VTG speed and course of the antenna; course noise is the velocity noise over the speed."""
        self.predict_to(t)
        p = self.p
        args = (fwd_m, lft_m, fwd_rate_mps, lft_rate_mps, latency_s, p.l1_m, p.l2_m)
        hx = m.antenna_velocity(self.kf.x, *args)
        H = m.antenna_velocity_jacobian(self.kf.x, *args)
        R = np.diag([sd_mps ** 2, (sd_mps / max(speed_mps, 0.3)) ** 2])
        z = np.array([speed_mps, course_rad])
        y = self.innovation(z, hx, angle_index=1)
        if not self.gate(y, H, R, "other"):
            return False
        self.apply(z, H, hx, R, angle_index=1)
        return True

    def update_scalar(self, t: float, z: float, hx: float, H: np.ndarray, R: float, kind: str = "other",
                      angle: bool = False, gated: bool = True, hph: float | None = None) -> bool:
        """A one-dimensional measurement whose model the caller evaluated (the dual EKF's measurements).

        The 50 Hz updates: filterpy's update equations for one scalar (:func:`kalman_update_scalar`)
        on this filter's state, with the gate's ``H P H^T`` (``hph``, when the caller has it) computed once.
        ``tests/unit/test_estimate_filter.py`` holds them to filterpy's own update.
        """
        self.predict_to(t)
        y = float(z) - float(hx)
        if angle:
            y = wrap_pi(y)
        if gated:
            if hph is None:
                hph = dot(dot(H, self.kf.P), H.T).item()
            if not self._gate_scalar(y, hph + R, kind):
                return False
        kf = self.kf
        x0 = kf.x
        kf.x, kf.P = kalman_update_scalar(x0, kf.P, y, H, R, self._I)  # a new x: x0 is the prior
        self._add_correction(x0)
        # wrap_pi on the float (its float branch written out): the same remainder as on the numpy scalar.
        kf.x[m.IPSI] = (kf.x.item(m.IPSI) + PI) % TWO_PI - PI
        self._clamp()
        return True

    def _add_correction(self, x0: np.ndarray) -> None:
        """Add what an update moved the position by (from the prior ``x0``) to the corrections not yet taken."""
        e0, n0 = x0.item(0), x0.item(1)
        x = self.kf.x
        self._corr_e += x.item(0) - e0
        self._corr_n += x.item(1) - n0

    def _gate_scalar(self, y: float, s: float, kind: str) -> bool:
        """:meth:`gate` for one dimension, ``s = H P H^T + R`` given: ``y^2 / s`` (as ``y (y / s)``) against the gate."""
        if y * (y / s) <= self.p.gate_chi2_1dof:
            self._consecutive[kind] = 0
            return True
        self._consecutive[kind] = self._consecutive.get(kind, 0) + 1
        if self._consecutive[kind] <= self.p.max_consecutive_rejections:
            self.rejected[kind] = self.rejected.get(kind, 0) + 1
            return False
        self._consecutive[kind] = 0
        if kind == "heading":
            self.kf.P[m.IPSI, m.IPSI] += np.float64(y) ** 2  # the operation gate() makes on y[0]
        return True


def kalman_update_scalar(x: np.ndarray, P: np.ndarray, y: float, H: np.ndarray, R: float,
                         eye: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """filterpy's ``ExtendedKalmanFilter.update`` for one scalar measurement, operation for operation.

    ``K = P H^T (H P H^T + R)^-1``, ``x' = x + K y``,
    ``P' = (I - K H) P (I - K H)^T + K R K^T`` (the Joseph form filterpy uses), with the
    innovation ``y = z - h(x)`` given. The products filterpy makes on 1 x 1 and 11 x 1 arrays
    are single multiplications, written so; the 11 x 11 ones stay numpy's, so the doubles
    are filterpy's (``tests/unit/test_estimate_filter.py`` compares them bit for bit).
    Returns the new ``(x, P)``.
    """
    PHT = dot(P, H.T)
    si = 1.0 / (dot(H, PHT).item() + R)  # scipy's inverse of a 1 x 1 matrix is this division
    K = PHT * si
    x = x + K[:, 0] * y
    I_KH = eye - K * H
    KR = K * R
    return x, dot(dot(I_KH, P), I_KH.T) + KR * K.T
