"""The ``export`` service: a waypoint file, a path or a run log as GeoJSON, KML or GPX, in WGS84.

Every farm and GIS tool opens these (QGIS, Google Earth, AgOpenGPS, Mission
Planner). The project's files carry UTM metres; each is turned back into
latitude and longitude through pyproj with the file's own zone (the
``# utm_zone:`` header line), except a waypoint file, whose ``lat_deg`` and
``lon_deg`` are the receiver's own and are written as they are.

What becomes a feature:

- waypoints: one line, the taught track, with altitude;
- path: one line per segment (``row-1``, ``turn-1``...), and start and end markers;
- run log: one line per position source (true pose in simulation, GNSS fix at
  the reference point, estimate) and a marker where the pass stopped, named by
  its stop reason.

A line drops consecutive repeats of a point (a rover standing still draws nothing).

Track points carry their UTC time where the file has a clock (GPX ``<time>``;
a path has none): a waypoint's ``time_utc`` on the date of the receiver
(``# receiver_date:``) or else of the header's ``written_utc``, a run log's
``t_s`` after the pass's UTC start, which is the GNSS time column's when the
log has one (``gnss_time_utc``), else the header's ``started_utc`` or
``written_utc`` (the log is opened as the pass starts). A time of day that
falls back by more than half a day has passed midnight (:func:`utc_times_s`).

Each format is written by a maintained library (``geojson``, ``simplekml``,
``gpxpy``) rather than by hand, so that escaping and schema are theirs.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from datetime import date, datetime, timedelta, timezone
from pathlib import Path

import numpy as np

from teachrepeat import logs
from teachrepeat.errors import InputFileError, TeachRepeatError, ValueRefused
from teachrepeat.geo import UtmZone, from_utm, utm_plausible

#: Decimal places of a degree written to GeoJSON: 1e-9 deg is 0.1 mm, far below any receiver's resolution.
GEOJSON_DECIMALS = 9

#: Run-log position sources: (feature name, easting column, northing column, description).
RUNLOG_TRACES = (
    ("true pose", "true_easting_m", "true_northing_m", "the simulator's true pose (simulation only)"),
    ("GNSS", "gnss_easting_m", "gnss_northing_m", "the GNSS fix carried to the reference point, as the paper measured"),
    ("estimate", "est_easting_m", "est_northing_m", "the estimate the controller acted on"),
)

#: KML line colours (aabbggrr) by feature name; rows and turns alternate two colours.
_KML_COLOURS = {"true pose": "ff3ca02c", "GNSS": "ff0e7fff", "estimate": "ffb4771f", "taught track": "ff000000",
                "row": "ff000000", "turn": "ff7f7f7f"}


@dataclass(frozen=True)
class Feature:
    """One named thing to draw, in WGS84.

    Attributes
    ----------
    name : shown as the feature's label (``row-1``, ``GNSS``, ``stop: end_of_path``).
    description : one sentence saying what it is.
    lat_deg, lon_deg : WGS84 degrees, one element for a marker.
    alt_m : altitude above mean sea level per point, or None when the file has none.
    marker : a single point (start, end, stop) rather than a line.
    time_s : UTC time of each point, POSIX seconds (NaN where unknown), or None when the file has no clock.
    """

    name: str
    description: str
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray | None = None
    marker: bool = False
    time_s: np.ndarray | None = None


@dataclass(frozen=True)
class Export:
    """A project file read for export: its kind, its title and description, and its features."""

    kind: str
    title: str
    description: str
    features: tuple[Feature, ...]
    clock: str = ""  # where the points' times come from ("" when they have none)


@dataclass(frozen=True)
class ExportSummary:
    """What :func:`export_file` wrote; ``line`` is the one-line summary."""

    source: str
    kind: str
    fmt: str
    out_file: str
    lines: int
    markers: int
    points: int
    clock: str = ""

    @property
    def line(self) -> str:
        times = f"; times from {self.clock}" if self.clock and self.fmt == "gpx" else ""
        return (f"export: {self.kind} {self.source} as {self.fmt}: {self.lines} line(s), {self.points} points, "
                f"{self.markers} marker(s){times}; written to "
                f"{'standard output' if logs.is_stdout(self.out_file) else self.out_file}")


def _line(name: str, description: str, lat_deg, lon_deg, alt_m=None, time_s=None) -> Feature:
    """A line feature without consecutive repeats of a point.

    A rover standing still logs the same position tick after tick; the repeats
    draw nothing, and some readers drop them (KML through pygeoif), so a line
    would not read back as written.
    """
    lat, lon = np.asarray(lat_deg, dtype=float), np.asarray(lon_deg, dtype=float)
    keep = np.ones(lat.shape, dtype=bool)
    keep[1:] = (lat[1:] != lat[:-1]) | (lon[1:] != lon[:-1])
    return Feature(name, description, lat[keep], lon[keep], None if alt_m is None else np.asarray(alt_m)[keep],
                   time_s=None if time_s is None else np.asarray(time_s, dtype=float)[keep])


# ------------------------------------------------------------------------------------------- clocks

#: A time of day falling back by more than this has passed midnight (a teach or pass is far shorter than a day).
_MIDNIGHT_BACK_S = 43200.0
_DAY_S = 86400.0


def seconds_of_day(hhmmss: str) -> float:
    """``hhmmss.ss`` (NMEA's UTC time of day) as seconds since midnight; NaN for an empty or malformed cell."""
    m = re.fullmatch(r"([01]\d|2[0-3])([0-5]\d)([0-5]\d(?:\.\d+)?)", hhmmss.strip())
    if m is None:
        return math.nan
    return int(m.group(1)) * 3600.0 + int(m.group(2)) * 60.0 + float(m.group(3))


def utc_times_s(day_s: np.ndarray, near_s: float | None = None, on: date | None = None) -> np.ndarray:
    """Times of day (seconds since midnight, NaN unknown) in order as POSIX seconds, across midnight.

    Parameters
    ----------
    day_s : seconds of day, in the order they were recorded; NaN where a row has none.
    near_s : a POSIX time near the first known one (a header's ``written_utc``): its date, the day
        before or the day after, whichever puts the first time nearest it.
    on : the UTC date of the first known time (the receiver's own); wins over ``near_s``.

    Returns
    -------
    POSIX seconds, NaN where ``day_s`` is NaN or neither ``near_s`` nor ``on`` is given.
    """
    day_s = np.asarray(day_s, dtype=float)
    out = np.full(day_s.shape, math.nan)
    known = np.flatnonzero(np.isfinite(day_s))
    if not known.size or (near_s is None and on is None):
        return out
    k = day_s[known]
    days = np.concatenate([[0.0], np.cumsum(np.diff(k) < -_MIDNIGHT_BACK_S)])
    rel_s = k + days * _DAY_S
    if on is not None:
        midnight_s = datetime(on.year, on.month, on.day, tzinfo=timezone.utc).timestamp()
    else:
        d = datetime.fromtimestamp(near_s, timezone.utc).date()
        base_s = datetime(d.year, d.month, d.day, tzinfo=timezone.utc).timestamp()
        midnight_s = min((base_s + j * _DAY_S for j in (-1, 0, 1)), key=lambda m: abs(m + rel_s[0] - near_s))
    out[known] = midnight_s + rel_s
    return out


def _header_utc_s(table: logs.Table, key: str) -> float | None:
    """A header's ``2024-05-01T13:28:19Z`` as POSIX seconds, or None when absent or malformed."""
    text = table.meta.get(key, "")
    try:
        return datetime.strptime(text, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=timezone.utc).timestamp()
    except ValueError:
        return None


def _header_date(table: logs.Table, key: str) -> date | None:
    """A header's date (``2024-05-01``, or NMEA's ``010524``), or None when absent or malformed."""
    text = table.meta.get(key, "").strip()
    for fmt in ("%Y-%m-%d", "%d%m%y"):
        try:
            return datetime.strptime(text, fmt).date()
        except ValueError:
            continue
    return None


def waypoint_times_s(table: logs.Table) -> tuple[np.ndarray | None, str]:
    """Each waypoint's UTC time (POSIX seconds, NaN where its ``time_utc`` is unreadable) and where it came from.

    The date is the receiver's (``# receiver_date_utc:``, or an older file's ``# receiver_date:``) or else the header's ``written_utc``
    (the file is opened at the first kept fix); (None, "") when the file has neither, or no ``time_utc``.
    """
    if not table.has("time_utc"):
        return None, ""
    day_s = np.array([seconds_of_day(c) for c in table.text("time_utc")])
    # receiver_date_utc (ISO, from the first kept fix's RMC); receiver_date the older files' DDMMYY.
    on = _header_date(table, "receiver_date_utc") or _header_date(table, "receiver_date")
    near = _header_utc_s(table, "written_utc")
    if on is None and near is None:
        return None, ""
    times = utc_times_s(day_s, near, on)
    if not np.isfinite(times).any():
        return None, ""
    return times, ("time_utc on the receiver's date" if on is not None else "time_utc on the date of written_utc")


def runlog_times_s(table: logs.Table) -> tuple[np.ndarray | None, str]:
    """Each run-log row's UTC time (POSIX seconds) and where it came from: the pass's UTC start plus ``t_s``.

    The start is the GNSS clock's when the log has a ``gnss_time_utc`` column (the median of
    its time minus ``t_s``: one late or damaged sentence moves nothing), else the header's
    ``started_utc``, else its ``written_utc``; (None, "") when there is none.
    """
    if not table.has("t_s"):
        return None, ""
    t_s = table.floats("t_s")
    start_s, clock = None, ""
    near = _header_utc_s(table, "started_utc") or _header_utc_s(table, "written_utc")
    if table.has("gnss_time_utc") and near is not None:
        gnss = utc_times_s(np.array([seconds_of_day(c) for c in table.text("gnss_time_utc")]), near)
        ok = np.isfinite(gnss) & np.isfinite(t_s)
        if ok.any():
            start_s, clock = float(np.median(gnss[ok] - t_s[ok])), "the GNSS clock (gnss_time_utc) and t_s"
    if start_s is None:
        for key in ("started_utc", "written_utc"):
            start_s = _header_utc_s(table, key)
            if start_s is not None:
                clock = f"the pass's start ({key}) and t_s"
                break
    if start_s is None:
        return None, ""
    return start_s + t_s, clock


def _zone(table: logs.Table) -> UtmZone:
    if "utm_zone" not in table.meta:
        raise InputFileError(f"{table.path}: no '# utm_zone:' header line, so its UTM metres cannot be placed")
    return UtmZone.parse(table.meta["utm_zone"])


def _wgs84(easting_m: np.ndarray, northing_m: np.ndarray, zone: UtmZone) -> tuple[np.ndarray, np.ndarray]:
    lat, lon = from_utm(np.asarray(easting_m, dtype=float), np.asarray(northing_m, dtype=float), zone)
    return np.atleast_1d(np.asarray(lat, dtype=float)), np.atleast_1d(np.asarray(lon, dtype=float))


def _waypoints(table: logs.Table) -> Export:
    lat, lon = table.floats("lat_deg"), table.floats("lon_deg")
    with np.errstate(invalid="ignore"):
        ok = (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0)  # NaN fails both
    if not ok.any():
        raise InputFileError(f"{table.path}: no waypoint with a latitude and longitude")
    alt = table.floats("alt_m")[ok] if table.has("alt_m") else None
    if alt is not None and not np.all(np.isfinite(alt)):
        alt = None  # KML and GPX take one altitude for every point or none
    name = Path(table.path).name
    times, clock = waypoint_times_s(table)
    track = _line("taught track", f"{int(ok.sum())} accepted fixes recorded by teachrepeat record", lat[ok], lon[ok],
                  alt, None if times is None else times[ok])
    return Export("waypoints", name, f"teachrepeat waypoints {name}", (track,), clock)


def _path(table: logs.Table) -> Export:
    from teachrepeat.pathio import load_path

    path, zone = load_path(table.path)
    lat, lon = _wgs84(path.easting_m, path.northing_m, zone)
    features = []
    for label, a, b in path.segment_spans():
        length = float(path.s_m[b] - path.s_m[a])
        kind = "row" if label.startswith("row") else "turn"
        features.append(_line(label, f"{kind} {label}: {length:.1f} m from s = {path.s_m[a]:.1f} m",
                              lat[a:b + 1], lon[a:b + 1]))
    features.append(Feature("start", "start of the taught path (s = 0)", lat[:1], lon[:1], marker=True))
    features.append(Feature("end", f"end of the taught path (s = {path.length_m:.1f} m)", lat[-1:], lon[-1:],
                            marker=True))
    name = Path(table.path).name
    return Export("path", name, f"teachrepeat path {name}: {path.length_m:.1f} m in UTM {zone}", tuple(features))


def _runlog(table: logs.Table) -> Export:
    zone = _zone(table)
    reasons = [r for r in table.text("stop_reason") if r] if table.has("stop_reason") else []
    reason = reasons[-1] if reasons else ""
    features: list[Feature] = []
    times, clock = runlog_times_s(table)
    for name, ecol, ncol, what in RUNLOG_TRACES:
        if not (table.has(ecol) and table.has(ncol)):
            continue
        e, n = table.floats(ecol), table.floats(ncol)
        ok = utm_plausible(e, n)  # a damaged cell (1e300) is no position: it became inf, inf in the KML
        if not ok.any():
            continue  # no true pose outside simulation; no fix at all
        lat, lon = _wgs84(e[ok], n[ok], zone)
        features.append(_line(name, f"{what}; {int(ok.sum())} ticks", lat, lon,
                              time_s=None if times is None else times[ok]))
    if not features:
        raise InputFileError(f"{table.path}: no tick has a position to export")
    last = features[0]  # the truth when there is one, as the report measures the end distance
    features.append(Feature(f"stop: {reason or 'none logged'}", f"where the pass ended ({last.name}); stop reason "
                            f"{reason or 'none logged'}", last.lat_deg[-1:], last.lon_deg[-1:], marker=True,
                            time_s=None if last.time_s is None else last.time_s[-1:]))
    name = Path(table.path).name
    return Export("runlog", name, f"teachrepeat run log {name}: stop reason {reason or 'none logged'}",
                  tuple(features), clock)


_READERS = {"waypoints": _waypoints, "path": _path, "runlog": _runlog}


def read_for_export(file: str | Path) -> Export:
    """The features of a waypoint file, a path or a run log, told apart by their header.

    Raises
    ------
    InputFileError
        unreadable, not one of the three kinds, no zone where UTM must be converted, or nothing to draw.
    """
    table = logs.read_table(file)
    reader = _READERS.get(table.kind)
    if reader is None:
        raise InputFileError(f"{table.path}: not a teachrepeat waypoint, path or run-log file "
                             f"(its first line names {table.kind or 'no kind'}); nothing to export")
    return reader(table)


# ------------------------------------------------------------------------------------------- writers


def to_geojson(ex: Export) -> str:
    """A GeoJSON FeatureCollection (RFC 7946: lon, lat[, alt]), each feature with its name and description."""
    import geojson

    feats = []
    for f in ex.features:
        coords = [(float(lo), float(la)) if f.alt_m is None else (float(lo), float(la), float(al))
                  for la, lo, al in zip(f.lat_deg, f.lon_deg, f.alt_m if f.alt_m is not None else f.lat_deg)]
        geom = (geojson.Point(coords[0], precision=GEOJSON_DECIMALS) if f.marker
                else geojson.LineString(coords, precision=GEOJSON_DECIMALS))
        feats.append(geojson.Feature(geometry=geom, properties={"name": f.name, "description": f.description}))
    doc = geojson.FeatureCollection(feats, name=ex.title, description=ex.description)
    if not doc.is_valid:
        raise InputFileError(f"export: GeoJSON not valid ({doc.errors()})")
    return geojson.dumps(doc, indent=1) + "\n"


def to_kml(ex: Export) -> str:
    """A KML document: a placemark per feature, lines coloured by kind, markers as points."""
    import simplekml

    kml = simplekml.Kml(name=ex.title)
    kml.document.description = ex.description
    for f in ex.features:
        alt = f.alt_m if f.alt_m is not None else np.zeros_like(f.lat_deg)
        coords = [(float(lo), float(la), float(al)) if f.alt_m is not None else (float(lo), float(la))
                  for la, lo, al in zip(f.lat_deg, f.lon_deg, alt)]
        if f.marker:
            kml.newpoint(name=f.name, description=f.description, coords=coords)
        else:
            ls = kml.newlinestring(name=f.name, description=f.description, coords=coords)
            ls.style.linestyle.width = 2
            ls.style.linestyle.color = _KML_COLOURS.get(f.name, _KML_COLOURS.get(f.name.split("-")[0], "ff000000"))
    return kml.kml()


def _datetime(t_s: float) -> datetime | None:
    """POSIX seconds as a UTC ``datetime`` (to the microsecond), None for NaN."""
    if not math.isfinite(t_s):
        return None
    return datetime(1970, 1, 1, tzinfo=timezone.utc) + timedelta(microseconds=round(t_s * 1e6))


def to_gpx(ex: Export) -> str:
    """A GPX 1.1 document: lines as tracks (one segment each), markers as waypoints, each point with its ``<time>``."""
    import gpxpy.gpx

    gpx = gpxpy.gpx.GPX()
    gpx.name, gpx.description, gpx.creator = ex.title, ex.description, "teachrepeat"
    for f in ex.features:
        alt = f.alt_m if f.alt_m is not None else [None] * len(f.lat_deg)
        when = [_datetime(t) for t in f.time_s] if f.time_s is not None else [None] * len(f.lat_deg)
        points = [(float(la), float(lo), None if al is None else float(al), t)
                  for la, lo, al, t in zip(f.lat_deg, f.lon_deg, alt, when)]
        if f.marker:
            la, lo, al, t = points[0]
            gpx.waypoints.append(gpxpy.gpx.GPXWaypoint(la, lo, elevation=al, time=t, name=f.name,
                                                       description=f.description))
            continue
        trk = gpxpy.gpx.GPXTrack(name=f.name, description=f.description)
        seg = gpxpy.gpx.GPXTrackSegment()
        seg.points.extend(gpxpy.gpx.GPXTrackPoint(la, lo, elevation=al, time=t) for la, lo, al, t in points)
        trk.segments.append(seg)
        gpx.tracks.append(trk)
    return gpx.to_xml()


#: ``--to`` choices: the file suffix and the writer of each format.
FORMATS = {"geojson": (".geojson", to_geojson), "kml": (".kml", to_kml), "gpx": (".gpx", to_gpx)}


def export_file(file: str | Path, fmt: str, out_file: str | Path | None = None, force: bool = False) -> ExportSummary:
    """Write ``file`` (waypoints, path or run log) as ``fmt`` (``geojson``, ``kml`` or ``gpx``).

    Parameters
    ----------
    file : the project file to export.
    fmt : one of :data:`FORMATS`.
    out_file : where to write; None for ``file`` with the format's suffix.
    force : write over an existing ``out_file``.

    Raises
    ------
    TeachRepeatError
        unknown format.
    OutputRefused
        the output is the input, or exists without ``force`` (:func:`teachrepeat.logs.check_outputs`).
    InputFileError
        the input cannot be exported (see :func:`read_for_export`) or the output cannot be written.
    """
    if fmt not in FORMATS:
        raise ValueRefused(f"the export format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    suffix, write = FORMATS[fmt]
    src = Path(file)
    out = Path(out_file) if out_file is not None else src.with_suffix(suffix)
    logs.check_outputs([("--out", out)], [("input", src)], force=force, stdout_ok=("--out",))
    ex = read_for_export(src)
    # Where it came from, in the description every format carries (GeoJSON, KML, GPX alike).
    ex = dataclasses.replace(ex, description=f"{ex.description}; "
                                             f"{logs.provenance_text(logs.provenance_of({ex.kind: src}))}")
    logs.write_text(out, write(ex))
    markers = sum(f.marker for f in ex.features)
    points = sum(len(f.lat_deg) for f in ex.features if not f.marker)
    return ExportSummary(str(src), ex.kind, fmt, str(out), len(ex.features) - markers, markers, points, ex.clock)

