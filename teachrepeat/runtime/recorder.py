"""The recorder behind ``teachrepeat record``: GNSS bytes in, waypoint rows out.

One row per accepted GGA, appended, flushed and fsync'd as it comes, so a
power cut loses at most the row being written. Speed and course from the
same epoch's RMC/VTG are attached when the receiver sends them (they arrive
just after the GGA, so a row waits for them until the next GGA at most).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from teachrepeat.devices.nmea import GnssFix, GnssMotion, NmeaReader, quality_accepted
from teachrepeat.errors import DeviceError, InputFileError
from teachrepeat.geo import UtmZone, to_utm, utm_zone_for
from teachrepeat.logs import WAYPOINT_COLUMNS, WAYPOINT_UNITS, CsvWriter
from teachrepeat.runtime.ports import ByteSource, Clock


@dataclass
class RecordSummary:
    """What a recording saw and kept; ``line`` is the one-line summary."""

    fixes_seen: int = 0
    accepted: int = 0
    rejected_quality: int = 0
    skipped_spacing: int = 0
    bad_sentences: int = 0
    other_sentences: int = 0
    duration_s: float = 0.0
    ended_by: str = ""
    out_file: str = ""
    zone: str = ""

    @property
    def line(self) -> str:
        return (f"record: {self.fixes_seen} fixes seen, {self.accepted} accepted, "
                f"{self.rejected_quality} rejected by quality, {self.skipped_spacing} closer than min spacing, "
                f"{self.bad_sentences} bad sentences; ended by {self.ended_by}; {self.accepted} rows in {self.out_file}")


class _Recorder:
    def __init__(self, out_file: str, min_quality: str, min_spacing_m: float, zone: UtmZone | None) -> None:
        self.out_file = out_file
        self.min_quality = min_quality
        self.min_spacing_m = min_spacing_m
        self.zone = zone
        self.writer: CsvWriter | None = None
        self.pending: dict | None = None
        self.last_written: tuple[float, float] | None = None
        # Receivers differ in order: Trimble sends GGA then RMC, u-blox RMC, VTG then
        # GGA. Motion seen since the last GGA belongs to the next one if its time
        # matches (VTG carries no time: it belongs to the epoch it sits in).
        self.motion_since_fix: GnssMotion | None = None
        self.summary = RecordSummary(out_file=out_file)

    def _open(self) -> None:
        self.writer = CsvWriter(self.out_file, "waypoints", WAYPOINT_COLUMNS,
                                {"utm_zone": str(self.zone), "units": WAYPOINT_UNITS}, fsync=True)

    def on_fix(self, fix: GnssFix) -> None:
        self.flush_pending()
        self.summary.fixes_seen += 1
        if not fix.has_position or not quality_accepted(fix.fix_quality, self.min_quality):
            self.summary.rejected_quality += 1
            return
        if self.zone is None:
            self.zone = utm_zone_for(fix.lat_deg, fix.lon_deg)
        e, n = to_utm(fix.lat_deg, fix.lon_deg, self.zone)
        if self.last_written is not None and self.min_spacing_m > 0:
            if math.hypot(e - self.last_written[0], n - self.last_written[1]) < self.min_spacing_m:
                self.summary.skipped_spacing += 1
                return
        early = self.motion_since_fix
        self.motion_since_fix = None
        self.pending = {"time_utc": fix.time_utc, "lat_deg": round(fix.lat_deg, 10), "lon_deg": round(fix.lon_deg, 10),
                        "alt_m": fix.alt_m, "fix_quality": fix.fix_quality, "num_sats": fix.num_sats,
                        "hdop": fix.hdop, "easting_m": round(e, 4), "northing_m": round(n, 4)}
        self.last_written = (e, n)
        if early is not None and (not early.time_utc or early.time_utc == fix.time_utc):
            self._attach(early)

    def on_motion(self, m: GnssMotion) -> None:
        if self.pending is not None and m.time_utc and m.time_utc == self.pending["time_utc"]:
            self._attach(m)
        elif self.pending is not None and not m.time_utc and "speed_mps" not in self.pending:
            self._attach(m)
        else:
            if m.time_utc or self.motion_since_fix is None or not self.motion_since_fix.time_utc:
                self.motion_since_fix = m

    def _attach(self, m: GnssMotion) -> None:
        if not math.isnan(m.speed_mps):
            self.pending["speed_mps"] = round(m.speed_mps, 4)
        if not math.isnan(m.course_deg):
            self.pending["course_deg"] = m.course_deg

    def flush_pending(self) -> None:
        if self.pending is None:
            return
        if self.writer is None:
            self._open()
        self.writer.write(self.pending)
        self.summary.accepted += 1
        self.pending = None

    def close(self) -> None:
        self.flush_pending()
        if self.writer is None:  # nothing accepted: still leave a valid, empty file
            self._open()
        self.writer.close()


def record(source: ByteSource, clock: Clock, out_file: str, min_quality: str = "rtk-float",
           min_spacing_m: float = 0.03, duration_s: float | None = None, zone: UtmZone | None = None,
           stop_when: Callable[[], bool] | None = None, progress: Callable[[RecordSummary], None] | None = None,
           poll_period_s: float = 0.02, progress_period_s: float = 5.0) -> RecordSummary:
    """Record waypoints from a GNSS byte source until duration, Ctrl-C, the device going, or ``stop_when``.

    Nothing accepted is lost on any of these ends: the pending row is written
    and the file closed before returning.
    """
    if min_spacing_m < 0:
        raise InputFileError("--min-spacing must be 0 or more metres")
    rec = _Recorder(out_file, min_quality, min_spacing_m, zone)
    reader = NmeaReader()
    t = clock.now()
    next_progress = t + progress_period_s
    try:
        while True:
            if duration_s is not None and clock.now() >= duration_s:
                rec.summary.ended_by = f"--duration {duration_s:g} s"
                break
            if stop_when is not None and stop_when():
                rec.summary.ended_by = "end of route"
                break
            t += poll_period_s
            clock.sleep_until(t)
            try:
                data = source.read()
            except DeviceError as exc:
                rec.summary.ended_by = f"device gone ({exc})"
                break
            for msg in reader.feed(data):
                if isinstance(msg, GnssFix):
                    rec.on_fix(msg)
                elif isinstance(msg, GnssMotion):
                    rec.on_motion(msg)
            if progress is not None and clock.now() >= next_progress:
                next_progress += progress_period_s
                rec.summary.bad_sentences = reader.counts.bad
                progress(rec.summary)
    except KeyboardInterrupt:
        rec.summary.ended_by = "Ctrl-C"
    finally:
        rec.close()
        rec.summary.bad_sentences = reader.counts.bad
        rec.summary.other_sentences = reader.counts.other
        rec.summary.duration_s = clock.now()
        rec.summary.zone = str(rec.zone) if rec.zone else ""
    return rec.summary
