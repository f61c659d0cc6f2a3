"""Sensor fusion for one pass: the dual EKF and the tilt filters, fed measurement by measurement. Pure.

:class:`RoverEstimator` is what the loop talks to. It owns

* the **state filter** (:class:`~teachrepeat.estimate.ekf.RoverEkf`): pose, speed,
  acceleration, articulation and its rate, and the error states that keep its
  covariance honest (the receiver's correlated error, the slip's wander, what
  the kinematics miss of the yaw rate);
* the **parameter filter** (:class:`~teachrepeat.estimate.params.ParamFilter`):
  the odometry scale, each IMU's compass and gyro bias, the pot's offset and
  gains;
* one **tilt filter** per IMU (:mod:`.tilt`), whose roll and pitch carry the
  antenna on its 2.46 m mast down to the reference point.

The two EKFs run as the paper's dual EKF (§2.4, Fig. 8): each measurement's
model uses the current parameters (their uncertainty added to the measurement
noise) and the state filter updates the state; the parameter filter updates
the parameters from what the state filter knows, but only where something
independent pins them, or it would learn that a sensor agrees with itself:

* compass biases from the compass-versus-state innovation, while moving on
  fixes that carry the heading;
* the odometry scale from the state filter's estimate of it, its slow part,
  while fixes carry the speed;
* gyro biases standing still (the body does not turn);
* the pot's offset and gains against the articulation the gyros imply.

What the state filter cannot know of the parameters while dead-reckoning is
added back as a "consider" covariance (:meth:`RoverEstimator.consider_cov`).

Output: the state filter takes every correction in full; the estimate handed
out glides through a correction larger than ``estimate.max_step_m`` (a fix
back after an outage, a fix-type change) at ``estimate.glide_mps``, so that
what the controller steers by never jumps.

Time: every measurement comes with the host time it arrived. A GNSS fix
describes its epoch, which is ``gnss.latency_s`` before it arrives plus however
long the host took to look: the fix's own UTC time tag, against the smallest
arrival-minus-tag offset of the last few seconds, tells how old it is.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from teachrepeat.estimate import models as m
from teachrepeat.estimate.ekf import EkfParams, RoverEkf
from teachrepeat.estimate.params import ParamFilter, ParamPriors
from teachrepeat.estimate.tilt import TiltFilter, TiltParams, fuse
from teachrepeat.devices.nmea import seconds_of_day
from teachrepeat.geo import wrap_pi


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

    def age(self, t: float, sod: float | None, record: bool = True) -> float:
        if sod is None:
            return self.latency_s
        off = t - sod
        if self.offsets:
            ref = self.offsets[-1]
            while off - ref > 43200.0:  # the UTC tag went past midnight
                off -= 86400.0
            while off - ref < -43200.0:
                off += 86400.0
        if record or not self.offsets:
            self.offsets.append(off)
        return self.latency_s + max(0.0, off - min(self.offsets))


@dataclass(frozen=True)
class FusionConfig:
    """Everything the estimator needs from the rover profile."""

    ekf: EkfParams
    priors: ParamPriors
    tilt: TiltParams
    n_imu: int
    imu_ahead_m: tuple[float, ...]
    heading_sd_rad: float
    yaw_rate_sd_radps: float
    heading_interval_s: float
    articulation_sd_rad: float
    odometry_sd_mps: float
    odometry_window_s: float
    gnss_latency_s: float
    velocity_sd_mps: float
    velocity_lag_s: float
    course_min_speed_mps: float
    max_step_m: float = 0.05
    glide_mps: float = 0.25


def config_from_profile(profile) -> FusionConfig:
    """The estimator's configuration from a :class:`~teachrepeat.profile.Profile`."""
    r, a, g, imu, est = profile.rover, profile.antenna, profile.gnss, profile.imu, profile.estimate
    ekf = EkfParams(
        l1_m=r.front_hinge_to_axle_m, l2_m=r.rear_hinge_to_axle_m, antenna_ahead_m=a.ahead_of_front_axle_m,
        antenna_left_m=a.left_of_centre_m, antenna_height_m=a.height_m, gnss_latency_s=g.latency_s,
        pos_psd_m2ps=est.position_psd_m2ps, side_slip_rad_per_rad=math.radians(est.side_slip_deg_per_rad),
        heading_psd_rad2ps=math.radians(math.sqrt(est.heading_psd_deg2ps)) ** 2,
        accel_psd_m2ps3=est.accel_psd_m2ps3, accel_sd_mps2=est.accel_sd_mps2,
        accel_tau_s=est.accel_tau_s, yaw_rate_error_sd_radps=math.radians(est.yaw_rate_error_sd_dps),
        yaw_rate_error_tau_s=est.yaw_rate_error_tau_s,
        articulation_psd_rad2ps=math.radians(math.sqrt(est.articulation_psd_deg2ps)) ** 2,
        articulation_accel_psd_rad2ps3=math.radians(math.sqrt(est.articulation_accel_psd_deg2ps3)) ** 2,
        gnss_error_tau_s=g.error_tau_s, gnss_white_frac=g.white_frac, odo_dev_sd=est.slip_wander_frac,
        odo_dev_tau_s=est.slip_wander_tau_s, gate_chi2_2dof=est.gate_chi2_2dof, gate_chi2_1dof=est.gate_chi2_1dof,
        max_consecutive_rejections=est.max_consecutive_rejections,
        max_articulation_rad=math.radians(r.max_articulation_deg),
        max_articulation_rate_radps=2.0 * math.radians(profile.control.articulation_rate_dps))
    priors = ParamPriors(
        n_imu=imu.count, scale=est.odometry_scale_prior, scale_sd=est.odometry_scale_prior_sd,
        scale_walk_per_sqrt_s=est.odometry_scale_walk_per_sqrt_s,
        heading_bias_sd_rad=math.radians(imu.heading_bias_sd_deg),
        heading_bias_walk_rad_per_sqrt_s=math.radians(est.heading_bias_walk_deg_per_sqrt_s),
        gyro_bias_sd_radps=math.radians(imu.gyro_bias_sd_dps),
        gyro_bias_walk_radps_per_sqrt_s=math.radians(est.gyro_bias_walk_dps_per_sqrt_s))
    tilt = TiltParams(gyro_sd_radps=math.radians(imu.gyro_noise_sd_dps),
                      gyro_bias_sd_radps=math.radians(imu.gyro_bias_sd_dps),
                      gyro_bias_walk_radps_per_sqrt_s=math.radians(est.gyro_bias_walk_dps_per_sqrt_s),
                      accel_sd_mps2=imu.accel_sd_mps2)
    return FusionConfig(
        ekf=ekf, priors=priors, tilt=tilt, n_imu=imu.count,
        imu_ahead_m=(imu.imu1_ahead_of_front_axle_m, imu.imu2_ahead_of_front_axle_m)[:imu.count],
        heading_sd_rad=math.radians(imu.heading_sd_deg), yaw_rate_sd_radps=math.radians(imu.yaw_rate_sd_dps),
        heading_interval_s=imu.heading_interval_s, articulation_sd_rad=math.radians(est.articulation_sd_deg),
        odometry_sd_mps=est.odometry_sd_mps, odometry_window_s=est.odometry_window_s, gnss_latency_s=g.latency_s,
        velocity_sd_mps=g.velocity_sd_mps, velocity_lag_s=g.velocity_lag_s,
        course_min_speed_mps=g.course_min_speed_mps, max_step_m=est.max_step_m, glide_mps=est.glide_mps)


class RoverEstimator:
    """The dual EKF and the tilt filters behind one small interface (see the module docstring).

    ``gnss_only=True`` gives the same state filter fed by nothing but the
    receiver (positions, speed and course; no tilt), the benchmark's baseline.
    """

    def __init__(self, cfg: FusionConfig, gnss_only: bool = False) -> None:
        self.cfg = cfg
        self.gnss_only = gnss_only
        self.state = RoverEkf(cfg.ekf)
        self.params = ParamFilter(cfg.priors)
        self.tilts = [TiltFilter(cfg.tilt) for _ in range(cfg.n_imu)]
        self.epoch = EpochClock(cfg.gnss_latency_s)
        self.tilt_now = (0.0, 0.0, math.radians(5.0) ** 2, math.radians(5.0) ** 2, 0.0, 0.0)
        self._tilt_hist: deque = deque(maxlen=40)
        self._v_hist: deque = deque(maxlen=40)
        self._heading_acc: dict[int, list] = {}
        self._heading_pre: dict[int, deque] = {}
        self._odo_last: tuple[float, float] | None = None
        self._gyro_last: dict[int, tuple[int, float, float]] = {}
        self.last_fix_t: float | None = None
        self.learned = {"scale": 0, "heading": 0, "gyro": 0}
        self._still_since: float | None = None
        self._glide = np.zeros(2)
        self._glide_t: float | None = None
        self._dr_d = np.zeros(2)
        self._dr_g = np.zeros(2)
        self._dr_last: np.ndarray | None = None
        self._wheel_hist: deque = deque(maxlen=3)
        self._acc_last: tuple[int, float] | None = None
        self._jerk = 0.0
        self._scale_learn_t: float | None = None
        self._pot_learn_t: float | None = None
        self._pot_hist: deque = deque(maxlen=25)
        self._gyro_hist: deque = deque(maxlen=12)  # the IMUs' bias-corrected yaw rates, last ~0.25 s

    # -- views ---------------------------------------------------------------------
    @property
    def initialised(self) -> bool:
        return self.state.initialised

    @property
    def x(self) -> np.ndarray:
        """The estimate the rover steers by: the state filter's, its position glided (see :meth:`_glide_step`)."""
        x = self.state.x.copy()
        x[:2] += self._glide
        return x

    @property
    def glide_m(self) -> float:
        """How far the output still trails the filter after a large correction, m."""
        return float(math.hypot(*self._glide))

    def _take_correction(self) -> None:
        """A correction of the position larger than ``max_step_m`` is not passed on at once:
        the output keeps the old position and closes on the filter at ``glide_mps``. The
        filter, and its covariance, take the correction in full."""
        c = self.state.last_correction
        step = math.hypot(c[0], c[1])
        if step > self.cfg.max_step_m:
            self._glide -= c * (1.0 - self.cfg.max_step_m / step)
        self.state.last_correction = np.zeros(2)

    def _glide_step(self, t: float) -> None:
        if self._glide_t is not None and t > self._glide_t:
            g = math.hypot(*self._glide)
            if g > 0.0:
                d = self.cfg.glide_mps * (t - self._glide_t)
                self._glide *= max(0.0, g - d) / g
        self._glide_t = t

    @property
    def P(self) -> np.ndarray:
        return self.state.P

    @property
    def rejected(self) -> dict:
        return self.state.rejected

    def position_sd_m(self) -> float:
        """1-sigma of the position (larger eigenvalue), the parameters' share of a dead reckoning included."""
        P = self.state.P[:2, :2] + self.consider_cov()
        return float(math.sqrt(max(np.linalg.eigvalsh(P).max(), 0.0)))

    def consider_cov(self) -> np.ndarray:
        """What the parameters' own uncertainty has added to the position since the last fix.

        The dual EKF's state filter treats the parameters as known; dead-reckoning on
        them, a constant error in each builds a position error along the way: a
        turn-slip error ``dk`` gives ``dk g`` with ``g`` the displacement since the last
        fix weighted by ``|gamma|``, and a compass-bias error ``db`` (the compasses hold
        the heading) gives ``db`` times ``d``, the displacement, turned a right angle
        (the two compasses' errors averaged). Their covariance is
        added to what the supervisor sees, and into the filter when the next fix comes.
        (The odometry scale's own uncertainty needs no such term: the state filter's
        odometry-deviation state already carries what is known of the present scale,
        and its wander.)
        """
        d, g = self._dr_d, self._dr_g
        pf = self.params
        perp = np.array([-d[1], d[0]])
        n = max(self.cfg.n_imu, 1)
        pb = sum(pf.var(pf.i_heading(i)) for i in range(1, self.cfg.n_imu + 1)) / (n * n) if self.cfg.n_imu else 0.0
        return pf.var(pf.i_turn_slip()) * np.outer(g, g) + pb * np.outer(perp, perp)

    def _dead_reckon_track(self, t: float) -> None:
        """Keep the displacement since the last fix (and its articulation-weighted twin)."""
        p = self.state.x[:2].copy()
        if self._dr_last is not None and not self._gnss_recent(t):
            dp = p - self._dr_last
            self._dr_d += dp
            self._dr_g += abs(float(self.state.x[m.IG])) * dp
        self._dr_last = p

    @property
    def roll_rad(self) -> float:
        return self.tilt_now[0]

    @property
    def pitch_rad(self) -> float:
        return self.tilt_now[1]

    def odometry_scale(self) -> float:
        """Ground distance per counted wheel distance now: the parameter's mean, the turn, the fast deviation."""
        if not self.initialised:
            return self.params.scale
        return self.params.odometry_scale(float(self.state.x[m.IG])) * (1.0 + float(self.state.x[m.IODO]))

    def heading_bias_deg(self, imu: int) -> float:
        """IMU ``imu``'s compass bias as the parameter filter has it, degrees clockwise (as the compass reads)."""
        return math.degrees(self.params.heading_bias(imu))

    def gyro_bias_dps(self, imu: int) -> float:
        return math.degrees(self.params.gyro_bias(imu))

    # -- helpers -----------------------------------------------------------------------
    def _tilt_at(self, t: float):
        """Fused (roll, pitch, roll_var, pitch_var) at time ``t``, interpolated in the recent history."""
        if self.gnss_only or not self._tilt_hist:
            return 0.0, 0.0, 0.0, 0.0
        h = self._tilt_hist
        if t >= h[-1][0]:
            return h[-1][1:5]
        for i in range(len(h) - 1, 0, -1):
            t0, t1 = h[i - 1][0], h[i][0]
            if t0 <= t <= t1:
                f = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
                return tuple(h[i - 1][k] + f * (h[i][k] - h[i - 1][k]) for k in range(1, 5))
        return h[0][1:5]

    def _speed_now(self) -> float:
        return float(self.state.x[m.IV]) if self.initialised else 0.0

    def _accel_now(self) -> float:
        """Longitudinal acceleration of the front axle, for the tilt filters.

        The slope of the last few odometry windows' speeds (scaled to the ground): the
        wheels see a speed change before anything else does, and their counts are far
        quieter over half a second than a speed the GNSS updates keep nudging.
        """
        h = self._wheel_hist
        if len(h) < 3:
            return 0.0
        ts = np.array([p[0] for p in h])
        vs = np.array([p[1] for p in h])
        ts = ts - ts.mean()
        den = float(ts @ ts)
        return float(ts @ (vs - vs.mean()) / den) * self.params.scale if den > 1e-9 else 0.0

    def _gnss_recent(self, t: float) -> bool:
        return self.last_fix_t is not None and t - self.last_fix_t < 0.5

    def _dual(self, t: float, z: float, model, R: float, learn: bool, kind: str = "other",
              angle: bool = False, gated: bool = True) -> bool:
        """One measurement through both filters: ``model(x) -> (hx, H_x, H_w)``."""
        st, pf = self.state, self.params
        st.predict_to(t)
        pf.predict_to(t)
        hx, H_x, H_w = model(st.x)
        R_w = (H_w @ pf.P @ H_w.T).item()
        y = z - hx
        if angle:
            y = wrap_pi(y)
        S_x = (H_x @ st.P @ H_x.T).item() + R
        ok = st.update_scalar(t, z, hx, H_x, R + R_w, kind=kind, angle=angle, gated=gated)
        if ok and learn:
            pf.update(t, y, H_w, np.array([[S_x]]))
        return ok

    # -- start -----------------------------------------------------------------------------
    def initial_heading(self) -> tuple[float, int] | None:
        """Circular mean of the compasses' recent yaws (their prior biases taken off), and how many went in."""
        vals = [y + self.params.heading_bias(i) for i, d in self._heading_pre.items() for y in d]
        if not vals:
            return None
        return math.atan2(sum(math.sin(v) for v in vals), sum(math.cos(v) for v in vals)), len(vals)

    def initialise(self, t: float, antenna_e: float, antenna_n: float, quality: int | None, sd_m: float,
                   heading_rad: float, heading_sd_rad: float, articulation_rad: float = 0.0) -> None:
        """Start from a fix and a heading; the reference point is placed under the (tilted) lever arm."""
        e = self.cfg.ekf
        roll, pitch, _, _ = self._tilt_at(t)
        fwd, lft = m.lever_on_ground(e.antenna_ahead_m, e.antenna_left_m, e.antenna_height_m, roll, pitch)
        c, s = math.cos(heading_rad), math.sin(heading_rad)
        pos_sd = math.hypot(sd_m, math.hypot(fwd, lft) * heading_sd_rad)
        self.state.initialise(t, antenna_e - c * fwd + s * lft, antenna_n - s * fwd - c * lft, heading_rad, pos_sd,
                              heading_sd_rad, articulation_rad, gnss_sd_m=sd_m, quality=quality)
        self.params.predict_to(t)
        self._v_hist.append((t, 0.0))

    # -- GNSS --------------------------------------------------------------------------------
    def gnss_fix(self, t: float, utc: str, antenna_e: float, antenna_n: float, quality: int, sd_m: float) -> bool | None:
        """An accepted fix at the antenna; returns whether the gate let it in (None before initialising)."""
        age = self.epoch.age(t, seconds_of_day(utc))
        if not self.initialised:
            return None
        roll, pitch, rv, pv = self._tilt_at(t - age)
        # The dead reckoning's parameter share becomes the filter's before it meets the fix.
        self.state.predict_to(t)
        self.state.P[:2, :2] += self.consider_cov()
        self._dr_d = np.zeros(2)
        self._dr_g = np.zeros(2)
        ok = self.state.update_gnss(t, antenna_e, antenna_n, sd_m, quality, age, roll, pitch, (rv, pv))
        if ok:
            self.last_fix_t = t
        self._after_update(t)
        return ok

    def gnss_motion(self, t: float, utc: str, speed_mps: float, course_rad: float) -> bool | None:
        """Speed and course over ground (RMC / VTG), used when moving fast enough for the course to mean something."""
        if not self.initialised or math.isnan(speed_mps) or math.isnan(course_rad):
            return None
        if speed_mps < self.cfg.course_min_speed_mps:
            return None
        age = self.epoch.age(t, seconds_of_day(utc), record=False) + self.cfg.velocity_lag_s
        e = self.cfg.ekf
        roll, pitch, _, _ = self._tilt_at(t - age)
        rr, pr = (0.0, 0.0) if self.gnss_only else self.tilt_now[4:6]
        fwd, lft = m.lever_on_ground(e.antenna_ahead_m, e.antenna_left_m, e.antenna_height_m, roll, pitch)
        fwd_rate = -e.antenna_height_m * math.cos(pitch) * pr
        lft_rate = -e.antenna_height_m * math.cos(roll) * rr
        ok = self.state.update_gnss_velocity(t, speed_mps, course_rad, self.cfg.velocity_sd_mps, age, fwd, lft,
                                             fwd_rate, lft_rate)
        self._after_update(t)
        return ok

    # -- navigation controller -----------------------------------------------------------------
    def odometry(self, t: float, ms: int, distance_m: float) -> None:
        """The front wheels' mean distance at the firmware's clock; fused once per non-overlapping window."""
        if self.gnss_only:
            return
        if self._odo_last is None:
            self._odo_last = (ms, distance_m)
            return
        ms0, d0 = self._odo_last
        dt = (ms - ms0) / 1000.0
        if dt < self.cfg.odometry_window_s - 1e-6:
            return
        self._odo_last = (ms, distance_m)
        if dt > 1.0:
            return
        z = (distance_m - d0) / dt
        # Not a count in the window: standing (a count is 1.87 mm, 0.019 m/s over 0.1 s).
        self._still_since = (self._still_since if self._still_since is not None else t) if abs(z) < 0.005 else None
        self._wheel_hist.append((0.5 * (ms + ms0) / 1000.0, z))
        if not self.initialised:
            return
        pf = self.params
        gamma = float(self.state.x[m.IG])
        scale = pf.odometry_scale(gamma)
        # The window's mean speed is the speed at its middle (plus the link's delay).
        lag = 0.5 * dt + 0.01

        def model(x):
            H, dh_ds = m.wheel_speed_jacobian(x, scale, lag)
            return float(m.wheel_speed(x, scale, lag)[0]), H, dh_ds * pf.odometry_scale_row(gamma)

        self._dual(t, z, model, self.cfg.odometry_sd_mps ** 2, learn=False, gated=False)
        if self._gnss_recent(t) and self._speed_now() > 0.3:
            self._learn_scale(t)
        self._after_update(t)

    def _learn_scale(self, t: float) -> None:
        """The parameter filter takes the slow part of the odometry scale from the state filter.

        The state filter knows the scale as ``s (1 + d)``: the parameter's mean times its
        fast deviation, which fixes pin down through the speed. Once a second the
        parameter filter observes that product (its noise the deviation's wander over
        the samples that are independent within a correlation time), and the deviation
        is re-expressed about the new mean so that the product, and the state filter's
        speed, do not move.
        """
        if self._scale_learn_t is not None and t - self._scale_learn_t < 1.0:
            return
        self._scale_learn_t = t
        pf, st = self.params, self.state
        e = self.cfg.ekf
        gamma = float(st.x[m.IG])
        s0 = pf.odometry_scale(gamma)
        total = s0 * (1.0 + st.x[m.IODO])
        R = (e.odo_dev_sd ** 2) * 2.0 * e.odo_dev_tau_s / 1.0 + s0 * s0 * st.P[m.IODO, m.IODO]
        H_s = pf.row(pf.i_scale(), 1.0 - pf.turn_slip * abs(gamma))
        pf.update(t, total - s0, H_s, np.array([[R]]))
        s1 = pf.odometry_scale(gamma)
        st.x[m.IODO] = total / s1 - 1.0
        self.learned["scale"] += 1

    def articulation(self, t: float, articulation_rad: float) -> None:
        """The pot's reading: ``z = g_side gamma + o`` with the parameter filter's gain and offset."""
        if self.gnss_only or not self.initialised:
            return
        pf, st = self.params, self.state
        st.predict_to(t)
        pf.predict_to(t)
        o = pf.pot_offset()
        side = 1.0 if articulation_rad - o >= 0.0 else -1.0
        gain = pf.pot_gain(side)
        H = m.select_full(m.IG) * gain
        hx = gain * float(st.x[m.IG]) + o
        H_w = np.zeros((1, pf.dim))
        H_w[0, pf.i_pot_offset()] = 1.0
        H_w[0, pf.i_pot_gain(side)] = float(st.x[m.IG])
        R = self.cfg.articulation_sd_rad ** 2 + (H_w @ pf.P @ H_w.T).item()
        st.update_scalar(t, articulation_rad, hx, H, R, gated=False)
        self._pot_hist.append((t, articulation_rad))
        self._learn_pot(t, articulation_rad)

    def _learn_pot(self, t: float, pot_rad: float) -> None:
        """The parameter filter learns the pot's offset and gains from what the gyros say the articulation is.

        Moving steadily, the kinematics turned round give the articulation that makes
        the front body turn as fast as the (bias-corrected) gyros say it does:
        ``sin(gamma) v = psi_dot (l1 cos(gamma) + l2) - l2 gamma_dot``. Against that,
        the pot's reading is a straight line, ``z = g_side gamma + o``: a regression
        the parameter filter solves as it goes. The articulation rate comes from the
        pot's own readings over the last half second (an offset does not change a
        rate), not from the state filter, which would have bent its rate to fit the
        very offset being looked for.
        """
        if not self._gyro_last or self._speed_now() < 0.3 or len(self._pot_hist) < 10:
            return
        # The inferred articulation divides by the speed, and the speed is only as good as
        # the fixes that scale the odometry: learn on RTK fixed only.
        if not self._gnss_recent(t) or self.state.gnss_quality != 4:
            return
        if self._pot_learn_t is not None and t - self._pot_learn_t < 0.1:
            return
        st, pf, e = self.state, self.params, self.cfg.ekf
        ts = np.array([p[0] for p in self._pot_hist])
        zs = np.array([p[1] for p in self._pot_hist])
        if ts[-1] - ts[0] < 0.3:
            return
        tc = ts - ts.mean()
        gd = float(tc @ (zs - zs.mean()) / (tc @ tc)) / pf.pot_gain(1.0 if pot_rad >= pf.pot_offset() else -1.0)
        # Only a still articulation: the valves move it at 25 deg/s, and a move hidden at
        # the end of the window would be a 20 degree error in the articulation inferred.
        if abs(gd) > math.radians(1.5) or abs(pot_rad) > math.radians(35.0) or (
                np.max(np.abs(zs - zs.mean() - gd * tc)) > math.radians(0.3)):
            return
        if len(self._gyro_hist) < 5 or np.ptp(self._gyro_hist) > math.radians(1.0):
            return
        self._pot_learn_t = t
        rates = [v[1] for v in self._gyro_last.values()]
        roll, pitch = self.tilt_now[0], self.tilt_now[1]
        psi_dot = float(np.mean(rates)) / (math.cos(roll) * math.cos(pitch))
        v = self._speed_now()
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
        hx = pf.pot_gain(side) * gamma + pf.pot_offset()
        S = (H_w @ pf.P @ H_w.T).item() + var
        if (pot_rad - hx) ** 2 > 9.0 * S:
            return
        pf.update(t, pot_rad - hx, H_w, np.array([[var]]))
        self.learned["pot"] = self.learned.get("pot", 0) + 1

    def imu(self, t: float, imu_id: int, ms: int, heading_yaw_rad: float, gyro_radps, accel_mps2) -> None:
        """One IMU sample: tilt filter, then yaw rate and (averaged) compass heading into the dual EKF."""
        if self.gnss_only or not 1 <= imu_id <= self.cfg.n_imu:
            return
        i = imu_id
        gx, gy, gz = gyro_radps
        r = gz - self.params.gyro_bias(i)
        last = self._gyro_last.get(i)
        psi_ddot = 0.0
        if last is not None and 0 < ms - last[0] < 1000:
            psi_ddot = 0.5 * last[2] + 0.5 * (r - last[1]) / ((ms - last[0]) / 1000.0)
        self._gyro_last[i] = (ms, r, psi_ddot)
        self._gyro_hist.append(r)
        d = self.cfg.imu_ahead_m[i - 1]
        v = self._speed_now()
        a_now = self._accel_now()
        a_fwd = a_now - r * r * d
        a_left = v * r + psi_ddot * d
        # The wheels' acceleration is a slope over the last windows, 0.15 s late: while it
        # changes (a launch, a braking) the accelerometers are compared with the past.
        if self._acc_last is not None and ms > self._acc_last[0]:
            jerk = (a_now - self._acc_last[1]) / ((ms - self._acc_last[0]) / 1000.0)
            self._jerk = 0.7 * self._jerk + 0.3 * jerk
        self._acc_last = (ms, a_now)
        a_sd = abs(self._jerk) * 0.15
        standing = self._still_since is not None and t - self._still_since >= 0.3 and (
            not self.initialised or abs(self.state.x[m.IGD]) < math.radians(0.5))
        self.tilts[i - 1].step(ms, (gx, gy, r), accel_mps2, a_fwd, a_left, still=standing, a_sd=a_sd)
        self.tilt_now = fuse(self.tilts)
        self._tilt_hist.append((t,) + self.tilt_now[:4])
        if not math.isnan(heading_yaw_rad) and not self.initialised:
            self._heading_pre.setdefault(i, deque(maxlen=25)).append(heading_yaw_rad)
        if not self.initialised:
            return
        roll, pitch, _, _, _, pitch_rate = self.tilt_now
        e = self.cfg.ekf

        def gyro_model(x):
            return (float(m.gyro_z(x, roll, pitch, pitch_rate, self.params.gyro_bias(i), e.l1_m, e.l2_m)[0]),
                    m.gyro_z_jacobian(x, roll, pitch, e.l1_m, e.l2_m), self.params.row(self.params.i_gyro(i)))

        still = standing
        if still:
            # Standing still, valves shut: the body does not turn, so the gyro reads its bias.
            # (While moving, the state filter explains the gyro through the articulation rate
            # and speed as readily as through a bias: learning it there learns the model's
            # errors, and a biased yaw rate drags the heading.)
            pf = self.params
            pf.update(t, gz - pitch_rate * math.sin(roll) - pf.gyro_bias(i), pf.row(pf.i_gyro(i)),
                      np.array([[self.cfg.yaw_rate_sd_radps ** 2]]))
            self.learned["gyro"] += 1
        self._dual(t, gz, gyro_model, self.cfg.yaw_rate_sd_radps ** 2, learn=False)
        if not math.isnan(heading_yaw_rad):
            self._compass(t, i, heading_yaw_rad)
        self._after_update(t)

    def _compass(self, t: float, i: int, yaw: float) -> None:
        """Average what the compass says against the state's yaw over the interval, then fuse that once.

        Averaging the offset (not the heading) keeps a turn during the interval out of it.
        """
        acc = self._heading_acc.get(i)
        off = wrap_pi(yaw - self.state.x[m.IPSI])
        if acc is None:
            self._heading_acc[i] = acc = [t, 0.0, 0]
        acc[1] += off
        acc[2] += 1
        if t - acc[0] < self.cfg.heading_interval_s - 1e-9:
            return
        mean_off = acc[1] / acc[2]
        del self._heading_acc[i]
        st = self.state
        z = wrap_pi(st.x[m.IPSI] + mean_off)
        bias = self.params.heading_bias(i)
        H = m.select_full(m.IPSI)

        def model(x):
            return float(m.compass_yaw(x, bias)[0]), H, self.params.row(self.params.i_heading(i), -1.0)

        # Learn the bias only while something else carries the heading: moving on fixes.
        learn = (self._gnss_recent(t) and self._speed_now() > 0.5
                 and math.sqrt(st.P[m.IPSI, m.IPSI]) < 0.5 * self.cfg.heading_sd_rad)
        self._dual(t, z, model, self.cfg.heading_sd_rad ** 2, learn, kind="heading", angle=True)
        if learn:
            self.learned["heading"] += 1

    def _after_update(self, t: float) -> None:
        self._take_correction()
        self._glide_step(t)
        if self.initialised:
            self._dead_reckon_track(t)
        if self.initialised:
            if not self._v_hist or t > self._v_hist[-1][0]:
                self._v_hist.append((t, float(self.state.x[m.IV])))
