"""``record --from-file``: a saved receiver log gives the same rows as its bytes through a pseudo-terminal.

The pseudo-terminal route is the regression suite's (tests/regression/test_real_logs.py: the
file's bytes written to a pty that ``record --gnss`` reads); the file route is the same command
with ``--from-file``. Same reader, same gates: the rows must be identical, cell for cell, and
the summary's counts too (only the end differs: the file's end, exit 0, instead of the device going).
"""

import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "regression"))
from test_real_logs import EXE, LOGS, _data_dir, gga_fixes, pty_recording, read_rows  # noqa: E402


def from_file(log: Path, out: Path, *extra):
    res = subprocess.run([str(EXE), "record", "--from-file", str(log), "--min-spacing", "0", "--out", str(out), *extra],
                         capture_output=True, text=True, cwd=out.parent, timeout=60)
    return res.returncode, res.stdout, res.stderr


def _counts(summary_line: str) -> str:
    """The summary without its end ("ended by ...") and file name: what the gates did."""
    return re.sub(r"; ended by .*", "", summary_line)


@pytest.mark.parametrize("name", LOGS)
@pytest.mark.parametrize("quality", ["single", "rtk-fixed"])
def test_same_rows_as_the_pty_route(tmp_path, shared_dir, name, quality):
    log = _data_dir() / name
    data = log.read_bytes()
    (tmp_path / "file").mkdir()
    # the pty route's recording is the regression suite's own (made once a session, whichever asks first)
    rc_p, so_p, se_p, rows_p = pty_recording(shared_dir, name, quality)
    t0 = time.monotonic()
    rc_f, so_f, se_f = from_file(log, tmp_path / "file" / "wp.csv", "--min-quality", quality)
    took_s = time.monotonic() - t0
    assert "Traceback" not in se_f, se_f
    assert rows_p is not None, (rc_p, so_p, se_p)  # the pty route writes its file, rows or none
    rows_f = read_rows(tmp_path / "file" / "wp.csv")
    assert rows_f == rows_p
    exact = 4 if quality == "rtk-fixed" else None
    assert len(rows_f) == len(gga_fixes(data, exact=exact))  # made from the file itself
    # the file's end is a teach's normal end (0), not a receiver gone (3, the pty's); 1 when nothing was kept
    assert rc_f == (0 if rows_f else 1), (rc_f, so_f, se_f)
    assert rc_p in ((0, 3) if rows_p else (1, 3)), (rc_p, so_p, se_p)
    if rows_f:
        line_f = next(x for x in so_f.splitlines() if x.startswith("record:"))
        line_p = next(x for x in so_p.splitlines() if x.startswith("record:"))
        assert _counts(line_f) == _counts(line_p)
        assert "ended by end of the receiver log" in line_f
    else:  # nothing reached the quality: the same one-line reason, ended by the file's end
        assert [x for x in se_f.splitlines() if x.startswith("teachrepeat:")][0].startswith("teachrepeat: record: no waypoint kept")
    # "as fast as the disk allows": the poll period (0.02 s) is not waited for; a pty takes seconds
    assert took_s < 10.0


def test_rtk_counts_by_hand(tmp_path):
    """nmea-rtk.log, default gates: 122 GGA, 104 DGPS below rtk-float, 18 RTK fixed kept (README of the data)."""
    rc, so, se = from_file(_data_dir() / "nmea-rtk.log", tmp_path / "wp.csv")
    assert rc == 0, se
    assert re.search(r"record: 122 fixes seen, 18 accepted, 104 rejected by quality", so), so
    rows = read_rows(tmp_path / "wp.csv")
    assert len(rows) == 18 and {r["fix_quality"] for r in rows} == {"4"}


def test_missing_file_is_one_line(tmp_path):
    rc, so, se = from_file(tmp_path / "nope.log", tmp_path / "wp.csv")
    assert rc == 2
    assert se.strip() == f"teachrepeat: {tmp_path / 'nope.log'}: no such file"
    assert not (tmp_path / "wp.csv").exists()


def test_from_file_excludes_the_other_sources(tmp_path):
    res = subprocess.run([str(EXE), "record", "--sim", "--from-file", str(_data_dir() / "gpsdf.log"), "--out",
                          str(tmp_path / "wp.csv")], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert "exactly one of --sim, --gnss PORT or --from-file" in res.stderr


def test_force_over_a_good_teach_keeps_it_when_the_new_teach_keeps_nothing(tmp_path):
    # A probe: re-teaching onto wp.csv with --force before RTK was fixed left a header-only file
    # where 619 good rows had been. gpsdf.log reaches no rtk-float fix (51 GGA, best single).
    rc, _, se = from_file(_data_dir() / "nmea-rtk.log", tmp_path / "wp.csv")
    assert rc == 0, se
    good = (tmp_path / "wp.csv").read_bytes()
    rc, so, se = from_file(_data_dir() / "gpsdf.log", tmp_path / "wp.csv", "--force")
    assert rc == 1
    assert se.strip().endswith("ended by end of the receiver log; "
                               f"{tmp_path / 'wp.csv'} was left as it was (an earlier file: --force replaces it "
                               "only with a teach that keeps a waypoint)"), se
    assert (tmp_path / "wp.csv").read_bytes() == good
    # and a teach that keeps a waypoint does replace it, as --force says
    rc, so, se = from_file(_data_dir() / "nmea-rtk.log", tmp_path / "wp.csv", "--force", "--min-quality", "rtk-fixed")
    assert rc == 0 and read_rows(tmp_path / "wp.csv") and (tmp_path / "wp.csv").read_bytes() != good


def test_simulator_options_without_sim_are_refused_not_ignored(tmp_path):
    # A probe: --route, --sim-scenario and --realtime were ignored without a word without --sim.
    res = subprocess.run([str(EXE), "record", "--from-file", str(_data_dir() / "gpsdf.log"), "--route", "r.csv",
                          "--realtime", "--out", str(tmp_path / "wp.csv")], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and not (tmp_path / "wp.csv").exists()
    assert res.stderr == "teachrepeat: --route, --realtime go with --sim: without the simulated rover they would be ignored\n"
    res = subprocess.run([str(EXE), "repeat", "--gnss", "/dev/nope", "--controller", "/dev/nope2", "--sim-scenario",
                          "s.toml", "--path", "p.csv", "--log", str(tmp_path / "run.csv")], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 2
    assert res.stderr == "teachrepeat: --sim-scenario goes with --sim: without the simulated rover it would be ignored\n"
