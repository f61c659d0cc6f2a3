"""The magnetometers' distortion on the simulated rover: hard and soft iron (docs/design.md §7.6).

A magnetometer bolted to a steel-framed vehicle does not read the earth's
field. Magnetised steel near it adds a constant field in the body frame (hard
iron; on a tractor-sized frame of order 0.1-0.3 gauss, as large as the earth's
horizontal field itself), and soft steel bends and scales the field passing
through it (soft iron; a few percent). Each IMU reads::

    raw = D @ m_body + b + noise

with ``D = I + E`` (``E`` symmetric, a few percent) and ``b`` the hard iron,
so the calibration that undoes it is ``soft_iron = D^-1``, ``hard_iron = b``
(``corrected = soft_iron @ (raw - hard_iron)``). The distortion belongs to the
physical rover, seeded by ``[sim] rover_seed``; the noise to the run.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from teachrepeat.fastnp import dot

HARD_IRON_GAUSS = (0.1, 0.3)  # range of the hard-iron magnitude
SOFT_IRON_DIAG_SD = 0.03  # 1-sigma of the scale errors along the axes
SOFT_IRON_OFF_SD = 0.015  # 1-sigma of the cross-coupling terms


@dataclass(frozen=True)
class MagDistortion:
    """One IMU's magnetometer: ``raw = D @ m + b + noise``."""

    soft_distortion: tuple  # D, 3 x 3
    hard_iron_gauss: tuple  # b, 3
    noise_gauss: float = 0.0

    @cached_property
    def _arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(D, b) as arrays, made once (``apply`` runs for every IMU sample of a simulated pass)."""
        return np.asarray(self.soft_distortion), np.asarray(self.hard_iron_gauss)

    def apply(self, m_body, rng: np.random.Generator | None = None) -> tuple[float, float, float]:
        soft, hard = self._arrays
        raw = dot(soft, np.asarray(m_body, dtype=float)) + hard  # np.dot (fastnp): ``@``'s BLAS call, less dispatch
        if rng is not None and self.noise_gauss > 0:
            raw = raw + self.noise_gauss * rng.standard_normal(3)
        x, y, z = raw.tolist()  # the same doubles as float(raw[i]), without three numpy scalars
        return x, y, z

    @property
    def calibration(self) -> tuple[np.ndarray, np.ndarray]:
        """(hard_iron, soft_iron) that undo this distortion exactly."""
        return np.asarray(self.hard_iron_gauss), np.linalg.inv(np.asarray(self.soft_distortion))


def ideal(noise_gauss: float = 0.0) -> MagDistortion:
    return MagDistortion(((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), (0.0, 0.0, 0.0), noise_gauss)


def distorted(rng: np.random.Generator, noise_gauss: float = 0.0) -> MagDistortion:
    """A realistic distortion for a magnetometer on a steel frame."""
    v = rng.standard_normal(3)
    b = v / np.linalg.norm(v) * rng.uniform(*HARD_IRON_GAUSS)
    e = rng.standard_normal((3, 3)) * SOFT_IRON_OFF_SD
    e = 0.5 * (e + e.T)
    e[np.diag_indices(3)] = rng.standard_normal(3) * SOFT_IRON_DIAG_SD
    d = np.eye(3) + e
    return MagDistortion(tuple(tuple(float(x) for x in row) for row in d), tuple(float(x) for x in b), noise_gauss)
