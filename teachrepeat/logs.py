"""Waypoint, path and run-log files: schema, header, append-and-flush writer, tolerant reader.

Every file is CSV with a commented header::

    # teachrepeat waypoints v1
    # utm_zone: 17N
    # units: time_utc hhmmss.ss UTC; lat_deg/lon_deg WGS84 degrees; ...
    time_utc,lat_deg,lon_deg,...
    132819.60,41.57496591,-93.75057190,...

Rows are appended and flushed as they come (and fsync'd, for the files a
power cut must not lose), so a crash loses at most the row being written; the
reader skips such a torn last line and says how many it skipped.
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from teachrepeat.errors import InputFileError

SCHEMA_VERSION = 1

WAYPOINT_COLUMNS = (
    "time_utc", "lat_deg", "lon_deg", "alt_m", "fix_quality", "num_sats", "hdop",
    "easting_m", "northing_m", "speed_mps", "course_deg",
)
WAYPOINT_UNITS = ("time_utc hhmmss.ss UTC; lat_deg/lon_deg WGS84 degrees; alt_m above MSL; "
                  "fix_quality GGA code (4 RTK fixed, 5 RTK float); easting_m/northing_m UTM metres; "
                  "speed_mps over ground and course_deg true from RMC/VTG (empty when not sent)")

PATH_COLUMNS = ("s_m", "easting_m", "northing_m", "heading_rad", "curvature_1pm", "segment")
PATH_UNITS = ("s_m arc length; easting_m/northing_m UTM metres; heading_rad ENU yaw, CCW from east; "
              "curvature_1pm 1/m, positive turning left; segment row-N or turn-N")


@dataclass
class Table:
    """A file read back: its header metadata and its columns by name."""

    kind: str
    meta: dict[str, str]
    columns: list[str]
    rows: list[list[str]]
    skipped_rows: int = 0
    path: str = ""
    _cache: dict = field(default_factory=dict, repr=False)

    def __len__(self) -> int:
        return len(self.rows)

    def text(self, name: str) -> list[str]:
        i = self._index(name)
        return [r[i] for r in self.rows]

    def floats(self, name: str) -> np.ndarray:
        """A column as floats; empty cells are NaN."""
        if name not in self._cache:
            i = self._index(name)
            try:
                self._cache[name] = np.array([float(r[i]) if r[i] != "" else math.nan for r in self.rows])
            except ValueError as exc:
                raise InputFileError(f"{self.path}: column {name!r} holds a non-number ({exc})") from None
        return self._cache[name]

    def has(self, name: str) -> bool:
        return name in self.columns

    def _index(self, name: str) -> int:
        try:
            return self.columns.index(name)
        except ValueError:
            raise InputFileError(f"{self.path}: no column {name!r}") from None


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return ""
        return repr(round(v, 9))
    if isinstance(v, np.integer):
        return str(int(v))
    return str(v)


class CsvWriter:
    """Append-and-flush CSV writer with the project's header.

    Parameters
    ----------
    path : output file; its directory is created.
    kind : schema name written in the first header line (``waypoints``, ``path``, ``runlog``).
    columns : column names, in order.
    meta : ``key: value`` header lines (UTM zone, units, source...).
    fsync : fsync every row (waypoints: a power cut must not lose the teach).
    """

    def __init__(self, path: str | Path, kind: str, columns, meta: dict[str, str] | None = None,
                 fsync: bool = False) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self._fsync = fsync
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, "w", encoding="utf-8", newline="")
        except OSError as exc:
            raise InputFileError(f"cannot write {self.path}: {exc.strerror}") from None
        self._f.write(f"# teachrepeat {kind} v{SCHEMA_VERSION}\n")
        for k, v in (meta or {}).items():
            self._f.write(f"# {k}: {v}\n")
        self._f.write(",".join(self.columns) + "\n")
        self._flush()
        self.rows_written = 0

    def write(self, row: dict) -> None:
        """Write one row (missing keys are empty cells) and flush it to disk."""
        self._f.write(",".join(_fmt(row.get(c)) for c in self.columns) + "\n")
        self.rows_written += 1
        self._flush()

    def _flush(self) -> None:
        self._f.flush()
        if self._fsync:
            os.fsync(self._f.fileno())

    def close(self) -> None:
        if not self._f.closed:
            self._flush()
            self._f.close()

    def __enter__(self) -> "CsvWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_table(path: str | Path, kind: str | None = None, required=()) -> Table:
    """Read a project CSV (or any CSV with a header row, for routes).

    Lines starting with ``#`` before the column row are header metadata. A
    torn last row (fewer cells than columns, from a power cut) is skipped and
    counted in ``skipped_rows``.

    Raises
    ------
    InputFileError
        file missing, unreadable, of another kind, or lacking a ``required`` column.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputFileError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(f"{p}: cannot read ({exc})") from None
    meta: dict[str, str] = {}
    file_kind = ""
    lines = text.splitlines()
    i = 0
    while i < len(lines) and (lines[i].startswith("#") or not lines[i].strip()):
        line = lines[i].lstrip("#").strip()
        if line.startswith("teachrepeat "):
            file_kind = line.split()[1]
        elif ":" in line:
            k, v = line.split(":", 1)
            meta[k.strip()] = v.strip()
        i += 1
    if i >= len(lines):
        raise InputFileError(f"{p}: empty file (no column header)")
    if kind is not None and file_kind and file_kind != kind:
        raise InputFileError(f"{p}: this is a {file_kind} file, expected {kind}")
    reader = csv.reader(io.StringIO("\n".join(lines[i:])))
    columns = [c.strip() for c in next(reader)]
    rows, skipped = [], 0
    for r in reader:
        if not r or (len(r) == 1 and not r[0].strip()) or r[0].startswith("#"):
            continue
        if len(r) < len(columns):
            skipped += 1
            continue
        rows.append([c.strip() for c in r[: len(columns)]])
    missing = [c for c in required if c not in columns]
    if missing:
        raise InputFileError(f"{p}: missing column(s) {', '.join(missing)}")
    return Table(file_kind or (kind or ""), meta, columns, rows, skipped, str(p))
