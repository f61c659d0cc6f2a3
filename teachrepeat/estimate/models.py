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

The state filter carries five more (``N_FULL``, further down: GNSS correlated
error, odometry-scale deviation, acceleration, yaw-rate error); the functions
named ``*_full`` work on that state. Measurement models: the GNSS antenna
position (lever arm through heading, roll and pitch, the fix's latency through
the model run backwards), the antenna's speed and course (RMC/VTG), an IMU's
compass heading and z gyro, the wheels' mean speed, the pot. Each Jacobian is
derived in its docstring and tested against finite differences
(``tests/unit/test_estimate_models.py``).
"""

from __future__ import annotations

import math

import numpy as np

IX, IY, IPSI, IV, IG, IGD = range(6)
N_STATE = 6


def yaw_rate(v: float, gamma: float, gamma_dot: float, l1: float, l2: float) -> float:
    """Front-body yaw rate of an articulated vehicle (Corke & Ridley 2001; docs/design.md §5.4).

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
    F = np.eye(N_STATE)
    _kinematic_jacobian_into(F, x, dt, l1, l2)
    return F


def _kinematic_jacobian_into(F: np.ndarray, x, dt: float, l1: float, l2: float) -> None:
    """The kinematic entries of :func:`predict_jacobian` written into ``F`` (identity elsewhere), shared with
    :func:`predict_full_jacobian_into`."""
    psi, v, g, gd = x[IPSI], x[IV], x[IG], x[IGD]
    F[IX, IPSI] = -v * math.sin(psi) * dt
    F[IX, IV] = math.cos(psi) * dt
    F[IY, IPSI] = v * math.cos(psi) * dt
    F[IY, IV] = math.sin(psi) * dt
    dv, dg, dgd = yaw_rate_jacobian(v, g, gd, l1, l2)
    F[IPSI, IV] = dv * dt
    F[IPSI, IG] = dg * dt
    F[IPSI, IGD] = dgd * dt
    F[IG, IGD] = dt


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


# ---------------------------------------------------------------------------
# The state filter's full state: the six kinematic states above plus the
# slowly varying errors that make a dead-reckoned covariance honest.
#
# ==== ================= ===============================================
# idx  name              meaning
# ==== ================= ===============================================
# 6    gnss_bias_e       correlated part of the GNSS error (multipath,
# 7    gnss_bias_n       atmosphere), m; first-order Gauss-Markov
# 8    odo_dev           fast deviation of the odometry scale from the
#                        parameter filter's mean (patchy slip), fraction;
#                        first-order Gauss-Markov
# 9    accel             longitudinal acceleration of the front axle, m/s^2;
#                        first-order Gauss-Markov (a hydrostatic drive's speed
#                        settles after a command with its lag, so its
#                        acceleration dies away)
# 10   yaw_rate_error    what the kinematics miss of the front body's yaw
#                        rate, rad/s (a pot a little off, slip in a turn, a
#                        lagging speed); first-order Gauss-Markov. The gyros
#                        see it, so the heading turns as they say.
# ==== ================= ===============================================
IBE, IBN, IODO, IACC, IW = 6, 7, 8, 9, 10
N_FULL = 11


def gauss_markov_factor(dt: float, tau_s: float) -> float:
    """``a = exp(-dt / tau)``: a first-order Gauss-Markov state decays by ``a`` over ``dt``;
    its driving-noise variance over the step is ``(1 - a^2) sigma^2`` for stationary ``sigma``."""
    return math.exp(-dt / tau_s)


def predict_full(x: np.ndarray, dt: float, l1: float, l2: float, tau_gnss_s: float, tau_odo_s: float,
                 tau_accel_s: float = 1.0, tau_yaw_s: float = 2.0) -> np.ndarray:
    """Articulated kinematics on the first six states; the error states decay towards zero.

    x'[0:6] = predict_state(x[0:6]), then v' += accel dt and psi' += yaw_rate_error dt;
    b' = a_g b with a_g = exp(-dt/tau_gnss); odo_dev' = a_o odo_dev with
    a_o = exp(-dt/tau_odo); accel' = a_a accel with a_a = exp(-dt/tau_accel);
    yaw_rate_error' = a_w yaw_rate_error with a_w = exp(-dt/tau_yaw).
    """
    out = x.copy()
    out[:N_STATE] = predict_state(x[:N_STATE], dt, l1, l2)
    out[IV] += x[IACC] * dt
    out[IPSI] += x[IW] * dt
    out[IACC] *= gauss_markov_factor(dt, tau_accel_s)
    out[IW] *= gauss_markov_factor(dt, tau_yaw_s)
    a_g = gauss_markov_factor(dt, tau_gnss_s)
    out[IBE] *= a_g
    out[IBN] *= a_g
    out[IODO] *= gauss_markov_factor(dt, tau_odo_s)
    return out


def predict_full_jacobian(x: np.ndarray, dt: float, l1: float, l2: float, tau_gnss_s: float,
                          tau_odo_s: float, tau_accel_s: float = 1.0, tau_yaw_s: float = 2.0) -> np.ndarray:
    """F of :func:`predict_full`: ``predict_jacobian`` on the first six, dv'/d accel = dt,
    dpsi'/d yaw_rate_error = dt, then ``a_g, a_g, a_o, a_a, a_w`` on the diagonal of the rest."""
    F = np.eye(N_FULL)
    F[:N_STATE, :N_STATE] = predict_jacobian(x[:N_STATE], dt, l1, l2)
    F[IV, IACC] = dt
    F[IPSI, IW] = dt
    F[IW, IW] = gauss_markov_factor(dt, tau_yaw_s)
    a_g = gauss_markov_factor(dt, tau_gnss_s)
    F[IBE, IBE] = F[IBN, IBN] = a_g
    F[IODO, IODO] = gauss_markov_factor(dt, tau_odo_s)
    F[IACC, IACC] = gauss_markov_factor(dt, tau_accel_s)
    return F


def predict_full_floats(x: list[float], dt: float, l1: float, l2: float, a_g: float, a_o: float, a_a: float,
                        a_w: float) -> list[float]:
    """:func:`predict_full` on a list of floats, the decay factors ``a = exp(-dt / tau)`` given
    (:func:`gauss_markov_factor`): the same operations in the same order, so the same doubles, at a
    fraction of the cost of one-element array arithmetic (the filter predicts at 50 Hz)."""
    out = list(x)
    psi, v, g, gd = x[IPSI], x[IV], x[IG], x[IGD]
    out[IX] = x[IX] + v * math.cos(psi) * dt
    out[IY] = x[IY] + v * math.sin(psi) * dt
    out[IPSI] = psi + yaw_rate(v, g, gd, l1, l2) * dt + x[IW] * dt
    out[IG] = g + gd * dt
    out[IV] = v + x[IACC] * dt
    out[IACC] = x[IACC] * a_a
    out[IW] = x[IW] * a_w
    out[IBE] = x[IBE] * a_g
    out[IBN] = x[IBN] * a_g
    out[IODO] = x[IODO] * a_o
    return out


def predict_full_jacobian_into(F: np.ndarray, x: list[float], dt: float, l1: float, l2: float, a_g: float,
                               a_o: float, a_a: float, a_w: float) -> None:
    """:func:`predict_full_jacobian` written into ``F`` (an identity, N_FULL x N_FULL), ``x`` a list of
    floats and the decay factors given: the entries :func:`predict_jacobian` and the error states set."""
    _kinematic_jacobian_into(F, x, dt, l1, l2)
    F[IV, IACC] = dt
    F[IPSI, IW] = dt
    F[IW, IW] = a_w
    F[IBE, IBE] = F[IBN, IBN] = a_g
    F[IODO, IODO] = a_o
    F[IACC, IACC] = a_a


def back_project(x: np.ndarray, tau_s: float, l1: float, l2: float) -> np.ndarray:
    """The six kinematic states ``tau_s`` ago (a fix describes the past).

    The articulated model run backwards with the mean speed over the interval,
    ``v_m = v - a tau / 2``: ``xp = predict_state([.., v_m, ..], -tau)``, then the
    speed at the time itself, ``xp_v = v - a tau``, and the heading less what the
    yaw-rate error turned it, ``xp_psi -= w_err tau``.
    """
    xm = np.array(x[:N_STATE], dtype=float)
    xm[IV] = x[IV] - 0.5 * x[IACC] * tau_s
    xp = predict_state(xm, -tau_s, l1, l2)
    xp[IV] = x[IV] - x[IACC] * tau_s
    xp[IPSI] -= x[IW] * tau_s
    return xp


def back_project_jacobian(x: np.ndarray, tau_s: float, l1: float, l2: float) -> np.ndarray:
    """d back_project / d x (6 x N_FULL): ``predict_jacobian(x_m, -tau) . M`` with
    ``M = [I_6 | 0]`` and ``M[v, accel] = -tau/2``; then the speed row is ``e_v - tau e_accel``
    and d psi/d yaw_rate_error = -tau."""
    xm = np.array(x[:N_STATE], dtype=float)
    xm[IV] = x[IV] - 0.5 * x[IACC] * tau_s
    M = np.zeros((N_STATE, N_FULL))
    M[:, :N_STATE] = np.eye(N_STATE)
    M[IV, IACC] = -0.5 * tau_s
    J = predict_jacobian(xm, -tau_s, l1, l2) @ M
    J[IV, :] = 0.0
    J[IV, IV] = 1.0
    J[IV, IACC] = -tau_s
    J[IPSI, IW] = -tau_s
    return J


def lever_on_ground(ahead_m: float, left_m: float, height_m: float, roll_rad: float,
                    pitch_rad: float) -> tuple[float, float]:
    """Where a point ``height_m`` up the front body lands on the ground plane, body axes.

    Roll (right side down positive) swings the mast top to the right, pitch (nose up
    positive) swings it back: ``fwd = a - h sin(pitch)``, ``left = b - h sin(roll)``.
    """
    return ahead_m - height_m * math.sin(pitch_rad), left_m - height_m * math.sin(roll_rad)


def antenna_position_full(x: np.ndarray, ahead_m: float, left_m: float, height_m: float, roll_rad: float,
                          pitch_rad: float, latency_s: float, l1: float, l2: float) -> np.ndarray:
    """What the receiver reports: the antenna, tilted, ``latency_s`` ago, plus its correlated error.

    With ``xp = predict_state(x, -tau)`` (the state carried back to the fix's epoch) and the
    tilted lever arm ``(fwd, lft) = lever_on_ground(a, b, h, roll, pitch)``:
    ``h = [xp_e + c fwd - s lft, xp_n + s fwd + c lft] + [b_e, b_n]``, ``c, s`` of ``xp_psi``.
    Carrying back through the model (:func:`back_project`) also turns the lever arm
    back by ``psi_dot tau``.
    """
    xp = back_project(x, latency_s, l1, l2)
    fwd, lft = lever_on_ground(ahead_m, left_m, height_m, roll_rad, pitch_rad)
    return antenna_position(xp, fwd, lft, 0.0) + x[IBE:IBN + 1]


def antenna_position_full_jacobian(x: np.ndarray, ahead_m: float, left_m: float, height_m: float, roll_rad: float,
                                   pitch_rad: float, latency_s: float, l1: float, l2: float) -> np.ndarray:
    """H of :func:`antenna_position_full` by the chain rule.

    ``dh/dx = antenna_jacobian(xp; fwd, lft, 0) . back_project_jacobian(x, tau)``
    (the second factor is d xp / d x); plus ``dh/d(b_e, b_n) = I``.
    """
    xp = back_project(x, latency_s, l1, l2)
    fwd, lft = lever_on_ground(ahead_m, left_m, height_m, roll_rad, pitch_rad)
    H = antenna_jacobian(xp, fwd, lft, 0.0) @ back_project_jacobian(x, latency_s, l1, l2)
    H[0, IBE] = H[1, IBN] = 1.0
    return H


def antenna_tilt_jacobian(x: np.ndarray, height_m: float, roll_rad: float, pitch_rad: float, latency_s: float,
                          l1: float, l2: float) -> np.ndarray:
    """d(antenna position)/d(roll, pitch), to carry the tilt estimate's uncertainty into R.

    ``d fwd/d pitch = -h cos(pitch)``, ``d lft/d roll = -h cos(roll)``; rotated into the
    world by ``xp_psi``: column roll ``= [-s, c] dlft``, column pitch ``= [c, s] dfwd``.
    """
    xp = back_project(x, latency_s, l1, l2)
    c, s = math.cos(xp[IPSI]), math.sin(xp[IPSI])
    dl = -height_m * math.cos(roll_rad)
    df = -height_m * math.cos(pitch_rad)
    return np.array([[-s * dl, c * df], [c * dl, s * df]])


def antenna_velocity(x: np.ndarray, fwd_m: float, lft_m: float, fwd_rate_mps: float, lft_rate_mps: float,
                     latency_s: float, l1: float, l2: float) -> np.ndarray:
    """Speed and course (ENU yaw) over ground of the antenna, ``latency_s`` ago (RMC / VTG).

    With ``xp`` carried back, ``w = psi_dot(xp) + yaw_rate_error``, the antenna's velocity relative to the
    front axle in body axes is ``r = (fwd_rate - w lft, lft_rate + w fwd)`` (rotation of the
    lever arm plus the mast's tilt rate); in the world ``u = v (c, s) + R(psi) r``:
    ``u_e = v c + c r_x - s r_y``, ``u_n = v s + s r_x + c r_y``;
    ``h = [|u|, atan2(u_n, u_e)]``.
    """
    xp = back_project(x, latency_s, l1, l2)
    ue, un = _antenna_velocity_world(xp, x[IW], fwd_m, lft_m, fwd_rate_mps, lft_rate_mps, l1, l2)
    return np.array([math.hypot(ue, un), math.atan2(un, ue)])


def _antenna_velocity_world(xp, w_err, fwd, lft, fwd_rate, lft_rate, l1, l2):
    psi, v = xp[IPSI], xp[IV]
    w = yaw_rate(v, xp[IG], xp[IGD], l1, l2) + w_err
    c, s = math.cos(psi), math.sin(psi)
    rx, ry = fwd_rate - w * lft, lft_rate + w * fwd
    return v * c + c * rx - s * ry, v * s + s * rx + c * ry


def antenna_velocity_jacobian(x: np.ndarray, fwd_m: float, lft_m: float, fwd_rate_mps: float, lft_rate_mps: float,
                              latency_s: float, l1: float, l2: float) -> np.ndarray:
    """H of :func:`antenna_velocity`.

    du/dpsi = (-v s - s r_x - c r_y, v c + c r_x - s r_y);
    du/dv = (c, s) + (-c lft - s fwd, -s lft + c fwd) dw/dv, and the same bracket times
    dw/dgamma, dw/dgamma_dot for the articulation columns (:func:`yaw_rate_jacobian`);
    d|u| = (u_e du_e + u_n du_n)/|u|, d course = (u_e du_n - u_n du_e)/|u|^2;
    finally times d xp/d x = ``back_project_jacobian(x, tau)``; and the yaw-rate error
    column, the same bracket as dw (dw/d w_err = 1).
    """
    xp = back_project(x, latency_s, l1, l2)
    psi, v = xp[IPSI], xp[IV]
    w = yaw_rate(v, xp[IG], xp[IGD], l1, l2) + x[IW]
    dw_dv, dw_dg, dw_dgd = yaw_rate_jacobian(v, xp[IG], xp[IGD], l1, l2)
    c, s = math.cos(psi), math.sin(psi)
    rx, ry = fwd_rate_mps - w * lft_m, lft_rate_mps + w * fwd_m
    ue, un = v * c + c * rx - s * ry, v * s + s * rx + c * ry
    du = np.zeros((2, N_STATE))
    du[0, IPSI], du[1, IPSI] = -v * s - s * rx - c * ry, v * c + c * rx - s * ry
    be, bn = -c * lft_m - s * fwd_m, -s * lft_m + c * fwd_m  # d u / d w
    du[0, IV], du[1, IV] = c + be * dw_dv, s + bn * dw_dv
    du[0, IG], du[1, IG] = be * dw_dg, bn * dw_dg
    du[0, IGD], du[1, IGD] = be * dw_dgd, bn * dw_dgd
    sp2 = max(ue * ue + un * un, 1e-12)
    sp = math.sqrt(sp2)
    dh = np.vstack([(ue * du[0] + un * du[1]) / sp, (ue * du[1] - un * du[0]) / sp2])
    H = dh @ back_project_jacobian(x, latency_s, l1, l2)
    du_w = np.array([be, bn])
    H[0, IW] += (ue * du_w[0] + un * du_w[1]) / sp
    H[1, IW] += (ue * du_w[1] - un * du_w[0]) / sp2
    return H


def select_full(index: int) -> np.ndarray:
    """H (1 x N_FULL) for a direct measurement of one state."""
    H = np.zeros((1, N_FULL))
    H[0, index] = 1.0
    return H


def wheel_speed(x: np.ndarray, scale: float, lag_s: float = 0.0) -> np.ndarray:
    """Mean tread speed of the two front wheels over a window whose middle was ``lag_s`` ago.

    ``h = (v - a lag) / (s (1 + d))`` with ``s`` the parameter filter's mean odometry
    scale (ground distance per wheel distance, ``1 - slip``), ``d = x[odo_dev]`` and
    ``a = x[accel]``: ground speed then, over the scale.
    """
    return np.array([(x[IV] - x[IACC] * lag_s) / (scale * (1.0 + x[IODO]))])


def wheel_speed_jacobian(x: np.ndarray, scale: float, lag_s: float = 0.0) -> tuple[np.ndarray, float]:
    """(H by the state, dh/d scale) of :func:`wheel_speed`, with ``u = v - a lag``:

    dh/dv = 1/(s(1+d)); dh/da = -lag/(s(1+d)); dh/dd = -u/(s (1+d)^2); dh/ds = -u/(s^2 (1+d)).
    """
    k = 1.0 + x[IODO]
    u = x[IV] - x[IACC] * lag_s
    H = np.zeros((1, N_FULL))
    H[0, IV] = 1.0 / (scale * k)
    H[0, IACC] = -lag_s / (scale * k)
    H[0, IODO] = -u / (scale * k * k)
    return H, -u / (scale * scale * k)


def gyro_z(x: np.ndarray, roll_rad: float, pitch_rad: float, pitch_rate_radps: float, bias_radps: float,
           l1: float, l2: float) -> np.ndarray:
    """What an IMU's z gyro (body axis, up) reads on the tilted front body.

    Body rates of a roll-pitch-yaw body (roll about x forward, pitch nose-up, x fwd / y left /
    z up): ``r = psi_dot cos(pitch) cos(roll) + pitch_dot sin(roll)``, the yaw rate the
    kinematics give plus the yaw-rate error state; plus the gyro's bias.
    """
    return np.array([gyro_z_value(x, roll_rad, pitch_rad, pitch_rate_radps, bias_radps, l1, l2)])


def gyro_z_value(x, roll_rad: float, pitch_rad: float, pitch_rate_radps: float, bias_radps: float, l1: float,
                 l2: float) -> float:
    """:func:`gyro_z` as a float (``x`` an array or a list of floats: the same doubles), for the 50 Hz update."""
    c = math.cos(roll_rad) * math.cos(pitch_rad)
    return c * (yaw_rate(x[IV], x[IG], x[IGD], l1, l2) + x[IW]) + pitch_rate_radps * math.sin(roll_rad) + bias_radps


def gyro_z_jacobian(x: np.ndarray, roll_rad: float, pitch_rad: float, l1: float, l2: float) -> np.ndarray:
    """H of :func:`gyro_z` by the state: ``cos(roll) cos(pitch)`` times the yaw-rate partials
    (and times 1 for the yaw-rate error); dh/d bias = 1."""
    c = math.cos(roll_rad) * math.cos(pitch_rad)
    H = np.zeros((1, N_FULL))
    dv, dg, dgd = yaw_rate_jacobian(x[IV], x[IG], x[IGD], l1, l2)
    H[0, IV], H[0, IG], H[0, IGD] = c * dv, c * dg, c * dgd
    H[0, IW] = c
    return H


def compass_yaw(x: np.ndarray, bias_rad: float) -> np.ndarray:
    """An IMU's heading as an ENU yaw: the true yaw less the compass's bias.

    The bias is in the compass's own sense (degrees clockwise, as a compass reads), so a
    compass reading ``bias`` clockwise of true gives a yaw ``bias`` smaller: ``h = psi - b``,
    dh/dpsi = 1, dh/db = -1.
    """
    return np.array([x[IPSI] - bias_rad])
