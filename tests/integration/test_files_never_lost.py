"""No command writes over a file it should not, and a full disk is one line (since issue 11 items 1, 4 and 7).

Each test fails on the code before issue 11: there every one of these exited 0 and replaced the file.
"""

from __future__ import annotations

import re

import pytest

from cli_files import made, no_room_for_files, run
from teachrepeat.errors import OutputRefused
from teachrepeat.report import report_run


@pytest.fixture(scope="module")
def files(tmp_path_factory, shared_dir):
    return made(tmp_path_factory.mktemp("never_lost"), shared_dir=shared_dir)


def _one_line(stderr: str) -> str:
    lines = [x for x in stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def test_record_refuses_an_existing_teach_before_driving(tmp_path):
    precious = tmp_path / "precious.csv"
    precious.write_text("the only teach of the season\n")
    r = run("record", "--sim", "--seed", 2, "--out", precious)
    assert r.returncode == 2
    assert _one_line(r.stderr) == (f"teachrepeat: --out {precious} exists; choose another name, or give --force to "
                                   "write over it")
    assert precious.read_text() == "the only teach of the season\n"


def test_record_default_name_is_timestamped_so_two_teaches_do_not_collide(tmp_path):
    r = run("record", "--sim", "--seed", 1, "--duration", 3, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    made_now = [p.name for p in tmp_path.iterdir()]
    assert len(made_now) == 1 and re.fullmatch(r"waypoints-\d{8}-\d{6}\.csv", made_now[0]), made_now
    assert not (tmp_path / "waypoints.csv").exists()


def test_repeat_refuses_to_log_over_the_waypoints(files):
    before = files["wp"].read_bytes()
    r = run("repeat", "--sim", "--path", files["path"], "--log", files["wp"])
    assert r.returncode == 2
    assert _one_line(r.stderr) == (f"teachrepeat: --log {files['wp']} exists; choose another name, or give --force "
                                   "to write over it")
    assert files["wp"].read_bytes() == before


def test_repeat_never_logs_over_its_own_path_even_with_force(files):
    before = files["path"].read_bytes()
    r = run("repeat", "--sim", "--path", files["path"], "--log", files["path"], "--force")
    assert r.returncode == 2
    assert "is the path file this command reads" in _one_line(r.stderr)
    assert files["path"].read_bytes() == before


def test_spline_refuses_to_write_its_path_over_the_waypoints(files):
    before = files["wp"].read_bytes()
    for extra in ((), ("--force",)):
        r = run("spline", files["wp"], "--out", files["wp"], *extra)
        assert r.returncode == 2
        assert _one_line(r.stderr) == (f"teachrepeat: --out {files['wp']} is the waypoints file this command reads; "
                                       "choose another name")
    assert files["wp"].read_bytes() == before


def test_spline_writes_over_an_old_path_only_with_force(files, tmp_path):
    old = tmp_path / "old_path.csv"
    old.write_text("old\n")
    assert run("spline", files["wp"], "--out", old).returncode == 2
    assert old.read_text() == "old\n"
    r = run("spline", files["wp"], "--out", old, "--force")
    assert r.returncode == 0, r.stderr
    assert old.read_text().startswith("# teachrepeat path v1\n")


def test_report_refuses_json_over_its_run_log(files):
    before = files["run"].read_bytes()
    with pytest.raises(OutputRefused, match=r"--json .*run.csv is the run log this command reads"):
        report_run(files["run"], files["path"], json_file=files["run"], force=True)
    with pytest.raises(OutputRefused, match=r"--figure .* is also given as --json"):
        report_run(files["run"], files["path"], json_file=files["run"].with_suffix(".png"),
                   figure_file=files["run"].with_suffix(".png"))
    assert files["run"].read_bytes() == before


def test_record_onto_a_full_disk_is_one_line_not_a_traceback(tmp_path):
    out = tmp_path / "wp.csv"
    r = run("record", "--sim", "--seed", 1, "--out", out, preexec_fn=no_room_for_files)
    assert r.returncode == 2
    assert _one_line(r.stderr) == (f"teachrepeat: record: cannot write {out}: File too large; "
                                   "0 waypoints were saved before it")


def test_repeat_logging_onto_a_full_disk_is_one_line_and_moves_nothing(files, tmp_path):
    log = tmp_path / "run.csv"
    r = run("repeat", "--sim", "--path", files["path"], "--log", log, preexec_fn=no_room_for_files)
    assert r.returncode == 2
    assert _one_line(r.stderr).startswith(f"teachrepeat: cannot write {log}: File too large")
    assert r.stdout == ""


def test_a_disk_that_fills_mid_pass_is_exit_2_and_the_summary_counts_the_rows_kept(files, tmp_path, monkeypatch,
                                                                                  capsys):
    # A probe on a 20 kB tmpfs: exit 1, and "88 rows logged" over a file of 67. The card fills
    # after 40 rows here (the fault matrix's way: the log's file turned into /dev/full).
    import sys

    from teachrepeat import cli
    from teachrepeat.logs import CsvWriter, read_table

    real_write = CsvWriter.write

    def write(self, row):
        if self.rows_written == 40 and "cross_track_m" in self.columns:
            self._f = open("/dev/full", "wb", buffering=0)
        real_write(self, row)

    monkeypatch.setattr(CsvWriter, "write", write)
    log = tmp_path / "run.csv"
    monkeypatch.setattr(sys, "argv", ["teachrepeat", "repeat", "--sim", "--path", str(files["path"]), "--log",
                                      str(log)])
    with pytest.raises(SystemExit) as exited:
        cli.main()
    out, err = capsys.readouterr()
    assert exited.value.code == 2 and out == ""
    line = _one_line(err)
    assert line.startswith(f"teachrepeat: repeat: cannot write the run log {log} (No space left on device; the 40 "
                           "rows before are kept) after ")
    assert len(read_table(str(log)).rows) == 40 and "; 40 rows logged to" in line


def test_record_that_loses_its_receiver_exits_3_with_the_fixes_saved(tmp_path):
    """A pseudo-terminal as the receiver: ten good fixes, each on disk before the next, then the device goes away."""
    import os

    from helpers import record_on_pty, wait_until
    from teachrepeat.sim.gnss import nmea_sentence

    out = tmp_path / "wp.csv"
    proc, master, slave = record_on_pty(out, "--min-spacing", "0")

    def rows() -> int:
        return sum(1 for x in out.read_text().splitlines() if x[:1].isdigit()) if out.exists() else 0

    try:
        for k in range(10):
            # 10 fixes 0.2 m apart going north, RTK fixed (quality 4)
            lat_min = 28.37911 + k * 0.2 / 1852.0
            os.write(master, nmea_sentence(f"GPGGA,1328{k:02d}.00,31{lat_min:08.5f},N,08331.87364,W,4,16,0.6,100.0,M,"
                                           "-30.0,M,1.0,0000"))
            if k >= 1:  # the first fix waits for the second to confirm it
                wait_until(f"row {k + 1} on disk", lambda: rows() == k + 1, proc)
        os.close(master)  # the receiver's cable pulled
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(slave)
    assert proc.returncode == 3, stderr
    assert b"device gone" in stdout
    assert rows() == 10
