"""The paper's modified pure pursuit for a centre-articulated rover (Eq. 4, 5, 10, 12). Pure.

Frames: ``goal_in_rover`` is (forward_m, left_m) in the front body's frame at
the reference point. Articulation is positive LEFT.
"""

from __future__ import annotations

import math

import numpy as np


def goal_in_rover(easting_m: float, northing_m: float, heading_rad: float, goal_e: float, goal_n: float) -> tuple[float, float]:
    """A world point in the rover frame: (forward_m, left_m)."""
    dx, dy = goal_e - easting_m, goal_n - northing_m
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return c * dx + s * dy, -s * dx + c * dy


def pursuit_curvature_1pm(goal_left_m: float, lookahead_m: float) -> float:
    """Eq. 5: C = 2x / L^2, x the goal's lateral offset (positive left)."""
    return 2.0 * goal_left_m / (lookahead_m * lookahead_m)


def articulation_for_curvature_rad(curvature_1pm: float, half_length_m: float) -> float:
    """Articulation that turns on a given curvature, for l1 = l2 = Lf (Eq. 8 corrected).

    r = Lf / tan(gamma/2)  =>  gamma = 2 atan(Lf C).
    """
    return 2.0 * math.atan(half_length_m * curvature_1pm)


def turning_radius_front_m(gamma_rad: float, l1_m: float, l2_m: float) -> float:
    """Eq. 7: radius of the front axle centre, r1 = (l1 cos g + l2) / sin g (inf when straight)."""
    s = math.sin(gamma_rad)
    return math.inf if abs(s) < 1e-12 else (l1_m * math.cos(gamma_rad) + l2_m) / s


def turning_radius_rear_m(gamma_rad: float, l1_m: float, l2_m: float) -> float:
    """Eq. 7: radius of the rear axle centre, r2 = (l2 cos g + l1) / sin g."""
    s = math.sin(gamma_rad)
    return math.inf if abs(s) < 1e-12 else (l2_m * math.cos(gamma_rad) + l1_m) / s


def modified_goal_left_m(goal_left_m: float, path_error_m: float, k: float) -> float:
    """Eq. 12: the goal's lateral offset increased by K * Pe.

    ``path_error_m`` is Pe, the signed perpendicular distance from the rover to
    the path measured in the rover's lateral sense (positive: the path lies to
    the rover's left), so the correction always pushes the goal further towards
    the path and small errors still exceed the articulation dead band.
    """
    return goal_left_m + k * path_error_m


def paper_articulation_rad(goal_left_m: float, lookahead_m: float, half_length_m: float, max_articulation_rad: float) -> float:
    """Eq. 10: gamma = 2 atan(2 Lf sin(theta) / L), with sin(theta) = x / L, clamped to the rover's limit."""
    sin_theta = max(-1.0, min(1.0, goal_left_m / lookahead_m))
    gamma = 2.0 * math.atan(2.0 * half_length_m * sin_theta / lookahead_m)
    return max(-max_articulation_rad, min(max_articulation_rad, gamma))


def articulation_for_front_curvature_rad(curvature_1pm: float, l1_m: float, l2_m: float) -> float:
    """Articulation whose steady turn puts the front axle on ``curvature_1pm`` (Eq. 7 inverted).

    From r1 = (l1 cos g + l2)/sin g: kappa (l1 cos g + l2) = sin g. With
    A = kappa l1, B = kappa l2: sin g - A cos g = B, i.e.
    sqrt(1 + A^2) sin(g - atan A) = B, so g = atan(A) + asin(B / sqrt(1 + A^2)).
    For l1 = l2 = Lf this is 2 atan(Lf kappa), the paper's Eq. 8 corrected.
    """
    a, b = curvature_1pm * l1_m, curvature_1pm * l2_m
    r = b / math.sqrt(1.0 + a * a)
    r = max(-1.0, min(1.0, r))
    return math.atan(a) + math.asin(r)


def articulation_for_front_curvature_rad_many(curvature_1pm: np.ndarray, l1_m: float, l2_m: float) -> np.ndarray:
    """:func:`articulation_for_front_curvature_rad` of each curvature, 1/m -> rad, for samples along a path."""
    a, b = curvature_1pm * l1_m, curvature_1pm * l2_m
    return np.arctan(a) + np.arcsin(np.clip(b / np.sqrt(1.0 + a * a), -1.0, 1.0))


def front_curvature_1pm(gamma_rad: float, l1_m: float, l2_m: float) -> float:
    """Steady front-axle curvature at articulation gamma: sin g / (l1 cos g + l2) (1 / Eq. 7)."""
    return math.sin(gamma_rad) / (l1_m * math.cos(gamma_rad) + l2_m)
