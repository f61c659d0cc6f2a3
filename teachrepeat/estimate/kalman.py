"""filterpy's Kalman equations in plain numpy: the dual EKF's filter core without filterpy. Pure.

Why not filterpy itself (issue 31): every import of filterpy, ``filterpy.kalman`` included,
runs ``filterpy/__init__``, which imports all its subpackages; ``filterpy.stats`` imports
``scipy.stats`` and with it scipy's interpolate, spatial, optimize and ndimage. That is
0.43 s of CPU and 63 MiB before the first control tick, over half of the 0.8 s start-up
budget, for four equations. The design's rule ("filterpy stays the EKF's core where its
cost allows; where it does not, use its equations in plain code and keep filterpy as the
test oracle") makes filterpy the oracle here: ``tests/unit/test_estimate_plain.py`` drives
these functions and filterpy's ``ExtendedKalmanFilter`` / ``KalmanFilter`` through the same
sequences and holds them to 1e-9 (they agree to the last bit).

Each function is filterpy 1.4.5's code for that step, **the same numpy operations in the
same order** (``np.dot`` where filterpy calls ``dot``, its inverse where it inverts), so the
doubles are filterpy's and a run log is byte for byte what it was with filterpy:

* :func:`ekf_update` -- ``ExtendedKalmanFilter.update`` (``filterpy/kalman/EKF.py``),
  whose ``S`` is inverted by ``scipy.linalg.inv`` (LAPACK getrf + getri; numpy's inverse,
  gesv against the identity, differs in the last bits);
* :func:`kf_predict`, :func:`kf_update` -- ``KalmanFilter.predict`` / ``update``
  (``filterpy/kalman/kalman_filter.py``), which inverts with ``numpy.linalg.inv``.

What filterpy keeps besides (``x_prior``, ``P_post``, ``z``, the likelihood) nothing here
reads, so it is not kept.
"""

from __future__ import annotations

import numpy as np


class KalmanState:
    """What a filter holds between its steps: the state ``x`` (1-D) and its covariance ``P``.

    The attributes the estimator reads of the filterpy object it replaces; the equations
    are the functions of this module.
    """

    __slots__ = ("x", "P")

    def __init__(self, dim: int) -> None:
        # filterpy's ExtendedKalmanFilter / KalmanFilter start at x = 0, P = I; every owner sets both.
        self.x = np.zeros(dim)
        self.P = np.eye(dim)


def ekf_update(x: np.ndarray, P: np.ndarray, z: np.ndarray, H: np.ndarray, hx: np.ndarray, R: np.ndarray,
               residual, eye: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """filterpy's ``ExtendedKalmanFilter.update`` with ``H`` and ``h(x)`` evaluated by the caller.

    ``K = P H^T (H P H^T + R)^-1``, ``x' = x + K residual(z, h(x))``,
    ``P' = (I - K H) P (I - K H)^T + K R K^T`` (the Joseph form). ``eye`` is the identity of
    ``P``'s size (filterpy's ``_I``). Returns the new ``(x, P)``.
    """
    import scipy.linalg  # filterpy's EKF inverts with scipy's (see the module docstring); cached after the first

    dot = np.dot
    PHT = dot(P, H.T)
    S = dot(H, PHT) + R
    SI = scipy.linalg.inv(S)
    K = PHT.dot(SI)
    y = residual(z, hx)
    x = x + dot(K, y)
    I_KH = eye - dot(K, H)
    return x, dot(I_KH, P).dot(I_KH.T) + dot(K, R).dot(K.T)


def kf_predict(x: np.ndarray, P: np.ndarray, F: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """filterpy's ``KalmanFilter.predict`` without a control input: ``x' = F x``, ``P' = F P F^T + Q``.

    filterpy multiplies ``F P F^T`` by its fading-memory factor, 1.0 unless set; times 1.0 is
    exact in IEEE arithmetic, so it is left out. Returns the new ``(x, P)``.
    """
    dot = np.dot
    return dot(F, x), dot(dot(F, P), F.T) + Q


def kf_update(x: np.ndarray, P: np.ndarray, z: np.ndarray, H: np.ndarray, R: np.ndarray,
              eye: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """filterpy's ``KalmanFilter.update`` with ``H`` and ``R`` given: ``y = z - H x``, then as :func:`ekf_update`.

    (filterpy inverts ``S`` with ``numpy.linalg.inv`` here.) Returns the new ``(x, P)``.
    """
    dot = np.dot
    y = z - dot(H, x)
    PHT = dot(P, H.T)
    S = dot(H, PHT) + R
    SI = np.linalg.inv(S)
    K = dot(PHT, SI)
    x = x + dot(K, y)
    I_KH = eye - dot(K, H)
    return x, dot(dot(I_KH, P), I_KH.T) + dot(dot(K, R), K.T)
