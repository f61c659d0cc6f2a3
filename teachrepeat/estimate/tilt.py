"""Roll and pitch of the front body from an IMU's accelerometers and gyros. Pure.

The antenna sits 2.46 m up a mast on the front body: 1 degree of roll moves it
4.3 cm sideways, 5 degrees 21 cm. Each IMU gets a small EKF with state
``[roll, pitch, gyro_x_bias, gyro_y_bias]``:

* **predict** with the gyros: Euler rates of a roll-pitch-yaw body
  (roll about x forward, positive right side down; pitch positive nose up;
  body axes x forward, y left, z up)::

      roll_dot  = p - (q sin(roll) + r cos(roll)) tan(pitch)
      pitch_dot = r sin(roll) - q cos(roll)

  with ``p, q`` the bias-corrected x and y gyros and ``r`` the z gyro;
* **correct** with the accelerometers, which read specific force (at rest and
  level: ``(0, 0, +g)``). Gravity is not all they feel: the front body also
  accelerates along the row (``a_f = v_dot - psi_dot^2 d``) and, in a turn,
  towards its centre (``a_l = v psi_dot + psi_ddot d``) for an IMU ``d`` ahead
  of the front axle. Both are taken off with the state filter's speed and the
  gyro's yaw rate, and the accelerometers are trusted less while they are large
  (their compensation is only as good as the speed estimate).

With ``u = (a_f, a_l, g)`` in the heading frame and the body turned by
``R = Ry(-pitch) Rx(roll)``, the accelerometers read ``f = R^T u``::

    f_x =  cos(p) a_f                            + sin(p) g
    f_y = -sin(p) sin(r) a_f + cos(r) a_l        + cos(p) sin(r) g
    f_z = -sin(p) cos(r) a_f - sin(r) a_l        + cos(p) cos(r) g

(``r`` roll, ``p`` pitch). The two IMUs' estimates are then averaged, weighted
by their variances (:func:`fuse`); :class:`TiltTracker` keeps the filters, the
fused tilt and its recent history, for fixes that describe the past.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from teachrepeat.estimate.heading import tilt_from_accel
from teachrepeat.fastnp import dot

G_MPS2 = 9.80665
IR, IP, IBX, IBY = range(4)
_EYE4 = np.eye(4)  # copied, never written: np.eye(4) anew costs 7 times a copy, 50 times a second
_EYE4.flags.writeable = False


def euler_rates(roll: float, pitch: float, p: float, q: float, r: float) -> tuple[float, float]:
    """(roll_dot, pitch_dot) from body rates (see the module docstring for the conventions)."""
    return (p - (q * math.sin(roll) + r * math.cos(roll)) * math.tan(pitch),
            r * math.sin(roll) - q * math.cos(roll))


def tilt_predict(x: np.ndarray, gyro_radps, dt: float) -> np.ndarray:
    """Euler step of the tilt state with the gyros (biases held)."""
    p, q, r = gyro_radps
    roll, pitch, bx, by = x.tolist()
    rd, pd = euler_rates(roll, pitch, p - bx, q - by, r)
    return np.array([roll + rd * dt, pitch + pd * dt, bx, by])


def tilt_predict_jacobian(x: np.ndarray, gyro_radps, dt: float) -> np.ndarray:
    """F of :func:`tilt_predict`, with ``q' = q - b_y``, ``p' = p - b_x``:

    d roll_dot/d roll = -(q' cos r - r_z sin r) tan p;  d roll_dot/d pitch = -(q' sin r + r_z cos r)/cos^2 p;
    d roll_dot/d b_x = -1;  d roll_dot/d b_y = sin r tan p;
    d pitch_dot/d roll = r_z cos r + q' sin r;  d pitch_dot/d b_y = cos r; the rest zero.
    """
    _, q, rz = gyro_radps
    roll, pitch, _, by = x.tolist()
    qc = q - by
    sr, cr, tp = math.sin(roll), math.cos(roll), math.tan(pitch)
    F = _EYE4.copy()
    F[IR, IR] += -(qc * cr - rz * sr) * tp * dt
    F[IR, IP] += -(qc * sr + rz * cr) / math.cos(pitch) ** 2 * dt
    F[IR, IBX] += -dt
    F[IR, IBY] += sr * tp * dt
    F[IP, IR] += (rz * cr + qc * sr) * dt
    F[IP, IBY] += cr * dt
    return F


def specific_force(roll: float, pitch: float, a_fwd: float, a_left: float, g: float = G_MPS2) -> np.ndarray:
    """What the accelerometers read for a tilt and a horizontal acceleration (module docstring)."""
    sr, cr, sp, cp = math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch)
    return np.array([cp * a_fwd + sp * g,
                     -sp * sr * a_fwd + cr * a_left + cp * sr * g,
                     -sp * cr * a_fwd - sr * a_left + cp * cr * g])


def specific_force_jacobian(roll: float, pitch: float, a_fwd: float, a_left: float, g: float = G_MPS2) -> np.ndarray:
    """H (3 x 4) of :func:`specific_force` by ``[roll, pitch, b_x, b_y]``.

    df_x = (0, -sp a_f + cp g); df_y = (-sp cr a_f - sr a_l + cp cr g, -cp sr a_f - sp sr g);
    df_z = (sp sr a_f - cr a_l - cp sr g, -cp cr a_f - sp cr g); zero by the biases.
    """
    sr, cr, sp, cp = math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch)
    H = np.zeros((3, 4))
    H[0, IP] = -sp * a_fwd + cp * g
    H[1, IR] = -sp * cr * a_fwd - sr * a_left + cp * cr * g
    H[1, IP] = -cp * sr * a_fwd - sp * sr * g
    H[2, IR] = sp * sr * a_fwd - cr * a_left - cp * sr * g
    H[2, IP] = -cp * cr * a_fwd - sp * cr * g
    return H


@dataclass(frozen=True)
class TiltParams:
    """Noise of one IMU as its tilt filter believes it."""

    gyro_sd_radps: float
    """White noise of one x / y gyro sample, rad/s (``[imu] gyro_noise_sd_dps``): the prediction's process
    noise is this times the sample interval, per axis. Larger: the accelerometers pull the tilt harder."""
    gyro_bias_sd_radps: float
    """Prior 1-sigma of the x / y gyro biases, rad/s (``[imu] gyro_bias_sd_dps``)."""
    gyro_bias_walk_radps_per_sqrt_s: float
    """Random walk of those biases, rad/s per sqrt(s) (``[estimate] gyro_bias_walk_dps_per_sqrt_s``)."""
    accel_sd_mps2: float
    """White noise of one accelerometer sample, vibration included, m/s^2 (``[imu] accel_sd_mps2``)."""
    motion_distrust_frac: float = 0.25
    """The compensated acceleration (``a_f``, ``a_l``) is trusted to this fraction: it adds this times
    its magnitude to the accelerometers' 1-sigma (it is only as good as the speed estimate)."""
    initial_tilt_sd_rad: float = math.radians(3.0)
    """Prior 1-sigma of roll and pitch before the first sample levels the filter, rad."""


class TiltFilter:
    """Roll, pitch and the x / y gyro biases of one IMU."""

    def __init__(self, params: TiltParams) -> None:
        self.p = params
        self.x = np.zeros(4)
        self.P = np.diag([params.initial_tilt_sd_rad ** 2] * 2 + [params.gyro_bias_sd_radps ** 2] * 2)
        self.t_ms: int | None = None
        self.initialised = False
        self.roll_rate = 0.0
        self.pitch_rate = 0.0
        self._I = np.eye(4)
        self._Q = np.zeros((4, 4))  # the prediction's process noise, refilled each sample
        self._R = np.zeros((3, 3))  # the accelerometers' noise, refilled each sample

    def initialise(self, accel) -> None:
        self.x[IR], self.x[IP] = tilt_from_accel(accel)  # a body at rest: gravity alone
        self.initialised = True

    def step(self, t_ms: int, gyro_radps, accel, a_fwd: float, a_left: float, still: bool = False,
             a_sd: float = 0.0) -> None:
        """One IMU sample: predict with the gyros over the time since the last, correct with the accelerometers.

        ``still``: the rover stands (no wheel counts, valves shut), so the body does not
        rotate and the x and y gyros read their biases: they are measured directly, and
        no later disturbance of the accelerometers (a launch the speed estimate lags
        behind) can talk the filter into a bias it then integrates for seconds.
        ``a_sd``: how wrong the caller's ``a_fwd`` may be (it lags a changing acceleration).
        """
        if not self.initialised:
            self.initialise(accel)
        dt = 0.0 if self.t_ms is None else (t_ms - self.t_ms) / 1000.0
        self.t_ms = t_ms
        p = self.p
        # dot (np.dot undispatched, fastnp.dot), not @: the same BLAS calls and doubles
        # (tests/unit/test_fast_paths.py), for less dispatch.
        if 0.0 < dt < 1.0:
            F = tilt_predict_jacobian(self.x, gyro_radps, dt)
            self.x = tilt_predict(self.x, gyro_radps, dt)
            Q = self._Q  # diagonal: the entries set here, the rest zero
            Q[IR, IR] = Q[IP, IP] = (p.gyro_sd_radps * dt) ** 2
            Q[IBX, IBX] = Q[IBY, IBY] = p.gyro_bias_walk_radps_per_sqrt_s ** 2 * dt
            self.P = dot(dot(F, self.P), F.T) + Q
        gx, gy, gz = gyro_radps
        if still:
            Hb = np.zeros((2, 4))
            Hb[0, IBX] = Hb[1, IBY] = 1.0
            Rb = np.eye(2) * p.gyro_sd_radps ** 2
            yb = np.array([gx, gy]) - self.x[[IBX, IBY]]
            Kb = self.P @ Hb.T @ np.linalg.inv(Hb @ self.P @ Hb.T + Rb)
            self.x = self.x + Kb @ yb
            I_KH = np.eye(4) - Kb @ Hb
            self.P = I_KH @ self.P @ I_KH.T + Kb @ Rb @ Kb.T
        roll, pitch, bx, by = self.x.tolist()
        self.roll_rate, self.pitch_rate = euler_rates(roll, pitch, gx - bx, gy - by, gz)
        h = specific_force(roll, pitch, a_fwd, a_left)
        H = specific_force_jacobian(roll, pitch, a_fwd, a_left)
        extra = math.hypot(p.motion_distrust_frac * math.hypot(a_fwd, a_left), a_sd)
        R = self._R
        R[0, 0] = R[1, 1] = R[2, 2] = p.accel_sd_mps2 ** 2 + extra ** 2
        y = np.asarray(accel, dtype=float) - h
        P, HT = self.P, H.T
        S = dot(dot(H, P), HT) + R
        K = dot(dot(P, HT), np.linalg.inv(S))
        self.x = self.x + dot(K, y)
        I_KH = self._I - dot(K, H)
        self.P = dot(dot(I_KH, P), I_KH.T) + dot(dot(K, R), K.T)

    @property
    def roll(self) -> float:
        return float(self.x[IR])

    @property
    def pitch(self) -> float:
        return float(self.x[IP])


class Tilt(NamedTuple):
    """The IMUs' fused tilt of the front body (module docstring for the signs)."""

    roll_rad: float
    pitch_rad: float
    roll_var_rad2: float
    pitch_var_rad2: float
    roll_rate_radps: float
    pitch_rate_radps: float


#: Before any IMU sample: level, give or take 5 degrees, not turning.
NO_TILT = Tilt(0.0, 0.0, math.radians(5.0) ** 2, math.radians(5.0) ** 2, 0.0, 0.0)


def fuse(filters: list[TiltFilter]) -> Tilt:
    """Inverse-variance average of several IMUs' tilt (and rates, with the same weights)."""
    live = [f for f in filters if f.initialised]
    if not live:
        return NO_TILT
    out = []
    for i, rate in ((IR, "roll_rate"), (IP, "pitch_rate")):
        # Plain floats summed in order: the doubles numpy's dot and sum of one or two give.
        ws = wv = wr = 0.0
        for f in live:
            w = 1.0 / f.P.item(i, i)
            ws += w
            wv += w * f.x.item(i)
            wr += w * float(getattr(f, rate))
        out.append((wv / ws, 1.0 / ws, wr / ws))
    (roll, rv, rr), (pitch, pv, pr) = out
    return Tilt(roll, pitch, rv, pv, rr, pr)


class TiltTracker:
    """One tilt filter per IMU, their fused tilt now, and its recent history.

    A fix describes the antenna some 0.1 s before it arrives; its lever arm
    turns with the tilt of that moment, which :meth:`at` interpolates from the
    last ``history`` IMU samples.
    """

    def __init__(self, params: TiltParams, n_imu: int, history: int = 40) -> None:
        self.filters = [TiltFilter(params) for _ in range(n_imu)]
        self.now = NO_TILT
        self._hist: deque = deque(maxlen=history)  # (t, roll, pitch, roll_var, pitch_var)

    def step(self, t: float, imu: int, t_ms: int, gyro_radps, accel, a_fwd: float, a_left: float,
             still: bool, a_sd: float) -> None:
        """IMU ``imu`` (from 1) sampled at host time ``t``: :meth:`TiltFilter.step`, then fuse."""
        self.filters[imu - 1].step(t_ms, gyro_radps, accel, a_fwd, a_left, still=still, a_sd=a_sd)
        self.now = fuse(self.filters)
        self._hist.append((t,) + self.now[:4])

    def at(self, t: float) -> tuple[float, float, float, float]:
        """(roll, pitch, roll_var, pitch_var) at host time ``t``: linear between samples, the ends held;
        all zero before any sample (no tilt known, none applied)."""
        h = self._hist
        if not h:
            return 0.0, 0.0, 0.0, 0.0
        if t >= h[-1][0]:
            return h[-1][1:5]
        for i in range(len(h) - 1, 0, -1):
            t0, t1 = h[i - 1][0], h[i][0]
            if t0 <= t <= t1:
                f = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
                return tuple(h[i - 1][k] + f * (h[i][k] - h[i - 1][k]) for k in range(1, 5))
        return h[0][1:5]
