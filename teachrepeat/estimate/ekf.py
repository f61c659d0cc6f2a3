"""The rover's EKF (filterpy) over GNSS, wheel odometry, IMU heading and yaw rate, and articulation.

Filter core only: no I/O, no clock. The loop hands it measurements with the
time they arrived; it predicts forward to that time with the articulated
kinematics (:mod:`.models`) and updates. Each update is gated by its
Mahalanobis distance, so a float fix leaping half a metre is rejected and
counted, not believed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from teachrepeat.estimate import models as m
from teachrepeat.geo import wrap_pi


@dataclass(frozen=True)
class EkfParams:
    """Noise and gating parameters, every one with its unit.

    Process noise is given as spectral densities (variance per second).
    """

    l1_m: float
    l2_m: float
    antenna_ahead_m: float
    antenna_left_m: float
    gnss_latency_s: float = 0.08
    pos_psd_m2ps: float = 2e-3  # side slip and unmodelled motion, m^2/s
    heading_psd_rad2ps: float = math.radians(0.5) ** 2  # rad^2/s
    accel_psd_m2ps3: float = 0.25  # speed changes, (m/s^2)^2 s
    articulation_psd_rad2ps: float = math.radians(0.2) ** 2
    articulation_accel_psd_rad2ps3: float = math.radians(40.0) ** 2  # valves switch on and off
    odometry_sd_mps: float = 0.03  # encoder speed noise at standstill, m/s
    odometry_slip_frac: float = 0.08  # wheels slip 3-10 % (worse in turns): speed sd grows with speed
    articulation_sd_rad: float = math.radians(0.4)
    gate_chi2_2dof: float = 13.8  # 99.9 % for position
    gate_chi2_1dof: float = 10.8  # 99.9 %
    max_consecutive_rejections: int = 5  # then the filter, not the fixes, is wrong: accept and re-widen


class RoverEkf:
    """EKF with state (easting, northing, heading, speed, articulation, articulation rate)."""

    def __init__(self, params: EkfParams) -> None:
        from filterpy.kalman import ExtendedKalmanFilter  # heavy: imported on first use

        self.p = params
        self.kf = ExtendedKalmanFilter(dim_x=m.N_STATE, dim_z=2)
        self.t: float | None = None
        self.rejected = {"gnss": 0, "heading": 0, "other": 0}
        self._consecutive = {"gnss": 0, "heading": 0, "other": 0}

    @property
    def initialised(self) -> bool:
        return self.t is not None

    @property
    def x(self) -> np.ndarray:
        return self.kf.x

    @property
    def P(self) -> np.ndarray:
        return self.kf.P

    def position_sd_m(self) -> float:
        """1-sigma of the horizontal position: square root of the larger eigenvalue."""
        return float(math.sqrt(max(np.linalg.eigvalsh(self.kf.P[:2, :2]).max(), 0.0)))

    def initialise(self, t: float, antenna_e: float, antenna_n: float, heading_rad: float, pos_sd_m: float,
                   heading_sd_rad: float, articulation_rad: float = 0.0) -> None:
        """Start from a fix and a heading, the reference point placed behind the antenna."""
        c, s = math.cos(heading_rad), math.sin(heading_rad)
        a, b = self.p.antenna_ahead_m, self.p.antenna_left_m
        self.kf.x = np.array([antenna_e - c * a + s * b, antenna_n - s * a - c * b, heading_rad, 0.0,
                              articulation_rad, 0.0])
        self.kf.P = np.diag([pos_sd_m ** 2, pos_sd_m ** 2, heading_sd_rad ** 2, 0.1 ** 2,
                             math.radians(2.0) ** 2, math.radians(5.0) ** 2])
        self.t = t

    def predict_to(self, t: float) -> None:
        """Predict forward to ``t``; a measurement older than the filter is used as if now."""
        if self.t is None or t <= self.t:
            return
        dt = t - self.t
        p = self.p
        x = self.kf.x
        F = m.predict_jacobian(x, dt, p.l1_m, p.l2_m)
        self.kf.x = m.predict_state(x, dt, p.l1_m, p.l2_m)
        self.kf.x[m.IPSI] = wrap_pi(self.kf.x[m.IPSI])
        Q = np.zeros((m.N_STATE, m.N_STATE))
        Q[m.IX, m.IX] = Q[m.IY, m.IY] = p.pos_psd_m2ps * dt
        Q[m.IPSI, m.IPSI] = p.heading_psd_rad2ps * dt
        Q[m.IV, m.IV] = p.accel_psd_m2ps3 * dt
        Q[m.IG, m.IG] = p.articulation_psd_rad2ps * dt
        Q[m.IGD, m.IGD] = p.articulation_accel_psd_rad2ps3 * dt
        self.kf.P = F @ self.kf.P @ F.T + Q
        self.t = t

    def _update(self, z, H, hx, R, gate: float, kind: str, angle_index: int | None = None) -> bool:
        """Gate by Mahalanobis distance, then let filterpy do the update."""
        y = np.atleast_1d(z - hx)
        if angle_index is not None:
            y[angle_index] = wrap_pi(y[angle_index])
        S = H @ self.kf.P @ H.T + R
        d2 = float(y @ np.linalg.solve(S, y))
        if d2 > gate:
            self._consecutive[kind] = self._consecutive.get(kind, 0) + 1
            if self._consecutive[kind] <= self.p.max_consecutive_rejections:
                self.rejected[kind] = self.rejected.get(kind, 0) + 1
                return False
            # A run of rejections means the prediction has drifted (slip, a
            # missed turn): widen the covariance along what this measures and
            # take the measurement, rather than dead-reckon away from the truth.
            K_dir = H.T @ np.linalg.solve(H @ H.T, np.eye(H.shape[0]))
            self.kf.P = self.kf.P + K_dir @ (np.diag(np.atleast_1d(y) ** 2)) @ K_dir.T
        self._consecutive[kind] = 0
        residual = (lambda a, b: np.atleast_1d(wrap_pi(a - b))) if angle_index is not None else np.subtract
        self.kf.update(np.atleast_1d(z), lambda _x: H, lambda _x: hx, R=R, residual=residual)
        self.kf.x[m.IPSI] = wrap_pi(self.kf.x[m.IPSI])
        return True

    def update_gnss(self, t: float, antenna_e: float, antenna_n: float, sd_m: float) -> bool:
        """A fix at the antenna (lever arm through heading, latency through speed)."""
        self.predict_to(t)
        p = self.p
        hx = m.antenna_position(self.kf.x, p.antenna_ahead_m, p.antenna_left_m, p.gnss_latency_s)
        H = m.antenna_jacobian(self.kf.x, p.antenna_ahead_m, p.antenna_left_m, p.gnss_latency_s)
        return self._update(np.array([antenna_e, antenna_n]), H, hx, np.eye(2) * sd_m ** 2,
                            p.gate_chi2_2dof, "gnss")

    def update_heading(self, t: float, heading_rad: float, sd_rad: float) -> bool:
        self.predict_to(t)
        return self._update(np.array([heading_rad]), m.select(m.IPSI), np.array([self.kf.x[m.IPSI]]),
                            np.eye(1) * sd_rad ** 2, self.p.gate_chi2_1dof, "heading", angle_index=0)

    def update_yaw_rate(self, t: float, yaw_rate_radps: float, sd_radps: float) -> bool:
        self.predict_to(t)
        p = self.p
        hx = m.yaw_rate_measurement(self.kf.x, p.l1_m, p.l2_m)
        H = m.yaw_rate_measurement_jacobian(self.kf.x, p.l1_m, p.l2_m)
        return self._update(np.array([yaw_rate_radps]), H, hx, np.eye(1) * sd_radps ** 2,
                            self.p.gate_chi2_1dof, "other")

    def update_speed(self, t: float, speed_mps: float, sd_mps: float | None = None) -> bool:
        self.predict_to(t)
        sd = (self.p.odometry_sd_mps + self.p.odometry_slip_frac * abs(speed_mps)) if sd_mps is None else sd_mps
        return self._update(np.array([speed_mps]), m.select(m.IV), np.array([self.kf.x[m.IV]]),
                            np.eye(1) * sd ** 2, 1e9, "other")

    def update_articulation(self, t: float, articulation_rad: float) -> bool:
        self.predict_to(t)
        return self._update(np.array([articulation_rad]), m.select(m.IG), np.array([self.kf.x[m.IG]]),
                            np.eye(1) * self.p.articulation_sd_rad ** 2, 1e9, "other")
