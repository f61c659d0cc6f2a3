"""Routes the simulated person drives when teaching: the paper's field, or a CSV of lat/lon.

The default is the paper's field test (DESIGN §6): an 18.5 m row at Tifton
(31.472985 N, 83.531228 W), a U-turn, and the return row. Rows are 0.9144 m
apart and planted two, skipped two, so the return row is four rows
(3.658 m) over. The rover turns no tighter than about 2.2 m (Eq. 7 at 45
degrees), so a 3.66 m U-turn cannot be a half circle: it is a bulb turn (swing
out the other way first on a 5 m arc, turn on a 3 m arc, swing back in): the
slow articulation cannot reverse abruptly, so the swings are gentler than the turn.
"""

from __future__ import annotations

import math

import numpy as np

from teachrepeat.errors import InputFileError
from teachrepeat.geo import UtmZone, from_utm, to_utm, utm_zone_for

PAPER_FIELD_LAT_DEG = 31.472985
PAPER_FIELD_LON_DEG = -83.531228
ROW_SPACING_M = 0.9144
ROW_LENGTH_M = 18.5


def _arc(x, y, psi, radius_m, angle_rad, step_m):
    """Points along an arc turning by angle (positive left) from pose (x, y, psi)."""
    n = max(2, int(abs(angle_rad) * radius_m / step_m))
    pts = []
    sign = math.copysign(1.0, angle_rad)
    cx, cy = x - sign * radius_m * math.sin(psi), y + sign * radius_m * math.cos(psi)
    for i in range(1, n + 1):
        a = psi + angle_rad * i / n
        pts.append((cx + sign * radius_m * math.sin(a), cy - sign * radius_m * math.cos(a)))
    return pts, psi + angle_rad


class RouteBuilder:
    """A route drawn as straights and arcs, in local metres from (0, 0).

    ``points`` starts at the origin; ``straight`` and ``arc`` (angle positive left)
    append points ``step_m`` apart and carry the heading on.
    """

    def __init__(self, step_m: float, heading_rad: float = math.pi / 2) -> None:
        self.step_m = step_m
        self.psi = heading_rad
        self.points: list[tuple[float, float]] = [(0.0, 0.0)]

    def straight(self, length_m: float) -> "RouteBuilder":
        x, y = self.points[-1]
        for _ in range(int(round(length_m / self.step_m))):
            x, y = x + self.step_m * math.cos(self.psi), y + self.step_m * math.sin(self.psi)
            self.points.append((x, y))
        return self

    def arc(self, radius_m: float, angle_rad: float) -> "RouteBuilder":
        pts, self.psi = _arc(*self.points[-1], self.psi, radius_m, angle_rad, self.step_m)
        self.points += pts
        return self


def bulb_turn(offset_m: float, radius_m: float, swing_radius_m: float, step_m: float = 0.05, right: bool = True):
    """A bulb U-turn from (0,0) heading north, ending heading south ``offset_m`` to the side.

    Swing out by ``alpha`` on ``swing_radius_m`` the other way, turn ``pi + 2 alpha`` on
    ``radius_m``, swing back in by ``alpha``. By symmetry about the big arc's centre,
    offset = 2 ((Rs + R) cos(alpha) - Rs), so cos(alpha) = (offset/2 + Rs) / (Rs + R).
    Returns the points (the first excluded) and alpha.
    """
    c = (offset_m / 2.0 + swing_radius_m) / (swing_radius_m + radius_m)
    if not 0.0 < c <= 1.0:
        raise ValueError("offset too large for a bulb turn of these radii; use a plain U-turn")
    alpha = math.acos(c)
    s = 1.0 if right else -1.0
    p1, psi = _arc(0.0, 0.0, math.pi / 2, swing_radius_m, s * alpha, step_m)
    p2, psi = _arc(*p1[-1], psi, radius_m, -s * (math.pi + 2 * alpha), step_m)
    p3, psi = _arc(*p2[-1], psi, swing_radius_m, s * alpha, step_m)
    return p1 + p2 + p3, alpha


def paper_field_route(step_m: float = 0.1):
    """The default route in UTM metres: (zone, easting_m, northing_m) of the reference path."""
    zone = utm_zone_for(PAPER_FIELD_LAT_DEG, PAPER_FIELD_LON_DEG)
    e0, n0 = to_utm(PAPER_FIELD_LAT_DEG, PAPER_FIELD_LON_DEG, zone)
    pts = [(0.0, y) for y in np.arange(0.0, ROW_LENGTH_M + 1.0, step_m)]  # row-1 and 1 m of headland
    turn, _ = bulb_turn(4 * ROW_SPACING_M, 3.0, 5.0, step_m)
    y_top = pts[-1][1]
    pts += [(x, y + y_top) for x, y in turn]
    x_end, y_end = pts[-1]
    pts += [(x_end, y) for y in np.arange(y_end - step_m, -1e-9, -step_m)]  # row-2 back to the start line
    xy = np.array(pts)
    return zone, e0 + xy[:, 0], n0 + xy[:, 1]


def route_to_latlon(zone: UtmZone, e, n):
    return from_utm(np.asarray(e), np.asarray(n), zone)


def load_route(table) -> tuple[UtmZone, np.ndarray, np.ndarray]:
    """A route from a read CSV table with ``lat_deg`` and ``lon_deg`` (a waypoint file is a route)."""
    lat, lon = table.floats("lat_deg"), table.floats("lon_deg")
    ok = ~(np.isnan(lat) | np.isnan(lon))
    lat, lon = lat[ok], lon[ok]
    if len(lat) < 2:
        raise InputFileError(f"{table.path}: a route needs at least 2 points with lat_deg and lon_deg")
    zone = utm_zone_for(float(lat[0]), float(lon[0]))
    zones = {str(utm_zone_for(float(a), float(b))) for a, b in zip(lat, lon)}
    if len(zones) > 1:
        raise InputFileError(f"{table.path}: route spans UTM zones {', '.join(sorted(zones))}; teach one field per file")
    e, n = to_utm(lat, lon, zone)
    return zone, np.asarray(e, dtype=float), np.asarray(n, dtype=float)


def densify(e: np.ndarray, n: np.ndarray, step_m: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Linear resampling of a polyline at ``step_m``, dropping repeated points."""
    pts = np.column_stack([e, n])
    keep = np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > 1e-3]
    pts = pts[keep]
    if len(pts) < 2:
        raise InputFileError("a route needs at least 2 distinct points")
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s = np.r_[0.0, np.cumsum(seg)]
    si = np.arange(0.0, s[-1], step_m)
    si = np.r_[si, s[-1]] if s[-1] - si[-1] > 1e-6 else si
    return np.interp(si, s, pts[:, 0]), np.interp(si, s, pts[:, 1])
