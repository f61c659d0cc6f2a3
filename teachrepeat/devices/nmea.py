"""NMEA 0183 reader for GNSS receivers, on pynmeagps (docs/design.md §4.1), and the one table of fix qualities.

The reader takes bytes from any stream (a serial port, a pseudo-terminal, the
simulated receiver, a log file) in whatever chunks they arrive, frames them
into lines and parses each complete line with pynmeagps (a plain GGA, RMC or
GST, the sentences of every epoch, as pynmeagps would, by :func:`_parse_plain`;
docs/design.md §4.1). Lines that are not
NMEA, fail their checksum or are of a sentence we do not use are counted and
skipped, never fatal: real receivers interleave vendor sentences
(``$PGLOR`` in ``gpsdf.log``), text banners (``$GNTXT`` in ``nl2008u.log``)
and line noise.

A valid checksum proves only that the line was not damaged on the wire, not
that the receiver (or whatever wrote the stream) said something possible. So
every field we use is range-checked here, before anything reaches the
estimator or a file (docs/design.md §8.2): latitude, longitude, fix quality, satellites,
HDOP, altitude, speed, course, the GST sigmas and the UTC time's form; a fix
must have the satellites its solution needs (:data:`MIN_SATS`) and an HDOP in
(0, :data:`MAX_FIX_HDOP`]. And the receiver's time is evidence, not authority
(docs/design.md §8.4): each sentence kind's epoch is judged against the ones
kept before it on the host's clock at its arrival (:class:`_Timeline`), so one
sentence whose time is impossible is refused alone and never shuts out the
ones after it, while a receiver that steps its clock resynchronises without
losing a fix. A sentence that fails is dropped whole and counted by reason in
:class:`NmeaCounts`, never fatal.
"""

from __future__ import annotations

import math
import re
from collections import deque
from dataclasses import dataclass, field
from enum import IntEnum

from teachrepeat.devices.link import LineFramer
from teachrepeat.errors import TeachRepeatError, ValueRefused


def checksum(body: bytes) -> int:
    """NMEA's XOR checksum of the bytes between ``$`` and ``*``.

    The reader checks it in :func:`_parse_plain` or leaves it to pynmeagps; this is for writing
    sentences (the simulated receiver). The controller link does not use it: it uses :func:`teachrepeat.devices.link.crc16`.
    """
    cs = 0
    for b in body:
        cs ^= b
    return cs

KNOT_MPS = 1852.0 / 3600.0


class FixQuality(IntEnum):
    """GGA fix-quality indicator (NMEA 0183 v4.1, GGA field 6): its code, its name and its rank.

    The value is the GGA code, so a member compares and hashes as that int and is
    written to files as it (``str(FixQuality.RTK_FIXED) == "4"``). ``label`` is
    the name ``--min-quality`` and the profile use; ``rank`` orders acceptance:
    rtk-fixed 4 > rtk-float 3 > dgps 2 > single 1. PPS (3, the P(Y)-code
    stand-alone fix) is metre-level with no corrections, like single: rank 1.
    Rank 0 is never accepted, whatever the minimum: no fix, and the three codes
    whose position the receiver did not measure at that epoch (dead reckoning
    extrapolates, manual is typed in, simulation is the receiver's own
    simulator), which must neither steer a rover nor become a waypoint.
    """

    NONE = (0, "none", 0)
    SINGLE = (1, "single", 1)
    DGPS = (2, "dgps", 2)
    PPS = (3, "pps", 1)
    RTK_FIXED = (4, "rtk-fixed", 4)
    RTK_FLOAT = (5, "rtk-float", 3)
    DEAD_RECKONING = (6, "dead-reckoning", 0)
    MANUAL = (7, "manual", 0)
    SIMULATION = (8, "simulation", 0)

    def __new__(cls, code: int, label: str, rank: int) -> "FixQuality":
        member = int.__new__(cls, code)
        member._value_ = code
        member.label = label
        member.rank = rank
        return member

    @property
    def gga_code(self) -> int:
        return int(self)

    @classmethod
    def from_gga(cls, code: int) -> "FixQuality":
        """The member for a GGA quality code; :class:`TeachRepeatError` for a code the standard does not define."""
        try:
            return cls(code)
        except ValueError:
            raise ValueRefused(f"GGA fix quality {code!r} is not a code of NMEA 0183 (0-8)") from None

    @classmethod
    def from_name(cls, name: "str | FixQuality") -> "FixQuality":
        """The member for a ``--min-quality`` / profile name such as ``"rtk-fixed"`` (a member passes through)."""
        if isinstance(name, FixQuality):
            return name
        for q in cls:
            if q.label == name:
                return q
        raise ValueRefused(f"fix quality {name!r} is not one of {', '.join(q.label for q in cls)}")

    @classmethod
    def selectable(cls) -> tuple["FixQuality", ...]:
        """The levels offered as a minimum (``--min-quality``, ``[gnss] min_quality``), best first."""
        return (cls.RTK_FIXED, cls.RTK_FLOAT, cls.DGPS, cls.SINGLE)

    def accepts(self, min_quality: "str | FixQuality") -> bool:
        """True when a fix of this quality meets ``min_quality``; rank-0 qualities never do."""
        return self.rank > 0 and self.rank >= FixQuality.from_name(min_quality).rank


#: Names ``--min-quality`` and ``[gnss] min_quality`` accept, best first.
MIN_QUALITY_NAMES = tuple(q.label for q in FixQuality.selectable())


def quality_accepted(fix_quality: int, min_quality: "str | FixQuality") -> bool:
    """True when a GGA quality code meets ``min_quality`` (see :meth:`FixQuality.accepts`); unknown codes never do."""
    try:
        return FixQuality(fix_quality).accepts(min_quality)
    except ValueError:
        return False


#: Plausible bands: a sentence with a used field outside is refused whole.
MAX_SATS = 99  # GGA's satellites field is two digits ("xx")
MAX_HDOP = 99.99  # what receivers send for "no geometry"; larger does not fit the field's meaning
#: HDOP a fix may have: above 20 the geometry is so poor that receivers' own guidance calls the fix
#: unusable (DOP ratings: 10-20 "fair", >20 "poor"); the real logs here send 0.4-1.2.
MAX_FIX_HDOP = 20.0
#: Fewest satellites each solution needs: a stand-alone 3-D fix solves 4 unknowns (position and clock),
#: an RTK (fixed or float) solution needs a fifth for its ambiguities to be checked at all (receivers
#: drop to float or single below it); a GGA claiming RTK with 0-2 satellites is corrupt, not a fix.
MIN_SATS = {FixQuality.RTK_FIXED: 5, FixQuality.RTK_FLOAT: 5}
ALT_BAND_M = (-1000.0, 10000.0)  # above MSL: the Dead Sea shore is -430 m, Everest 8849 m, plus margin
MAX_GROUND_SPEED_MPS = 50.0  # 180 km/h: above any ground vehicle; 9999 kn is a corrupt field, not a rover
MAX_SD_M = 10000.0  # GST 1-sigma errors: 10 km is already "no fix"
_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)")
_DEG_MIN = re.compile(r"\d*[0-5]\d\.\d*")  # (d)ddmm.mmm: minutes below 60; pynmeagps needs the point
_UTC = re.compile(r"([01]\d|2[0-3])([0-5]\d)([0-5]\d|60)(?:\.(\d+))?")  # 60: a leap second
_DATE = re.compile(r"(0[1-9]|[12]\d|3[01])(0[1-9]|1[0-2])\d\d")


class _Refused(Exception):
    """A sentence dropped by a check: ``reason`` is an :class:`NmeaCounts` counter, ``what`` the field."""

    def __init__(self, reason: str, what: str = "") -> None:
        super().__init__(reason, what)
        self.reason = reason
        self.what = what


@dataclass(frozen=True)
class GnssFix:
    """One GGA: where the antenna was, and how good the fix is (every field range-checked by the reader)."""

    time_utc: str  # hhmmss.ss as sent, two decimals; "" only in a no-fix sentence that carried none
    lat_deg: float
    lon_deg: float
    alt_m: float  # NaN when not sent
    fix_quality: FixQuality
    num_sats: int
    hdop: float  # NaN when not sent
    diff_age_s: float = math.nan  # GGA field 13: age of the differential (RTK) corrections, s; NaN when not sent
    diff_station: str = ""  # GGA field 14: the reference station's id as sent ("" when not sent)
    resolution_deg: float = math.nan  # the coarser step of its latitude and longitude fields, degrees

    @property
    def has_position(self) -> bool:
        return self.fix_quality > 0 and not math.isnan(self.lat_deg) and not math.isnan(self.lon_deg)


@dataclass(frozen=True)
class GnssMotion:
    """Speed and course over ground from RMC or VTG (course NaN when not sent).

    An RMC also carries its epoch's position (the same solution as that epoch's GGA) and
    status: ``"V"`` (void) says the receiver had no fix at ``time_utc``, speed and course NaN.
    """

    time_utc: str
    speed_mps: float
    course_deg: float
    lat_deg: float = math.nan  # RMC's position; NaN from VTG
    lon_deg: float = math.nan
    resolution_deg: float = math.nan  # the coarser step of its latitude and longitude fields, degrees
    status: str = "A"  # RMC's status: "A" active, "V" void
    date_ddmmyy: str = ""  # RMC's UTC date (DDMMYY), "" from VTG or when not sent

    def position_agrees(self, fix: "GnssFix") -> bool:
        """True when this RMC puts the antenna where ``fix`` (a GGA of the same epoch) does.

        Both come from one solution, so real receivers send the same digits in both (every
        epoch of the four gpsd logs); they may round to different decimals, so they are compared
        within the coarser field's step, plus a millimetre. A VTG (no position) agrees with anything.
        """
        if math.isnan(self.lat_deg) or not fix.has_position:
            return True
        tol = max(self.resolution_deg, fix.resolution_deg, 0.0) + 1e-8  # 1e-8 deg: about 1 mm
        return abs(self.lat_deg - fix.lat_deg) <= tol and abs(self.lon_deg - fix.lon_deg) <= tol


@dataclass(frozen=True)
class GnssErrorStats:
    """GST: the receiver's own 1-sigma error estimate, metres."""

    time_utc: str
    lat_sd_m: float
    lon_sd_m: float
    alt_sd_m: float


#: What each refusal counter means, for the one-line breakdowns.
_REASON_TEXT = {"bad_checksum": "bad checksum", "not_nmea": "not NMEA", "unparsed": "unparsable",
                "out_of_range": "out of range", "duplicate_epoch": "duplicate epoch",
                "time_backwards": "time backwards", "time_ahead": "time ahead of the host's clock"}


@dataclass
class NmeaCounts:
    """What the reader has seen, for the live view and the one-line summaries.

    ``gga`` .. ``gst`` count every sentence of that kind with a valid checksum,
    kept or refused; the other counters are the lines dropped, one reason each;
    ``out_of_range_fields`` says which field (``lat_deg``, ``speed_mps``...) made
    a sentence out of range.
    """

    lines: int = 0
    gga: int = 0
    rmc: int = 0
    vtg: int = 0
    gst: int = 0
    bad_checksum: int = 0
    not_nmea: int = 0
    unparsed: int = 0
    out_of_range: int = 0
    duplicate_epoch: int = 0
    time_backwards: int = 0
    time_ahead: int = 0
    other: int = 0  # valid NMEA we do not use (GSV, GSA, TXT, vendor sentences)
    out_of_range_fields: dict[str, int] = field(default_factory=dict)

    @property
    def refused(self) -> int:
        """Sentences with a valid checksum dropped by a range or time check."""
        return self.out_of_range + self.duplicate_epoch + self.time_backwards + self.time_ahead

    @property
    def bad(self) -> int:
        """Every line dropped: damaged, not NMEA, unparsable or refused."""
        return self.bad_checksum + self.not_nmea + self.unparsed + self.refused

    def breakdown(self) -> str:
        """The non-zero drop counters as text, e.g. ``46 bad checksum, 2 out of range (lat_deg 2)``; "" when none."""
        parts = []
        for name, text in _REASON_TEXT.items():
            n = getattr(self, name)
            if n:
                parts.append(f"{n} {text}")
                if name == "out_of_range":
                    parts[-1] += " (" + ", ".join(f"{k} {v}" for k, v in sorted(self.out_of_range_fields.items())) + ")"
        return ", ".join(parts)

    def _refuse(self, why: _Refused) -> None:
        setattr(self, why.reason, getattr(self, why.reason) + 1)
        if why.reason == "out_of_range":
            self.out_of_range_fields[why.what] = self.out_of_range_fields.get(why.what, 0) + 1


#: How far a receiver's epoch may run ahead of the host's clock since the last kept one, s: data
#: reach the host late, never early, so a step ahead of the host's own elapsed time comes only
#: from a burst after a host stall (one receiver period per sentence: 1 s at 1 Hz) or a 1 Hz
#: receiver that skipped an epoch (2 s). Farther ahead is a corrupt time (a same-bit double flip
#: turned 14 h into 16 h, issue 27) or the receiver's clock stepping: held until the next
#: sentence confirms it.
AHEAD_TOL_S = 2.5
#: How far back a receiver may step its clock without losing a fix, s: one module sent GGA at
#: 105153.71, then 105153.408, then on by whole seconds (a clock aligned at its first fixes).
#: As far back as ahead, so a time that ran ahead within AHEAD_TOL_S (and was kept) never shuts
#: out the true epochs after it. An exact repeat of a recent epoch is a replay all the same.
BACK_TOL_S = AHEAD_TOL_S
#: A time line older than the kept one is adopted once it has itself run this long: a replayed
#: block (a forwarder resending its buffer) is shorter, and never moves the clock back.
RESYNC_S = 60.0
#: Recent epochs remembered per sentence kind, so that a replay of any of them is a duplicate.
RECENT_EPOCHS = 32
_DAY_MS = 86_400_000
_HALF_DAY_MS = _DAY_MS // 2


def _signed_step_ms(a_ms: int, b_ms: int) -> int:
    """``b - a`` in ms of the UTC day, wrapped into [-12 h, 12 h): midnight is crossed either way."""
    return (b_ms - a_ms + _HALF_DAY_MS) % _DAY_MS - _HALF_DAY_MS


@dataclass
class _Epoch:
    """A sentence's time: ms of the UTC day as the receiver says, and when its bytes arrived on the host's clock."""

    rx_ms: int
    host_s: float | None
    line: bytes = b""  # the sentence as sent: a replay repeats it byte for byte

    def follows(self, before: "_Epoch") -> bool:
        """True when this epoch can be the next after ``before``: later or a little earlier on the receiver's
        clock (:data:`BACK_TOL_S`), and not farther ahead of the host's elapsed time than :data:`AHEAD_TOL_S`."""
        step_ms = _signed_step_ms(before.rx_ms, self.rx_ms)
        host_ms = 0.0 if self.host_s is None or before.host_s is None else 1000.0 * max(0.0, self.host_s - before.host_s)
        if step_ms == 0:  # the same time with other contents: the last one's time was not its own (see admit)
            return self.line != before.line
        return step_ms > -1000.0 * BACK_TOL_S and step_ms - host_ms <= 1000.0 * AHEAD_TOL_S


@dataclass
class _Timeline:
    """The epochs kept of one sentence kind, judged on the host's clock; a rival time line being watched.

    The receiver's time is evidence, not authority (docs/design.md §8.4). An epoch that
    :meth:`_Epoch.follows` the last kept one is kept. Any other is held as a
    rival and refused until the rival is adopted, which takes:

    * one more epoch that follows it, when the rival ran *ahead* (a receiver
      whose clock stepped forward, or a log replayed faster than it was
      recorded, gaps and all) or when the kept line is a single epoch (a bogus
      first sentence); the held epoch is then released, not lost;
    * :data:`RESYNC_S` of its own time, when it is older than a kept line of
      many epochs (a replay must not move the clock back).

    So one implausible sentence is refused alone and never shuts out the ones after it.
    """

    last: _Epoch | None = None
    line_len: int = 0  # epochs kept on the current line since it began
    recent: deque = field(default_factory=lambda: deque(maxlen=RECENT_EPOCHS))
    rival_first: _Epoch | None = None
    rival_last: _Epoch | None = None
    rival_reason: str = ""  # "time_ahead": the rival began ahead of the kept line; "time_backwards": behind it
    rival_held: "_Queued | None" = None  # the rival's first sentence, released if the rival is adopted at its second

    def admit(self, epoch: _Epoch, entry: "_Queued") -> tuple[str | None, str]:
        """Judge ``entry`` (a sentence) of ``epoch``: (its refusal reason or None, the confirmed held one's reason).

        Kept: ``(None, "")``, or ``(None, reason)`` when it confirms a rival whose first
        sentence was held (that one's state turns ``"ok"``; it was counted refused under
        ``reason``, to be taken back). Held: ``(reason, "")`` with ``entry.state == "held"``.
        Refused: ``(reason, "")``. A held sentence the line goes on without turns ``"drop"``.
        """
        # A recent epoch's time again is a replay, unless it steps forward from the last kept one, or
        # repeats the last one's time with other contents: then the earlier sentence took a time ahead
        # of its place (a flipped seconds digit, 140002 -> 140003) and this is the true epoch of that
        # time, which must not be lost to it. A replay repeats its sentence byte for byte.
        if self.last is not None and epoch.rx_ms in self.recent:
            step_ms = _signed_step_ms(self.last.rx_ms, epoch.rx_ms)
            if step_ms < 0 or (step_ms == 0 and epoch.line == self.last.line):
                return "duplicate_epoch", ""
        rival = self.rival_last
        confirms_rival = rival is not None and epoch.rx_ms != rival.rx_ms and epoch.follows(rival)
        # An epoch that steps back onto the kept line but forward from a held rival confirms the rival: one
        # corrupt time a little ahead (02.70 between 00.00 and 00.20) is not the line, its neighbours are.
        prefer_rival = (confirms_rival and self.rival_held is not None and self.last is not None
                        and _signed_step_ms(self.last.rx_ms, epoch.rx_ms) < 0)
        if self.last is None or (epoch.follows(self.last) and not prefer_rival):
            self._keep(epoch)
            return None, ""
        if confirms_rival:
            held = self.rival_held
            if held is not None:  # ahead of the line, or a line of one epoch: confirmed now
                reason, self.rival_held = self.rival_reason, None
                confirmed = held.state == "held"  # not already given up by the reader (see MAX_BEHIND_HELD)
                held.state = "ok" if confirmed else held.state
                self._begin_line(self.rival_first)
                self._keep(epoch)
                return None, reason if confirmed else ""
            self.rival_last = epoch
            if _signed_step_ms(self.rival_first.rx_ms, epoch.rx_ms) >= 1000.0 * RESYNC_S:
                self._begin_line(epoch)  # an older time line that has run on long enough: the receiver's own
                self.line_len = 2
                return None, ""
            return "time_backwards", ""
        ahead = _signed_step_ms(self.last.rx_ms, epoch.rx_ms) > 0
        self._forget_rival()
        self.rival_first = self.rival_last = epoch
        self.rival_reason = "time_ahead" if ahead else "time_backwards"
        if ahead or self.line_len <= 1:
            entry.state, self.rival_held = "held", entry
        return self.rival_reason, ""

    def _forget_rival(self) -> None:
        if self.rival_held is not None and self.rival_held.state == "held":
            self.rival_held.state = "drop"  # the line went on without it: it stays refused
        self.rival_first = self.rival_last = self.rival_held = None

    def _begin_line(self, first: _Epoch) -> None:
        """A new time line begins with ``first`` (kept)."""
        self.recent.clear()
        self.last, self.line_len = first, 1
        self.recent.append(first.rx_ms)
        self._forget_rival()

    def _keep(self, epoch: _Epoch) -> None:
        self.last = epoch
        self.line_len += 1
        self.recent.append(epoch.rx_ms)
        self._forget_rival()


@dataclass
class _Queued:
    """A checked sentence on its way out: ``"ok"`` to go, ``"held"`` while its time is in doubt, ``"drop"`` refused."""

    msg: object
    state: str = "ok"


#: Checked sentences that may queue behind a held one, in arrival order, before it is given up
#: as refused: about 10 epochs of GGA, RMC, VTG and GST (2 s at 5 Hz), so a held sentence whose
#: kind then stops coming (a receiver that lost its fix) never stalls the others for long.
MAX_BEHIND_HELD = 40


def _text(payload: list, i: int) -> str:
    return payload[i].strip() if i < len(payload) and isinstance(payload[i], str) else ""


def _number(text: str, what: str, lo: float, hi: float, lo_open: bool = False) -> float:
    """A decimal field within [lo, hi] (or (lo, hi]); NaN when empty. ``nan``, ``inf`` and exponents are refused."""
    if text == "":
        return math.nan
    if not _NUMBER.fullmatch(text):
        raise _Refused("out_of_range", what)
    v = float(text)
    if v > hi or v < lo or (lo_open and v == lo):
        raise _Refused("out_of_range", what)
    return v


def _utc(text: str, what: str = "time_utc") -> tuple[str, int] | None:
    """``hhmmss[.s..]`` to (``hhmmss.ss``, ms of the day); None when empty; refused when malformed."""
    if text == "":
        return None
    m = _UTC.fullmatch(text)
    if not m:
        raise _Refused("out_of_range", what)
    hh, mm, ss, frac = m.group(1), m.group(2), m.group(3), m.group(4) or ""
    ms = ((int(hh) * 60 + int(mm)) * 60 + int(ss)) * 1000 + int((frac + "000")[:3])
    return f"{hh}{mm}{ss}.{(frac + '00')[:2]}", ms


def _coordinate(text: str, hemisphere: str, value, hemispheres: str, limit_deg: float, what: str) -> float:
    """A (d)ddmm.mmm field with its N/S or E/W letter, as the signed degrees pynmeagps made of it; NaN when absent."""
    if text == "" and hemisphere == "":
        return math.nan
    if len(hemisphere) != 1 or hemisphere not in hemispheres or not _DEG_MIN.fullmatch(text) or not isinstance(value, float):
        raise _Refused("out_of_range", what)
    if not abs(value) <= limit_deg:
        raise _Refused("out_of_range", what)
    return value


def _resolution_deg(lat_text: str, lon_text: str) -> float:
    """The coarser step of two (d)ddmm.mmm fields, degrees: ``4807.038`` has 1e-3 minutes (1.9 m of latitude).

    GGA and RMC of one epoch carry the same solution, each at its own number of decimals; they are
    compared within the coarser one. NaN when a field is empty.
    """
    steps = [10.0 ** -len(t.split(".", 1)[1]) / 60.0 for t in (lat_text, lon_text) if "." in t]
    return max(steps) if len(steps) == 2 else math.nan


def _position(payload: list, i: int, msg) -> tuple[float, float]:
    """Latitude and longitude from fields i..i+3; both present or both absent."""
    lat = _coordinate(_text(payload, i), _text(payload, i + 1), msg.lat, "NS", 90.0, "lat_deg")
    lon = _coordinate(_text(payload, i + 2), _text(payload, i + 3), msg.lon, "EW", 180.0, "lon_deg")
    if math.isnan(lat) != math.isnan(lon):
        raise _Refused("out_of_range", "lat_deg" if math.isnan(lat) else "lon_deg")
    return lat, lon


MAX_IDENTITY_LINES = 8  # a receiver's banner is a few lines; more is chatter

#: The sentences :func:`_parse_plain` reads itself: each field's pynmeagps type in payload order
#: (pynmeagps 1.1's ``NMEA_PAYLOADS_GET``: "DE" decimal, "IN" integer, others never fail), and
#: the payload indices of latitude, N/S, longitude, E/W (None: no position).
_PLAIN_FIELDS = {
    "GGA": (("TM", "LA", "LAD", "LN", "LND", "IN", "IN", "DE", "DE", "CH", "DE", "CH", "DE", "IN"), (1, 2, 3, 4)),
    "RMC": (("TM", "CH", "LA", "LAD", "LN", "LND", "DE", "DE", "DT", "DE", "ST", "CH", "CH"), (2, 3, 4, 5)),
    "GST": (("TM", "DE", "DE", "DE", "DE", "DE", "DE", "DE"), None),
}
#: ``$``, a two-letter talker that is not proprietary, one of those sentences, its fields (no ``$`` or ``*``
#: in them) and a two-digit checksum: the form whose every step of pynmeagps's parse is the one below.
_PLAIN = re.compile(rb"\$((?!P)[A-Z]{2}(GGA|RMC|GST)(?:,[^$*]*)?)\*([0-9A-Fa-f]{2})\Z")


class _PlainSentence:
    """What :meth:`NmeaReader._check_line` reads of a parsed sentence: pynmeagps's attributes of the same names."""

    __slots__ = ("msgID", "payload", "lat", "lon")

    def __init__(self, msg_id: str, payload: list, lat, lon) -> None:
        self.msgID, self.payload, self.lat, self.lon = msg_id, payload, lat, lon


def _dmm2ddd(pos: str) -> float | str:
    """pynmeagps's ``dmm2ddd``, expression for expression: (d)ddmm.mmm to unsigned degrees, "" when invalid."""
    try:
        dp = pos.find(".")
        if dp < 4:
            raise ValueError()
        posdeg = abs(float(pos[0: dp - 2]))
        posmin = float(pos[dp - 2:])
        return round((posdeg + posmin / 60), 10)
    except (TypeError, ValueError):
        return ""


def _parse_plain(stripped: bytes) -> _PlainSentence | None:
    """A GGA, RMC or GST parsed as pynmeagps parses it (``NMEAReader.parse(..., validate=1)``), or None.

    None for any line not of the plain form (:data:`_PLAIN`), with a wrong checksum, with too few
    fields to carry its position, or with a field pynmeagps would fail to read (it raises, and the
    line is unparsed): those go through pynmeagps itself, which counts them. What comes back is
    pynmeagps's payload (the fields as text) and its latitude and longitude (``dmm2ddd`` signed by
    the hemisphere letter), the only attributes the checks read. The receiver's sentences at 5-20 Hz
    are parsed here in a tenth of the time; tests/unit/test_nmea_plain.py holds the two to the same
    messages and counts.
    """
    m = _PLAIN.match(stripped)
    if m is None or not stripped.isascii():
        return None
    content, msg_id, sent = m.group(1), m.group(2).decode("ascii"), m.group(3)
    cs = 0
    for b in content:
        cs ^= b
    if int(sent, 16) != cs:
        return None
    payload = content.decode("ascii").split(",")[1:]
    kinds, where = _PLAIN_FIELDS[msg_id]
    for kind, text in zip(kinds, payload):
        if text != "":
            try:
                if kind == "DE":
                    float(text)
                elif kind == "IN":
                    int(text)
            except ValueError:
                return None
    if where is None:
        return _PlainSentence(msg_id, payload, None, None)
    i_lat, i_ns, i_lon, i_ew = where
    if len(payload) <= i_ew:
        return None  # pynmeagps stops short of a hemisphere letter: its own rules for what is then set
    lat, lon = _dmm2ddd(payload[i_lat]), _dmm2ddd(payload[i_lon])
    if isinstance(lat, (int, float)):
        lat = -abs(lat) if payload[i_ns] == "S" else abs(lat)
    if isinstance(lon, (int, float)):
        lon = -abs(lon) if payload[i_ew] == "W" else abs(lon)
    return _PlainSentence(msg_id, payload, lat, lon)


@dataclass
class NmeaReader:
    """Frames, parses and checks NMEA bytes; call :meth:`feed` with whatever arrived."""

    counts: NmeaCounts = field(default_factory=NmeaCounts)
    _framer: LineFramer = field(default_factory=LineFramer)
    _timelines: dict[str, _Timeline] = field(default_factory=dict)
    # Checked sentences in arrival order, held behind one whose time is in doubt, so that none
    # overtakes another (a recorder pairs an epoch's RMC and GGA by their order).
    _queue: deque = field(default_factory=deque)
    _now_s: float | None = None  # when the bytes being parsed arrived, on the host's clock (feed's t_s)
    _line: bytes = b""  # the line being parsed
    identity: list[str] = field(default_factory=list)  # the receiver's own TXT banner lines, for headers

    def feed(self, data: bytes, t_s: float | None = None) -> list:
        """Parse the complete lines in ``data`` (plus what was held back).

        Parameters
        ----------
        data : bytes
            whatever arrived, in any chunking.
        t_s : float, optional
            when it arrived, on the host's own clock (the run's injected clock, s). Each
            sentence's epoch is judged against the ones before it on this clock (see
            :class:`_Timeline`). None (a receiver log read from a file: there is no wire)
            judges the file's times by themselves.

        Returns
        -------
        list of GnssFix | GnssMotion | GnssErrorStats, in arrival order; only
        sentences that passed every check. A sentence held back while its time was
        in doubt comes out just before the one that confirmed it.
        """
        self._now_s = t_s
        out = []
        for line in self._framer.feed(data):
            out += self.parse_line(line)
        return out

    def parse_line(self, line: bytes) -> list:
        """Parse and check one line; count it; return the messages that may go out now, in arrival order
        (none, it, or it and those queued behind a held one)."""
        msg = self._check_line(line)
        if msg is not None:
            self._queue.append(msg if isinstance(msg, _Queued) else _Queued(msg))
        return self._release()

    def _release(self) -> list:
        """The sentences at the queue's head that are no longer held (a held one given up past MAX_BEHIND_HELD)."""
        q, out = self._queue, []
        while q:
            if q[0].state == "held":
                if len(q) <= MAX_BEHIND_HELD:
                    break
                q[0].state = "drop"  # stays counted as refused
            head = q.popleft()
            if head.state == "ok":
                out.append(head.msg)
        return out

    def _check_line(self, line: bytes):
        """Parse and check one line; count it; return its message (or its queue entry when held), or None."""
        stripped = line.strip()
        self._line = stripped
        if not stripped:
            return None
        self.counts.lines += 1
        if not stripped.startswith(b"$") or b"*" not in stripped:
            self.counts.not_nmea += 1
            return None
        msg = _parse_plain(stripped)
        if msg is None:  # anything but a plain GGA, RMC or GST with its checksum right: pynmeagps's own parse
            from pynmeagps import NMEAReader  # imported here: keeps `--help` fast
            from pynmeagps.exceptions import NMEAParseError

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
        if ident == "TXT":
            self._note_identity(getattr(msg, "text", ""))
        check = {"GGA": self._gga, "RMC": self._rmc, "VTG": self._vtg, "GST": self._gst}.get(ident)
        if check is None:
            self.counts.other += 1
            return None
        setattr(self.counts, ident.lower(), getattr(self.counts, ident.lower()) + 1)
        payload = getattr(msg, "payload", None) or []
        try:
            return check(payload, msg)
        except _Refused as why:
            self.counts._refuse(why)
        except (AttributeError, TypeError, ValueError):
            self.counts.unparsed += 1
        return None

    def _note_identity(self, text) -> None:
        """Keep what the receiver says of itself (u-blox's ``$GNTXT,01,01,02,HW UBX-M80xx 00080000``
        banner at power-up, in ``nl2008u.log``) for the files' headers: printable, short, once each."""
        text = "".join(c for c in str(text) if c.isprintable())[:80].strip()
        if text and text not in self.identity and len(self.identity) < MAX_IDENTITY_LINES:
            self.identity.append(text)

    def _new_epoch(self, kind: str, utc: tuple[str, int] | None, msg):
        """Judge this sentence kind's epoch on the host's clock (checked last: a refused line keeps no time);
        return its queue entry. A sentence without a time (a no-fix GGA) passes alone."""
        entry = _Queued(msg)
        if utc is None:
            return entry
        reason, held_reason = self._timelines.setdefault(kind, _Timeline()).admit(_Epoch(utc[1], self._now_s, self._line), entry)
        if held_reason:  # a held sentence confirmed: it was counted refused when it was held
            setattr(self.counts, held_reason, getattr(self.counts, held_reason) - 1)
        if entry.state == "held":
            self.counts._refuse(_Refused(reason))  # counted now; taken back if a later epoch confirms it
            return entry
        if reason is not None:
            raise _Refused(reason)
        return entry

    def _gga(self, p: list, msg) -> GnssFix:
        code = _text(p, 5)
        if not code.isdigit() or int(code) not in FixQuality._value2member_map_:
            raise _Refused("out_of_range", "fix_quality")
        quality = FixQuality(int(code))
        utc = _utc(_text(p, 0))
        if utc is None and quality != FixQuality.NONE:
            raise _Refused("out_of_range", "time_utc")  # a fix without its epoch cannot be ordered or matched
        lat, lon = _position(p, 1, msg)
        sats = _text(p, 6)
        if sats and not (sats.isdigit() and int(sats) <= MAX_SATS):
            raise _Refused("out_of_range", "num_sats")
        num_sats = int(sats) if sats else 0
        if quality.rank > 0 and num_sats < MIN_SATS.get(quality, 4):
            raise _Refused("out_of_range", "num_sats")  # fewer satellites than that solution needs
        # A fix needs some geometry (0 < HDOP <= MAX_FIX_HDOP); a no-fix sentence may send 0 or 99.99.
        fixed = quality != FixQuality.NONE
        hdop = _number(_text(p, 7), "hdop", 0.0, MAX_FIX_HDOP if quality.rank > 0 else MAX_HDOP, lo_open=fixed)
        alt = _number(_text(p, 8), "alt_m", *ALT_BAND_M)
        resolution = _resolution_deg(_text(p, 1), _text(p, 3))
        return self._new_epoch("GGA", utc, GnssFix(
            time_utc=utc[0] if utc else "", lat_deg=lat, lon_deg=lon, alt_m=alt, fix_quality=quality,
            num_sats=num_sats, hdop=hdop, resolution_deg=resolution, **_differential(p)))

    def _rmc(self, p: list, msg) -> GnssMotion | None:
        status = _text(p, 1)
        if status == "V":  # void: the receiver has no fix; only that is used (the recorder holds a GGA of
            utc = _utc(_text(p, 0))  # the same epoch claiming a fix against it), so no time line is kept
            return GnssMotion(utc[0], math.nan, math.nan, status="V") if utc is not None else None
        if status != "A":
            raise _Refused("out_of_range", "status")
        utc = _utc(_text(p, 0))
        if utc is None:
            raise _Refused("out_of_range", "time_utc")
        lat, lon = _position(p, 2, msg)
        resolution = _resolution_deg(_text(p, 2), _text(p, 4))
        speed_kn = _number(_text(p, 6), "speed_mps", 0.0, MAX_GROUND_SPEED_MPS / KNOT_MPS)
        course = _number(_text(p, 7), "course_deg", 0.0, 360.0)
        date = _text(p, 8)
        if date and not _DATE.fullmatch(date):
            raise _Refused("out_of_range", "date")
        return self._new_epoch("RMC", utc, GnssMotion(utc[0], speed_kn * KNOT_MPS, course, lat, lon, resolution,
                                                      date_ddmmyy=date))

    def _vtg(self, p: list, msg) -> GnssMotion:
        # VTG carries no time, so it cannot be checked for replay: the recorder and the loop
        # take it only with the epoch it sits in.
        course = _number(_text(p, 0), "course_deg", 0.0, 360.0)
        _number(_text(p, 2), "course_deg", 0.0, 360.0)  # magnetic course: unused, but part of the same sentence
        _number(_text(p, 4), "speed_mps", 0.0, MAX_GROUND_SPEED_MPS / KNOT_MPS)
        speed_kmh = _number(_text(p, 6), "speed_mps", 0.0, MAX_GROUND_SPEED_MPS * 3.6)
        return GnssMotion("", speed_kmh / 3.6, course)

    def _gst(self, p: list, msg) -> GnssErrorStats:
        utc = _utc(_text(p, 0))
        if utc is None:
            raise _Refused("out_of_range", "time_utc")
        lat_sd, lon_sd, alt_sd = (_number(_text(p, i), what, 0.0, MAX_SD_M)
                                  for i, what in ((5, "lat_sd_m"), (6, "lon_sd_m"), (7, "alt_sd_m")))
        return self._new_epoch("GST", utc, GnssErrorStats(utc[0], lat_sd, lon_sd, alt_sd))


#: Largest believable age of differential corrections in GGA, s (receivers drop corrections far sooner).
MAX_DIFF_AGE_S = 3600.0


def _differential(p: list) -> dict:
    """GGA's age of differential and reference station id (fields 13 and 14).

    Informational, so never a reason to refuse the fix: a field out of its range
    (or a station id that is not 0-4095, RTCM's DF003) is taken as not sent.
    """
    age_text, station = _text(p, 12), _text(p, 13)
    try:
        age = float(age_text) if age_text else math.nan
    except ValueError:
        age = math.nan
    if not 0.0 <= age <= MAX_DIFF_AGE_S:
        age = math.nan
    if not (station.isdigit() and int(station) <= 4095):
        station = ""
    return {"diff_age_s": age, "diff_station": station}


def seconds_of_day(hhmmss: str) -> float | None:
    """``hhmmss.ss`` (as NMEA sends it) to seconds since midnight; None when absent or malformed."""
    if not hhmmss or len(hhmmss) < 6:
        return None
    try:
        return int(hhmmss[0:2]) * 3600.0 + int(hhmmss[2:4]) * 60.0 + float(hhmmss[4:])
    except ValueError:
        return None
