"""The simulated rover's own calibration: what ``teachrepeat calibrate`` would find on it (issue 6).

The simulated rover is not the profile's. Its true pot centre and slopes,
encoder scales and magnetometer distortion are the rover's nominal (design)
values, those of the paper's MPR (:class:`~teachrepeat.profile.Pot` and
:class:`~teachrepeat.profile.Encoders` defaults), perturbed by realistic
amounts drawn from ``[sim] rover_seed``: a property of the physical rover,
the same in teach, repeat and calibrate, independent of the run's seed and of
whatever the profile currently believes (so that calibrating and then
repeating converges on this rover, not on a moving target).

With ``[sim] calibration_error = false`` the rover is exactly what the
profile says and its magnetometers are undistorted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teachrepeat.profile import Encoders, Pot, Profile
from teachrepeat.sim.magnetometer import MagDistortion, distorted, ideal

POT_CENTRE_SD_COUNT = 2.5  # the pot's straight reading is a few counts off 493 ...
POT_CENTRE_MAX_COUNT = 5.0
POT_SLOPE_FRAC = (0.01, 0.03)  # ... and each slope 1-3 % off, either way
ENCODER_SCALE_FRAC = (0.005, 0.02)  # each wheel's rolling circumference 0.5-2 % off, independently


@dataclass(frozen=True)
class RoverTruth:
    pot_centre_count: float
    pot_left_slope_deg_per_count: float
    pot_right_slope_deg_per_count: float
    left_m_per_count: float
    right_m_per_count: float
    magnetometers: tuple[MagDistortion, ...]


def rover_truth(profile: Profile, n_imu: int = 2) -> RoverTruth:
    sim = profile.sim
    noise = sim.mag_noise_gauss
    if not sim.calibration_error:
        p, e = profile.pot, profile.encoders
        return RoverTruth(p.centre_count, p.left_slope_deg_per_count, p.right_slope_deg_per_count,
                          e.left_m_per_count, e.right_m_per_count, tuple(ideal(noise) for _ in range(n_imu)))
    rng = np.random.default_rng([sim.rover_seed, 0x6CA1])
    pot, enc = Pot(), Encoders()

    def frac(lo_hi):
        return (1.0 + rng.choice((-1.0, 1.0)) * rng.uniform(*lo_hi))

    centre = float(np.clip(rng.normal(0.0, POT_CENTRE_SD_COUNT), -POT_CENTRE_MAX_COUNT, POT_CENTRE_MAX_COUNT))
    left_slope = pot.left_slope_deg_per_count * frac(POT_SLOPE_FRAC)
    right_slope = pot.right_slope_deg_per_count * frac(POT_SLOPE_FRAC)
    left_mpc = enc.left_m_per_count * frac(ENCODER_SCALE_FRAC)
    right_mpc = enc.right_m_per_count * frac(ENCODER_SCALE_FRAC)
    mags = tuple(distorted(rng, noise) for _ in range(n_imu))
    return RoverTruth(pot.centre_count + centre, left_slope, right_slope, left_mpc, right_mpc, mags)
