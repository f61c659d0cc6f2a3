"""WGS84 <-> UTM (pyproj), zone choice and angle wrapping. Pure: no I/O.

A whole taught path lives in one UTM zone, chosen from its first fix; the
zone is written in every file header so that repeat and report use the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from teachrepeat.errors import InputFileError


@dataclass(frozen=True)
class UtmZone:
    """A UTM zone: number 1-60 and hemisphere ('N' or 'S')."""

    number: int
    hemisphere: str

    @property
    def epsg(self) -> int:
        return (32600 if self.hemisphere == "N" else 32700) + self.number

    def __str__(self) -> str:
        return f"{self.number}{self.hemisphere}"

    @classmethod
    def parse(cls, text: str) -> "UtmZone":
        """Parse ``"17N"`` / ``"33S"``."""
        t = text.strip().upper()
        try:
            number, hemi = int(t[:-1]), t[-1]
        except (ValueError, IndexError):
            raise InputFileError(f"bad UTM zone {text!r} (expected e.g. 17N)") from None
        if not 1 <= number <= 60 or hemi not in "NS":
            raise InputFileError(f"bad UTM zone {text!r} (expected e.g. 17N)")
        return cls(number, hemi)


def utm_zone_for(lat_deg: float, lon_deg: float) -> UtmZone:
    """The standard UTM zone of a point, with the Norway and Svalbard exceptions."""
    if not (-80.0 <= lat_deg <= 84.0):
        raise InputFileError(f"latitude {lat_deg:.6f} is outside UTM's -80..84 degrees")
    if not (-180.0 <= lon_deg <= 180.0):
        raise InputFileError(f"longitude {lon_deg:.6f} is outside -180..180 degrees")
    number = int((lon_deg + 180.0) // 6.0) % 60 + 1
    if 56.0 <= lat_deg < 64.0 and 3.0 <= lon_deg < 12.0:
        number = 32
    elif 72.0 <= lat_deg < 84.0 and lon_deg >= 0.0:
        for lo, hi, z in ((0.0, 9.0, 31), (9.0, 21.0, 33), (21.0, 33.0, 35), (33.0, 42.0, 37)):
            if lo <= lon_deg < hi:
                number = z
    return UtmZone(number, "N" if lat_deg >= 0.0 else "S")


@lru_cache(maxsize=8)
def _transformers(epsg: int):
    from pyproj import Transformer  # heavy: imported on first use only

    fwd = Transformer.from_crs(4326, epsg, always_xy=True)
    inv = Transformer.from_crs(epsg, 4326, always_xy=True)
    return fwd, inv


def to_utm(lat_deg, lon_deg, zone: UtmZone):
    """WGS84 degrees to (easting_m, northing_m) in ``zone``; scalars or arrays."""
    fwd, _ = _transformers(zone.epsg)
    e, n = fwd.transform(lon_deg, lat_deg)
    return e, n


def from_utm(easting_m, northing_m, zone: UtmZone):
    """(easting_m, northing_m) in ``zone`` to WGS84 (lat_deg, lon_deg)."""
    _, inv = _transformers(zone.epsg)
    lon, lat = inv.transform(easting_m, northing_m)
    return lat, lon


#: What a UTM coordinate in metres can be: easting within the zone's 1000 km (false easting
#: 500 km), northing from the equator (or, south, from 10 000 km false northing) to the pole.
UTM_EASTING_RANGE_M = (0.0, 1_000_000.0)
UTM_NORTHING_RANGE_M = (0.0, 10_000_000.0)


def utm_plausible(easting_m, northing_m):
    """Where a pair read from a file can be a UTM position at all: finite and in the zone's ranges.

    A run log's cell of 1e300 (a damaged file) is finite; reaching the projection it crashed
    ``report`` and gave ``export`` infinite coordinates.
    """
    e = np.asarray(easting_m, dtype=float)
    n = np.asarray(northing_m, dtype=float)
    with np.errstate(invalid="ignore"):
        return ((e >= UTM_EASTING_RANGE_M[0]) & (e <= UTM_EASTING_RANGE_M[1])
                & (n >= UTM_NORTHING_RANGE_M[0]) & (n <= UTM_NORTHING_RANGE_M[1]))


#: pi and the wrap's period, for :func:`wrap_pi` written out on floats in the 50 Hz code (the same doubles:
#: ``2.0 * math.pi`` is one correctly rounded product, whenever it is made).
PI = math.pi
TWO_PI = 2.0 * math.pi


def wrap_pi(angle_rad):
    """Wrap an angle (or array) to [-pi, pi)."""
    return (np.asarray(angle_rad) + math.pi) % (2.0 * math.pi) - math.pi if isinstance(angle_rad, np.ndarray) \
        else (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def heading_from_course_deg(course_deg: float) -> float:
    """Compass course (degrees clockwise from north) to ENU yaw (rad, CCW from east)."""
    return wrap_pi(math.radians(90.0 - course_deg))


def course_deg_from_heading(heading_rad: float) -> float:
    """ENU yaw (rad, CCW from east) to compass course (degrees clockwise from north, 0..360)."""
    return (90.0 - math.degrees(heading_rad)) % 360.0
