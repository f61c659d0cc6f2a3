"""The parameter filter of the dual EKF: slowly varying model parameters. Pure.

The paper (§2.4, Fig. 8, after Wan & Nelson 2001) runs two EKFs side by side:
a state filter that uses the current parameter estimate ``w`` for its models,
and a parameter filter that uses the current state estimate to update ``w``.
Here ``w`` holds

==== ======================= =====================================================
idx  name                    meaning
==== ======================= =====================================================
0    odometry scale          ground distance per distance the wheels turned (1 - slip)
1..n heading bias, IMU i     what IMU i's compass reads clockwise of the truth, rad
n+1  gyro z bias, IMU i      what IMU i's z gyro reads above the truth, rad/s
2n+1 pot offset              what the pot reads with the rover straight, rad
2n+2 pot gain, left          pot reading per true articulation to the left
2n+3 pot gain, right         the same to the right (the two slopes differ, Eq. 1)
2n+4 turn slip               extra slip per radian of articulation: the odometry
                             scale is ``s (1 - k |gamma|)`` (wheels slip more in turns)
==== ======================= =====================================================

The turn slip is not learned: on a field of long rows there is too little
turning at speed to tell it from the slip's wander, and a wrong value costs
more than none. Its prior (zero, give or take 5 % per radian) is what a
dead-reckoned turn must allow for: it widens that covariance
(:class:`teachrepeat.estimate.output.ConsiderCovariance`).

The pot's three parameters make the estimate robust to a calibration that is
a count or two and a per cent or two off: the articulation feeds the yaw rate
the kinematics predict, and a 0.2 degree offset is a 0.13 deg/s heading drift
at 1.2 m/s.

Each parameter is a random walk. For a measurement ``z = h(x, w) + n`` the
state filter hands over its innovation ``nu = z - h(x^-, w^-)``, the
parameter Jacobian ``H_w = dh/dw`` and the state's share of the innovation
covariance ``S_x = H_x P_x H_x^T + R``; the update is the linearised one,
``z_w = nu + H_w w^-`` against the model ``z_w = H_w w + e``, ``e ~ N(0, S_x)``.

The filter is filterpy's ``KalmanFilter`` predict and update in plain numpy
(:func:`~.kalman.kf_predict`, with its identity ``F``'s products taken as the exact
no-ops they are, :meth:`ParamFilter.predict_to`; :func:`~.kalman.kf_update`: the same
operations in the same order), not filterpy itself, whose import is 0.43 s of the 0.8 s
start-up budget (:mod:`.kalman`); filterpy is the tests' oracle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from teachrepeat.estimate.kalman import KalmanState, kf_update


@dataclass(frozen=True)
class ParamPriors:
    """Priors and random walks of the parameters, every one with its unit.

    A prior 1-sigma is what is known before the pass; a walk ``q`` per sqrt(s)
    adds ``q^2 dt`` of variance over ``dt`` (how fast the parameter may change:
    larger, it follows a change sooner and wanders more).
    """

    n_imu: int
    """IMUs fitted (``[imu] count``): one compass bias and one gyro bias each."""
    scale: float = 0.97
    """Odometry scale before anything is known, fraction (``[estimate] odometry_scale_prior``): 3 % slip on
    firm ground."""
    scale_sd: float = 0.05
    """Its prior 1-sigma, fraction (``[estimate] odometry_scale_prior_sd``)."""
    scale_walk_per_sqrt_s: float = 0.002
    """Its random walk, fraction per sqrt(s) (``[estimate] odometry_scale_walk_per_sqrt_s``): the ground
    changes along the field."""
    heading_bias_sd_rad: float = math.radians(3.0)
    """Prior 1-sigma of each compass's bias, rad (``[imu] heading_bias_sd_deg``)."""
    heading_bias_walk_rad_per_sqrt_s: float = math.radians(0.01)
    """Its random walk, rad per sqrt(s) (``[estimate] heading_bias_walk_deg_per_sqrt_s``)."""
    gyro_bias_sd_radps: float = math.radians(0.1)
    """Prior 1-sigma of each z gyro's bias, rad/s (``[imu] gyro_bias_sd_dps``)."""
    gyro_bias_walk_radps_per_sqrt_s: float = math.radians(0.0005)
    """Its random walk, rad/s per sqrt(s) (``[estimate] gyro_bias_walk_dps_per_sqrt_s``)."""
    pot_offset_sd_rad: float = math.radians(1.0)
    """Prior 1-sigma of the pot's offset (reading with the rover straight), rad: a count or two of
    calibration error."""
    pot_gain_sd: float = 0.03
    """Prior 1-sigma of each side's pot gain (reading per true articulation), fraction."""
    pot_walk_per_sqrt_s: float = 1e-5
    """Random walk of the pot's offset (rad) and gains (fraction) per sqrt(s): nearly constant."""
    turn_slip: float = 0.0
    """Extra slip per radian of articulation, ``k`` in ``s (1 - k |gamma|)`` (not learned, see the module
    docstring)."""
    turn_slip_sd: float = 0.05
    """Its 1-sigma per radian: what a dead-reckoned turn must allow for (the consider covariance)."""
    turn_slip_walk_per_sqrt_s: float = 0.0005
    """Its random walk per sqrt(s)."""


class ParamFilter:
    """Random-walk parameters updated from the state filter's innovations."""

    def __init__(self, priors: ParamPriors) -> None:
        self.priors = priors
        n = priors.n_imu
        self.n_imu = n
        self.dim = 1 + 2 * n + 4
        self.kf = KalmanState(self.dim)
        self.kf.x = np.zeros(self.dim)
        self.kf.x[0] = priors.scale
        self.kf.x[self.i_pot_gain(1)] = self.kf.x[self.i_pot_gain(-1)] = 1.0
        self.kf.x[self.i_turn_slip()] = priors.turn_slip
        self.kf.P = np.diag([priors.scale_sd ** 2] + [priors.heading_bias_sd_rad ** 2] * n
                            + [priors.gyro_bias_sd_radps ** 2] * n
                            + [priors.pot_offset_sd_rad ** 2, priors.pot_gain_sd ** 2, priors.pot_gain_sd ** 2]
                            + [priors.turn_slip_sd ** 2])
        self._I = np.eye(self.dim)
        self._q = np.array([priors.scale_walk_per_sqrt_s ** 2] + [priors.heading_bias_walk_rad_per_sqrt_s ** 2] * n
                           + [priors.gyro_bias_walk_radps_per_sqrt_s ** 2] * n
                           + [priors.pot_walk_per_sqrt_s ** 2] * 3 + [priors.turn_slip_walk_per_sqrt_s ** 2])
        # The prediction's Q, np.diag(q dt) without a new matrix each time: zero (+0.0) off the diagonal,
        # as np.diag's, the diagonal refilled each predict.
        self._Q = np.zeros((self.dim, self.dim))
        self.t: float | None = None

    # -- indices ---------------------------------------------------------------
    @staticmethod
    def i_scale() -> int:
        return 0

    def i_heading(self, imu: int) -> int:
        """Index of IMU ``imu``'s heading bias (IMUs numbered from 1)."""
        return imu

    def i_gyro(self, imu: int) -> int:
        return self.n_imu + imu

    def i_pot_offset(self) -> int:
        return 2 * self.n_imu + 1

    def i_pot_gain(self, side: float) -> int:
        """The left (``side > 0``) or right gain of the pot."""
        return 2 * self.n_imu + (2 if side > 0 else 3)

    def i_turn_slip(self) -> int:
        return 2 * self.n_imu + 4

    @property
    def turn_slip(self) -> float:
        return float(self.kf.x[self.i_turn_slip()])

    def odometry_scale(self, articulation_rad: float) -> float:
        """Ground distance per wheel distance at this articulation: ``s (1 - k |gamma|)``."""
        return self.scale * (1.0 - self.turn_slip * abs(articulation_rad))

    def odometry_scale_row(self, articulation_rad: float) -> np.ndarray:
        """d odometry_scale / d w (1 x dim)."""
        H = np.zeros((1, self.dim))
        g = abs(articulation_rad)
        H[0, 0] = 1.0 - self.turn_slip * g
        H[0, self.i_turn_slip()] = -self.scale * g
        return H

    def pot_offset(self) -> float:
        return float(self.kf.x[self.i_pot_offset()])

    def pot_gain(self, side: float) -> float:
        return float(self.kf.x[self.i_pot_gain(side)])

    def pot_reading_rad(self, articulation_rad: float) -> float:
        """The pot line, ``z = g_side gamma + o``: what the pot reads at ``articulation_rad``, rad."""
        side = 1.0 if articulation_rad >= 0.0 else -1.0
        return self.pot_gain(side) * articulation_rad + self.pot_offset()

    # -- values ----------------------------------------------------------------
    @property
    def P(self) -> np.ndarray:
        return self.kf.P

    @property
    def scale(self) -> float:
        return float(self.kf.x[0])

    def heading_bias(self, imu: int) -> float:
        return float(self.kf.x[self.i_heading(imu)]) if 1 <= imu <= self.n_imu else 0.0

    def gyro_bias(self, imu: int) -> float:
        return float(self.kf.x[self.i_gyro(imu)]) if 1 <= imu <= self.n_imu else 0.0

    def var(self, index: int) -> float:
        return float(self.kf.P[index, index])

    def row(self, index: int, value: float = 1.0) -> np.ndarray:
        """H_w (1 x dim) with one non-zero entry."""
        H = np.zeros((1, self.dim))
        H[0, index] = value
        return H

    def widen(self, index: int, variance: float) -> None:
        """Add ``variance`` to parameter ``index``'s: process noise its random walk did not foresee."""
        self.kf.P[index, index] += max(0.0, variance)

    # -- filter ------------------------------------------------------------------
    def predict_to(self, t: float) -> None:
        """filterpy's ``KalmanFilter.predict`` (:func:`~.kalman.kf_predict`) with the random walks' ``F = I``.

        ``F x`` is ``x + 0.0`` and ``F P F^T + Q`` is ``P + Q`` to the bit for finite ``x`` and ``P``:
        each sum of the identity's products adds exact zeros to one term (and a sum of zeros comes
        out +0.0, as ``+ 0.0`` makes it). So neither is multiplied out, 50 times a second
        (``tests/unit/test_fast_paths.py`` holds this to :func:`~.kalman.kf_predict`).
        """
        if self.t is not None and t > self.t:
            kf = self.kf
            kf.x = kf.x + 0.0
            self._Q.reshape(-1)[::self.dim + 1] = self._q * (t - self.t)  # the diagonal, through a flat view
            kf.P = kf.P + self._Q  # np.diag(q dt): the same matrix, so the same sums
        if self.t is None or t > self.t:
            self.t = t

    def update(self, t: float, innovation, H_w: np.ndarray, S_x: np.ndarray) -> None:
        """Linearised update from a state-filter innovation (module docstring)."""
        self.predict_to(t)
        nu = np.atleast_1d(np.asarray(innovation, dtype=float))
        z = nu + H_w @ self.kf.x
        self.kf.x, self.kf.P = kf_update(self.kf.x, self.kf.P, z, H_w, np.atleast_2d(S_x), self._I)
        # A scale outside (0.3, 1.2) is not slip, it is a fault: keep the model usable.
        self.kf.x[0] = min(max(self.kf.x[0], 0.3), 1.2)
        self.kf.x[self.i_turn_slip()] = min(max(self.kf.x[self.i_turn_slip()], 0.0), 0.5)
