"""Path files on disk and the ``spline`` service: waypoint CSV in, path CSV out.

This module does the file I/O around the pure :mod:`teachrepeat.path`.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from teachrepeat import logs
from teachrepeat.errors import InputFileError, ValueRefused
from teachrepeat.geo import UtmZone, to_utm, utm_zone_for
from teachrepeat.path import (BULB_RADIUS_MARGIN, CURVATURE_WINDOW_M, MAX_SPACING_M, MAX_WAYPOINT_GAP_M, MIN_SPACING_M,
                              BulbNote, TaughtPath, Undrivable, _drop_stationary, column_problems, drivability_problems,
                              fit_path, longest_waypoint_gap, offset_path_with_bulbs, offset_problems,
                              path_reversal_problems, radius_problems, u_turns)

#: How far (m) a waypoint file's own easting/northing may sit from a fresh projection of its
#: lat/lon before the file's columns are distrusted. record writes lat/lon to 1e-10 degrees
#: (1e-5 m) and UTM to 0.1 mm from the same projection, so anything past rounding is an edit or
#: another tool's projection, and the lat/lon win (0.5 m let a 0.4 m edit of lon pass unseen).
_UTM_AGREEMENT_M = 0.005
#: How far (m) a path's first point may sit from the first waypoint's lat/lon (its ``origin_*``
#: header lines) projected into the header's zone: the lever arm and the smoothing are metres;
#: a wrong zone is hundreds of kilometres.
_ORIGIN_AGREEMENT_M = 1000.0


#: Header line holding the SHA-256 of what spline wrote (:func:`path_digest`): a path whose file no
#: longer matches it is not driven (an editor's 1 m shift of every easting keeps every column
#: consistent, and a crop row over was driven, exit 0).
DIGEST_KEY = "data_sha256"
#: Header line holding the longest step between the taught waypoints (m), where along the path it
#: is: across a gap the spline is as smooth as anywhere, so only spline can know it.
GAP_KEY = "longest_waypoint_gap_m"
#: What a ``warning`` line of a path written with ``--accept-undrivable`` starts with: the kind and
#: the place, so that ``repeat`` can match the problem it finds again to the one accepted.
_ACCEPTED = re.compile(r"not drivable, accepted with --accept-undrivable \((\w+) at s = (-?[0-9.]+) m\): ")


def _header_hash(meta: dict[str, str]):
    """The SHA-256 of :func:`path_digest` fed the header lines: the column and data rows come next."""
    h = hashlib.sha256()
    for k, v in meta.items():
        if k != DIGEST_KEY:
            h.update(f"{k}: {v}\n".encode("utf-8"))
    return h


def path_digest(meta: dict[str, str], columns, rows) -> str:
    """SHA-256 (hex) of a path file's content: its header lines but :data:`DIGEST_KEY`, its column row
    and its data rows, as :class:`~teachrepeat.logs.CsvWriter` writes them.

    The header is part of it because it says what the rows mean and what was accepted about them
    (the zone, the base station, the longest waypoint gap, each ``--accept-undrivable`` place):
    deleting a warning line must make a path edited as surely as shifting its rows. Computed on the
    parsed lines (``key: value``, cells as read), so line endings an editor changed do not count, and
    every cell ``repeat`` will drive does.
    """
    h = _header_hash(meta)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(list(columns))
    # The rows as one text: the digest of the lines one after another is the digest of their concatenation.
    w.writerows(rows)
    h.update(out.getvalue().encode("utf-8"))
    return h.hexdigest()


def accepted_text(problem: Undrivable) -> str:
    """The ``warning`` header line of a place written with ``--accept-undrivable`` (kind, place, why)."""
    return f"not drivable, accepted with --accept-undrivable ({problem.kind} at s = {problem.s_m:.1f} m): {problem.text}"


def save_path(path: TaughtPath, out_file: str | Path, zone: UtmZone, source_file: str | Path,
              source_sha256: str, origin_deg: tuple[float, float] | None = None,
              base_station: str | None = None, longest_gap: tuple[float, float, str] = (0.0, 0.0, ""),
              offset: dict[str, str] | None = None) -> Path:
    """Write a path CSV (docs/design.md §3.3) with its zone, where it came from and when in the header.

    ``origin_deg`` (the first waypoint's lat, lon) lets :func:`load_path` check the zone.
    ``base_station`` (the waypoints' ``base_station`` header line) is kept for ``repeat``'s base check.
    ``longest_gap`` (:func:`teachrepeat.path.longest_waypoint_gap`: m, at s m, segment) is written as
    :data:`GAP_KEY` for ``repeat``'s gap check (a path made without waypoints has none: 0).
    ``offset`` (``spline --offset-m``: :func:`offset_header`) is written after ``units``. The
    header ends with :data:`DIGEST_KEY`, the SHA-256 of the rest (:func:`path_digest`).

    Returns
    -------
    Path of the written file.
    """
    meta = {"utm_zone": str(zone), **logs.provenance(source_file, source_sha256=source_sha256)}
    if origin_deg is not None:
        meta["origin_lat_deg"], meta["origin_lon_deg"] = (repr(round(float(v), 10)) for v in origin_deg)
    if base_station:
        meta["base_station"] = base_station
    gap_m, gap_s, gap_seg = longest_gap
    meta[GAP_KEY] = f"{gap_m:.3f} at s = {gap_s:.1f} m ({gap_seg or path.segment[0]})"
    meta.update({"spacing_m": repr(float(path.spacing_m)), "units": logs.PATH_UNITS, **(offset or {})})
    # A path written with --accept-undrivable says so in its own header, each place on its own
    # line, so that whoever repeats it later (and `repeat`) sees what was accepted.
    for i, text in enumerate(path.warnings):
        meta["warning" if i == 0 else f"warning_{i + 1}"] = text
    # The cells as logs.CsvWriter.write formats them (logs.float_cells), a column at a time: 1e5 waypoints
    # make a path of 2.4e5 rows, and formatting each cell through a dict took 8 s.
    columns = {"s_m": path.s_m, "easting_m": path.easting_m, "northing_m": path.northing_m,
               "heading_rad": path.heading_rad, "curvature_1pm": path.curvature_1pm}
    assert tuple(columns) + ("segment",) == logs.PATH_COLUMNS
    rows = list(zip(*(logs.float_cells(v) for v in columns.values()), (str(v) for v in path.segment)))
    meta[DIGEST_KEY] = path_digest(meta, logs.PATH_COLUMNS, rows)
    # Whole or not at all (logs.whole_file): a path cut short by a full disk is a valid, shorter path.
    with logs.whole_file(out_file) as tmp, logs.CsvWriter(tmp, kind="path", columns=logs.PATH_COLUMNS, meta=meta) as w:
        w.write_cells(rows)
    return Path(out_file)


def load_path(file: str | Path) -> tuple[TaughtPath, UtmZone]:
    """Read a path CSV written by :func:`save_path`.

    Raises
    ------
    InputFileError
        not a path file, no UTM zone, missing columns, fewer than 2 rows,
        empty or non-numeric cells, or arc length not strictly increasing.
    """
    path, zone, _meta = read_path(file)
    return path, zone


def read_path(file: str | Path) -> tuple[TaughtPath, UtmZone, dict[str, str]]:
    """:func:`load_path`, and the file's header lines (read once: a pass also wants its base station)."""
    path, zone, meta, _seal = read_sealed_path(file)
    return path, zone, meta


@dataclass(frozen=True)
class PathSeal:
    """What spline sealed into a path file, and whether the file as read still matches it.

    Attributes
    ----------
    written_sha256 : the header's :data:`DIGEST_KEY` line; None when there is none (a path from
        before it, or made by hand).
    read_sha256 : :func:`path_digest` of the file as read now.
    longest_gap_m : the header's :data:`GAP_KEY`, m; None when absent or not a number.
    longest_gap_text : that line as written (length, place, segment), for a message.
    """

    written_sha256: str | None
    read_sha256: str
    longest_gap_m: float | None = None
    longest_gap_text: str = ""

    @property
    def intact(self) -> bool:
        """The file is what spline wrote: a digest line, and the content matches it."""
        return self.written_sha256 is not None and self.written_sha256.lower() == self.read_sha256


def read_sealed_path(file: str | Path) -> tuple[TaughtPath, UtmZone, dict[str, str], PathSeal]:
    """:func:`read_path`, and the file's :class:`PathSeal` (what ``repeat`` checks before driving it)."""
    # The numbers parsed as the rows come, the digest made as they come (logs.read_columns): a 10 km
    # path kept as a string per cell cost 80 MiB that the process never gave back (issue 31).
    table = logs.read_columns(file, "path", logs.PATH_COLUMNS, logs.PATH_COLUMNS[:5], digest=_header_hash)
    where = table.path
    if "utm_zone" not in table.meta:
        raise InputFileError(f"{where}: not a teachrepeat path file (no '# utm_zone:' header line); "
                             "make one with `teachrepeat spline`")
    zone = UtmZone.parse(table.meta["utm_zone"])
    if len(table) < 2:
        raise InputFileError(f"{where}: only {len(table)} path row(s); a path needs at least 2")
    cols = {}
    for name in ("s_m", "easting_m", "northing_m", "heading_rad", "curvature_1pm"):
        arr = table.floats(name)
        if not np.all(np.isfinite(arr)):
            row = int(np.flatnonzero(~np.isfinite(arr))[0])
            raise InputFileError(f"{where}: column {name!r} is empty or not finite in data row {row + 1}")
        cols[name] = arr
    d = np.diff(cols["s_m"])
    if np.any(d <= 0.0):
        row = int(np.flatnonzero(d <= 0.0)[0])
        raise InputFileError(f"{where}: s_m does not increase at data row {row + 2} "
                             f"({cols['s_m'][row]:g} then {cols['s_m'][row + 1]:g})")
    _check_origin(table, zone, float(cols["easting_m"][0]), float(cols["northing_m"][0]))
    segment = table.text("segment")
    if any(not lab for lab in segment):
        raise InputFileError(f"{where}: empty segment label")
    try:
        spacing = float(table.meta.get("spacing_m", "nan"))
    except ValueError:
        spacing = math.nan
    if not (math.isfinite(spacing) and spacing > 0.0):
        spacing = float(np.median(d))
    gap_text = table.meta.get(GAP_KEY, "")
    try:
        gap_m = float(gap_text.split()[0]) if gap_text else None
    except ValueError:
        gap_m = None
    if gap_m is not None and not (math.isfinite(gap_m) and gap_m >= 0.0):
        gap_m = None
    seal = PathSeal(table.meta.get(DIGEST_KEY), table.digest, gap_m, gap_text)
    return TaughtPath(cols["s_m"], cols["easting_m"], cols["northing_m"], cols["heading_rad"],
                      cols["curvature_1pm"], tuple(segment), spacing, path_warnings(table.meta)), zone, table.meta, seal


#: What a refusal of a path for driving tells the operator to do.
_RESPLINE = "re-run teachrepeat spline on the waypoints"


def min_turn_radius_m(rover) -> float:
    """The tightest circle the front axle (the path's reference point) drives: full articulation, Eq. 7.

    ``rover`` is the profile's ``[rover]`` section; the same radius ``spline`` holds a path against.
    """
    from teachrepeat.control.pursuit import turning_radius_front_m

    return turning_radius_front_m(math.radians(rover.max_articulation_deg), rover.front_hinge_to_axle_m,
                                  rover.rear_hinge_to_axle_m)


def _accepted_for(problem: Undrivable, warnings: tuple[str, ...]) -> bool:
    """Whether a ``warning`` line (``spline --accept-undrivable``) names this problem: same kind, same place."""
    for w in warnings:
        m = _ACCEPTED.match(w)
        if m is None or m.group(1) != problem.kind:
            continue
        try:
            s = float(m.group(2))
        except ValueError:
            continue
        if abs(s - problem.s_m) <= CURVATURE_WINDOW_M:
            return True
    return False


def check_geometry(path: TaughtPath, where: str | Path, min_turn_radius_m: float | None) -> None:
    """The checks of :func:`check_for_driving` that need only the path's rows. Pure: raises or returns.

    * the columns agree with the path's own coordinates: heading with the direction of the
      points, curvature with the change of heading, ``s_m`` with the distance between points
      (:func:`teachrepeat.path.column_problems`; tolerances measured on spline's own output);
    * the rover can drive it: the same radius rule as ``spline`` (its margin included,
      :func:`teachrepeat.path.radius_problems`), and the path does not turn back on itself
      (:func:`teachrepeat.path.path_reversal_problems`), unless the header names that place as
      accepted with ``spline --accept-undrivable`` (``path.warnings``).

    Parameters
    ----------
    path : the path as read (with the header's warnings).
    where : the file, for the message.
    min_turn_radius_m : the rover's tightest front-axle radius, m (:func:`min_turn_radius_m`);
        None: no radius check.

    Raises
    ------
    InputFileError
        one line: what disagrees or is too tight, at which arc length and segment, and what to do.
    """
    for p in column_problems(path):
        raise InputFileError(f"{where}: {p.text}: the file was edited or damaged; {_RESPLINE}")
    for p in (*radius_problems(path, min_turn_radius_m), *path_reversal_problems(path)):
        if not _accepted_for(p, path.warnings):
            raise InputFileError(f"{where}: path not drivable: {p.text}, and {_RESPLINE} (not accepted with "
                                 "spline --accept-undrivable in its header)")


def check_for_driving(path: TaughtPath, where: str | Path, min_turn_radius_m: float | None, seal: PathSeal,
                      max_gap_m: float) -> None:
    """Refuse a path read from a file that ``repeat`` should not drive. Pure: raises or returns.

    What :func:`read_path` does not check (it also serves ``report`` and ``export``, which must
    read old, edited and accepted paths as they are), in this order:

    * the file is the one spline wrote (``seal``, :func:`path_digest`): no digest line, or content
      that no longer matches it, is refused whatever else holds;
    * the longest step between the taught waypoints (spline's :data:`GAP_KEY`) is at most
      ``max_gap_m`` (``[safety] max_path_gap_m``): no flag drives further on an invented path;
    * :func:`check_geometry`: columns, radius, reversals.

    Parameters
    ----------
    path : the path as read (with the header's warnings).
    where : the file, for the message.
    min_turn_radius_m : the rover's tightest front-axle radius, m; None: no radius check.
    seal : from :func:`read_sealed_path`.
    max_gap_m : longest waypoint gap driven, m.

    Raises
    ------
    InputFileError
        one line: what is wrong and what to do.
    """
    if seal.written_sha256 is None:
        raise InputFileError(f"{where}: no {DIGEST_KEY} line in its header, so it cannot be known unedited "
                             f"(a path from before spline wrote one, or made by hand); {_RESPLINE}")
    if not seal.intact:
        detail = next((f"; {p.text}" for p in column_problems(path)), "")
        raise InputFileError(f"{where}: edited since spline wrote it (its content does not match the header's "
                             f"{DIGEST_KEY}{detail}); {_RESPLINE}")
    if seal.longest_gap_m is None:
        raise InputFileError(f"{where}: no {GAP_KEY} line in its header, so its gaps cannot be checked; {_RESPLINE}")
    if seal.longest_gap_m > max_gap_m:
        place = seal.longest_gap_text.split(None, 1)[1] if " " in seal.longest_gap_text else ""
        raise InputFileError(f"{where}: path not drivable: {seal.longest_gap_m:.1f} m between the taught waypoints "
                             f"{place}, over [safety] max_path_gap_m {max_gap_m:g} m, which no flag drives past; "
                             "teach that stretch again")
    check_geometry(path, where, min_turn_radius_m)


def check_base_known(base, where: str | Path, accept_base_shift: bool) -> str | None:
    """Refuse a path whose teach recorded no base station, unless ``accept_base_shift``.

    A path without a base cannot be checked against the day's base: a base moved since the
    teach moves every row with it, unseen (a spreadsheet's re-save dropped the header and the
    rover drove past a moved base, exit 0). So no base is not a base that matches.

    Returns
    -------
    None when the path names a base; with ``accept_base_shift``, what was accepted, one line
    (for the screen and the run log's header).

    Raises
    ------
    InputFileError
        no base, without ``accept_base_shift``: one line.
    """
    if base is not None:
        return None
    if not accept_base_shift:
        raise InputFileError(f"{where}: names no base station (its teach recorded none), so a base moved since "
                             "the teach cannot be seen; not starting the pass (--accept-base-shift drives anyway)")
    return "the path names no base station (its teach recorded none): a moved base cannot be seen"


def base_from_meta(meta: dict[str, str], where: str | Path):
    """The ``base_station`` header line of a path file (``meta``, from ``where``) as a base station, or None.

    Raises
    ------
    InputFileError
        a ``base_station`` line that is not ``id N[, ECEF X Y Z m]``.
    """
    from teachrepeat.devices.ntrip import parse_base_header

    text = meta.get("base_station")
    if text is None:
        return None
    base = parse_base_header(text)
    if base is None:
        raise InputFileError(f"{where}: base_station header line {text!r} is not 'id N, ECEF X Y Z m'")
    return base


def path_warnings(meta: dict[str, str]) -> tuple[str, ...]:
    """The ``warning`` header lines of a path file (``spline --accept-undrivable``), in order."""
    keys = [k for k in meta if k == "warning" or (k.startswith("warning_") and k[8:].isdigit())]
    keys.sort(key=lambda k: 1 if k == "warning" else int(k[8:]))
    return tuple(meta[k] for k in keys)


def _check_origin(table: logs.Table | logs.ColumnTable, zone: UtmZone, e0: float, n0: float) -> None:
    """A path's header zone must be the zone its coordinates were made in (the origin's lat/lon says which)."""
    try:
        lat, lon = float(table.meta["origin_lat_deg"]), float(table.meta["origin_lon_deg"])
    except (KeyError, ValueError):
        return  # a path from before the origin was written: nothing to check against
    oe, on = to_utm(lat, lon, zone)
    if math.hypot(oe - e0, on - n0) > _ORIGIN_AGREEMENT_M:
        raise InputFileError(f"{table.path}: header says utm_zone {zone}, but the path was made from waypoints in "
                             f"{utm_zone_for(lat, lon)} (origin {lat:.6f}, {lon:.6f}); fix the header or spline again")


@dataclass(frozen=True)
class SplineSummary:
    """What :func:`spline_waypoints` did, for a one-screen summary.

    Attributes
    ----------
    waypoints_read : data rows read from the waypoint file.
    waypoints_used : distinct points the spline was fitted through.
    dropped_stationary : rows dropped as repeated or stationary (closer than min_step_m).
    skipped_rows : torn rows (power cut) and rows with an empty lat/lon, not read.
    length_m : path length.
    segments : ``(label, length_m)`` in path order.
    zone : UTM zone of the path.
    out_file : the path file written.
    warnings : each place the path is not drivable, when ``accept_undrivable`` wrote it anyway (also
        in its header, one ``warning`` line each).
    refused_by_repeat : why ``repeat`` will refuse the path whatever flag it is given (a waypoint
        gap over ``[safety] max_path_gap_m``), or "".
    base_station : the teach's base station as the waypoints' header gives it, or "" (``repeat``
        refuses a path without one unless ``--accept-base-shift``).
    bulb_turns : the U-turns an offset widened into bulb turns (the header's ``bulb_turns``), or "".
    """

    waypoints_read: int
    waypoints_used: int
    dropped_stationary: int
    skipped_rows: int
    length_m: float
    segments: tuple[tuple[str, float], ...]
    zone: UtmZone
    out_file: str
    warnings: tuple[str, ...] = ()
    refused_by_repeat: str = ""
    base_station: str = ""
    bulb_turns: str = ""


def spline_gap_limit_m(max_gap_m: float | None) -> float:
    """The longest waypoint gap ``spline`` writes without ``--accept-undrivable``, m: its own
    :data:`~teachrepeat.path.MAX_WAYPOINT_GAP_M`, or ``[safety] max_path_gap_m`` when tighter
    (``record`` warns of a gap over it as the teach goes)."""
    return MAX_WAYPOINT_GAP_M if max_gap_m is None else min(MAX_WAYPOINT_GAP_M, max_gap_m)


def offset_header(offset_right_m: float, source: Path, spacing_m: float, smoothing_m: float) -> dict[str, str]:
    """The header lines of a path written with ``spline --offset-m``: the offset and what it was made from."""
    side = "right" if offset_right_m >= 0.0 else "left"
    return {"offset_m": f"{offset_right_m!r} ({abs(offset_right_m):g} m {side} of the direction of travel)",
            "offset_source": f"the path splined from {source.name} at spacing {spacing_m:g} m, smoothing "
                             f"{smoothing_m:g} m, each point moved along its normal and splined again"}


def bulb_rate_1pm2(rover, control) -> float:
    """The largest curvature rate along a path the rover follows at ``[control] target_speed_mps``, 1/m^2:
    the full-lock curvature over the metres it drives while the joint swings from straight to full
    lock at ``[control] articulation_rate_dps`` (what the host assumes the valves achieve). A bulb
    turn's curvature changes no faster (:func:`teachrepeat.bulb.bulb_turn`)."""
    k_full = 1.0 / min_turn_radius_m(rover)
    swing_s = rover.max_articulation_deg / control.articulation_rate_dps
    return k_full / (swing_s * control.target_speed_mps)


def offset_spline(path: TaughtPath, where: str | Path, offset_right_m: float, min_turn_radius_m: float | None,
                  bulb_rate_1pm2: float = math.inf) -> tuple[TaughtPath, list[BulbNote]]:
    """``path`` moved ``offset_right_m`` to the right (negative: left), refused in one line where it cannot be driven.

    First the taught curvature's rule (:func:`teachrepeat.path.offset_problems`: past a turn's centre,
    or a radius the offset makes tighter than the rover's). A U-turn (:func:`teachrepeat.path.u_turns`)
    it makes too tight is widened into a bulb turn of :data:`~teachrepeat.path.BULB_RADIUS_MARGIN`
    over the rover's minimum radius, its curvature changing at most ``bulb_rate_1pm2`` a metre
    (:func:`bulb_rate_1pm2`); any other turn made too tight is refused, naming the place. Then the
    moved path is checked as ``repeat`` will check it (its columns, radius and reversals,
    :func:`check_geometry`). ``--accept-undrivable`` does not write an offset path that is not drivable.

    Returns
    -------
    (the moved path, one :class:`~teachrepeat.path.BulbNote` per widened turn)

    Raises
    ------
    InputFileError
        one line naming the first place (arc length on the taught path, segment).
    """
    problems = offset_problems(path, offset_right_m, min_turn_radius_m)
    turns = u_turns(path) if min_turn_radius_m else {}
    refused = [p for p in problems if p.segment not in turns]
    if refused:
        more = f" (and {len(refused) - 1} more)" if len(refused) > 1 else ""
        raise InputFileError(f"{where}: offset path not drivable: {refused[0].text}{more}")
    bulbs = sorted({p.segment for p in problems})
    try:
        moved, notes = offset_path_with_bulbs(path, offset_right_m, bulbs,
                                              (1.0 + BULB_RADIUS_MARGIN) * (min_turn_radius_m or 0.0), bulb_rate_1pm2)
    except ValueRefused as exc:
        raise InputFileError(f"{where}: offset path not drivable: {exc}; offset less or teach the turn wider") from None
    for p in (*column_problems(moved), *radius_problems(moved, min_turn_radius_m), *path_reversal_problems(moved)):
        raise InputFileError(f"{where}: offset path not drivable: {p.text} on the moved path; offset less or teach "
                             "the turn wider")
    return moved, notes


def spline_waypoints(waypoints_file: str | Path, out_file: str | Path, spacing_m: float = 0.1,
                     smoothing_m: float = 0.02, antenna_ahead_m: float = 0.0,
                     antenna_left_m: float = 0.0, min_step_m: float = 0.02, force: bool = False,
                     reads: tuple[tuple[str, str], ...] = (),
                     min_turn_radius_m: float | None = None, accept_undrivable: bool = False,
                     max_gap_m: float | None = None, offset_m: float = 0.0,
                     bulb_rate_1pm2: float = math.inf) -> SplineSummary:
    """Fit a path through a waypoint file and write it (the ``spline`` command).

    Parameters
    ----------
    waypoints_file : waypoint CSV from ``record`` (needs ``lat_deg``, ``lon_deg``).
    out_file : path CSV to write.
    spacing_m : path sample spacing, metres, 0 < spacing <= 5.
    smoothing_m : RMS waypoint noise the fit may smooth away, metres (0: interpolate).
    antenna_ahead_m, antenna_left_m : antenna lever arm from the reference point, body frame.
    min_step_m : waypoints closer than this to the last kept one are dropped.
    force : write over an existing ``out_file`` (never over the waypoints nor one of ``reads``);
        nothing else.
    reads : ``(what, file)`` of other files the command reads (the profile).
    min_turn_radius_m : the rover's tightest front-axle radius, m; None: no radius check
        (gaps and reversals are always checked, see :func:`teachrepeat.path.drivability_problems`).
    accept_undrivable : write a path that is not drivable, each place named in a ``warning``
        header line (``--accept-undrivable``); ``repeat`` drives those places, except a gap over
        ``max_gap_m``.
    max_gap_m : ``[safety] max_path_gap_m``, m: a waypoint gap longer than the lesser of it and
        :data:`~teachrepeat.path.MAX_WAYPOINT_GAP_M` is not drivable; None: the latter alone.
    offset_m : write the path moved this far to the right of its direction of travel (negative: left), m
        (``--offset-m``; :func:`offset_spline`, after the taught path's own checks); 0: the taught path.
    bulb_rate_1pm2 : largest curvature rate of a bulb turn an offset needs, 1/m^2 (:func:`bulb_rate_1pm2`).

    Raises
    ------
    OutputRefused
        ``out_file`` exists (without ``force``) or is an input; checked before anything is read.
    ValueRefused
        bad spacing or smoothing (worded as the quantity; ``runtime.options.SplineOptions`` words them as flags).
    InputFileError
        unreadable file, non-numeric cells, too few points, points in mixed UTM zones, a
        header zone that is not the zone of the waypoints' lat/lon; a path the rover cannot
        drive (tighter than its radius, a gap in the waypoints, a reversal), without
        ``accept_undrivable``: one line naming the first place (arc length, segment) and what to do.
    """
    if not (isinstance(spacing_m, (int, float)) and math.isfinite(spacing_m)
            and MIN_SPACING_M <= spacing_m <= MAX_SPACING_M):
        raise ValueRefused(f"spacing must be >= {MIN_SPACING_M:g} and <= {MAX_SPACING_M:g} m, got {spacing_m}")
    if not (isinstance(smoothing_m, (int, float)) and math.isfinite(smoothing_m) and smoothing_m >= 0.0):
        raise ValueRefused(f"smoothing must be >= 0 m, got {smoothing_m}")
    src = Path(waypoints_file)
    logs.check_outputs([("--out", out_file)], [("waypoints file", src), *reads], force)
    table = logs.read_table(src, kind="waypoints", required=("lat_deg", "lon_deg"))
    where = table.path
    lat, lon = table.floats("lat_deg"), table.floats("lon_deg")
    ok = np.isfinite(lat) & np.isfinite(lon)
    n_read = len(table)
    skipped = table.skipped_rows + int(np.count_nonzero(~ok))
    lat, lon = lat[ok], lon[ok]
    if len(lat) == 0:
        raise InputFileError(f"{where}: no waypoints with a latitude and longitude; need at least 4")

    zones = sorted({utm_zone_for(a, b) for a, b in zip(lat.tolist(), lon.tolist())},
                   key=lambda z: (z.hemisphere, z.number))
    if len(zones) > 1:
        listed = " and ".join(str(z) for z in zones) if len(zones) == 2 else ", ".join(str(z) for z in zones)
        raise InputFileError(f"{where}: waypoints span UTM zones {listed}; teach one field per file")
    zone = utm_zone_for(float(lat[0]), float(lon[0]))

    e = n = None
    header_zone = table.meta.get("utm_zone")
    if header_zone:
        try:
            said = UtmZone.parse(header_zone)
        except InputFileError:
            said = None
        if said is not None and said != zone:
            raise InputFileError(f"{where}: header says utm_zone {said}, but its waypoints' lat/lon are in {zone} "
                                 f"(first {float(lat[0]):.6f}, {float(lon[0]):.6f}); fix the header line")
    # lat/lon are the primary record; the file's own UTM columns are only a convenience, kept
    # when every row agrees with its lat/lon and recomputed otherwise (a probe moved lon 2.8 m on
    # 11 rows and the path ignored it: only the first row had been compared).
    e, n = (np.asarray(v, dtype=float) for v in to_utm(lat, lon, zone))
    if header_zone and table.has("easting_m") and table.has("northing_m"):
        fe, fn = table.floats("easting_m")[ok], table.floats("northing_m")[ok]
        with np.errstate(invalid="ignore", over="ignore"):
            if np.all(np.hypot(fe - e, fn - n) <= _UTM_AGREEMENT_M):  # NaN, 1e300 disagree
                e, n = fe, fn

    used = len(_drop_stationary(e, n, min_step_m))
    try:
        path = fit_path(e, n, spacing_m=spacing_m, smoothing_m=smoothing_m, min_step_m=min_step_m,
                        antenna_ahead_m=antenna_ahead_m, antenna_left_m=antenna_left_m)
    except InputFileError as exc:
        raise InputFileError(f"{where}: {exc}") from None
    # Gaps: spline's own limit, or the profile's if tighter, so that spline never writes without
    # --accept-undrivable a path that repeat refuses.
    gap_limit_m = spline_gap_limit_m(max_gap_m)
    problems = drivability_problems(path, e, n, min_turn_radius_m, max_gap_m=gap_limit_m, min_step_m=min_step_m)
    # repeat has no waypoints and looks for reversals in the path's own samples: one the fit made
    # that the waypoints do not show is refused there, so it is named here.
    found = [p.s_m for p in problems if p.kind == "reversal"]
    problems += [p for p in path_reversal_problems(path) if all(abs(p.s_m - s) > CURVATURE_WINDOW_M for s in found)]
    problems.sort(key=lambda p: p.s_m)
    if problems and not accept_undrivable:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise InputFileError(f"{where}: path not drivable: {problems[0].text}{more}; --accept-undrivable writes "
                             "it anyway")
    if problems:
        path = replace(path, warnings=tuple(accepted_text(p) for p in problems))
    offset = None
    if offset_m:
        path, bulbs = offset_spline(path, where, float(offset_m), min_turn_radius_m, bulb_rate_1pm2)
        offset = offset_header(float(offset_m), src, spacing_m, smoothing_m)
        if bulbs:
            offset["bulb_turns"] = "; ".join(b.text() for b in bulbs)
    gap = longest_waypoint_gap(path, e, n, min_step_m)
    refused = ""
    if max_gap_m is not None and gap[0] > max_gap_m:
        refused = (f"repeat will refuse it: {gap[0]:.1f} m between waypoints at s = {gap[1]:.1f} m ({gap[2]}) is over "
                   f"[safety] max_path_gap_m {max_gap_m:g} m")
    save_path(path, out_file, zone, src, logs.sha256_file(src), (float(lat[0]), float(lon[0])),
              table.meta.get("base_station"), gap, offset)
    return SplineSummary(
        waypoints_read=n_read,
        waypoints_used=used,
        dropped_stationary=len(e) - used,
        skipped_rows=skipped,
        length_m=path.length_m,
        segments=tuple(path.segment_lengths()),
        zone=zone,
        out_file=str(out_file),
        warnings=path.warnings,
        refused_by_repeat=refused,
        base_station=table.meta.get("base_station", ""),
        bulb_turns=(offset or {}).get("bulb_turns", ""),
    )
