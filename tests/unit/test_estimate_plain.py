"""The estimator's plain-float paths against what they replace (issue 31): filterpy, numpy, LAPACK.

Since issue 31 filterpy is nowhere in the running code (``estimate/kalman.py``: its equations in
plain numpy, operation for operation); it is the oracle here, for every step the filters make: the
50 Hz scalar updates, the 10 Hz two-dimensional ones (a fix, speed and course), the prediction's
covariance and the parameter filter's predict and update.

The 50 Hz parts of the loop evaluate their equations on plain floats (``ekf.kalman_update_scalar``,
``models.predict_full_floats``, ``fusion.larger_eigenvalue_2x2``, ``path._foot_point``). Each is held
here to the code it stands for, on a recorded-style sequence: filterpy's ``ExtendedKalmanFilter``
driven with the array models (the oracle), ``numpy.linalg.eigvalsh``, the vectorised ``_foot``.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter

from teachrepeat.estimate import models as m
from teachrepeat.estimate.config import config_from_profile
from teachrepeat.estimate.ekf import RoverEkf
from teachrepeat.estimate.fusion import larger_eigenvalue_2x2
from teachrepeat.estimate.kalman import inv_as_scipy
from teachrepeat.estimate.params import ParamFilter, ParamPriors
from teachrepeat.geo import wrap_pi
from teachrepeat.path import _foot, _foot_point, fit_path
from teachrepeat.profile import load_profile


def _oracle_model(x: np.ndarray, p, dt: float, gnss_sd_m: float):
    """The prediction's state, Jacobian F and process noise Q with the array models (ekf.py at 011d5fe)."""
    taus = (p.gnss_error_tau_s, p.odo_dev_tau_s, p.accel_tau_s, p.yaw_rate_error_tau_s)
    F = m.predict_full_jacobian(x, dt, p.l1_m, p.l2_m, *taus)
    new = m.predict_full(x, dt, p.l1_m, p.l2_m, *taus)
    new[m.IPSI] = wrap_pi(new[m.IPSI])
    Q = np.zeros((m.N_FULL, m.N_FULL))
    psi, v, g = x[m.IPSI], x[m.IV], x[m.IG]
    lat = p.side_slip_rad_per_rad * g * v
    c, s = math.cos(psi), math.sin(psi)
    Q[:2, :2] = np.eye(2) * p.pos_psd_m2ps * dt + np.outer([-s, c], [-s, c]) * lat * lat * dt
    Q[m.IPSI, m.IPSI] = p.heading_psd_rad2ps * dt
    Q[m.IV, m.IV] = p.accel_psd_m2ps3 * dt
    a_a, a_w, a_g, a_o = F[m.IACC, m.IACC], F[m.IW, m.IW], F[m.IBE, m.IBE], F[m.IODO, m.IODO]
    Q[m.IACC, m.IACC] = (1.0 - a_a * a_a) * p.accel_sd_mps2 ** 2
    Q[m.IW, m.IW] = (1.0 - a_w * a_w) * p.yaw_rate_error_sd_radps ** 2
    Q[m.IG, m.IG] = p.articulation_psd_rad2ps * dt
    Q[m.IGD, m.IGD] = p.articulation_accel_psd_rad2ps3 * dt
    Q[m.IBE, m.IBE] = Q[m.IBN, m.IBN] = (1.0 - a_g * a_g) * ((1.0 - p.gnss_white_frac) * gnss_sd_m ** 2)
    Q[m.IODO, m.IODO] = (1.0 - a_o * a_o) * p.odo_dev_sd ** 2
    return new, F, Q


def _clamp(kf, p) -> None:
    kf.x[m.IG] = min(max(kf.x[m.IG], -p.max_articulation_rad), p.max_articulation_rad)
    kf.x[m.IGD] = min(max(kf.x[m.IGD], -p.max_articulation_rate_radps), p.max_articulation_rate_radps)


def _oracle_predict(kf: ExtendedKalmanFilter, p, dt: float, gnss_sd_m: float) -> None:
    """The prediction as the state filter made it with array models before issue 31 (ekf.py at 011d5fe)."""
    new, F, Q = _oracle_model(kf.x, p, dt, gnss_sd_m)
    kf.P = F @ kf.P @ F.T + Q
    kf.x = new
    _clamp(kf, p)


def _filter_and_oracle(dim_z: int):
    """The nominal profile's state filter started on a turning drive, and filterpy's EKF holding the same state
    and covariance (the oracle the test drives beside it)."""
    p = config_from_profile(load_profile()).ekf
    ekf = RoverEkf(p)
    ekf.initialise(0.0, 100.0, 200.0, 0.3, 0.05, math.radians(3.0), articulation_rad=0.05, gnss_sd_m=0.02, quality=4)
    oracle = ExtendedKalmanFilter(dim_x=m.N_FULL, dim_z=dim_z)
    oracle.x, oracle.P = ekf.x.copy(), ekf.P.copy()
    return p, ekf, oracle


def test_state_filter_agrees_with_filterpy_over_a_sequence_of_predicts_and_scalar_updates():
    """500 steps of a turning drive, 50 Hz: wheel speed, pot, gyro and compass updates through the plain-float
    prediction and update, and the same through filterpy's update with the array models: state and
    covariance agree to 1e-9 at every step (on this machine, to the last bit)."""
    p, ekf, oracle = _filter_and_oracle(dim_z=1)
    rng = np.random.default_rng(7)
    t = 0.0
    worst = 0.0
    for k in range(500):
        t_before, t = t, t + 0.02
        _oracle_predict(oracle, p, t - t_before, ekf.gnss_sd_m)  # the filter's own dt (t - its t)
        ekf.predict_to(t)
        truth_v, truth_g = 1.2 * min(1.0, k / 100), 0.2 * math.sin(k / 60)
        kind = k % 4
        if kind == 0:  # wheel speed through the odometry scale
            H, _ = m.wheel_speed_jacobian(oracle.x, 0.97, 0.06)
            hx, z, R, angle = float(m.wheel_speed(oracle.x, 0.97, 0.06)[0]), truth_v / 0.97 + 0.01 * rng.normal(), 1e-4, False
        elif kind == 1:  # the pot
            H = m.select_full(m.IG) * 1.02
            hx, z, R, angle = 1.02 * float(oracle.x[m.IG]) + 0.001, truth_g + 0.003 * rng.normal(), 3e-6, False
        elif kind == 2:  # a z gyro on a tilted body
            H = m.gyro_z_jacobian(oracle.x, 0.02, -0.01, p.l1_m, p.l2_m)
            hx = float(m.gyro_z(oracle.x, 0.02, -0.01, 0.001, 0.0005, p.l1_m, p.l2_m)[0])
            z, R, angle = m.yaw_rate(truth_v, truth_g, 0.0, p.l1_m, p.l2_m) + 0.002 * rng.normal(), 4e-6, False
        else:  # a compass yaw, wrapped
            H = m.select_full(m.IPSI)
            hx, z, R, angle = float(oracle.x[m.IPSI]), wrap_pi(0.3 + 0.01 * rng.normal()), 1e-3, True
        residual = (lambda a, b: np.atleast_1d(wrap_pi(float(a[0] - b[0])))) if angle else np.subtract
        oracle.update(np.array([z]), lambda _x, H=H: H, lambda _x, hx=hx: np.array([hx]), R=np.array([[R]]),
                      residual=residual)
        _oracle_finish(oracle, p)
        assert ekf.update_scalar(t, z, hx, H, R, angle=angle, gated=False)
        np.testing.assert_allclose(ekf.x, oracle.x, rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(ekf.P, oracle.P, rtol=0.0, atol=1e-9)
        worst = max(worst, float(np.max(np.abs(ekf.P - oracle.P))), float(np.max(np.abs(ekf.x - oracle.x))))
    assert ekf.x[m.IV] > 0.5  # the sequence really drove the filter (not a test of a standing state)
    assert worst <= 1e-9


def test_gated_scalar_update_rejects_as_the_mahalanobis_gate():
    """A compass 20 degrees off a filter sure of its heading to 1 degree is rejected (chi^2 1 dof 10.8), counted."""
    p = config_from_profile(load_profile()).ekf
    ekf = RoverEkf(p)
    ekf.initialise(0.0, 0.0, 0.0, 0.0, 0.05, math.radians(1.0), quality=4, gnss_sd_m=0.02)
    H = m.select_full(m.IPSI)
    assert not ekf.update_scalar(0.02, math.radians(20.0), 0.0, H, math.radians(1.0) ** 2, kind="heading", angle=True)
    assert ekf.rejected["heading"] == 1
    assert ekf.update_scalar(0.04, math.radians(1.0), float(ekf.x[m.IPSI]), H, math.radians(1.0) ** 2,
                             kind="heading", angle=True)


def test_larger_eigenvalue_is_eigvalsh_to_the_last_bit():
    """Random covariances, correlated to near-singular, with tiny and zero off-diagonals: the same double."""
    rng = np.random.default_rng(3)
    for k in range(20000):
        L = rng.normal(size=(2, 2)) * rng.lognormal(-4, 3)
        P = L @ L.T
        if k % 5 == 0:
            P[0, 1] = P[1, 0] = P[0, 1] * 10.0 ** rng.uniform(-20, -5)
        elif k % 5 == 1:
            P[0, 1] = P[1, 0] = 0.0
        elif k % 5 == 2:
            P[1, 1] = P[0, 0] * (1.0 + 1e-12 * rng.normal())
        assert larger_eigenvalue_2x2(P[0, 0], P[1, 0], P[1, 1]) == np.linalg.eigvalsh(P).max()
    # Hand-worked: diag(4, 1) has 4; [[2, 1], [1, 2]] has 3.
    assert larger_eigenvalue_2x2(4.0, 0.0, 1.0) == 4.0
    assert larger_eigenvalue_2x2(2.0, 1.0, 2.0) == 3.0


def test_one_point_projection_is_the_vectorised_one_to_the_last_bit():
    """Points scattered about an arc, its ends included (past them the end tangent is followed)."""
    th = np.linspace(0.0, 2.0, 200)
    path = fit_path(30.0 * np.cos(th), 30.0 * np.sin(th))
    rng = np.random.default_rng(11)
    for _ in range(3000):
        i = int(rng.integers(0, len(path.s_m)))
        e = float(path.easting_m[i] + rng.normal(0.0, 0.6))
        n = float(path.northing_m[i] + rng.normal(0.0, 0.6))
        ref = [float(v[0]) for v in _foot(path, np.array([i]), np.array([e]), np.array([n]))]
        assert list(_foot_point(path, i, e, n)) == ref


def _oracle_predict_filterpy(kf: ExtendedKalmanFilter, p, dt: float, gnss_sd_m: float) -> None:
    """The prediction with its covariance step made by filterpy's own ``predict`` (``F P F^T + Q``)."""
    new, kf.F, kf.Q = _oracle_model(kf.x, p, dt, gnss_sd_m)
    kf.predict_x = lambda u=0: None  # the state is the nonlinear model's, not F x
    kf.predict()
    kf.x = new
    _clamp(kf, p)


def _oracle_finish(kf, p) -> None:
    kf.x[m.IPSI] = wrap_pi(kf.x[m.IPSI])
    _clamp(kf, p)


def test_state_filter_agrees_with_filterpy_over_fixes_and_speed_and_course_at_10_hz():
    """300 steps of a turning drive at 10 Hz, a fix and a speed-and-course each step (the 2-D updates, through
    the gate): the predictions' covariance by filterpy's ``predict``, the updates by filterpy's ``update`` with
    the array models, state and covariance agree to 1e-9 at every step (on this machine, to the last bit)."""
    p, ekf, oracle = _filter_and_oracle(dim_z=2)
    rng = np.random.default_rng(5)
    t, worst, moved, accepted = 0.0, 0.0, 0.0, 0
    fwd_m, lft_m = p.antenna_ahead_m, p.antenna_left_m
    for k in range(300):
        t_before, t = t, t + 0.1
        _oracle_predict_filterpy(oracle, p, t - t_before, ekf.gnss_sd_m)
        # A fix at the antenna, 2 cm about the oracle's own prediction of it (inside the gate).
        args = (p.antenna_ahead_m, p.antenna_left_m, p.antenna_height_m, 0.01, -0.02, p.gnss_latency_s, p.l1_m, p.l2_m)
        hx = m.antenna_position_full(oracle.x, *args)
        H = m.antenna_position_full_jacobian(oracle.x, *args)
        J = m.antenna_tilt_jacobian(oracle.x, p.antenna_height_m, 0.01, -0.02, p.gnss_latency_s, p.l1_m, p.l2_m)
        R = np.eye(2) * p.gnss_white_frac * 0.02 ** 2 + J @ np.diag((1e-6, 2e-6)) @ J.T
        z = hx + 0.02 * rng.normal(size=2) + (0.01 * k / 300, 0.0)
        # The filter gates each update (its own Mahalanobis distance): the oracle takes what it takes.
        if ekf.update_gnss(t, float(z[0]), float(z[1]), 0.02, quality=4, roll_rad=0.01, pitch_rad=-0.02,
                           tilt_var=(1e-6, 2e-6)):
            x_before = oracle.x.copy()
            oracle.update(z, lambda _x, H=H: H, lambda _x, hx=hx: np.atleast_1d(hx), R=R)
            _oracle_finish(oracle, p)
            moved += float(np.hypot(*(oracle.x[:2] - x_before[:2])))
            accepted += 1
        # Speed and course of the antenna, the course wrapped (the innovation's angle).
        vargs = (fwd_m, lft_m, 0.0, 0.0, 0.05, p.l1_m, p.l2_m)
        speed = 1.2 * min(1.0, (k + 1) / 50) + 0.02 * rng.normal()
        hv = m.antenna_velocity(oracle.x, *vargs)
        Hv = m.antenna_velocity_jacobian(oracle.x, *vargs)
        Rv = np.diag([0.05 ** 2, (0.05 / max(speed, 0.3)) ** 2])
        zv = np.array([speed, wrap_pi(float(hv[1]) + 0.03 * rng.normal())])
        if ekf.update_gnss_velocity(t, speed, float(zv[1]), 0.05, 0.05, fwd_m, lft_m):
            oracle.update(zv, lambda _x, Hv=Hv: Hv, lambda _x, hv=hv: np.atleast_1d(hv), R=Rv,
                          residual=lambda a, b: np.array([a[0] - b[0], wrap_pi(a[1] - b[1])]))
            _oracle_finish(oracle, p)
            accepted += 1
        worst = max(worst, float(np.max(np.abs(ekf.P - oracle.P))), float(np.max(np.abs(ekf.x - oracle.x))))
        np.testing.assert_allclose(ekf.x, oracle.x, rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(ekf.P, oracle.P, rtol=0.0, atol=1e-9)
    # The updates really drove the filter: most taken, the speed learnt (its size: the course given is the
    # filter's own, which does not tell forward from reverse), the fixes pulled the position.
    assert accepted > 500 and abs(ekf.x[m.IV]) > 1.0 and moved > 0.05
    assert worst <= 1e-9


def test_parameter_filter_agrees_with_filterpy_kalman_filter():
    """400 updates of the parameter filter (2 IMUs) at uneven times, each on one parameter's row or the odometry
    scale's two-entry row, against filterpy's ``KalmanFilter`` predict (random walks) and update: parameters and
    covariance to 1e-9 at every step (to the last bit)."""
    pf = ParamFilter(ParamPriors(n_imu=2))
    oracle = KalmanFilter(dim_x=pf.dim, dim_z=1)
    oracle.x, oracle.P = pf.kf.x.copy(), pf.P.copy()
    q = pf._q
    rng = np.random.default_rng(9)
    t, t_last, worst = 0.0, None, 0.0
    for k in range(400):
        t += float(rng.uniform(0.005, 0.3)) if k % 7 else 0.0  # some at the same time: no prediction
        H_w = pf.odometry_scale_row(0.1 * math.sin(k / 20)) if k % 3 == 0 else pf.row(1 + k % (pf.dim - 2))
        S_x = np.array([[10.0 ** rng.uniform(-6, -2)]])
        nu = float(rng.normal(0.0, math.sqrt(S_x[0, 0])))
        if t_last is not None and t > t_last:
            oracle.Q = np.diag(q * (t - t_last))
            oracle.predict()
        t_last = t if t_last is None or t > t_last else t_last
        oracle.update(np.atleast_1d(nu) + H_w @ oracle.x, R=S_x, H=H_w)
        oracle.x[0] = min(max(oracle.x[0], 0.3), 1.2)
        oracle.x[pf.i_turn_slip()] = min(max(oracle.x[pf.i_turn_slip()], 0.0), 0.5)
        pf.update(t, nu, H_w, S_x)
        worst = max(worst, float(np.max(np.abs(pf.P - oracle.P))), float(np.max(np.abs(pf.kf.x - oracle.x))))
        np.testing.assert_allclose(pf.kf.x, oracle.x, rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(pf.P, oracle.P, rtol=0.0, atol=1e-9)
    assert pf.var(0) < 0.05 ** 2 / 4  # the scale was learnt from its updates: its variance fell by 4 at least
    assert worst <= 1e-9


def test_the_2x2_inverse_is_scipys_to_the_last_bit():
    """scipy.linalg.inv (filterpy's EKF's inverse) on 2 x 2 matrices of every kind it tells apart -- symmetric
    positive definite, not quite symmetric, diagonal, upper and lower triangular, general with and without
    a row swap, symmetric but not positive definite (handed to scipy) -- over ten orders of magnitude."""
    import scipy.linalg

    rng = np.random.default_rng(2)
    for k in range(14000):
        A = rng.normal(size=(2, 2)) * rng.lognormal(-3, 3)
        S = A @ A.T + np.eye(2) * rng.random() * 10.0 ** rng.uniform(-8, 0)
        kind = k % 7
        if kind == 1:
            S[0, 1] = np.nextafter(S[1, 0], 1.0)
        elif kind == 2:
            S[0, 1] = S[1, 0] = 0.0
        elif kind == 3:
            S[1, 0] = 0.0
        elif kind == 4:
            S[0, 1] = 0.0
        elif kind == 5:
            S = rng.normal(size=(2, 2))
        elif kind == 6:
            S[0, 1] = S[1, 0] = math.sqrt(S[0, 0] * S[1, 1]) * 1.5
        assert inv_as_scipy(S).tobytes() == scipy.linalg.inv(S).tobytes(), (kind, S.tolist())
    # Hand-worked: [[4, 2], [2, 2]] (Cholesky) has the inverse [[0.5, -0.5], [-0.5, 1]]; [[0, 1], [2, 0]] (a swap)
    # has [[0, 0.5], [1, 0]].
    assert inv_as_scipy(np.array([[4.0, 2.0], [2.0, 2.0]])).tolist() == [[0.5, -0.5], [-0.5, 1.0]]
    assert inv_as_scipy(np.array([[0.0, 1.0], [2.0, 0.0]])).tolist() == [[0.0, 0.5], [1.0, 0.0]]
