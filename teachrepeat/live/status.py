"""Snapshots of a running pass and a running teach, for the live view. Pure data, no I/O, no clock.

The loop (``PassLoop.status``) and the recorder build these a few times a
second of the run's clock and hand them to a ``status_sink``; the views in
:mod:`teachrepeat.live.view` only read them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from teachrepeat.control.safety import StopReason
from teachrepeat.devices.nmea import FixQuality, GnssFix, GnssMotion, NmeaCounts

#: A fix older than this many receiver periods means the estimate is dead reckoning
#: (one late epoch is jitter; one and a half periods is a fix that did not come).
DEAD_RECKONING_PERIODS = 1.5
#: How often the loop and the recorder hand a snapshot to the sink, s of the run's clock
#: (the views refresh at up to this rate: five times a second when the run is real time).
STATUS_PERIOD_S = 0.2


def switch_rate_per_m(switches: int | None, driven_m: float) -> float:
    """Relay switches per metre driven; NaN without a count or before the first metre (the start's
    few switches over a few centimetres are no rate)."""
    return switches / driven_m if switches is not None and driven_m >= 1.0 else math.nan


def fix_missing(fix_age_s: float | None, fix_period_s: float) -> bool:
    """True when no fix has come for more than :data:`DEAD_RECKONING_PERIODS` receiver periods (or ever)."""
    return fix_age_s is None or fix_age_s > DEAD_RECKONING_PERIODS * fix_period_s


@dataclass(frozen=True)
class CorrectionsLink:
    """Where the RTK corrections come from and how their link is, for the live view.

    Attributes
    ----------
    source : ``ntrip HOST:PORT/MOUNT``, ``radio (from the receiver's port)``, ``none`` or ``sim``
        (the headers' ``corrections:`` line, :func:`corrections_source`).
    state : the NTRIP link's state (``connected``, ``reconnecting in N s``, ``refused, retry in N s``),
        "" when the corrections do not come through the product.
    bytes_per_s : bytes per second from the caster (None: not through the product).
    """

    source: str
    state: str = ""
    bytes_per_s: float | None = None


#: The ``corrections:`` header line of a corrections radio or a receiver's own link.
RADIO_SOURCE = "radio (from the receiver's port)"


def corrections_source(rig_kind: str, ntrip_caster: str | None, gga_age_seen: bool) -> str:
    """The headers' ``corrections:`` line: ``ntrip HOST:PORT/MOUNT``, ``sim``, a radio, or ``none``.

    Parameters
    ----------
    rig_kind : the rig's kind ("serial", "file", "sim", "hil").
    ntrip_caster : the NTRIP relay's ``HOST:PORT/MOUNT``, None without ``--ntrip``.
    gga_age_seen : a GGA has given an age of differential: corrections reach the receiver on
        a port of its own (a radio); without one, and without NTRIP, there are none.
    """
    if ntrip_caster is not None:
        return f"ntrip {ntrip_caster}"
    if rig_kind in ("sim", "hil"):
        return "sim"
    return RADIO_SOURCE if gga_age_seen else "none"


@dataclass(frozen=True)
class PassStatus:
    """One autonomous pass now, as the operator needs it.

    Attributes
    ----------
    t_s : seconds since the pass started.
    segment : the path segment the rover is on (``row-1``, ``turn-1``...).
    s_m, length_m : distance along the path, and the path's length, m.
    cross_track_m : signed perpendicular distance to the path, m, positive left of it.
    cross_track_limit_m : the supervisor's stop limit on it, m.
    speed_target_mps, speed_mps : the speed asked for and the estimate's speed, m/s.
    articulation_target_deg, articulation_deg : target and measured articulation (telemetry),
        degrees positive left; measured None before the first telemetry.
    relay_left, relay_right : the articulation valves' relays as the controller reports them (None: unknown).
    fix_quality : the last accepted fix's quality (None before the first).
    fix_age_s : seconds since the last accepted fix (None before the first).
    position_sd_m, position_sd_limit_m : the estimate's 1-sigma position uncertainty and the stop limit, m.
    dead_reckoning : no fix for more than 1.5 receiver periods: the estimate runs on odometry and IMUs.
    enabled : the host is commanding motion (False once a stop is decided).
    fw_state : controller state (devices/link.py ``STATE_*``), None before telemetry.
    fw_faults : the controller's fault bits, present or latched since the re-arm.
    fault_text : those bits in words ("e-stop, pot"), "" when none.
    stop : the reason the pass stops, once decided; None while it runs.
    corrections_age_s : age of the RTK corrections (NTRIP stream or GGA), s; None when unknown.
    relay_switches : the controller's relay switches this pass (each a hydraulic shock), None before telemetry.
    driven_m : the path's arc length driven this pass, m (NaN before telemetry).
    speed_limits : the limits holding the speed target below the pass's speed, lowest first
        (``control.speedlimits.SpeedLimit``); () when none.
    corrections : the corrections' source and link (:class:`CorrectionsLink`), None when not known.
    """

    t_s: float
    segment: str
    s_m: float
    length_m: float
    cross_track_m: float
    cross_track_limit_m: float
    speed_target_mps: float
    speed_mps: float
    articulation_target_deg: float
    articulation_deg: float | None
    relay_left: bool | None
    relay_right: bool | None
    fix_quality: FixQuality | None
    fix_age_s: float | None
    position_sd_m: float
    position_sd_limit_m: float
    dead_reckoning: bool
    enabled: bool
    fw_state: int | None
    fw_faults: int
    fault_text: str
    stop: StopReason | None = None
    corrections_age_s: float | None = None  # age of the RTK corrections, s (None: unknown)
    relay_switches: int | None = None  # the controller's relay switches this pass (None: no telemetry yet)
    driven_m: float = math.nan  # the path driven this pass, m
    speed_limits: tuple = ()  # the named speed limits in force, lowest first
    corrections: CorrectionsLink | None = None  # where the corrections come from, and their link

    @property
    def switches_per_m(self) -> float:
        """Relay switches per metre of path driven this pass (:func:`switch_rate_per_m`)."""
        return switch_rate_per_m(self.relay_switches, self.driven_m)

    @property
    def remaining_m(self) -> float:
        """Distance left along the path, m (never below 0)."""
        return max(self.length_m - self.s_m, 0.0)


@dataclass(frozen=True)
class TeachStatus:
    """One teach (``record``) now.

    Attributes
    ----------
    t_s : seconds of the run's clock since the teach started.
    fix_quality : quality of the last GGA seen, kept or not (None before the first).
    fix_age_s : seconds since that GGA (None before the first).
    num_sats, hdop : of that GGA (hdop NaN when not sent).
    rows_kept : waypoint rows accepted so far.
    rejected_quality, rejected_jump, skipped_spacing : fixes dropped below ``--min-quality``,
        refused as jumps, and skipped as closer than ``--min-spacing``.
    bad_sentences : lines the reader dropped; ``bad_detail`` the reasons in words.
    valid_sentences : sentences with a valid checksum (GGA, RMC, VTG, GST and the ones not used).
    distance_m : distance along the kept fixes, m.
    speed_mps : the receiver's last speed over ground (RMC/VTG), NaN when it sends none.
    min_quality : the ``--min-quality`` label.
    fix_period_s : the receiver's period, s (profile ``[gnss] rate_hz``).
    ended_by : why the teach ended, "" while it runs.
    gaps : the teach's gaps over spline's limit so far (``runtime.recorder.TeachGap``), in order.
    corrections_age_s : age of the RTK corrections (the NTRIP stream's, else the last GGA's age of
        differential), s; None when unknown.
    corrections : the corrections' source and link (:class:`CorrectionsLink`), None when not known.
    """

    t_s: float
    fix_quality: FixQuality | None
    fix_age_s: float | None
    num_sats: int
    hdop: float
    rows_kept: int
    rejected_quality: int
    rejected_jump: int
    skipped_spacing: int
    bad_sentences: int
    bad_detail: str
    valid_sentences: int
    distance_m: float
    speed_mps: float
    min_quality: str
    fix_period_s: float
    ended_by: str = ""
    gaps: tuple = ()
    corrections_age_s: float | None = None
    corrections: CorrectionsLink | None = None

    @property
    def gap_warning(self) -> str:
        """The latest gap over spline's limit ("GNSS gap 11.9 m at 84 s: drive back over it"), with how
        many there are when more than one; "" when the teach has none."""
        if not self.gaps:
            return ""
        more = f" ({len(self.gaps)} gaps so far)" if len(self.gaps) > 1 else ""
        return self.gaps[-1].warning + more

    @property
    def warning(self) -> str:
        """What keeps fixes from being recorded now, in words; "" when they are being kept."""
        if self.fix_quality is None:
            return "NO FIX yet: nothing is being recorded"
        if fix_missing(self.fix_age_s, self.fix_period_s):
            return f"NO FIX for {self.fix_age_s:.1f} s: nothing is being recorded"
        if self.fix_quality is FixQuality.NONE:
            return "NO FIX: the receiver reports none; nothing is being recorded"
        if not self.fix_quality.accepts(self.min_quality):
            return f"fix {self.fix_quality.label} is below --min-quality {self.min_quality}: not recorded"
        return ""

    @property
    def hint(self) -> str:
        """A likely cause when only damaged data arrives; "" otherwise."""
        if self.bad_sentences and not self.valid_sentences:
            return "only bad sentences arrive: wrong baud rate (--baud) or not the receiver's port?"
        return ""


class TeachWatch:
    """What the recorder's summary does not keep but the teach view shows: the last GGA, speed, distance.

    Fed by the recorder with every GGA and RMC/VTG it reads; ``status`` makes
    the snapshot. ``anchor`` is the recorder's last kept fix (anything with
    ``easting_m`` and ``northing_m``): the distance taught is summed between
    consecutive anchors.
    """

    def __init__(self, min_quality: str, fix_period_s: float) -> None:
        self.min_quality = min_quality
        self.fix_period_s = fix_period_s
        self.last_fix: GnssFix | None = None
        self.last_fix_t: float | None = None
        self.speed_mps = math.nan
        self.distance_m = 0.0
        self._anchor = None
        self.gga_age_s: float | None = None  # the last GGA's age of differential, s (None: not sent)
        self.gga_age_t: float | None = None  # run time that GGA was read

    def on_fix(self, t: float, fix: GnssFix, anchor) -> None:
        """A GGA read at run time ``t``; ``anchor`` the recorder's last kept fix after it."""
        self.last_fix, self.last_fix_t = fix, t
        age = fix.diff_age_s  # GGA's age of differential: NaN when the receiver sends none
        self.gga_age_s, self.gga_age_t = (None, None) if math.isnan(age) else (age, t)
        if not fix.has_position:
            self.speed_mps = math.nan  # the last speed belongs to a fix that is gone
        if anchor is not None and anchor is not self._anchor:
            if self._anchor is not None:
                self.distance_m += math.hypot(anchor.easting_m - self._anchor.easting_m,
                                              anchor.northing_m - self._anchor.northing_m)
            self._anchor = anchor

    def on_motion(self, motion: GnssMotion) -> None:
        if not math.isnan(motion.speed_mps):
            self.speed_mps = motion.speed_mps

    def status(self, t: float, summary, counts: NmeaCounts, ended_by: str = "",
               corrections: CorrectionsLink | None = None, corrections_age_s: float | None = None) -> TeachStatus:
        """The teach at run time ``t``; ``summary`` the recorder's :class:`RecordSummary`, ``counts`` the reader's.

        ``corrections`` is the link (None: not known); ``corrections_age_s`` the NTRIP stream's age when the
        product relays it, else the last GGA's age of differential carried on to ``t`` is shown.
        """
        fix = self.last_fix
        if corrections_age_s is None and self.gga_age_s is not None:
            corrections_age_s = self.gga_age_s + max(t - self.gga_age_t, 0.0)
        return TeachStatus(
            t_s=t, fix_quality=None if fix is None else fix.fix_quality,
            fix_age_s=None if self.last_fix_t is None else max(t - self.last_fix_t, 0.0),
            num_sats=0 if fix is None else fix.num_sats, hdop=math.nan if fix is None else fix.hdop,
            rows_kept=summary.accepted, rejected_quality=summary.rejected_quality,
            rejected_jump=summary.rejected_jump, skipped_spacing=summary.skipped_spacing,
            bad_sentences=counts.bad, bad_detail=counts.breakdown(),
            valid_sentences=counts.gga + counts.rmc + counts.vtg + counts.gst + counts.other,
            distance_m=self.distance_m, speed_mps=self.speed_mps, min_quality=self.min_quality,
            fix_period_s=self.fix_period_s, ended_by=ended_by, gaps=tuple(getattr(summary, "gaps", ())),
            corrections_age_s=corrections_age_s, corrections=corrections)
