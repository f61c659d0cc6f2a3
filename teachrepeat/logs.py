"""Waypoint, path and run-log files: schema, header, append-and-flush writer, tolerant reader.

Every file is CSV with a commented header::

    # teachrepeat waypoints v1
    # utm_zone: 17N
    # units: time_utc hhmmss.ss UTC; lat_deg/lon_deg WGS84 degrees; ...
    time_utc,lat_deg,lon_deg,...
    132819.60,41.57496591,-93.75057190,...

Rows are appended and flushed as they come (and fsync'd, for the files a
power cut must not lose), so a crash loses at most the row being written; the
reader skips such a torn last line and says so on stderr. A row that cannot be
written (disk full) is cut back off the file, so the last complete row stays
the last line, and :class:`~teachrepeat.errors.WriteFailed` says which file.

Every command that writes calls :func:`check_outputs` before it does any
work: an existing file or one of the command's own inputs is never written
over (an existing file only with ``--force``), and an output is a regular file:
a device, FIFO or socket (or a link to one) is refused, ``--force`` or not, and
looked at again where the file is opened or renamed into place (:func:`not_regular`). Headers say where a file came
from (:func:`provenance`): the UTC time it was written, the software version,
the source file's name and SHA-256.
"""

from __future__ import annotations

import csv
import errno
import hashlib
import io
import math
import os
import re
import stat
import sys
from array import array
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from teachrepeat.errors import InputFileError, OutputRefused, WriteFailed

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

RUNLOG_COLUMNS = (
    "t_s", "control_tick", "est_easting_m", "est_northing_m", "est_heading_rad", "est_speed_mps", "est_articulation_deg",
    "est_roll_deg", "est_pitch_deg", "est_position_sd_m", "est_odometry_scale", "est_imu1_heading_bias_deg",
    "est_imu2_heading_bias_deg", "gnss_easting_m", "gnss_northing_m", "fix_quality", "num_sats", "fix_age_s",
    "corrections_age_s", "gnss_rejected",
    "path_s_m", "cross_track_m", "segment", "goal_easting_m", "goal_northing_m",
    "articulation_target_deg", "articulation_deg", "relay_left", "relay_right", "relay_switches", "speed_target_mps",
    "speed_command", "enc_left_count", "enc_right_count", "imu_heading_deg", "fw_state", "fw_faults",
    "fw_latched_faults", "stop_reason", "true_easting_m", "true_northing_m", "true_heading_rad", "true_articulation_deg",
    "true_speed_mps", "true_roll_deg", "true_pitch_deg",
)
RUNLOG_UNITS = ("t_s seconds since pass start; control_tick 1 where the tracking law ran; positions UTM metres at the reference point (front axle centre "
                "on the ground); headings rad ENU CCW from east; articulation degrees positive left; "
                "cross_track_m positive left of path; speed_command swashplate servo % of travel; "
                "imu_heading_deg compass degrees (clockwise from magnetic north); roll degrees positive right side down, pitch "
                "degrees positive nose up; est_odometry_scale ground distance per counted wheel distance, as the filter has it now (1 - slip, and the encoders' own error); "
                "est_imuN_heading_bias_deg what compass N reads clockwise of the truth; gnss_rejected fixes the gate "
                "has rejected so far; gnss_easting_m/northing_m the fix carried to the reference point through "
                "the estimated heading, roll and pitch, with fix_quality and num_sats only on the row after a new fix "
                "arrived (empty otherwise: a fix is never repeated); fix_age_s seconds since the last accepted fix; "
                "corrections_age_s seconds since the last RTK corrections (the NTRIP stream's last RTCM3 frame, else "
                "the last GGA's age of differential plus the time since that GGA; empty when unknown); "
                "relay_switches changes of relay state the navigation controller has made since it booted (cumulative); "
                "fw_faults the controller's fault bits present now, fw_latched_faults those latched since its last "
                "re-arm (devices/link.py FAULT_*); "
                "articulation_target_deg as sent to the navigation controller, in its pot's frame (that of articulation_deg, "
                "the telemetry's; est_articulation_deg is the estimate's)")


@dataclass
class Table:
    """A file read back: its header metadata and its columns by name.

    ``declared_kind`` is the kind its own first header line names (``# teachrepeat runlog v1``),
    "" for a file without one (``kind`` is then the kind it was read as); ``line_numbers`` holds
    the file's line number (1-based) of each row, for messages that name the line.
    """

    kind: str
    meta: dict[str, str]
    columns: list[str]
    rows: list[list[str]]
    skipped_rows: int = 0
    path: str = ""
    _cache: dict = field(default_factory=dict, repr=False)
    declared_kind: str = ""
    line_numbers: list[int] = field(default_factory=list, repr=False)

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
    t = type(v)  # the run log's cells are plain floats, ints and strings: each its own branch's result at once
    if t is float:
        return "" if v != v else repr(round(v, 9))
    if t is int or t is str:
        return str(v)
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return ""
        return repr(round(v, 9))
    if isinstance(v, np.integer):
        return str(int(v))
    return str(v)


def float_cells(values) -> list[str]:
    """:func:`_fmt` of each of an array of floats (NaN an empty cell), without its per-cell type tests."""
    return ["" if v != v else repr(round(v, 9)) for v in np.asarray(values, dtype=float).tolist()]


def cells(row: dict, columns) -> list[str]:
    """A row's cells as :class:`CsvWriter` writes them (missing keys are empty), for a digest of the rows."""
    return [_fmt(row.get(c)) for c in columns]


class CsvWriter:
    """Append-and-flush CSV writer with the project's header.

    Each row goes to the file in one unbuffered write; a write that fails
    (disk full, card pulled) is cut back off, so the file ends with the last
    complete row, and raises :class:`~teachrepeat.errors.WriteFailed`.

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
        self._good_size = 0  # bytes on disk up to the end of the last complete line
        self.rows_written = 0
        self.failed = False
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # Unbuffered: what write() returns for is on its way to the disk, and nothing
            # is left in a buffer for close() to fail on later.
            self._f = _open_regular(self.path)
        except WriteFailed:
            raise
        except OSError as exc:
            raise WriteFailed(f"cannot write {self.path}: {exc.strerror or exc}", exc.errno) from None
        header = [f"# teachrepeat {kind} v{SCHEMA_VERSION}\n"]
        header += [f"# {k}: {v}\n" for k, v in (meta or {}).items()]
        header.append(",".join(self.columns) + "\n")
        self._put("".join(header))

    def write(self, row: dict) -> None:
        """Write one row (missing keys are empty cells) and flush it to disk."""
        # csv quoting only where a cell needs it (a stop reason with a comma), so plain rows are
        # the same bytes as ",".join would give and every reader of CSV splits them right: a row
        # with no cell csv would quote (none holds a comma, a quote or a line break) is that join.
        cs = cells(row, self.columns)
        plain = "".join(cs)
        if len(cs) > 1 and not ("," in plain or '"' in plain or "\n" in plain or "\r" in plain):
            self._put(",".join(cs) + "\n")
        else:
            line = io.StringIO()
            csv.writer(line, lineterminator="\n").writerow(cs)
            self._put(line.getvalue())
        self.rows_written += 1

    def write_cells(self, rows, rows_per_write: int = 4096) -> None:
        """Write many rows of cells already formatted (:func:`cells`), in the column order, a few
        thousand rows a write: for a derived file written whole (``whole_file``), not a log whose
        every row must be on its way to the disk as it comes. A failed write is cut back to the
        last whole batch and raises :class:`~teachrepeat.errors.WriteFailed`, as :meth:`write`."""
        rows = list(rows)
        for a in range(0, len(rows), rows_per_write):
            text = io.StringIO()
            csv.writer(text, lineterminator="\n").writerows(rows[a:a + rows_per_write])
            self._put(text.getvalue())
            self.rows_written += len(rows[a:a + rows_per_write])

    def fileno(self) -> int:
        """The open file's descriptor."""
        return self._f.fileno()

    def _put(self, text: str) -> None:
        if self.failed:
            raise WriteFailed(f"cannot write {self.path}: an earlier write failed")
        data = memoryview(text.encode("utf-8"))
        try:
            while data:
                n = self._f.write(data)
                data = data[n:]
            if self._fsync:
                os.fsync(self._f.fileno())
        except OSError as exc:
            self.failed = True
            self._cut_back()
            kept = f" (the {self.rows_written} rows before are kept)" if self.rows_written else ""
            raise WriteFailed(f"cannot write {self.path}: {exc.strerror or exc}{kept}", exc.errno) from None
        self._good_size += len(text.encode("utf-8"))

    def _cut_back(self) -> None:
        """Take a half-written line off the file again (not possible on a device such as /dev/full)."""
        try:
            os.ftruncate(self._f.fileno(), self._good_size)
        except OSError:
            pass

    def close(self) -> None:
        if not self._f.closed:
            try:
                if self._fsync and not self.failed:
                    os.fsync(self._f.fileno())
            except OSError:
                pass  # every row was already written, and fsync'd one by one
            finally:
                self._f.close()

    def __enter__(self) -> "CsvWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# -- where files come from, and what may be written ----------------------------------------
def software_version() -> str:
    """``teachrepeat X.Y.Z`` as installed (``unknown`` when run from an uninstalled tree)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"teachrepeat {version('teachrepeat')}"
    except PackageNotFoundError:
        return "teachrepeat unknown"


def sha256_file(file: str | Path) -> str:
    """The file's SHA-256, hex."""
    h = hashlib.sha256()
    try:
        with open(file, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 16), b""):
                h.update(chunk)
    except OSError as exc:
        raise InputFileError(f"{file}: cannot read ({exc.strerror or exc})") from None
    return h.hexdigest()


def utc_text(now: datetime | None = None) -> str:
    """``2024-05-01T13:28:19Z``: the time a file is written, for its header."""
    now = now or datetime.now(timezone.utc)
    return now.astimezone(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def provenance(source: str | Path | None = None, now: datetime | None = None,
               source_sha256: str | None = None) -> dict[str, str]:
    """Header lines every written file starts with: when (UTC), by what software, and from which file.

    ``source_sha256`` saves hashing the source again when the caller has it.
    """
    meta = {"written_utc": utc_text(now), "software": software_version()}
    if source is not None:
        meta["source"] = Path(source).name
        meta["source_sha256"] = source_sha256 or sha256_file(source)
    return meta


def provenance_of(files: dict[str, str | Path]) -> dict:
    """Where a derived output (a JSON report, a figure, an export) came from: when, by what, from which files.

    ``files`` maps each input's role ("runlog", "path"...) to its file; each is given by name and
    SHA-256, so that the output can be matched to the very files it was made from.
    """
    meta = provenance()
    meta["sources"] = {role: {"file": Path(f).name, "sha256": sha256_file(f)} for role, f in files.items()}
    return meta


def provenance_text(meta: dict) -> str:
    """:func:`provenance_of` in one line, for a description or a PNG's text chunk."""
    src = "; ".join(f"{role} {s['file']} (SHA-256 {s['sha256']})" for role, s in meta["sources"].items())
    return f"written {meta['written_utc']} by {meta['software']} from {src}"


def timestamped(stem: str, suffix: str = ".csv", now: datetime | None = None) -> str:
    """A default output name that two runs cannot share: ``waypoints-20240501-132819.csv`` (local time)."""
    return f"{stem}-{(now or datetime.now()):%Y%m%d-%H%M%S}{suffix}"


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


#: The file name that means standard output, for the outputs that may go there (JSON, exports): never a file "-".
STDOUT = "-"
_DATA_OUT: list = []  # where "-" writes while the human-readable lines go to stderr (:func:`stdout_for_data`)


def is_stdout(file: str | Path | None) -> bool:
    """``file`` is ``-``: standard output, not a file of that name."""
    return file is not None and str(file) == STDOUT


@contextmanager
def stdout_for_data(asked: bool) -> Iterator[None]:
    """With ``-`` given for an output (``asked``), the block's own lines go to stderr: stdout carries the data alone."""
    if not asked:
        yield
        return
    from contextlib import redirect_stdout

    _DATA_OUT.append(sys.stdout)
    try:
        with redirect_stdout(sys.stderr):
            yield
    finally:
        _DATA_OUT.pop()


def check_outputs(outputs: Iterable[tuple[str, str | Path | None]], inputs: Iterable[tuple[str, str | Path | None]] = (),
                  force: bool = False, stdout_ok: Iterable[str] = ()) -> None:
    """Refuse, before any work, to write where a file would be lost.

    Parameters
    ----------
    outputs : ``(flag, file)`` for each file the command will write (None: not asked for).
    inputs : ``(what, file)`` for each file the command reads.
    force : allow writing over an existing file (never over an input, nor one output over another).
    stdout_ok : the flags whose output may be ``-``, standard output (JSON, exports); ``-`` for another is
        refused, never written as a file named ``-``.

    Raises
    ------
    OutputRefused
        an output is an input, names the same file as another output, exists
        (without ``force``), is not a regular file (a directory, a device such as
        ``/dev/null`` or a serial port, a FIFO, a socket, or a link to one of these;
        ``force`` never replaces one: as root, renaming over ``/dev/ttyACM0`` deleted
        the receiver's node), or lies where nothing can be written. One line per problem.
    """
    problems: list[str] = []
    ins = [(what, Path(f)) for what, f in inputs if f is not None]
    seen: list[tuple[str, Path]] = []
    allowed, on_stdout = set(stdout_ok), []
    for flag, f in outputs:
        if f is None:
            continue
        if is_stdout(f):
            if flag not in allowed:
                problems.append(f"{flag} -: only JSON and exports go to standard output; give a file name")
            elif on_stdout:
                problems.append(f"{flag} - and {on_stdout[0]} - both ask for standard output; give one a file name")
            on_stdout.append(flag)
            continue
        p = Path(f)
        hit = next((what for what, q in ins if _same_file(p, q)), None)
        twin = next((other for other, q in seen if _same_file(p, q)), None)
        seen.append((flag, p))
        if hit is not None:
            problems.append(f"{flag} {p} is the {hit} this command reads; choose another name")
        elif twin is not None:
            problems.append(f"{flag} {p} is also given as {twin}; choose another name")
        elif p.is_dir():
            problems.append(f"{flag} {p} is a directory; give a file name")
        elif p.exists() or p.is_symlink():
            odd = not_regular(p)
            if odd:
                problems.append(f"{flag} {p} {odd}; give a regular file's name (--force replaces nothing else)")
            elif not force:
                problems.append(f"{flag} {p} exists; choose another name, or give --force to write over it")
        else:
            where = _writable_parent(p)
            if where:
                problems.append(f"{flag} {p}: {where}")
    if problems:
        raise OutputRefused("\n".join(problems))


#: What :func:`not_regular` calls a file of each type.
_FILE_TYPES = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
               (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"))


def _type_name(mode: int) -> str:
    return next((name for test, name in _FILE_TYPES if test(mode)), "not a regular file")


def not_regular(file: str | Path, st: os.stat_result | None = None) -> str:
    """Why ``file`` is no output to write, as words after its name (``is a FIFO, not a regular file``), or "".

    Absent, a regular file, or a link to either (a dangling link: its target is created) is fine.
    A link counts as what it points at: a link to ``/dev/null`` is the device. ``st``: the file's
    ``os.stat`` already taken (an open file's ``fstat``).
    """
    p = Path(file)
    if st is None:
        try:
            st = os.stat(p)
        except OSError:
            return ""  # absent, or a dangling link
    if stat.S_ISREG(st.st_mode):
        return ""
    kind = _type_name(st.st_mode)
    if os.path.islink(p):
        return f"links to {os.path.realpath(p)}, {kind}, not a regular file"
    return f"is {kind}, not a regular file"


def _open_regular(path: Path):
    """``open(path, "wb", buffering=0)`` for a regular file only, checked on the open file itself.

    Opened without blocking (a FIFO would wait for a reader) and without truncating, then
    ``fstat``: anything but a regular file is closed again untouched (:class:`WriteFailed`), even
    one that took the place of the file checked before the work began.
    """
    odd = not_regular(path)  # before the open: opening a serial port can reset what is on it
    if not odd:
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_NONBLOCK | os.O_CLOEXEC | os.O_NOCTTY, 0o666)
        except OSError as exc:
            if exc.errno != errno.ENXIO:  # ENXIO: a FIFO without a reader, or a socket
                raise
            odd = not_regular(path) or "is not a regular file"
        else:
            odd = not_regular(path, os.fstat(fd))
            if odd:
                os.close(fd)
            else:
                os.set_blocking(fd, True)
                os.ftruncate(fd, 0)
                return os.fdopen(fd, "wb", buffering=0)
    raise WriteFailed(f"cannot write {path}: {_it(odd)}")


def _it(odd: str, now: bool = False) -> str:
    """:func:`not_regular`'s words said of the output: ``it is (now) a FIFO...``, ``it (now) links to...``."""
    if odd.startswith("is "):
        return f"it is {'now ' if now else ''}{odd[3:]}"
    return f"it {'now ' if now else ''}{odd}"


def _writable_parent(p: Path) -> str:
    """Why nothing can be written at ``p`` (whose directory may not exist yet), or ""."""
    d = p.parent
    while not d.exists():
        if d.parent == d:
            break
        d = d.parent
    if not d.is_dir():
        return f"cannot create it: {d} is not a directory"
    if not os.access(d, os.W_OK | os.X_OK):
        return f"cannot write in {d} (permission denied)"
    return ""


def read_table(path: str | Path, kind: str | None = None, required=(), warn=None) -> Table:
    """Read a project CSV (or any CSV with a header row, for routes).

    Lines starting with ``#`` before the column row are header metadata. A
    torn row (fewer cells than columns) and, in a file this project wrote, a
    last line without its newline (what a crash or a power cut leaves) are
    skipped, counted in ``skipped_rows`` and reported through ``warn``.

    Parameters
    ----------
    warn : called with one line when rows are skipped; None prints it on stderr.

    Raises
    ------
    InputFileError
        file missing, unreadable, of another kind, or lacking a ``required`` column.
    """
    p = Path(path)
    try:
        # utf-8-sig: a CSV saved by a spreadsheet ("CSV UTF-8") starts with a byte-order mark,
        # which would otherwise stick to the first column's name ("missing column(s) lat_deg").
        text = p.read_text(encoding="utf-8-sig")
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
    body = lines[i:]
    torn_tail = 0
    # Our writers end every line with a newline: a last line without one was cut short.
    if file_kind and len(body) > 1 and not text.endswith(("\n", "\r")):
        body, torn_tail = body[:-1], 1
    reader = csv.reader(io.StringIO("\n".join(body)))
    columns = [c.strip() for c in next(reader)]
    rows, skipped, numbers = [], torn_tail, []
    for r in reader:
        if not r or (len(r) == 1 and not r[0].strip()) or r[0].startswith("#"):
            continue
        if len(r) < len(columns):
            skipped += 1
            continue
        rows.append([c.strip() for c in r[: len(columns)]])
        numbers.append(i + reader.line_num)  # the column row is the file's line i + 1
    missing = [c for c in required if c not in columns]
    if missing:
        raise InputFileError(f"{p}: missing column(s) {', '.join(missing)}")
    if skipped:
        say = warn or (lambda line: print(f"teachrepeat: warning: {line}", file=sys.stderr))
        say(f"{p}: skipped {skipped} partial line{'s' if skipped > 1 else ''} (what a crash or a power cut "
            f"leaves); read {len(rows)} complete rows")
    return Table(file_kind or (kind or ""), meta, columns, rows, skipped, str(p), declared_kind=file_kind,
                 line_numbers=numbers)


#: What ``str.splitlines`` (which :func:`read_table` splits a file with) takes for a line break beside "\n".
_OTHER_LINE_BREAKS = re.compile("[\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]")


@dataclass
class ColumnTable:
    """A file read by :func:`read_columns`: its numeric columns as float arrays, its other columns as text.

    The same reading as :class:`Table` (the same rows, the same ``float()`` of the same cells, the same
    errors), without a string kept for every cell. ``digest`` is the hex digest of the hash
    ``read_columns`` was given, fed the column row and the data rows as read (None without one).
    """

    kind: str
    meta: dict[str, str]
    columns: list[str]
    numeric: dict[str, np.ndarray]
    texts: dict[str, list[str]]
    n_rows: int
    skipped_rows: int = 0
    path: str = ""
    digest: str | None = None
    declared_kind: str = ""
    _bad: dict[str, str] = field(default_factory=dict, repr=False)

    def __len__(self) -> int:
        return self.n_rows

    def floats(self, name: str) -> np.ndarray:
        """A numeric column; empty cells are NaN. Raises what :meth:`Table.floats` raises on a non-number."""
        if name not in self.numeric:
            raise InputFileError(f"{self.path}: no column {name!r}")
        if name in self._bad:
            raise InputFileError(f"{self.path}: column {name!r} holds a non-number ({self._bad[name]})")
        return self.numeric[name]

    def text(self, name: str) -> list[str]:
        if name not in self.texts:
            raise InputFileError(f"{self.path}: no column {name!r}")
        return self.texts[name]

    def has(self, name: str) -> bool:
        return name in self.columns


def _lines(text: str) -> Iterator[str]:
    """``text.splitlines()`` one line at a time, for a text whose only line break is "\n"."""
    pos, end = 0, len(text)
    while pos < end:
        j = text.find("\n", pos)
        if j < 0:
            yield text[pos:]
            return
        yield text[pos:j]
        pos = j + 1


def read_columns(path: str | Path, kind: str, required, numeric, digest=None, warn=None) -> ColumnTable:
    """:func:`read_table` for a large file of numbers: the columns ``numeric`` parsed to floats as the rows come.

    A 10 km path is 10^5 rows; kept as a string per cell (:func:`read_table`) it cost some 80 MiB,
    which the process never gave back (issue 31). Here each row's numeric cells become doubles
    (Python's ``float()`` of the same stripped text: the same values, bit for bit) and only the
    other ``required`` columns keep their text (one string object per distinct label). The rows
    read, skipped and warned about, and every error, are :func:`read_table`'s: a non-number in a
    numeric column is raised when that column is asked for (:meth:`ColumnTable.floats`), as there.

    Parameters
    ----------
    numeric : names of the ``required`` columns to parse as floats.
    digest : ``meta -> hash object`` (hashlib's), or None: called once the header is read, the object is
        fed the column row and each data row as :class:`CsvWriter` writes them (cells as read), and
        its hex digest is the table's ``digest``.
    warn : as :func:`read_table`.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")  # as read_table (the same errors, the byte-order mark)
    except FileNotFoundError:
        raise InputFileError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(f"{p}: cannot read ({exc})") from None
    ends_in_newline = text.endswith(("\n", "\r"))
    # One line at a time where "\n" is the only break (every file this project writes); a file with
    # others ("\r\n" from an editor) is split as read_table splits it, all at once.
    lines = iter(text.splitlines()) if _OTHER_LINE_BREAKS.search(text) else _lines(text)
    meta: dict[str, str] = {}
    file_kind = ""
    line = next(lines, None)
    while line is not None and (line.startswith("#") or not line.strip()):
        head = line.lstrip("#").strip()
        if head.startswith("teachrepeat "):
            file_kind = head.split()[1]
        elif ":" in head:
            k, v = head.split(":", 1)
            meta[k.strip()] = v.strip()
        line = next(lines, None)
    if line is None:
        raise InputFileError(f"{p}: empty file (no column header)")
    if kind is not None and file_kind and file_kind != kind:
        raise InputFileError(f"{p}: this is a {file_kind} file, expected {kind}")
    first = line
    dropped = [0]

    def body() -> Iterator[str]:
        # read_table's csv reads "\n".join(body): each line but the last with its "\n"; a last line
        # without its newline (in a file this project wrote) is a torn one, dropped and counted.
        prev, n = first, 1
        for nxt in lines:
            yield prev + "\n"
            prev, n = nxt, n + 1
        if file_kind and n > 1 and not ends_in_newline:
            dropped[0] = 1
            return
        yield prev

    reader = csv.reader(body())
    columns = [c.strip() for c in next(reader)]
    width = len(columns)
    missing = [c for c in required if c not in columns]
    if missing:
        raise InputFileError(f"{p}: missing column(s) {', '.join(missing)}")
    num_at = [(name, columns.index(name)) for name in numeric]
    txt_at = [(name, columns.index(name)) for name in required if name not in numeric]
    # array("d"): 8 bytes a number, no float object kept (a list of floats is 32 bytes a number)
    nums: dict[str, array] = {name: array("d") for name, _ in num_at}
    txts: dict[str, list[str]] = {name: [] for name, _ in txt_at}
    bad: dict[str, str] = {}
    labels: dict[str, str] = {}
    h = digest(meta) if digest is not None else None
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(columns)
    batch: list[list[str]] = []
    skipped = n_rows = 0
    nan = math.nan
    for r in reader:
        if not r or (len(r) == 1 and not r[0].strip()) or r[0].startswith("#"):
            continue
        if len(r) < width:
            skipped += 1
            continue
        cells = [c.strip() for c in r[:width]]
        n_rows += 1
        for name, i in num_at:
            c = cells[i]
            try:
                nums[name].append(float(c) if c != "" else nan)
            except ValueError as exc:
                bad.setdefault(name, str(exc))  # read_table's message names the first, in row order
                nums[name].append(nan)
        for name, i in txt_at:
            c = cells[i]
            txts[name].append(labels.setdefault(c, c))
        if h is not None:
            batch.append(cells)
            if len(batch) == 4096:  # hashed in batches: the digest of the whole text, a little of it in memory
                w.writerows(batch)
                h.update(out.getvalue().encode("utf-8"))
                out.seek(0)
                out.truncate()
                batch.clear()
    skipped += dropped[0]
    if h is not None:
        w.writerows(batch)
        h.update(out.getvalue().encode("utf-8"))
    arrays = {name: np.array(v, dtype=float) for name, v in nums.items()}
    if skipped:
        say = warn or (lambda line: print(f"teachrepeat: warning: {line}", file=sys.stderr))
        say(f"{p}: skipped {skipped} partial line{'s' if skipped > 1 else ''} (what a crash or a power cut "
            f"leaves); read {n_rows} complete rows")
    return ColumnTable(file_kind or (kind or ""), meta, columns, arrays, txts, n_rows, skipped, str(p),
                       h.hexdigest() if h is not None else None, file_kind, bad)


@contextmanager
def whole_file(file: str | Path) -> Iterator[Path]:
    """Write a derived output (a path, JSON, a figure, an export) whole or not at all.

    The block writes to the temporary name it is given, beside ``file``; when it ends, that file
    is flushed to disk and renamed onto ``file`` in one step. A disk that fills, a power cut, or an
    error in the block leaves ``file`` as it was (absent, or the earlier one ``--force`` was to
    replace) and no temporary behind: a probe found half a path (cut in turn-1) that ``repeat``
    drove to its "end of path", exit 0. Logs are not written this way: they must keep their rows
    as they come (:class:`CsvWriter`).

    Only a regular file (or none) is replaced: ``file`` is looked at on entry and again right
    before the rename, so that a device, FIFO or socket (or a link to one) that took its place
    while the block ran is left as it is (:func:`not_regular`; :func:`check_outputs` refused one
    before the work).

    Raises
    ------
    WriteFailed
        the file cannot be written (disk full, no permission, not a regular file), in one line.
    """
    out = Path(file)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.partial")
    odd = not_regular(out)
    if odd:
        raise WriteFailed(f"cannot write {out}: {_it(odd)}; it was left as it is")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        odd = not_regular(out)  # again, right before the rename: what is there now is what it replaces
        if not odd:
            os.replace(tmp, out)
    except OSError as exc:  # the operating system's words: a writer's own message would name the temporary
        why = os.strerror(exc.errno) if exc.errno else (exc.strerror or str(exc))
        kept = "; nothing was written" if not out.exists() else f"; {out.name} is as it was"
        raise WriteFailed(f"cannot write {out}: {why}{kept}", exc.errno) from None
    finally:
        tmp.unlink(missing_ok=True)
    if odd:
        raise WriteFailed(f"cannot write {out}: {_it(odd, now=True)}; it was left as it is")


def write_text(file: str | Path, text: str) -> None:
    """Write a small output (JSON, GeoJSON, KML, GPX) whole, or say in one line why not (:func:`whole_file`).

    ``-`` (:data:`STDOUT`) writes it to standard output (:func:`check_outputs` allowed it for the flag).
    """
    if is_stdout(file):
        out = _DATA_OUT[-1] if _DATA_OUT else sys.stdout
        out.write(text)
        out.flush()
        return
    with whole_file(file) as tmp:
        tmp.write_text(text, encoding="utf-8")
