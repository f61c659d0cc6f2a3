"""Real receiver logs, byte for byte through a pseudo-terminal, into `teachrepeat record --gnss`.

Provenance: the four NMEA logs in ``tests/data/nmea/`` (nmea-rtk.log,
ublox-neo-m9n-nmea.log, gpsdf.log, nl2008u.log) are taken unchanged from the
regression suite of the GPSD project, ``test/daemon/`` of the gpsd 3.22
source package (Debian bookworm); BSD-2-Clause, see ``COPYING.gpsd`` beside
them and each file's own ``#`` header. Which receiver made each, and its
SHA-256, is in ``tests/data/nmea/README.md``. They are part of the checkout,
so their absence is a failure, not a skip.

Each test opens a pty, starts the recorder on its slave, writes the file's
bytes to the master in small chunks as a receiver would, waits until the
recorder has read them all, then closes the master so that the device "goes
away". The expected row count is made from the file itself: every line
``$..GGA`` with a valid NMEA checksum, a fix quality >= 1 and a position.
"""

import csv
import fcntl
import io
import os
import re
import struct
import subprocess
import sys
import termios
import time
import tty
from pathlib import Path

import pytest

from helpers import wait_until_reading

EXE = Path(sys.executable).parent / "teachrepeat"
KNOT_MPS = 1852.0 / 3600.0


#: The logs, inside the checkout (never a folder beside it, nor a build machine's path).
DATA_DIR = Path(__file__).resolve().parent.parent / "data" / "nmea"


def _data_dir() -> Path:
    if DATA_DIR.is_dir():
        return DATA_DIR
    pytest.fail(f"real receiver logs not found at {DATA_DIR}: they are part of the checkout "
                "(tests/data/nmea/); these tests are never skipped")


LOGS = ("nmea-rtk.log", "ublox-neo-m9n-nmea.log", "gpsdf.log", "nl2008u.log")

# The module's tests share one recording of each log (the `recorded` fixture, ~6 s of pty feeding each,
# made once a session: pty_recording): on one xdist worker, so that no two workers wait on the same log.
pytestmark = pytest.mark.xdist_group("real-logs")
#: Each log's SHA-256, as tests/data/nmea/README.md lists it: the files are the GPSD project's, unchanged.
SHA256 = {
    "nmea-rtk.log": "138741f8069513e88f579192cbb6e65cf741dfb4736b5069637600db1a311fee",
    "ublox-neo-m9n-nmea.log": "f357f7329e435859bf3b774a332c63e15b98c0042f8855c334109d615a35bd58",
    "gpsdf.log": "f1844df2c5ebc0eaa980d860c8636f857a52a3d6a54ffbdb54aafefc3c79dd28",
    "nl2008u.log": "56d9b1796d7b5b96eeca141833bafb9aae1ad06d3fab53d0ea6298385251a8a3",
}


# --------------------------------------------------------------------------- counting from the file itself


def _valid(line: bytes):
    """The sentence's fields when the line is NMEA with a valid checksum, else None."""
    m = re.match(rb"^\$([^*]*)\*([0-9A-Fa-f]{2})\s*$", line)
    if not m:
        return None
    cs = 0
    for b in m.group(1):
        cs ^= b
    if cs != int(m.group(2), 16):
        return None
    return m.group(1).decode("ascii", "replace").split(",")


def sentences(data: bytes, kind: str):
    """Fields of every valid ``$..<kind>`` sentence in the file, in order."""
    out = []
    for line in data.splitlines():
        if re.match(rb"^\$[A-Z]{2}" + kind.encode() + rb",", line):
            f = _valid(line)
            if f is not None:
                out.append(f)
    return out


def gga_fixes(data: bytes, min_quality: int = 1, exact: int | None = None):
    """Valid GGA with quality >= min_quality (or == exact) and non-empty lat/lon: (time, quality)."""
    out = []
    for f in sentences(data, "GGA"):
        q = int(f[6]) if f[6].isdigit() else 0
        ok = (q == exact) if exact is not None else (q >= min_quality)
        if ok and f[2] and f[4]:
            out.append((f[1], q))
    return out


def _hhmmss(t: str) -> str:
    """'091232.000' -> '091232.00' (the recorder writes two decimals)."""
    if "." in t:
        a, b = t.split(".", 1)
        return f"{a}.{(b + '00')[:2]}"
    return t + ".00"


# --------------------------------------------------------------------------- the pty


def _inq(fd: int) -> int:
    buf = fcntl.ioctl(fd, termios.TIOCINQ, struct.pack("i", 0))
    return struct.unpack("i", buf)[0]


def feed_log(data: bytes, out: Path, *extra, chunk: int = 64, pause_s: float = 0.0003):
    """Run ``record --gnss <pty>`` over ``data``; returns (returncode, stdout, stderr)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    name = os.ttyname(slave)
    proc = subprocess.Popen(
        [str(EXE), "record", "--gnss", name, "--baud", "115200", "--min-spacing", "0", "--out", str(out), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=out.parent)
    err = ""
    try:
        # Write only once the recorder has the port open and configured: pyserial flushes the
        # input queue on open (helpers.wait_until_reading says how that is known).
        err = wait_until_reading(proc, name).decode(errors="replace")
        for i in range(0, len(data), chunk):
            view = memoryview(data)[i:i + chunk]
            while view:
                n = os.write(master, view)  # blocks while the tty's buffer is full: nothing is lost
                view = view[n:]
            if pause_s:
                time.sleep(pause_s)
        # Wait until the recorder has read every byte (input queue empty twice in a row).
        end = time.monotonic() + 20.0
        empty = 0
        while time.monotonic() < end and empty < 3:
            time.sleep(0.05)
            empty = empty + 1 if _inq(slave) == 0 else 0
        assert empty >= 3, "the recorder did not read all the bytes"
        # Closing the pty now loses nothing: what the recorder has read it parses before its next read,
        # which is the one that finds the device gone.
    finally:
        os.close(master)  # the device goes away: exit 3 (DeviceError), every fix already written kept
        try:
            stdout, stderr = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            stdout, stderr = proc.communicate()
        os.close(slave)
    return proc.returncode, stdout.decode(errors="replace"), err + stderr.decode(errors="replace")


def read_rows(file: Path):
    lines = [x for x in file.read_text(encoding="utf-8").splitlines() if not x.startswith("#")]
    return list(csv.DictReader(io.StringIO("\n".join(lines))))


@pytest.fixture(scope="module")
def data_dir():
    return _data_dir()


def pty_recording(shared_dir: Path, name: str, quality: str):
    """``name`` recorded through a pty with ``--min-quality quality``, once a session (helpers.made_once):
    (rc, stdout, stderr, rows or None when no file was written). test_record_from_file compares the
    same recordings with the file route; a pty replay is seconds of wall time, the same bytes give the
    same rows."""
    import json

    from helpers import made_once

    def make(folder: Path) -> None:
        rc, so, se = feed_log((_data_dir() / name).read_bytes(), folder / "wp.csv", "--min-quality", quality)
        (folder / "result.json").write_text(json.dumps([rc, so, se]), encoding="utf-8")

    folder = made_once(shared_dir, f"pty-{name}-{quality}", make)
    rc, so, se = json.loads((folder / "result.json").read_text(encoding="utf-8"))
    return rc, so, se, read_rows(folder / "wp.csv") if (folder / "wp.csv").exists() else None


class _Recorded:
    """{name: (rc, stdout, stderr, rows, data)} of each log recorded with --min-quality single, each made
    when a test first asks for it (a test waits only for its own log)."""

    def __init__(self, data_dir: Path, shared_dir: Path) -> None:
        self._data_dir, self._shared_dir = data_dir, shared_dir

    def __getitem__(self, name: str):
        f = self._data_dir / name
        assert f.is_file(), f"missing {f}"
        return (*pty_recording(self._shared_dir, name, "single"), f.read_bytes())


@pytest.fixture(scope="module")
def recorded(data_dir, shared_dir):
    """Each log recorded once with --min-quality single: {name: (rc, stdout, stderr, rows, data)}."""
    return _Recorded(data_dir, shared_dir)


@pytest.mark.parametrize("name", LOGS)
def test_row_count_matches_the_file(recorded, name):
    rc, so, se, rows, data = recorded[name]
    assert "Traceback" not in se, se
    assert rc == 3, (rc, so, se)  # the receiver went away (the pty closed): exit 3, rows kept
    summary = [x for x in so.splitlines() if x.startswith("record:")]
    assert len(summary) == 1, so
    assert "ended by device gone" in summary[0], summary[0]
    expected = gga_fixes(data, min_quality=1)
    assert rows is not None
    assert len(rows) == len(expected), (name, len(rows), len(expected), summary[0])
    assert f"{len(expected)} accepted" in summary[0]
    # the same fixes, in order
    assert [r["time_utc"] for r in rows] == [_hhmmss(t) for t, _ in expected]
    assert [int(r["fix_quality"]) for r in rows] == [q for _, q in expected]


def test_expected_counts_agree_with_the_data_readme(data_dir):
    # tests/data/nmea/README.md: 122 GGA in nmea-rtk (104 DGPS, 18 RTK fixed), 61 in the u-blox
    # log, 51 in gpsdf, 9 in nl2008u; gpsdf has 46 bad checksums. A cross-check of the counting code.
    rtk = (data_dir / "nmea-rtk.log").read_bytes()
    assert len(gga_fixes(rtk)) == 122
    assert len(gga_fixes(rtk, exact=2)) == 104 and len(gga_fixes(rtk, exact=4)) == 18
    assert len(gga_fixes((data_dir / "ublox-neo-m9n-nmea.log").read_bytes())) == 61
    assert len(gga_fixes((data_dir / "gpsdf.log").read_bytes())) == 51
    assert len(gga_fixes((data_dir / "nl2008u.log").read_bytes())) == 9


def test_logs_are_unchanged_and_carry_their_provenance_and_licence(data_dir):
    # Byte for byte the GPSD project's files (line endings included: .gitattributes), with the
    # README that says where each comes from and the licence they are distributed under beside them.
    import hashlib

    for name in LOGS:
        assert hashlib.sha256((data_dir / name).read_bytes()).hexdigest() == SHA256[name], name
    readme = (data_dir / "README.md").read_text(encoding="utf-8")
    assert all(name in readme and SHA256[name] in readme for name in LOGS)
    assert "gpsd 3.22" in readme and "BSD-2-Clause" in readme
    assert "BSD-2-Clause" in (data_dir / "COPYING.gpsd").read_text(encoding="utf-8")


def test_bad_sentences_are_counted_not_fatal(recorded):
    rc, so, se, rows, data = recorded["gpsdf.log"]
    # gpsdf.log: 46 lines with bad checksums, plus '#' comment lines; none of that stops the recording
    bad = sum(1 for line in data.splitlines() if line.startswith(b"$") and _valid(line) is None)
    assert bad == 46
    m = re.search(r"(\d+) bad sentences", so)
    assert m and int(m.group(1)) >= bad, so


def test_rtk_fixed_only(data_dir, shared_dir):
    data = (data_dir / "nmea-rtk.log").read_bytes()
    expected = gga_fixes(data, exact=4)
    assert len(expected) == 18
    rc, so, se, rows = pty_recording(shared_dir, "nmea-rtk.log", "rtk-fixed")
    assert rc == 3, (so, se)
    assert "ended by device gone" in so
    assert len(rows) == 18
    assert all(r["fix_quality"] == "4" for r in rows)
    assert [r["time_utc"] for r in rows] == [_hhmmss(t) for t, _ in expected]
    # 122 seen, 104 DGPS rejected by quality
    assert re.search(r"122 fixes seen, 18 accepted, 104 rejected by quality", so), so


def _rmc_by_time(data: bytes):
    """time -> (speed_mps, course_deg or None) from every valid, active RMC."""
    out = {}
    for f in sentences(data, "RMC"):
        if len(f) > 8 and f[2] == "A":
            spd = float(f[7]) * KNOT_MPS if f[7] else None
            cog = float(f[8]) if f[8] else None
            out[_hhmmss(f[1])] = (spd, cog)
    return out


@pytest.mark.parametrize("name", LOGS)
def test_speed_and_course_filled_when_the_log_has_rmc(recorded, name):
    rc, so, se, rows, data = recorded[name]
    rmc = _rmc_by_time(data)
    assert rmc, f"{name} carries RMC"
    assert rows
    with_rmc = [r for r in rows if r["time_utc"] in rmc]
    assert len(with_rmc) >= 0.9 * len(rows)
    # every row whose epoch has an RMC has a speed...
    assert all(r["speed_mps"] != "" for r in with_rmc), [r["time_utc"] for r in with_rmc if r["speed_mps"] == ""]
    # ...and a course whenever the receiver sent one
    for r in with_rmc:
        if rmc[r["time_utc"]][1] is not None:
            assert r["course_deg"] != "", r["time_utc"]


@pytest.mark.parametrize("name", ["nl2008u.log", "ublox-neo-m9n-nmea.log"])
def test_speed_is_from_the_same_epoch(recorded, name):
    """u-blox receivers send RMC and VTG BEFORE the GGA of their epoch: the row must still carry its own
    epoch's speed and course, not the next epoch's (nl2008u: 091233 once got 3.36 m/s and 175.87 deg
    from 091503, four minutes later, though its RMC says 0.00 kn), and the last row must have one too."""
    rc, so, se, rows, data = recorded[name]
    rmc = _rmc_by_time(data)
    for r in rows:
        spd, cog = rmc[r["time_utc"]]
        assert r["speed_mps"] != "", r["time_utc"]
        # VTG km/h has fewer digits than RMC knots: 0.1 km/h = 0.028 m/s
        assert float(r["speed_mps"]) == pytest.approx(spd, abs=0.03), r["time_utc"]
        if cog is not None and r["course_deg"]:
            assert float(r["course_deg"]) == pytest.approx(cog, abs=0.01), r["time_utc"]


def test_speed_is_from_the_same_epoch_when_gga_comes_first(recorded):
    # nmea-rtk.log (Trimble) sends GGA then RMC: each row carries its own epoch's RMC.
    rc, so, se, rows, data = recorded["nmea-rtk.log"]
    rmc = _rmc_by_time(data)
    for r in rows:
        spd, cog = rmc[r["time_utc"]]
        assert float(r["speed_mps"]) == pytest.approx(spd, abs=1e-3)
        assert float(r["course_deg"]) == pytest.approx(cog, abs=1e-3)


def test_rtk_log_in_process(data_dir):
    """nmea-rtk.log fed straight into the reader (no pty): counts made from the file."""
    from teachrepeat.devices.nmea import GnssFix, GnssMotion, NmeaReader

    data = (data_dir / "nmea-rtk.log").read_bytes()
    n_gga = len(sentences(data, "GGA"))
    n_rmc = len(sentences(data, "RMC"))
    n_comment = sum(1 for line in data.splitlines() if line.startswith(b"#"))
    assert (n_gga, n_rmc) == (122, 122)
    r = NmeaReader()
    msgs = []
    for i in range(0, len(data), 64):
        msgs += r.feed(data[i:i + 64])
    fixes = [m for m in msgs if isinstance(m, GnssFix)]
    motions = [m for m in msgs if isinstance(m, GnssMotion)]
    assert r.counts.gga == n_gga and len(fixes) == n_gga
    assert r.counts.rmc == n_rmc
    assert len(motions) == sum(1 for f in sentences(data, "RMC") if f[2] == "A")
    assert r.counts.not_nmea == n_comment
    assert r.counts.bad_checksum == 0 and r.counts.unparsed == 0
    assert sum(f.fix_quality == 4 for f in fixes) == 18
    assert sum(f.fix_quality == 2 for f in fixes) == 104
    # README: RMC speeds up to 3.25 kn
    assert max(m.speed_mps for m in motions) == pytest.approx(3.25 * KNOT_MPS, abs=0.01 * KNOT_MPS)
    # Ankeny, Iowa (41.57 N, 93.75 W)
    assert fixes[0].lat_deg == pytest.approx(41.5750, abs=0.01)
    assert fixes[0].lon_deg == pytest.approx(-93.7506, abs=0.01)


@pytest.mark.parametrize("name", LOGS)
def test_no_real_sentence_is_refused_by_the_range_or_epoch_checks(data_dir, name):
    """The reader's checks (ranges, quality codes, forward epochs) refuse nothing a real receiver sent:
    every refused line would be a lost fix. Counted from the file: every valid-checksum GGA/RMC/VTG/GST."""
    from teachrepeat.devices.nmea import NmeaReader

    data = (data_dir / name).read_bytes()
    r = NmeaReader()
    msgs = r.feed(data)
    c = r.counts
    assert (c.out_of_range, c.duplicate_epoch, c.time_backwards, c.unparsed) == (0, 0, 0, 0), c.breakdown()
    active_rmc = sum(1 for f in sentences(data, "RMC") if f[2] == "A")
    assert len(msgs) == len(sentences(data, "GGA")) + active_rmc + len(sentences(data, "VTG")) + len(sentences(data, "GST"))


def test_a_teach_that_never_reaches_the_minimum_exits_1_with_the_reason(data_dir, tmp_path):
    """nmea-rtk.log up to its first RTK fixed GGA: 104 DGPS fixes, none reaching rtk-float. `record` must
    not end "ok" with an empty file: exit 1, one line saying why, and the (header-only) file closed."""
    data = (data_dir / "nmea-rtk.log").read_bytes()
    lines = data.splitlines(keepends=True)
    first_fixed = next(i for i, x in enumerate(lines) if re.match(rb"^\$..GGA,", x) and x.split(b",")[6] == b"4")
    head = b"".join(lines[:first_fixed])  # line 218 of the file, 133859.80, is the first RTK fixed
    assert len(gga_fixes(head, exact=2)) == 104 and len(gga_fixes(head, exact=4)) == 0
    rc, so, se = feed_log(head, tmp_path / "wp.csv", "--min-quality", "rtk-float")
    assert "Traceback" not in se, se
    assert rc == 1, (rc, so, se)
    lines = [x for x in se.splitlines() if x.startswith("teachrepeat:")]
    assert len(lines) == 1, se
    assert "no fix reached --min-quality rtk-float: 104 seen, best dgps" in lines[0]
    assert "ended by device gone" in lines[0]
    assert read_rows(tmp_path / "wp.csv") == []


def test_the_receivers_banner_goes_into_the_waypoint_header(recorded):
    """A u-blox receiver's power-up TXT lines (nl2008u.log, lines 17-24) say which receiver taught the path."""
    rc, so, se, rows, data = recorded["nl2008u.log"]
    wp = Path(so.rsplit(" rows in ", 1)[1].strip())
    header = [x for x in wp.read_text().splitlines() if x.startswith("# receiver: ")]
    assert header and header[0].startswith("# receiver: u-blox AG - www.u-blox.com; HW UBX-M80xx 00080000"), header
