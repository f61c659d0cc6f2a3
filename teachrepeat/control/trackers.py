"""Path-tracking laws behind ``repeat --tracker``: each maps the estimate and the path to an articulation target.

Each tracker is a small object with its parameters validated once, at
construction, and a pure ``articulation_rad`` method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from teachrepeat.control.pursuit import goal_in_rover, modified_goal_left_m, paper_articulation_rad
from teachrepeat.errors import TeachRepeatError
from teachrepeat.path import Projection, TaughtPath, point_at


@dataclass(frozen=True)
class TrackInput:
    """What a tracker sees at one control tick, at the reference point."""

    easting_m: float
    northing_m: float
    heading_rad: float
    speed_mps: float
    articulation_rad: float
    projection: Projection


@dataclass(frozen=True)
class TrackOutput:
    articulation_rad: float
    goal_e: float
    goal_n: float


@dataclass(frozen=True)
class PaperPursuit:
    """The paper's modified pure pursuit: goal at look-ahead L along the path, Eq. 12 then Eq. 10.

    ``k = 0`` is plain pure pursuit (the paper's preliminary test 3, which never converged).
    """

    lookahead_m: float
    k: float
    half_length_m: float
    max_articulation_rad: float

    def __post_init__(self) -> None:
        if not self.lookahead_m > 0:
            raise TeachRepeatError(f"look-ahead must be > 0 m, got {self.lookahead_m}")
        if self.k < 0:
            raise TeachRepeatError(f"K must be >= 0, got {self.k}")

    def articulation_rad(self, inp: TrackInput, path: TaughtPath) -> TrackOutput:
        ge, gn, _ = point_at(path, inp.projection.s_m + self.lookahead_m)
        _, left = goal_in_rover(inp.easting_m, inp.northing_m, inp.heading_rad, ge, gn)
        # Pe: the path relative to the rover, positive when the path is to the left,
        # i.e. minus the rover's signed cross-track error (positive left of path).
        pe = -inp.projection.cross_track_m
        x = modified_goal_left_m(left, pe, self.k)
        gamma = paper_articulation_rad(x, self.lookahead_m, self.half_length_m, self.max_articulation_rad)
        return TrackOutput(gamma, ge, gn)


TRACKERS = ("paper", "pure-pursuit")


def make_tracker(name: str, profile, lookahead_m: float | None = None, k: float | None = None):
    """Build a tracker from its name and the profile, options overriding the profile."""
    c, r = profile.control, profile.rover
    L = c.lookahead_m if lookahead_m is None else lookahead_m
    half = 0.5 * (r.front_hinge_to_axle_m + r.rear_hinge_to_axle_m)
    gmax = math.radians(r.max_articulation_deg)
    if name == "paper":
        return PaperPursuit(L, c.k_path_error if k is None else k, half, gmax)
    if name == "pure-pursuit":
        return PaperPursuit(L, 0.0, half, gmax)
    raise TeachRepeatError(f"unknown tracker {name!r}; choose one of {', '.join(TRACKERS)}")
