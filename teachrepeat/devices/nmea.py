"""NMEA 0183 reader for GNSS receivers, on pynmeagps (DESIGN §4).

The reader takes bytes from any stream (a serial port, a pseudo-terminal, the
simulated receiver, a log file) in whatever chunks they arrive, frames them
into lines and parses each complete line with pynmeagps. Lines that are not
NMEA, fail their checksum or are of a sentence we do not use are counted and
skipped, never fatal: real receivers interleave vendor sentences
(``$PGLOR`` in ``gpsdf.log``), text banners (``$GNTXT`` in ``nl2008u.log``)
and line noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from teachrepeat.devices.link import LineFramer

#: GGA fix-quality codes (NMEA 0183 v4.1).
QUALITY_NAMES = {0: "none", 1: "single", 2: "dgps", 3: "pps", 4: "rtk-fixed", 5: "rtk-float", 6: "dead-reckoning"}

#: Acceptance order for ``--min-quality``: each level accepts itself and those above.
_RANK = {4: 4, 5: 3, 2: 2, 1: 1}
MIN_QUALITY_RANK = {"rtk-fixed": 4, "rtk-float": 3, "dgps": 2, "single": 1}
QUALITY_CODE = {"rtk-fixed": 4, "rtk-float": 5, "dgps": 2, "single": 1}

KNOT_MPS = 1852.0 / 3600.0


def quality_accepted(fix_quality: int, min_quality: str) -> bool:
    """True when a GGA quality code meets ``min_quality`` (rtk-fixed > rtk-float > dgps > single)."""
    return _RANK.get(fix_quality, 0) >= MIN_QUALITY_RANK[min_quality]


@dataclass(frozen=True)
class GnssFix:
    """One GGA: where the antenna was, and how good the fix is."""

    time_utc: str  # hhmmss.ss as sent
    lat_deg: float
    lon_deg: float
    alt_m: float
    fix_quality: int
    num_sats: int
    hdop: float

    @property
    def has_position(self) -> bool:
        return self.fix_quality > 0 and not math.isnan(self.lat_deg) and not math.isnan(self.lon_deg)


@dataclass(frozen=True)
class GnssMotion:
    """Speed and course over ground from RMC or VTG (course NaN when not sent)."""

    time_utc: str
    speed_mps: float
    course_deg: float


@dataclass(frozen=True)
class GnssErrorStats:
    """GST: the receiver's own 1-sigma error estimate, metres."""

    time_utc: str
    lat_sd_m: float
    lon_sd_m: float
    alt_sd_m: float


@dataclass
class NmeaCounts:
    """What the reader has seen, for the one-line summaries."""

    lines: int = 0
    gga: int = 0
    rmc: int = 0
    vtg: int = 0
    gst: int = 0
    bad_checksum: int = 0
    not_nmea: int = 0
    unparsed: int = 0
    other: int = 0  # valid NMEA we do not use (GSV, GSA, TXT, vendor sentences)

    @property
    def bad(self) -> int:
        return self.bad_checksum + self.not_nmea + self.unparsed


def _time_text(t) -> str:
    if t is None or t == "":
        return ""
    return f"{t.hour:02d}{t.minute:02d}{t.second:02d}.{t.microsecond // 10000:02d}"


def _num(v, default=math.nan) -> float:
    if v is None or v == "":
        return default
    try:
        return float(v)
    except (TypeError, ValueError):
        return default


@dataclass
class NmeaReader:
    """Frames and parses NMEA bytes; call :meth:`feed` with whatever arrived."""

    counts: NmeaCounts = field(default_factory=NmeaCounts)
    _framer: LineFramer = field(default_factory=LineFramer)

    def feed(self, data: bytes) -> list:
        """Parse the complete lines in ``data`` (plus what was held back).

        Returns
        -------
        list of GnssFix | GnssMotion | GnssErrorStats, in arrival order.
        """
        out = []
        for line in self._framer.feed(data):
            msg = self.parse_line(line)
            if msg is not None:
                out.append(msg)
        return out

    def parse_line(self, line: bytes):
        """Parse one line; count it; return a message or None."""
        from pynmeagps import NMEAReader  # imported here: keeps `--help` fast
        from pynmeagps.exceptions import NMEAParseError

        stripped = line.strip()
        if not stripped:
            return None
        self.counts.lines += 1
        if not stripped.startswith(b"$") or b"*" not in stripped:
            self.counts.not_nmea += 1
            return None
        try:
            msg = NMEAReader.parse(stripped + b"\r\n", validate=1)
        except NMEAParseError as exc:
            if "checksum" in str(exc):
                self.counts.bad_checksum += 1
            else:
                self.counts.unparsed += 1
            return None
        except Exception:  # pynmeagps raises assorted errors on mangled fields
            self.counts.unparsed += 1
            return None
        if msg is None:
            self.counts.unparsed += 1
            return None
        ident = getattr(msg, "msgID", "")
        try:
            if ident == "GGA":
                self.counts.gga += 1
                return GnssFix(
                    time_utc=_time_text(getattr(msg, "time", None)),
                    lat_deg=_num(msg.lat), lon_deg=_num(msg.lon), alt_m=_num(msg.alt),
                    fix_quality=int(_num(msg.quality, 0)), num_sats=int(_num(msg.numSV, 0)),
                    hdop=_num(msg.HDOP),
                )
            if ident == "RMC":
                self.counts.rmc += 1
                if getattr(msg, "status", "") != "A":
                    return None
                return GnssMotion(_time_text(getattr(msg, "time", None)),
                                  _num(msg.spd) * KNOT_MPS, _num(msg.cog))
            if ident == "VTG":
                self.counts.vtg += 1
                return GnssMotion("", _num(msg.sogk) / 3.6, _num(msg.cogt))
            if ident == "GST":
                self.counts.gst += 1
                return GnssErrorStats(_time_text(getattr(msg, "time", None)),
                                      _num(msg.stdLat), _num(msg.stdLong), _num(msg.stdAlt))
        except (AttributeError, TypeError, ValueError):
            self.counts.unparsed += 1
            return None
        self.counts.other += 1
        return None


def seconds_of_day(hhmmss: str) -> float | None:
    """``hhmmss.ss`` (as NMEA sends it) to seconds since midnight; None when absent or malformed."""
    if not hhmmss or len(hhmmss) < 6:
        return None
    try:
        return int(hhmmss[0:2]) * 3600.0 + int(hhmmss[2:4]) * 60.0 + float(hhmmss[4:])
    except ValueError:
        return None
