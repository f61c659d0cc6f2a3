"""Measurement routing: which update each sensor reading makes, gated how, with which age. Pure.

==================== ================================================ ==================================
reading              update                                           notes
==================== ================================================ ==================================
GNSS fix (GGA)       state filter, antenna position (2-D, gated)      age from the UTC tag
                                                                      (:class:`EpochClock`); the consider
                                                                      covariance goes in first
speed, course (RMC)  state filter, antenna velocity (2-D, gated)      above ``course_min_speed_mps`` only
wheel distances      dual, wheel speed over a window (not gated)      one window at a time, none
                                                                      overlapping; odometry-scale rule
pot                  dual, ``z = g_side gamma + o`` (not gated)       pot rule
IMU sample           tilt filter; dual, z gyro (gated); dual,         gyro-bias rule standing; compass
                     compass mean over ``heading_interval_s`` (gated) bias rule moving on fixes
==================== ================================================ ==================================

"Dual" is :func:`dual_update`: the paper's dual EKF (§2.4, Fig. 8), one
measurement through both filters. The learning rules are in :mod:`.learning`,
what the output does with a correction in :mod:`.output`.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from teachrepeat.estimate import models as m
from teachrepeat.estimate.config import FusionConfig
from teachrepeat.estimate.ekf import RoverEkf
from teachrepeat.fastnp import dot
from teachrepeat.estimate.learning import Learning
from teachrepeat.estimate.output import ConsiderCovariance, OutputGlide
from teachrepeat.estimate.params import ParamFilter
from teachrepeat.estimate.tilt import TiltTracker
from teachrepeat.geo import wrap_pi

FIX_RECENT_S = 0.5  # a fix this recent still pins the position (and speed, heading) for the learning rules


class EpochClock:
    """How old a fix is when it arrives, from its UTC tag.

    ``arrival - tag`` is the (unknown) host-to-GNSS clock offset plus the
    receiver's latency plus the host's own reading delay, which is never
    negative. The smallest value over a window is therefore offset plus latency;
    a fix's age is ``latency + (its offset - that minimum)``.
    """

    def __init__(self, latency_s: float, window: int = 25) -> None:
        self.latency_s = latency_s
        self.offsets: deque[float] = deque(maxlen=window)

    def age(self, t: float, epoch_sod: float | None, record: bool = True) -> float:
        """Age in seconds of a fix that arrived at host time ``t`` with UTC tag ``epoch_sod`` (seconds of day).

        ``None`` (no tag) is taken to be ``latency_s`` old. ``record=False`` measures
        without adding to the window (a second sentence of the same epoch).
        """
        if epoch_sod is None:
            return self.latency_s
        off = t - epoch_sod
        if self.offsets:
            ref = self.offsets[-1]
            while off - ref > 43200.0:  # the UTC tag went past midnight
                off -= 86400.0
            while off - ref < -43200.0:
                off += 86400.0
        if record or not self.offsets:
            self.offsets.append(off)
        return self.latency_s + max(0.0, off - min(self.offsets))


def dual_update(state: RoverEkf, params: ParamFilter, t: float, z: float, model, R: float, learn: bool,
                kind: str = "other", angle: bool = False, gated: bool = True) -> bool:
    """One scalar measurement through both filters; returns whether the state filter's gate let it in.

    ``model(x) -> (hx, H_x, H_w)``: the prediction and its Jacobians by the state
    and by the parameters, ``x`` the state as a list of floats (the same doubles as the
    array's, for a fraction of the cost of one-element arithmetic). The state filter takes
    it with ``R + H_w P_w H_w^T`` (the parameters' uncertainty as measurement noise); with
    ``learn`` the parameter filter takes the innovation ``y = z - hx`` with
    ``S_x = H_x P_x H_x^T + R`` (:meth:`~teachrepeat.estimate.params.ParamFilter.update`).
    ``H_w`` given as an int is the unit row of that parameter (:meth:`.ParamFilter.row`):
    ``H_w P_w H_w^T`` is then its variance, to the bit (every other term of both products
    is an exact zero, and adding zeros to a sum that is not zero leaves it as it is).
    """
    state.predict_to(t)
    params.predict_to(t)
    hx, H_x, H_w = model(state.kf.x.tolist())
    # dot: np.dot undispatched (fastnp.dot), ``@``'s BLAS calls and doubles (tests/unit/test_fast_paths.py)
    if isinstance(H_w, int):
        R_w = params.var(H_w)
        H_w = params.row(H_w) if learn else None
    else:
        R_w = dot(dot(H_w, params.P), H_w.T).item()
    y = z - hx
    if angle:
        y = wrap_pi(y)
    hph = dot(dot(H_x, state.kf.P), H_x.T).item()
    S_x = hph + R
    ok = state.update_scalar(t, z, hx, H_x, R + R_w, kind=kind, angle=angle, gated=gated, hph=hph)
    if ok and learn:
        params.update(t, y, H_w, np.array([[S_x]]))
    return ok


class WheelWindows:
    """The wheels' distance cut into windows, and what the windows tell: standing, and the acceleration."""

    def __init__(self, window_s: float) -> None:
        self.window_s = window_s
        self._last: tuple[int, float] | None = None  # (firmware ms, distance m) at the window's start
        self._still_since: float | None = None
        self._hist: deque = deque(maxlen=3)  # (firmware s at the window's middle, wheel speed m/s)
        self._acc_last: tuple[int, float] | None = None
        self._jerk_mps3 = 0.0

    def window(self, t: float, ms: int, distance_m: float) -> tuple[float, float] | None:
        """(mean wheel speed m/s, window length s) once a window is full, else None.

        A window longer than 1 s (telemetry lost) is dropped, not averaged over.
        """
        if self._last is None:
            self._last = (ms, distance_m)
            return None
        ms0, d0 = self._last
        dt = (ms - ms0) / 1000.0
        if dt < self.window_s - 1e-6:
            return None
        self._last = (ms, distance_m)
        if dt > 1.0:
            return None
        z = (distance_m - d0) / dt
        # Not a count in the window: standing (a count is 1.87 mm, 0.019 m/s over 0.1 s).
        self._still_since = (self._still_since if self._still_since is not None else t) if abs(z) < 0.005 else None
        self._hist.append((0.5 * (ms + ms0) / 1000.0, z))
        return z, dt

    def standing(self, t: float) -> bool:
        """No wheel count for 0.3 s."""
        return self._still_since is not None and t - self._still_since >= 0.3

    def acceleration(self, ms: int, scale: float) -> tuple[float, float]:
        """Longitudinal acceleration of the front axle and how wrong it may be, m/s^2, at an IMU sample.

        The slope of the last three windows' speeds, times the odometry ``scale``: the
        wheels see a speed change before anything else does, and their counts are far
        quieter over half a second than a speed the GNSS updates keep nudging. That
        slope is 0.15 s late: while it changes (a launch, a braking) its 1-sigma is
        ``0.15 s`` times the (smoothed) rate of change.
        """
        h = self._hist
        a_now = 0.0
        if len(h) >= 3:
            # The least-squares slope on plain floats, in numpy's order (its mean and dot of three).
            (t0, v0), (t1, v1), (t2, v2) = h
            tm, vm = (t0 + t1 + t2) / 3, (v0 + v1 + v2) / 3
            t0, t1, t2 = t0 - tm, t1 - tm, t2 - tm
            den = t0 * t0 + t1 * t1 + t2 * t2
            a_now = (t0 * (v0 - vm) + t1 * (v1 - vm) + t2 * (v2 - vm)) / den * scale if den > 1e-9 else 0.0
        if self._acc_last is not None and ms > self._acc_last[0]:
            jerk = (a_now - self._acc_last[1]) / ((ms - self._acc_last[0]) / 1000.0)
            self._jerk_mps3 = 0.7 * self._jerk_mps3 + 0.3 * jerk
        self._acc_last = (ms, a_now)
        return a_now, abs(self._jerk_mps3) * 0.15


class CompassMeans:
    """Each compass's offset from the state's heading, averaged over an interval; and its yaws before the start."""

    def __init__(self, interval_s: float) -> None:
        self.interval_s = interval_s
        self._acc: dict[int, list] = {}  # imu -> [t start, sum of offsets rad, count]
        self._before_start: dict[int, deque] = {}

    def remember(self, imu: int, yaw_rad: float) -> None:
        """A yaw read before the filter has started (for :meth:`initial_heading`)."""
        self._before_start.setdefault(imu, deque(maxlen=25)).append(yaw_rad)

    def initial_heading(self, params: ParamFilter) -> tuple[float, int] | None:
        """Circular mean of the compasses' recent yaws (their prior biases taken off), and how many went in."""
        vals = [y + params.heading_bias(i) for i, d in self._before_start.items() for y in d]
        if not vals:
            return None
        return math.atan2(sum(math.sin(v) for v in vals), sum(math.cos(v) for v in vals)), len(vals)

    def add(self, t: float, imu: int, offset_rad: float) -> float | None:
        """Add one offset; the interval's mean offset when it is complete (and start a new one), else None.

        Averaging the offset (not the heading) keeps a turn during the interval out of it.
        """
        acc = self._acc.get(imu)
        if acc is None:
            self._acc[imu] = acc = [t, 0.0, 0]
        acc[1] += offset_rad
        acc[2] += 1
        if t - acc[0] < self.interval_s - 1e-9:
            return None
        del self._acc[imu]
        return acc[1] / acc[2]


class YawRates:
    """Each IMU's latest bias-corrected z rate and its rate of change; the last ~0.25 s of rates."""

    def __init__(self) -> None:
        self._last: dict[int, tuple[int, float, float]] = {}  # imu -> (ms, rate rad/s, rate of change rad/s^2)
        self.hist: deque = deque(maxlen=12)

    def add(self, imu: int, ms: int, rate_radps: float) -> float:
        """Record one rate; returns the yaw acceleration ``psi_ddot`` (rad/s^2), smoothed half and half."""
        last = self._last.get(imu)
        psi_ddot = 0.0
        if last is not None and 0 < ms - last[0] < 1000:
            psi_ddot = 0.5 * last[2] + 0.5 * (rate_radps - last[1]) / ((ms - last[0]) / 1000.0)
        self._last[imu] = (ms, rate_radps, psi_ddot)
        self.hist.append(rate_radps)
        return psi_ddot

    def latest(self) -> list[float]:
        return [v[1] for v in self._last.values()]


class Router:
    """Each reading into the filters it belongs to (module docstring); the output and consider terms after."""

    def __init__(self, cfg: FusionConfig, gnss_only: bool, state: RoverEkf, params: ParamFilter,
                 tilt: TiltTracker, learning: Learning, glide: OutputGlide, consider: ConsiderCovariance) -> None:
        self.cfg = cfg
        self.gnss_only = gnss_only
        self.state = state
        self.params = params
        self.tilt = tilt
        self.learning = learning
        self.glide = glide
        self.consider = consider
        self.epoch = EpochClock(cfg.gnss_latency_s)
        self.wheels = WheelWindows(cfg.odometry_window_s)
        self.compasses = CompassMeans(cfg.heading_interval_s)
        self.yaw_rates = YawRates()
        self.last_fix_t: float | None = None

    def fix_recent(self, t: float) -> bool:
        return self.last_fix_t is not None and t - self.last_fix_t < FIX_RECENT_S

    def _speed_mps(self) -> float:
        return float(self.state.x[m.IV]) if self.state.initialised else 0.0

    def _after_update(self, t: float) -> None:
        """Hand the update's position correction to the glide, and keep the dead reckoning's displacement."""
        self.glide.take(self.state.pop_correction())
        self.glide.step(t)
        if self.state.initialised:
            since = t - self.last_fix_t if self.last_fix_t is not None else math.inf
            self.consider.track(self.state.x[:2].copy(), float(self.state.x[m.IG]), not self.fix_recent(t), since,
                               float(self.state.x[m.IODO]), self.learning.scale_moved(t))

    # -- GNSS ------------------------------------------------------------------------------
    def gnss_fix(self, t: float, epoch_sod: float | None, antenna_e: float, antenna_n: float, quality: int,
                 sd_m: float) -> bool | None:
        age = self.epoch.age(t, epoch_sod)
        if not self.state.initialised:
            return None
        roll, pitch, rv, pv = self.tilt.at(t - age)
        # The dead reckoning's parameter share becomes the filter's before it meets the fix.
        self.state.predict_to(t)
        self.state.P[:2, :2] += self.consider.cov(self.params)
        self.consider.restart()
        ok = self.state.update_gnss(t, antenna_e, antenna_n, sd_m, quality, age, roll, pitch, (rv, pv))
        if ok:
            self.last_fix_t = t
        self._after_update(t)
        return ok

    def gnss_motion(self, t: float, epoch_sod: float | None, speed_mps: float, course_rad: float) -> bool | None:
        if not self.state.initialised or math.isnan(speed_mps) or math.isnan(course_rad):
            return None
        if speed_mps < self.cfg.course_min_speed_mps:
            return None
        age = self.epoch.age(t, epoch_sod, record=False) + self.cfg.velocity_lag_s
        e = self.cfg.ekf
        roll, pitch, _, _ = self.tilt.at(t - age)
        # The antenna's own velocity from the mast rocking (rates are zero with no IMU).
        rr, pr = self.tilt.now.roll_rate_radps, self.tilt.now.pitch_rate_radps
        fwd, lft = m.lever_on_ground(e.antenna_ahead_m, e.antenna_left_m, e.antenna_height_m, roll, pitch)
        fwd_rate = -e.antenna_height_m * math.cos(pitch) * pr
        lft_rate = -e.antenna_height_m * math.cos(roll) * rr
        ok = self.state.update_gnss_velocity(t, speed_mps, course_rad, self.cfg.velocity_sd_mps, age, fwd, lft,
                                             fwd_rate, lft_rate)
        self._after_update(t)
        return ok

    # -- navigation controller -------------------------------------------------------------------
    def odometry(self, t: float, ms: int, distance_m: float) -> None:
        if self.gnss_only:
            return
        w = self.wheels.window(t, ms, distance_m)
        if w is None or not self.state.initialised:
            return
        z, dt = w
        pf = self.params
        gamma = float(self.state.x[m.IG])
        scale = pf.odometry_scale(gamma)
        # The window's mean speed is the speed at its middle (plus the link's delay).
        lag = 0.5 * dt + 0.01

        def model(x):
            H, dh_ds = m.wheel_speed_jacobian(x, scale, lag)
            return float(m.wheel_speed(x, scale, lag)[0]), H, dh_ds * pf.odometry_scale_row(gamma)

        dual_update(self.state, pf, t, z, model, self.cfg.odometry_sd_mps ** 2, learn=False, gated=False)
        self.learning.odometry_scale(t, self.fix_recent(t))
        self._after_update(t)

    def articulation(self, t: float, articulation_rad: float) -> None:
        if self.gnss_only or not self.state.initialised:
            return
        pf = self.params

        def model(x):
            o = pf.pot_offset()
            side = 1.0 if articulation_rad - o >= 0.0 else -1.0
            gain = pf.pot_gain(side)
            H_w = np.zeros((1, pf.dim))
            H_w[0, pf.i_pot_offset()] = 1.0
            H_w[0, pf.i_pot_gain(side)] = float(x[m.IG])
            return gain * float(x[m.IG]) + o, m.select_full(m.IG) * gain, H_w

        dual_update(self.state, pf, t, articulation_rad, model, self.cfg.articulation_sd_rad ** 2, learn=False,
                    gated=False)
        self.learning.pot(t, articulation_rad, self.fix_recent(t), self.yaw_rates.latest(), self.yaw_rates.hist,
                          self.tilt.now)

    def imu(self, t: float, imu_id: int, ms: int, heading_yaw_rad: float, gyro_radps, accel_mps2) -> None:
        if self.gnss_only or not 1 <= imu_id <= self.cfg.n_imu:
            return
        i, st, pf = imu_id, self.state, self.params
        gx, gy, gz = gyro_radps
        r = gz - pf.gyro_bias(i)
        psi_ddot = self.yaw_rates.add(i, ms, r)
        # What the accelerometers feel besides gravity, d ahead of the front axle (tilt.py).
        d = self.cfg.imu_ahead_m[i - 1]
        v = self._speed_mps()
        a_now, a_sd = self.wheels.acceleration(ms, pf.scale)
        a_fwd = a_now - r * r * d
        a_left = v * r + psi_ddot * d
        standing = self.wheels.standing(t) and (not st.initialised or abs(st.x[m.IGD]) < math.radians(0.5))
        self.tilt.step(t, i, ms, (gx, gy, r), accel_mps2, a_fwd, a_left, still=standing, a_sd=a_sd)
        if not st.initialised:
            if not math.isnan(heading_yaw_rad):
                self.compasses.remember(i, heading_yaw_rad)
            return
        tilt = self.tilt.now
        e = self.cfg.ekf

        def gyro_model(x):
            return (m.gyro_z_value(x, tilt.roll_rad, tilt.pitch_rad, tilt.pitch_rate_radps, pf.gyro_bias(i),
                                   e.l1_m, e.l2_m),
                    m.gyro_z_jacobian(x, tilt.roll_rad, tilt.pitch_rad, e.l1_m, e.l2_m), pf.i_gyro(i))

        if standing:
            self.learning.gyro_bias(t, i, gz, tilt)
        dual_update(st, pf, t, gz, gyro_model, self.cfg.yaw_rate_sd_radps ** 2, learn=False)
        if not math.isnan(heading_yaw_rad):
            self._compass(t, i, heading_yaw_rad)
        self._after_update(t)

    def _compass(self, t: float, i: int, yaw: float) -> None:
        """A compass's yaw into its interval mean; the mean, once complete, into the dual EKF."""
        st, pf = self.state, self.params
        mean_off = self.compasses.add(t, i, wrap_pi(yaw - st.x[m.IPSI]))
        if mean_off is None:
            return
        z = wrap_pi(st.x[m.IPSI] + mean_off)
        bias = pf.heading_bias(i)
        H = m.select_full(m.IPSI)

        def model(x):
            return float(m.compass_yaw(x, bias)[0]), H, pf.row(pf.i_heading(i), -1.0)

        learn = self.learning.compass_bias(t, self.fix_recent(t))
        dual_update(st, pf, t, z, model, self.cfg.heading_sd_rad ** 2, learn, kind="heading", angle=True)
