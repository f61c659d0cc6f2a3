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
  whose ``S`` is inverted by ``scipy.linalg.inv``. numpy's inverse (gesv against the
  identity) differs from it in the last bits, and importing ``scipy.linalg`` costs 27 MiB
  of RSS (scipy's own OpenBLAS, LAPACK wrappers) and 0.1 s: the 2 x 2 inverse is
  scipy's steps on floats (:func:`inv_as_scipy`);
* :func:`kf_predict`, :func:`kf_update` -- ``KalmanFilter.predict`` / ``update``
  (``filterpy/kalman/kalman_filter.py``), which inverts with ``numpy.linalg.inv``.

What filterpy keeps besides (``x_prior``, ``P_post``, ``z``, the likelihood) nothing here
reads, so it is not kept.
"""

from __future__ import annotations

import math

import numpy as np

from teachrepeat.fastnp import dot  # np.dot without its dispatch: the same function, the same doubles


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
    PHT = dot(P, H.T)
    S = dot(H, PHT) + R
    SI = inv_as_scipy(S)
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
    return dot(F, x), dot(dot(F, P), F.T) + Q


def kf_update(x: np.ndarray, P: np.ndarray, z: np.ndarray, H: np.ndarray, R: np.ndarray,
              eye: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """filterpy's ``KalmanFilter.update`` with ``H`` and ``R`` given: ``y = z - H x``, then as :func:`ekf_update`.

    (filterpy inverts ``S`` with ``numpy.linalg.inv`` here.) Returns the new ``(x, P)``.
    """
    y = z - dot(H, x)
    PHT = dot(P, H.T)
    S = dot(H, PHT) + R
    SI = np.linalg.inv(S)
    K = dot(PHT, SI)
    x = x + dot(K, y)
    I_KH = eye - dot(K, H)
    return x, dot(dot(I_KH, P), I_KH.T) + dot(dot(K, R), K.T)


def inv_as_scipy(S: np.ndarray) -> np.ndarray:
    """``scipy.linalg.inv(S)`` of a 2 x 2 matrix by its own steps on floats: the same doubles.

    scipy (1.17) looks at the matrix first: diagonal, it takes reciprocals; triangular, it
    inverts the triangle (LAPACK ``dtrtri``); symmetric, it inverts through the Cholesky factor
    ``S = U^T U`` (``dpotrf``, ``dpotri``); otherwise through ``P L U`` (``dgetrf`` with partial
    pivoting, ``dgetri``). OpenBLAS's unblocked steps for n = 2 multiply by reciprocals and make
    no fused multiply-adds, which is what is written here (``tests/unit/test_estimate_plain.py``
    compares every kind with scipy on 10^4 matrices, to the last bit). Anything else -- another
    size, a non-finite, tiny or huge entry, a zero pivot, a symmetric matrix that is not positive
    definite -- is handed to scipy itself, imported then (its errors are scipy's).
    """
    if S.shape == (2, 2):
        a, b, c, d = S.item(0), S.item(1), S.item(2), S.item(3)
        if all(v == 0.0 or 1e-150 < abs(v) < 1e150 for v in (a, b, c, d)):  # finite, no subnormal pivots
            out = _inv_2x2(a, b, c, d)
            if out is not None:
                return np.array(out)
    import scipy.linalg  # the cases above do not cover: rare, so its import is paid only then

    return scipy.linalg.inv(S)


def _inv_2x2(a: float, b: float, c: float, d: float):
    """:func:`inv_as_scipy`'s cases, as nested lists; None where scipy must decide (a zero pivot, not PD)."""
    if b == 0.0 and c == 0.0:  # diagonal
        return None if a == 0.0 or d == 0.0 else [[1.0 / a, 0.0], [0.0, 1.0 / d]]
    if a == 0.0 or d == 0.0:
        return None if b == 0.0 or c == 0.0 else _inv_lu(a, b, c, d)
    if c == 0.0:  # upper triangular (dtrti2, upper: the column above the diagonal by inv(U11), times -1/u22)
        i11, i22 = 1.0 / a, 1.0 / d
        return [[i11, (i11 * b) * (-i22)], [0.0, i22]]
    if b == 0.0:  # lower triangular (dtrti2, lower: from the last column back)
        i11, i22 = 1.0 / a, 1.0 / d
        return [[i11, 0.0], [(i22 * c) * (-i11), i22]]
    if b == c:  # symmetric: Cholesky, upper (dpotf2, then dtrti2 and dlauu2 for dpotri)
        if a <= 0.0:
            return None
        u11 = math.sqrt(a)
        u12 = b * (1.0 / u11)
        rest = d - u12 * u12
        if rest <= 0.0:
            return None  # not positive definite: scipy goes on to another factorisation
        i11, i22 = 1.0 / u11, 1.0 / math.sqrt(rest)
        a01 = (i11 * u12) * (-i22)
        off = a01 * i22
        return [[i11 * i11 + a01 * a01, off], [off, i22 * i22]]
    return _inv_lu(a, b, c, d)


def _inv_lu(a: float, b: float, c: float, d: float):
    """dgetrf (partial pivoting, the multiplier by the pivot's reciprocal) then dgetri, for 2 x 2."""
    swap = abs(c) > abs(a)  # idamax: the first of equal magnitudes, so no swap on a tie
    if swap:
        a, b, c, d = c, d, a, b
    if a == 0.0:
        return None
    l21 = c * (1.0 / a)
    u22 = d - b * l21
    if u22 == 0.0:
        return None  # singular: scipy's error
    i11, i22 = 1.0 / a, 1.0 / u22
    a01 = (i11 * b) * (-i22)  # inv(U) (dtrti2)
    inv = [[i11 - a01 * l21, a01], [-(l21 * i22), i22]]  # inv(U) inv(L) (dgetri's dgemv), then the column swap
    return [[row[1], row[0]] for row in inv] if swap else inv
