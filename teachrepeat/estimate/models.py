"""Motion and measurement models of the centre-articulated rover, with Jacobians. Pure.

State vector ``x`` (reference point = front axle centre on the ground):

==== ================= =====================================
idx  name              unit
==== ================= =====================================
0    easting           m
1    northing          m
2    heading           rad, front body yaw, CCW from east
3    speed             m/s, front axle ground speed
4    articulation      rad, positive left
5    articulation rate rad/s
==== ================= =====================================
"""

from __future__ import annotations

import math

import numpy as np

IX, IY, IPSI, IV, IG, IGD = range(6)
N_STATE = 6


def yaw_rate(v: float, gamma: float, gamma_dot: float, l1: float, l2: float) -> float:
    """Front-body yaw rate of an articulated vehicle (Corke & Ridley 2001; DESIGN §5).

    ``psi_dot = (v sin g + l2 g_dot) / (l1 cos g + l2)``
    """
    return (v * math.sin(gamma) + l2 * gamma_dot) / (l1 * math.cos(gamma) + l2)


def yaw_rate_jacobian(v: float, gamma: float, gamma_dot: float, l1: float, l2: float) -> tuple[float, float, float]:
    """Partial derivatives of :func:`yaw_rate` by (v, gamma, gamma_dot).

    With ``N = v sin g + l2 g_dot`` and ``D = l1 cos g + l2``:
    d/dv = sin g / D; d/dg = (v cos g D + N l1 sin g) / D^2; d/dg_dot = l2 / D.
    """
    n = v * math.sin(gamma) + l2 * gamma_dot
    d = l1 * math.cos(gamma) + l2
    return math.sin(gamma) / d, (v * math.cos(gamma) * d + n * l1 * math.sin(gamma)) / (d * d), l2 / d


def predict_state(x: np.ndarray, dt: float, l1: float, l2: float) -> np.ndarray:
    """Euler step of the articulated kinematics over ``dt`` (speed and articulation rate held).

    x' = x + v cos(psi) dt, y' = y + v sin(psi) dt, psi' = psi + psi_dot dt,
    gamma' = gamma + gamma_dot dt.
    """
    out = x.copy()
    psi, v, g, gd = x[IPSI], x[IV], x[IG], x[IGD]
    out[IX] += v * math.cos(psi) * dt
    out[IY] += v * math.sin(psi) * dt
    out[IPSI] += yaw_rate(v, g, gd, l1, l2) * dt
    out[IG] += gd * dt
    return out


def predict_jacobian(x: np.ndarray, dt: float, l1: float, l2: float) -> np.ndarray:
    """F = d(predict_state)/dx.

    dx'/dpsi = -v sin(psi) dt, dx'/dv = cos(psi) dt; dy'/dpsi = v cos(psi) dt,
    dy'/dv = sin(psi) dt; dpsi'/d(v, g, g_dot) = dt * yaw_rate_jacobian;
    dg'/dg_dot = dt; identity elsewhere.
    """
    psi, v, g, gd = x[IPSI], x[IV], x[IG], x[IGD]
    F = np.eye(N_STATE)
    F[IX, IPSI] = -v * math.sin(psi) * dt
    F[IX, IV] = math.cos(psi) * dt
    F[IY, IPSI] = v * math.cos(psi) * dt
    F[IY, IV] = math.sin(psi) * dt
    dv, dg, dgd = yaw_rate_jacobian(v, g, gd, l1, l2)
    F[IPSI, IV] = dv * dt
    F[IPSI, IG] = dg * dt
    F[IPSI, IGD] = dgd * dt
    F[IG, IGD] = dt
    return F


def antenna_position(x: np.ndarray, ahead_m: float, left_m: float, latency_s: float = 0.0) -> np.ndarray:
    """Where the GNSS antenna was ``latency_s`` ago, on the ground plane.

    h = [x + c a - s b - v c tau, y + s a + c b - v s tau] with c = cos psi,
    s = sin psi, a = ahead, b = left, tau = latency (a fix describes the past).
    """
    psi, v = x[IPSI], x[IV]
    c, s = math.cos(psi), math.sin(psi)
    return np.array([x[IX] + c * ahead_m - s * left_m - v * c * latency_s,
                     x[IY] + s * ahead_m + c * left_m - v * s * latency_s])


def antenna_jacobian(x: np.ndarray, ahead_m: float, left_m: float, latency_s: float = 0.0) -> np.ndarray:
    """H of :func:`antenna_position`.

    dh/dpsi = [-s a - c b + v s tau, c a - s b - v c tau]; dh/dv = [-c tau, -s tau].
    """
    psi, v = x[IPSI], x[IV]
    c, s = math.cos(psi), math.sin(psi)
    H = np.zeros((2, N_STATE))
    H[0, IX] = 1.0
    H[1, IY] = 1.0
    H[0, IPSI] = -s * ahead_m - c * left_m + v * s * latency_s
    H[1, IPSI] = c * ahead_m - s * left_m - v * c * latency_s
    H[0, IV] = -c * latency_s
    H[1, IV] = -s * latency_s
    return H


def select(index: int) -> np.ndarray:
    """H for a direct measurement of one state (heading, speed, articulation)."""
    H = np.zeros((1, N_STATE))
    H[0, index] = 1.0
    return H


def yaw_rate_measurement(x: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """What a gyro on the front body reads: the front-body yaw rate."""
    return np.array([yaw_rate(x[IV], x[IG], x[IGD], l1, l2)])


def yaw_rate_measurement_jacobian(x: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """H of :func:`yaw_rate_measurement`: the yaw-rate partials in the v, gamma, gamma_dot columns."""
    H = np.zeros((1, N_STATE))
    H[0, IV], H[0, IG], H[0, IGD] = yaw_rate_jacobian(x[IV], x[IG], x[IGD], l1, l2)
    return H
