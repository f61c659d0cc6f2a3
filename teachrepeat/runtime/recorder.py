"""The recorder behind ``teachrepeat record``: GNSS bytes in, waypoint rows out.

One row per accepted GGA, appended, flushed and fsync'd as soon as its epoch
is complete, so a power cut or kill -9 loses no accepted fix. An epoch is
complete when what this receiver sends after its GGA (learned from the
stream: an RMC, a VTG, or nothing when it sends them before) has come, or
the next epoch has begun; speed and course from its RMC/VTG go in the row.

A row is written only after four gates, so ``spline`` never gets a teach it
must refuse (docs/design.md §8.2):

1. the reader's checks (devices/nmea.py): no value out of its physical range,
   no replayed epoch, each time judged on the host's clock at its arrival;
2. the same epoch's RMC, where the receiver sends one: one solution in two
   sentences, so a void status, another position or another time in its
   place refuses the GGA (a bit flip the checksum cannot see, issue 27);
3. the fix quality (``min_quality``);
4. a jump check here: a fix farther from the last kept one than the rover can
   have driven since (:func:`plausible_step`) is refused. A flipped E/W or N/S letter, which the checksum
   and the ranges cannot see, puts a fix hundreds or thousands of kilometres away.

The first fix has no last one to be checked against, so it is held back until
a later fix agrees with it; a bad first fix is then dropped, rather than
ending the recording or becoming the anchor every good fix is refused against.
A recording that keeps no row at all ends with :class:`NothingRecorded`
(exit 1, the reason in one line) once its file is closed. A waypoint file
that cannot be written (disk full) ends the recording at once with
:class:`~teachrepeat.errors.WriteFailed` (exit 2), the rows before it intact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from teachrepeat.devices.nmea import FixQuality, GnssFix, GnssMotion, NmeaReader, seconds_of_day
from teachrepeat.devices.ntrip import base_from_gga
from teachrepeat.errors import DeviceError, StoppedError, WriteFailed
from teachrepeat.geo import UtmZone, to_utm, utm_zone_for
from teachrepeat.live.status import STATUS_PERIOD_S, TeachWatch
from teachrepeat.logs import WAYPOINT_COLUMNS, WAYPOINT_UNITS, CsvWriter, provenance
from teachrepeat.runtime.signals import deferred, how_interrupted
from teachrepeat.runtime.ports import ByteSource, Clock

#: Fastest a teach is driven, m/s: a walking-speed rover, or a car (nl2008u.log: 5 m/s), with margin.
JUMP_SPEED_MPS = 15.0
#: Scatter a fix may add to the distance driven, m: DGPS fixes of nmea-rtk.log move 1.4 m in 0.1 s
#: while the receiver stands; a single fix's multipath some metres more.
JUMP_SLACK_M = 5.0
#: Mutually contradicting first fixes held while waiting for one to be confirmed.
MAX_CANDIDATES = 4
_EARTH_RADIUS_M = 6_371_008.8  # mean radius (IUGG): plenty for a plausibility check


def ground_distance_m(lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float) -> float:
    """Great-circle distance on the mean sphere (haversine), m: needs no UTM zone, so fixes in two zones compare."""
    p1, p2 = math.radians(lat1_deg), math.radians(lat2_deg)
    h = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2_deg - lon1_deg) / 2) ** 2
    return 2.0 * _EARTH_RADIUS_M * math.asin(min(1.0, math.sqrt(h)))


def plausible_step(distance_m: float, elapsed_s: float | None, period_s: float) -> bool:
    """True when a rover can have moved ``distance_m`` in ``elapsed_s`` (at least one receiver period).

    ``elapsed_s`` None (a time missing) counts as one period. Allowed:
    ``JUMP_SPEED_MPS * max(elapsed, period) + JUMP_SLACK_M``; e.g. at 5 Hz 8 m
    between consecutive fixes, 20 m after a second's gap.
    """
    elapsed = period_s if elapsed_s is None else max(elapsed_s, period_s)
    return distance_m <= JUMP_SPEED_MPS * elapsed + JUMP_SLACK_M


def elapsed_s(earlier_utc: str, later_utc: str) -> float | None:
    """Seconds from one ``hhmmss.ss`` to another, across midnight either way (in [-12 h, 12 h)); None when
    either is missing. Negative when the receiver stepped its clock back: no time for the rover to move."""
    a, b = seconds_of_day(earlier_utc), seconds_of_day(later_utc)
    if a is None or b is None:
        return None
    return (b - a + 43200.0) % 86400.0 - 43200.0


@dataclass
class RecordCounts:
    """What a recording saw, fix by fix and sentence by sentence (:attr:`RecordSummary.counts`)."""

    fixes_seen: int = 0
    accepted: int = 0
    rejected_quality: int = 0
    rejected_jump: int = 0
    rejected_mismatch: int = 0  # GGAs their own epoch's RMC contradicts (time, position or a void status)
    skipped_spacing: int = 0
    bad_sentences: int = 0
    bad_detail: str = ""  # the reader's drop counters, e.g. "46 bad checksum, 1 out of range (lat_deg 1)"
    other_sentences: int = 0
    best_quality: FixQuality | None = None


def _count(name: str) -> property:
    """``RecordSummary.<name>``: its counts' ``<name>``, read only (the recorder counts on ``counts``)."""
    return property(lambda self: getattr(self.counts, name), doc=f"``counts.{name}``")


@dataclass
class RecordSummary:
    """What a recording saw and kept; ``line`` is the one-line summary.

    ``counts`` holds what it saw (:class:`RecordCounts`), each also read as ``summary.<count>``;
    the other fields say how it ended and where it wrote.
    """

    counts: RecordCounts = field(default_factory=RecordCounts)
    min_quality: str = ""
    duration_s: float = 0.0
    ended_by: str = ""
    out_file: str = ""
    zone: str = ""
    device_lost: bool = False  # the receiver went away: the rows are saved, and the exit is 3 (device)
    kept_earlier_file: bool = False  # nothing kept, and the file --force would have replaced is left untouched
    gaps: list = field(default_factory=list)  # :class:`TeachGap` of each gap over spline's limit, in order
    gap_limit_m: float | None = None  # spline's limit the gaps were judged by, m (None: not watched)

    fixes_seen = _count("fixes_seen")
    accepted = _count("accepted")
    rejected_quality = _count("rejected_quality")
    rejected_jump = _count("rejected_jump")
    rejected_mismatch = _count("rejected_mismatch")
    skipped_spacing = _count("skipped_spacing")
    bad_sentences = _count("bad_sentences")
    bad_detail = _count("bad_detail")
    other_sentences = _count("other_sentences")
    best_quality = _count("best_quality")

    @property
    def line(self) -> str:
        bad = f"{self.bad_sentences} bad sentences" + (f" ({self.bad_detail})" if self.bad_detail else "")
        return (f"record: {self.fixes_seen} fixes seen, {self.accepted} accepted, "
                f"{self.rejected_quality} rejected by quality, {self.rejected_jump} refused as jumps, "
                f"{self.rejected_mismatch} contradicted by their epoch's RMC, "
                f"{self.skipped_spacing} closer than min spacing, "
                f"{bad}; ended by {self.ended_by}; "
                # the file's name last, whole: a script (and the user's eye) takes it from the line's end
                + (f"{gaps_text(self.gaps, self.gap_limit_m)}; " if self.gaps else "")
                + f"{self.accepted} rows in {self.out_file}")

    def nothing_kept_reason(self) -> str:
        """Why no row was written, in words an operator can act on."""
        if self.fixes_seen == 0:
            why = f"no GGA fix received ({self.bad_sentences} bad sentences" + (
                f": {self.bad_detail})" if self.bad_detail else ")")
            if self.bad_sentences:
                return why + ": check the baud rate (--baud) and that --gnss is the receiver's port"
            return why + ": is the receiver sending GGA on this port?"
        if self.rejected_quality == self.fixes_seen:
            best = self.best_quality.label if self.best_quality is not None else "none"
            return f"no fix reached --min-quality {self.min_quality}: {self.fixes_seen} seen, best {best}"
        return (f"{self.fixes_seen} fixes seen, {self.rejected_quality} below --min-quality {self.min_quality}, "
                f"{self.rejected_jump} refused as jumps, {self.rejected_mismatch} contradicted by their epoch's RMC, "
                "none confirmed")


@dataclass(frozen=True)
class TeachGap:
    """A stretch of the teach with no kept fix longer than spline's limit: ``length_m`` between the two
    kept fixes either side, opened at ``t_s`` of the teach's clock (its last kept fix before)."""

    length_m: float
    t_s: float

    @property
    def text(self) -> str:
        return f"{self.length_m:.1f} m at {self.t_s:.0f} s"

    @property
    def warning(self) -> str:
        """What the operator is told the moment the gap closes."""
        return f"GNSS gap {self.text}: drive back over it"


def gaps_text(gaps, limit_m: float | None) -> str:
    """The summary's list of gaps: ``1 GNSS gap over 3 m: 11.9 m at 4 s (teach it again: record --patch)``."""
    over = f" over {limit_m:g} m" if limit_m is not None else ""
    return (f"{len(gaps)} GNSS gap{'s' if len(gaps) > 1 else ''}{over}: " + ", ".join(g.text for g in gaps)
            + " (teach it again: record --patch)")


class _GapWatch:
    """Gaps in the teach as they open: a kept fix farther than ``limit_m`` from the last kept one.

    ``now_s`` is the teach's clock as the recorder reads (set by :func:`record`); each gap goes to
    ``gaps`` (the summary's) at once, so the live view warns while the teach can still be mended.
    """

    def __init__(self, limit_m: float | None, gaps: list) -> None:
        self.limit_m = limit_m
        self.gaps = gaps
        self.now_s = 0.0

    def step(self, distance_m: float, opened_t_s: float) -> None:
        if self.limit_m is not None and distance_m > self.limit_m:
            self.gaps.append(TeachGap(distance_m, opened_t_s))


class NothingRecorded(StoppedError):
    """A recording ended with no waypoint kept: exit 1, after the (header-only) file is closed."""

    def __init__(self, summary: RecordSummary) -> None:
        self.summary = summary
        left = ("was left as it was (an earlier file: --force replaces it only with a teach that keeps a waypoint)"
                if summary.kept_earlier_file else "holds the header only")
        super().__init__(f"record: no waypoint kept ({summary.nothing_kept_reason()}); ended by {summary.ended_by}; "
                         f"{summary.out_file} {left}")


@dataclass
class _Held:
    """A kept fix: its row (written, or waiting for its epoch's speed and course) and where it is."""

    fix: GnssFix
    zone: UtmZone
    easting_m: float
    northing_m: float
    row: dict = field(default_factory=dict)
    t_s: float = 0.0  # the teach's clock when it was read


@dataclass
class _Awaited:
    """A GGA waiting for the rest of its epoch (the RMC and VTG this receiver sends after its GGA)."""

    fix: GnssFix
    kinds: set = field(default_factory=set)  # "RMC", "VTG": what of its epoch has come since
    rmc: GnssMotion | None = None
    vtg: GnssMotion | None = None


class _EpochAssembler:
    """Each GGA with its own epoch's RMC and VTG, handed to ``judge`` once the epoch is complete.

    Receivers differ in order: Trimble sends GGA then RMC, u-blox RMC, VTG then GGA. Motion
    seen before a GGA belongs to it if its time matches (VTG carries no time: it belongs to
    the epoch it sits in). A GGA is judged once its epoch is complete: the kinds this receiver
    sends after its GGA (learned from the stream: None until one epoch has been seen whole)
    have come, or the next epoch has begun. Its row is then written at once, so kill -9 loses
    no accepted fix (issue 27), and a GGA its own RMC contradicts is never written: an RMC of
    another time where this epoch's belongs goes to ``contradicted`` instead.
    """

    def __init__(self, judge: Callable[[_Awaited], None], contradicted: Callable[[_Awaited], None]) -> None:
        self.judge = judge
        self.contradicted = contradicted
        self.motion_since_fix: GnssMotion | None = None
        self.awaited: _Awaited | None = None
        self.after_kinds: set | None = None
        self.last_judged: GnssFix | None = None  # the last GGA judged, for an RMC that comes after its epoch closed

    def _judge(self, aw: _Awaited) -> None:
        self.last_judged = aw.fix
        self.judge(aw)

    def on_fix(self, fix: GnssFix) -> None:
        """A GGA came (the epoch before it closed first, :meth:`close`): awaited, or judged at once."""
        early, self.motion_since_fix = self.motion_since_fix, None
        if early is not None and early.time_utc and early.time_utc != fix.time_utc:
            early = None  # another epoch's RMC
        aw = _Awaited(fix)
        if early is not None:  # this receiver sends its motion before its GGA (u-blox: RMC, VTG, GGA)
            setattr(aw, "rmc" if early.time_utc else "vtg", early)
        if fix.time_utc and (self.after_kinds is None or self.after_kinds):
            self.awaited = aw  # judged when the rest of its epoch has come
        else:
            self._judge(aw)

    def on_motion(self, m: GnssMotion) -> None:
        """An RMC or VTG came: it completes the awaited GGA's epoch, contradicts it, or belongs to the next."""
        aw = self.awaited
        kind = "RMC" if m.time_utc else "VTG"
        last = self.last_judged
        late = kind == "RMC" and last is not None and m.time_utc == last.time_utc
        if aw is None:
            if late and self.after_kinds is not None:
                self.after_kinds.add("RMC")  # its RMC was lost once: this receiver does send one after its GGA
            elif m.time_utc or self.motion_since_fix is None or not self.motion_since_fix.time_utc:
                self.motion_since_fix = m
            return
        if late:
            return  # the judged epoch's RMC, come after the next GGA (the reader held both while their time was in doubt)
        if kind == "VTG":
            aw.kinds.add("VTG")
            aw.vtg = aw.vtg or m
        elif m.time_utc == aw.fix.time_utc:
            aw.kinds.add("RMC")
            aw.rmc = m
        elif self.after_kinds is not None and "RMC" in self.after_kinds and "RMC" not in aw.kinds:
            # Where this epoch's RMC belongs came an RMC of another time: one of the two times is
            # wrong, and a GGA whose time is in doubt is not a waypoint (a flipped bit of its time).
            self.awaited = None
            self.contradicted(aw)
            self.last_judged = aw.fix
            self.motion_since_fix = m
            return
        else:
            self.close()  # the next epoch has begun
            self.motion_since_fix = m
            return
        if self.after_kinds is not None and self.after_kinds <= aw.kinds:
            self.awaited = None
            self._judge(aw)

    def close(self) -> None:
        """The awaited GGA's epoch is over (the next has begun): learn what this receiver sends after a GGA; judge it."""
        aw, self.awaited = self.awaited, None
        if aw is None:
            return
        self.after_kinds = set(aw.kinds) if self.after_kinds is None else self.after_kinds | aw.kinds
        self._judge(aw)


@dataclass
class _ReceiverSays:
    """What the waypoint header tells of the receiver and its corrections, gathered as the teach runs."""

    identity: list = field(default_factory=list)  # the reader's receiver banner lines (set by record())
    base: Callable | None = None  # the rig's base station now (RTCM 1005/1006), or None (set by record())
    gga_station: str = ""  # the reference station id of the last differential GGA ("" when none sent)
    corrections: Callable | None = None  # gga_age_seen -> CorrectionsLink (the rig's; set by record())
    gga_age_seen: bool = False  # a GGA has given an age of differential: corrections reach the receiver
    receiver_date: str = ""  # the last RMC's UTC date, DDMMYY ("" before one)


class _Recorder:
    def __init__(self, out_file: str, min_quality: str, min_spacing_m: float, zone: UtmZone | None,
                 period_s: float, gap_limit_m: float | None = None) -> None:
        self.out_file = out_file
        self.min_quality = FixQuality.from_name(min_quality)
        self.min_spacing_m = min_spacing_m
        self.given_zone = zone
        self.zone = zone
        self.period_s = period_s
        self.writer: CsvWriter | None = None
        self.candidates: list[_Held] = []  # first fixes not yet confirmed by a later one
        self.anchor: _Held | None = None  # the last kept fix: jumps and spacing are measured from it
        self.epochs = _EpochAssembler(self._judge, self._contradicted)  # each GGA with its epoch's RMC and VTG
        self.summary = RecordSummary(out_file=out_file, min_quality=self.min_quality.label, gap_limit_m=gap_limit_m)
        self.gap_watch = _GapWatch(gap_limit_m, self.summary.gaps)
        self.said = _ReceiverSays()  # what the header tells of the receiver and its corrections

    def _open_file(self) -> None:
        meta = {"utm_zone": str(self.zone), **provenance(), "min_quality": self.min_quality.label,
                "min_spacing_m": f"{self.min_spacing_m:g}", "units": WAYPOINT_UNITS}
        said = self.said
        if said.identity:  # what the receiver said of itself (TXT banner), when it did
            meta = {**meta, "receiver": "; ".join(said.identity)}
        # The base is read here, at the first kept fix, and not waited for: a receiver gives no
        # RTK fix before it has the base's RTCM 1005/1006, which passes the relay's watch first.
        # A teach below RTK with no 1005 yet falls back to GGA's station id; no base, no line.
        base = said.base() if said.base is not None else None
        if base is None:
            base = base_from_gga(said.gga_station)
        if base is not None:
            meta = {**meta, "base_station": base.header_text()}
        if said.corrections is not None:  # the caster and mountpoint (never the user or password), a radio, none
            meta = {**meta, "corrections": said.corrections(said.gga_age_seen).source}
        if said.receiver_date:  # the day of time_utc, as the receiver has it (RMC), not the host's clock
            d = said.receiver_date
            meta = {**meta, "receiver_date_utc": f"20{d[4:6]}-{d[2:4]}-{d[0:2]}"}
        self.writer = CsvWriter(self.out_file, "waypoints", WAYPOINT_COLUMNS, meta, fsync=True)

    def _hold(self, fix: GnssFix, zone: UtmZone, motions) -> _Held:
        e, n = to_utm(fix.lat_deg, fix.lon_deg, zone)
        held = _Held(fix, zone, e, n, {
            "time_utc": fix.time_utc, "lat_deg": round(fix.lat_deg, 10), "lon_deg": round(fix.lon_deg, 10),
            "alt_m": fix.alt_m, "fix_quality": fix.fix_quality, "num_sats": fix.num_sats, "hdop": fix.hdop,
            "easting_m": round(e, 4), "northing_m": round(n, 4)}, self.gap_watch.now_s)
        for m in motions:  # the epoch's RMC first: its speed and course win over a VTG's
            if m is not None:
                _attach(held.row, m)
        return held

    def _plausible(self, kept: _Held, fix: GnssFix) -> bool:
        # The receiver's elapsed time, which the reader has already judged on the host's clock (a time
        # far ahead of it is held until the next epoch confirms it); not the host's own elapsed time,
        # since a receiver log replayed through a pty comes faster than it was recorded, gaps and all.
        d = ground_distance_m(kept.fix.lat_deg, kept.fix.lon_deg, fix.lat_deg, fix.lon_deg)
        return plausible_step(d, elapsed_s(kept.fix.time_utc, fix.time_utc), self.period_s)

    def on_fix(self, fix: GnssFix) -> None:
        """A GGA came: judge the epoch before it, then this one when its epoch is complete."""
        self.epochs.close()
        s = self.summary.counts
        s.fixes_seen += 1
        if not math.isnan(fix.diff_age_s):
            self.said.gga_age_seen = True
        if fix.diff_station and fix.fix_quality in (FixQuality.DGPS, FixQuality.RTK_FLOAT, FixQuality.RTK_FIXED):
            self.said.gga_station = fix.diff_station
        if s.best_quality is None or fix.fix_quality.rank > s.best_quality.rank:
            s.best_quality = fix.fix_quality
        self.epochs.on_fix(fix)

    def on_motion(self, m: GnssMotion) -> None:
        """An RMC or VTG came: it completes the awaited GGA's epoch, contradicts it, or belongs to the next."""
        if m.date_ddmmyy:
            self.said.receiver_date = m.date_ddmmyy
        self.epochs.on_motion(m)

    def _contradicted(self, aw: _Awaited) -> None:
        """The awaited GGA's epoch brought an RMC of another time: the GGA is no waypoint."""
        self.summary.counts.rejected_mismatch += 1

    def _judge(self, aw: _Awaited) -> None:
        """One GGA with its epoch: the RMC check, quality, the jump gate and spacing; written at once if kept."""
        s, fix = self.summary.counts, aw.fix
        if aw.rmc is not None and fix.has_position and (aw.rmc.status != "A" or not aw.rmc.position_agrees(fix)):
            # One solution, two sentences: a void RMC, or one elsewhere, says this GGA is not what the
            # receiver computed (a flipped digit the checksum cannot see), or the RMC is. Either way
            # the epoch is in doubt, and the teach loses one waypoint rather than gains a wrong one.
            s.rejected_mismatch += 1
            return
        if not fix.has_position or not fix.fix_quality.accepts(self.min_quality):
            s.rejected_quality += 1
            return
        motions = (aw.rmc, aw.vtg)
        if self.anchor is None:
            agreeing = next((c for c in reversed(self.candidates) if self._plausible(c, fix)), None)
            if agreeing is None:
                self.candidates.append(self._hold(fix, self.given_zone or utm_zone_for(fix.lat_deg, fix.lon_deg),
                                                  motions))
                if len(self.candidates) > MAX_CANDIDATES:
                    self.candidates.pop(0)
                    s.rejected_jump += 1
                return
            s.rejected_jump += len(self.candidates) - 1  # the first fixes it contradicts
            self.candidates = []
            self.zone = agreeing.zone
            self.anchor = agreeing
            self._write(agreeing.row)
        elif not self._plausible(self.anchor, fix):
            s.rejected_jump += 1
            return
        e, n = to_utm(fix.lat_deg, fix.lon_deg, self.zone)
        step_m = math.hypot(e - self.anchor.easting_m, n - self.anchor.northing_m)
        if self.min_spacing_m > 0 and step_m < self.min_spacing_m:
            s.skipped_spacing += 1
            return
        self.gap_watch.step(step_m, self.anchor.t_s)
        self.anchor = self._hold(fix, self.zone, motions)
        self._write(self.anchor.row)

    def _write(self, row: dict) -> None:
        if self.writer is None:
            self._open_file()
        with deferred():  # written and counted together, whatever signal comes
            self.writer.write(row)
            self.summary.counts.accepted += 1

    def abandon(self) -> None:
        """After a failed write: close the file as it is (its complete rows), writing nothing more."""
        if self.writer is not None:
            self.writer.close()

    def close(self) -> None:
        with deferred():  # judged once: never again by a second close after a signal
            self.epochs.close()
        if self.anchor is None and self.candidates:
            if len(self.candidates) == 1 and self.summary.rejected_jump == 0:
                # One fix, and nothing ever contradicted it: keep it, as every accepted fix is kept.
                self.zone = self.candidates[0].zone
                self._write(self.candidates[0].row)
            else:
                self.summary.counts.rejected_jump += len(self.candidates)
            self.candidates = []
        if self.writer is None:  # nothing accepted
            if Path(self.out_file).exists():
                # `record --force` over an earlier teach: a teach that kept nothing (no RTK yet,
                # the wrong port) must not wipe the good one. The file is replaced at the first kept fix.
                self.summary.kept_earlier_file = True
                return
            self._open_file()  # still leave a valid, empty file
        self.writer.close()


def _attach(row: dict, m: GnssMotion) -> None:
    """Speed and course of the row's epoch, unless an earlier sentence of it gave them."""
    if not math.isnan(m.speed_mps) and "speed_mps" not in row:
        row["speed_mps"] = round(m.speed_mps, 4)
    if not math.isnan(m.course_deg) and "course_deg" not in row:
        row["course_deg"] = m.course_deg


def _corrections_now(rec: _Recorder, age_s: Callable | None) -> tuple:
    """The corrections' link and (the NTRIP relay's) age for the teach's snapshot; (None, None) unknown."""
    said = rec.said
    link = said.corrections(said.gga_age_seen) if said.corrections is not None else None
    return link, (age_s() if age_s is not None else None)


def record(source: ByteSource, clock: Clock, out_file: str, min_quality: str = "rtk-float",
           min_spacing_m: float = 0.03, duration_s: float | None = None, zone: UtmZone | None = None,
           stop_when: Callable[[], bool] | None = None,
           poll_period_s: float = 0.02, gnss_rate_hz: float = 5.0,
           status_sink: Callable | None = None, base: Callable | None = None,
           done_text: str = "end of route", host_clock: bool = True,
           gap_limit_m: float | None = None, corrections: Callable | None = None,
           corrections_age_s: Callable | None = None) -> RecordSummary:
    """Record waypoints from a GNSS byte source until duration, Ctrl-C, the device going, or ``stop_when``.

    Nothing accepted is lost on any of these ends: the awaited GGA is judged (and written if kept)
    and the file closed before returning. ``gnss_rate_hz`` (the profile's
    ``[gnss] rate_hz``) sets the shortest time the jump check allows between fixes.
    ``status_sink`` (the live view) gets a :class:`~teachrepeat.live.status.TeachStatus` every
    0.2 s of ``clock`` and once when the teach ends, ``ended_by`` set.
    ``base`` (the rig's) gives the corrections' base station when known; the waypoint header
    keeps it (``base_station``), else GGA's reference station id, else no line.
    ``done_text`` is what ``stop_when`` ending the teach is called ("ended by ...").
    ``host_clock`` False (a receiver log read from a file, as fast as it reads) judges the
    receiver's times by themselves; True judges each sentence on ``clock`` at its arrival.
    ``corrections`` (``runtime.rig.corrections_link`` on the rig: a GGA's age of differential seen ->
    ``CorrectionsLink``) names the source in the header's ``corrections`` line and in the live view;
    ``corrections_age_s`` (the rig's NTRIP relay's) the age the view shows, else GGA's.
    The header's ``receiver_date_utc`` is the last RMC's date at the first kept fix.
    ``gap_limit_m`` (spline's gap limit): each kept fix farther than it from the last kept one is a
    :class:`TeachGap` in ``summary.gaps`` the moment it comes (the live view warns of it), listed in
    ``summary.line``; None watches no gaps.

    Raises
    ------
    NothingRecorded
        when no row was kept (exit 1), after the file is closed.
    """
    rec = _Recorder(out_file, min_quality, min_spacing_m, zone, 1.0 / gnss_rate_hz, gap_limit_m)
    reader = NmeaReader()
    rec.said.identity = reader.identity
    rec.said.base = base
    rec.said.corrections = corrections
    t = clock.now()
    watch = TeachWatch(rec.min_quality.label, rec.period_s) if status_sink is not None else None
    next_status = t
    failure: WriteFailed | None = None
    try:
        while True:
            if duration_s is not None and clock.now() >= duration_s:
                rec.summary.ended_by = f"--duration {duration_s:g} s"
                break
            if stop_when is not None and stop_when():
                rec.summary.ended_by = done_text
                break
            t += poll_period_s
            clock.sleep_until(t)
            try:
                data = source.read()
            except DeviceError as exc:
                rec.summary.ended_by = f"device gone ({exc})"
                rec.summary.device_lost = True
                break
            rec.gap_watch.now_s = t
            for msg in reader.feed(data, t if host_clock else None):
                if isinstance(msg, GnssFix):
                    rec.on_fix(msg)
                    if watch is not None:
                        watch.on_fix(t, msg, rec.anchor)
                elif isinstance(msg, GnssMotion):
                    rec.on_motion(msg)
                    if watch is not None:
                        watch.on_motion(msg)
            if watch is not None and t + 1e-9 >= next_status:
                next_status = t + STATUS_PERIOD_S
                status_sink(watch.status(t, rec.summary, reader.counts, "", *_corrections_now(rec, corrections_age_s)))
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP, SIGQUIT (runtime/signals.py)
        rec.summary.ended_by = how_interrupted(exc)
    except WriteFailed as exc:
        failure = exc
    finally:
        if failure is None:
            try:
                rec.close()
            except WriteFailed as exc:
                failure = exc
        else:
            rec.abandon()
        seen = rec.summary.counts
        seen.bad_sentences, seen.bad_detail, seen.other_sentences = (reader.counts.bad, reader.counts.breakdown(),
                                                                      reader.counts.other)
        rec.summary.duration_s = clock.now()
        rec.summary.zone = str(rec.zone) if rec.zone else ""
    if watch is not None:
        status_sink(watch.status(clock.now(), rec.summary, reader.counts,
                                 rec.summary.ended_by or ("a failed write" if failure is not None else "an error"),
                                 *_corrections_now(rec, corrections_age_s)))
    if failure is not None:
        raise WriteFailed(f"record: {failure}; {rec.summary.accepted} waypoints were saved before it", failure.errno)
    if rec.summary.accepted == 0:
        raise NothingRecorded(rec.summary)
    return rec.summary
