"""Sensor fusion for one pass: what the loop talks to. Pure.

:class:`RoverEstimator` is a façade over these parts, each in its own file:

================= ============================================= ======================
part              what it does                                  file
================= ============================================= ======================
``state``         the state filter: pose, speed, acceleration,  :mod:`.ekf` (models in
                  articulation and its rate, the error states   :mod:`.models`)
``params``        the parameter filter: odometry scale, each    :mod:`.params`
                  IMU's compass and gyro bias, the pot
``tilt``          one tilt filter per IMU, their fused roll     :mod:`.tilt`
                  and pitch and its recent history
``learning``      when and from what the parameters are learnt  :mod:`.learning`
``router``        which update each reading makes, gates, ages  :mod:`.routing`
``glide``,        the output's glide through large corrections; :mod:`.output`
``consider``      the parameters' share of a dead reckoning
================= ============================================= ======================

The configuration comes from the profile in one place, :mod:`.config`.

The two EKFs run as the paper's dual EKF (§2.4, Fig. 8): each measurement's
model uses the current parameters (their uncertainty added to the measurement
noise) and the state filter updates the state; the parameter filter updates
the parameters from what the state filter knows, but only where something
independent pins them (:mod:`.learning`). What the state filter cannot know
of the parameters while dead-reckoning is added back as a "consider"
covariance. The estimate handed out (:meth:`RoverEstimator.estimate`) glides
through a correction larger than ``estimate.max_step_m``, so that what the
controller steers by never jumps.

Time: every reading comes with the host time ``t`` it arrived. A GNSS fix
describes its epoch, ``gnss.latency_s`` before it arrives plus however long the
host took to look: the fix's own UTC tag, as seconds of day (the caller parses
it, :func:`teachrepeat.devices.nmea.seconds_of_day`), tells how old it is.
"""

from __future__ import annotations

import math

import numpy as np

from teachrepeat.estimate import models as m
from teachrepeat.estimate.config import FusionConfig
from teachrepeat.estimate.ekf import RoverEkf
from teachrepeat.estimate.learning import Learning
from teachrepeat.estimate.output import ConsiderCovariance, Estimate, OutputGlide
from teachrepeat.estimate.params import ParamFilter
from teachrepeat.estimate.routing import Router
from teachrepeat.estimate.tilt import TiltTracker


class RoverEstimator:
    """The dual EKF and the tilt filters behind one small interface (see the module docstring).

    ``gnss_only=True`` gives the same state filter fed by nothing but the
    receiver (positions, speed and course; no tilt), the benchmark's baseline.
    """

    def __init__(self, cfg: FusionConfig, gnss_only: bool = False) -> None:
        self.cfg = cfg
        self.state = RoverEkf(cfg.ekf)
        self.params = ParamFilter(cfg.priors)
        self.tilt = TiltTracker(cfg.tilt, cfg.n_imu)
        self.learning = Learning(cfg, self.state, self.params)
        self.glide = OutputGlide(cfg.max_step_m, cfg.glide_mps)
        self.consider = ConsiderCovariance(cfg.ekf.odo_dev_tau_s, cfg.ekf.odo_dev_sd)
        self.router = Router(cfg, gnss_only, self.state, self.params, self.tilt, self.learning, self.glide,
                             self.consider)

    # -- start -------------------------------------------------------------------------
    @property
    def initialised(self) -> bool:
        return self.state.initialised

    def initial_heading(self) -> tuple[float, int] | None:
        """Circular mean of the compasses' yaws read before :meth:`initialise` (prior biases off), and how many."""
        return self.router.compasses.initial_heading(self.params)

    def initialise(self, t: float, antenna_e: float, antenna_n: float, quality: int | None, sd_m: float,
                   heading_rad: float, heading_sd_rad: float, articulation_rad: float = 0.0) -> None:
        """Start from a fix at the antenna and a heading; the reference point is placed under the (tilted)
        lever arm, its 1-sigma the fix's and the heading's through the lever arm."""
        e = self.cfg.ekf
        roll, pitch, _, _ = self.tilt.at(t)
        fwd, lft = m.lever_on_ground(e.antenna_ahead_m, e.antenna_left_m, e.antenna_height_m, roll, pitch)
        c, s = math.cos(heading_rad), math.sin(heading_rad)
        pos_sd = math.hypot(sd_m, math.hypot(fwd, lft) * heading_sd_rad)
        self.state.initialise(t, antenna_e - c * fwd + s * lft, antenna_n - s * fwd - c * lft, heading_rad, pos_sd,
                              heading_sd_rad, articulation_rad, gnss_sd_m=sd_m, quality=quality)
        self.params.predict_to(t)

    # -- readings (routing.py says where each goes) -----------------------------------------
    def gnss_fix(self, t: float, epoch_sod: float | None, antenna_e: float, antenna_n: float, quality: int,
                 sd_m: float) -> bool | None:
        """An accepted fix at the antenna (UTM, m), its UTC tag as seconds of day (None: untagged), its GGA
        quality and 1-sigma; returns whether the gate let it in (None before :meth:`initialise`)."""
        return self.router.gnss_fix(t, epoch_sod, antenna_e, antenna_n, quality, sd_m)

    def gnss_motion(self, t: float, epoch_sod: float | None, speed_mps: float, course_rad: float) -> bool | None:
        """Speed and course over ground (RMC / VTG; course as ENU yaw), used when moving fast enough for the
        course to mean something; None when not used."""
        return self.router.gnss_motion(t, epoch_sod, speed_mps, course_rad)

    def odometry(self, t: float, ms: int, distance_m: float) -> None:
        """The front wheels' mean distance at the firmware's clock ``ms``; fused once per non-overlapping window."""
        self.router.odometry(t, ms, distance_m)

    def articulation(self, t: float, articulation_rad: float) -> None:
        """The pot's articulation reading (profile calibration applied), rad, positive left."""
        self.router.articulation(t, articulation_rad)

    def imu(self, t: float, imu_id: int, ms: int, heading_yaw_rad: float, gyro_radps, accel_mps2) -> None:
        """One IMU sample: compass heading as ENU yaw (NaN: none), gyros (x, y, z) rad/s, accelerometers m/s^2."""
        self.router.imu(t, imu_id, ms, heading_yaw_rad, gyro_radps, accel_mps2)

    # -- output ---------------------------------------------------------------------------
    def estimate(self) -> Estimate:
        """The estimate the rover steers by: the state filter's, its position glided (:class:`.OutputGlide`)."""
        if not self.initialised:
            raise RuntimeError("RoverEstimator.estimate() before initialise()")
        # :attr:`x`'s values as floats (its glided position is the same sum on floats), without its copy.
        x = self.state.kf.x.tolist()
        off_e, off_n = self.glide.offset_m.tolist()
        roll, pitch = self.tilt_rad
        return Estimate(easting_m=x[m.IX] + off_e, northing_m=x[m.IY] + off_n, heading_rad=x[m.IPSI],
                        speed_mps=x[m.IV], articulation_rad=x[m.IG], articulation_rate_radps=x[m.IGD],
                        position_sd_m=self.position_sd_m(), roll_rad=roll, pitch_rad=pitch)

    @property
    def x(self) -> np.ndarray:
        """The full state vector (:mod:`.models`, ``N_FULL``) with the output's glided position, for tests and
        benchmarks that look at the error states; the loop reads :meth:`estimate`."""
        x = self.state.x.copy()
        x[:2] += self.glide.offset_m
        return x

    @property
    def tilt_rad(self) -> tuple[float, float]:
        """(roll, pitch) of the front body now, rad; known from the first IMU sample on, before :meth:`initialise`."""
        return self.tilt.now.roll_rad, self.tilt.now.pitch_rad

    def consider_cov(self) -> np.ndarray:
        """The parameters' share of the position covariance since the last fix (:class:`.ConsiderCovariance`)."""
        return self.consider.cov(self.params)

    def position_sd_m(self) -> float:
        """1-sigma of the position (larger eigenvalue), the parameters' share of a dead reckoning included."""
        P = self.state.P
        if self.consider.empty:  # a fix is recent: no dead-reckoned share (cov() is exactly zero)
            a, b, c = P.item(0, 0), P.item(1, 0), P.item(1, 1)
        else:
            C = P[:2, :2] + self.consider_cov()
            a, b, c = C[0, 0], C[1, 0], C[1, 1]
        return math.sqrt(max(larger_eigenvalue_2x2(float(a), float(b), float(c)), 0.0))

    # -- diagnostics (the run log, the benchmark) ----------------------------------------------
    @property
    def rejected(self) -> dict:
        """Measurements the gates rejected, by kind (``gnss``, ``heading``, ``other``)."""
        return self.state.rejected

    @property
    def learned(self) -> dict:
        """How often each learning rule fired (:class:`.Learning`)."""
        return self.learning.counts

    def odometry_scale(self) -> float:
        """Ground distance per counted wheel distance now: the parameter's mean, the turn, the fast deviation."""
        if not self.initialised:
            return self.params.scale
        return self.params.odometry_scale(float(self.state.x[m.IG])) * (1.0 + float(self.state.x[m.IODO]))

    def pot_reading_rad(self, articulation_rad: float) -> float:
        """What the pot reads (the profile's calibration, as the firmware applies it) at ``articulation_rad``, rad.

        The parameter filter's pot line (:meth:`.ParamFilter.pot_reading_rad`, learned by :meth:`.Learning.pot`). The
        firmware closes its relay loop (Algorithm 1) on the pot, so a target meant in the
        estimate's articulation must be sent through this line: where the filter has learned a
        gain of 1.07 (family route-08 at 1.2 m/s), a 24 degree target sent as it is stops the
        joint 1.6 degrees short of what the host believes, and a 5 degree valve pulse the host
        sends falls inside the firmware's 3.5 degree E_t and never opens the valve.
        """
        return self.params.pot_reading_rad(articulation_rad)

    def heading_bias_deg(self, imu: int) -> float:
        """IMU ``imu``'s compass bias as the parameter filter has it, degrees clockwise (as the compass reads)."""
        return math.degrees(self.params.heading_bias(imu))

    def gyro_bias_dps(self, imu: int) -> float:
        """IMU ``imu``'s z-gyro bias as the parameter filter has it, deg/s."""
        return math.degrees(self.params.gyro_bias(imu))


_EPS2 = 2.0 ** -106  # LAPACK's eps (dlamch 'E', 2^-53) squared


def larger_eigenvalue_2x2(a: float, b: float, c: float) -> float:
    """The larger eigenvalue of the symmetric ``[[a, b], [b, c]]``, as ``numpy.linalg.eigvalsh(...).max()`` has it.

    ``lambda = (a + c) / 2 + sqrt(((a - c) / 2)^2 + b^2)``, computed the way LAPACK's
    ``dsterf`` does for a 2 x 2 (the path of ``eigvalsh``): ``b`` is squared and its
    root taken again, an off-diagonal below ``eps^2 |a c|`` leaves the diagonal as it is,
    and otherwise ``dlae2`` takes the root of the larger of ``|a - c|`` and ``2 |b|``
    scaled by it (no overflow), ``rt1 = (a + c + rt) / 2`` and the other eigenvalue from
    ``rt1 rt2 = a c - b^2``. Written in the same order, it gives the same double
    (``tests/unit/test_estimate_filter.py`` compares them), for a 20th of the cost of the
    LAPACK call on a 2 x 2 array, 50 times a second.
    """
    e2 = b * b
    if abs(e2) <= _EPS2 * abs(a * c):
        return max(a, c)
    rte = math.sqrt(e2)
    sm, adf, ab = a + c, abs(a - c), abs(rte + rte)
    acmx, acmn = (a, c) if abs(a) > abs(c) else (c, a)
    if adf > ab:
        t = ab / adf
        rt = adf * math.sqrt(1.0 + t * t)
    elif adf < ab:
        t = adf / ab
        rt = ab * math.sqrt(1.0 + t * t)
    else:
        rt = ab * math.sqrt(2.0)
    if sm < 0.0:
        rt1 = 0.5 * (sm - rt)
    elif sm > 0.0:
        rt1 = 0.5 * (sm + rt)
    else:
        return 0.5 * rt
    rt2 = (acmx / rt1) * acmn - (rte / rt1) * rte
    return max(rt1, rt2)
