"""``report`` judges its run log before it reports on it, and an unknown figure suffix is one line (since issue 27
item 7).

Measured before: a run log whose rows were shuffled was reported, exit 0 (16 397 switches in
2 326 m of "rows" for a pass of 56 m); one without its header, or with two rows swapped, too; a
cell of 1e300 in relay_switches or fix_age_s printed a number of 300 digits as the valves'
switching or an outage's length; ``--figure x.xyz`` was a 52-line traceback after all the work.
"""

from __future__ import annotations

import random
import subprocess

import pytest

from cli_files import TEACHREPEAT, made


def _run(*args) -> subprocess.CompletedProcess:
    return subprocess.run([TEACHREPEAT, *map(str, args)], stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def files(tmp_path_factory, shared_dir):
    return made(tmp_path_factory.mktemp("judged"), shared_dir=shared_dir)


def _parts(run_file):
    lines = run_file.read_text().splitlines(keepends=True)
    head = [x for x in lines if x.startswith("#")]
    body = [x for x in lines if not x.startswith("#")]
    return head, body[0], body[1:]


def _one_line(r: subprocess.CompletedProcess) -> str:
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 2 and len(lines) == 1, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and "Warning" not in r.stderr and r.stdout == "", r.stderr
    return lines[0]


def _with_cell(files, tmp_path, column: str, value: str, row: int = 200):
    head, cols, rows = _parts(files["run"])
    cells = rows[row].rstrip("\n").split(",")
    cells[cols.strip().split(",").index(column)] = value
    rows[row] = ",".join(cells) + "\n"
    f = tmp_path / f"{column}.csv"
    f.write_text("".join(head + [cols] + rows))
    return f, len(head) + 2 + row  # the file's line of that row


def test_a_run_log_whose_rows_are_shuffled_is_refused_unless_accepted(files, tmp_path):
    head, cols, rows = _parts(files["run"])
    random.Random(3).shuffle(rows)
    bad = tmp_path / "shuffled.csv"
    bad.write_text("".join(head + [cols] + rows))
    for extra in ((), ("--force",)):  # --force is report's for overwriting, not for this
        line = _one_line(_run("report", bad, "--path", files["path"], *extra))
        assert line.startswith(f"teachrepeat: {bad}:") and "out of time order" in line, line
        assert "--accept-damaged-log" in line
    r = _run("report", bad, "--path", files["path"], "--accept-damaged-log")
    assert r.returncode == 0, r.stderr
    assert "out of time order" in " ".join(r.stdout.split())  # said under the table (wrapped to the terminal)


def test_two_rows_swapped_name_the_line_where_t_s_goes_back(files, tmp_path):
    head, cols, rows = _parts(files["run"])
    rows[100], rows[101] = rows[101], rows[100]
    bad = tmp_path / "swapped.csv"
    bad.write_text("".join(head + [cols] + rows))
    line = _one_line(_run("report", bad, "--path", files["path"]))
    back_line = len(head) + 2 + 101  # the row that goes back is the second of the two
    assert line.startswith(f"teachrepeat: {bad}:{back_line}: t_s goes back"), line


def test_a_run_log_without_its_header_is_refused_unless_accepted(files, tmp_path):
    _head, cols, rows = _parts(files["run"])
    bad = tmp_path / "headless.csv"
    bad.write_text("".join([cols] + rows))
    line = _one_line(_run("report", bad, "--path", files["path"]))
    assert line.startswith(f"teachrepeat: {bad}:1: no '# teachrepeat runlog v1' header"), line
    assert _run("report", bad, "--path", files["path"], "--accept-damaged-log").returncode == 0


@pytest.mark.parametrize("column,value", [("relay_switches", "1e300"), ("fix_age_s", "1e300"), ("t_s", "1e300"),
                                          ("est_easting_m", "inf"), ("true_northing_m", "nan"),
                                          ("est_position_sd_m", "-1"), ("articulation_deg", "1e300")])
def test_a_damaged_cell_is_one_line_naming_file_line_and_column(files, tmp_path, column, value):
    bad, at = _with_cell(files, tmp_path, column, value)
    line = _one_line(_run("report", bad, "--path", files["path"], "--figure", tmp_path / "f.png",
                          "--json", tmp_path / "r.json"))
    assert line.startswith(f"teachrepeat: {bad}:{at}: column {column!r} "), line
    assert not (tmp_path / "f.png").exists() and not (tmp_path / "r.json").exists()


def test_a_damaged_cell_accepted_is_read_as_empty(files, tmp_path):
    bad, _at = _with_cell(files, tmp_path, "relay_switches", "1e300")
    r = _run("report", bad, "--path", files["path"], "--accept-damaged-log")
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert "e+" not in r.stdout and "0000000000" not in r.stdout, r.stdout


def test_an_unknown_figure_suffix_is_one_line_before_any_work(files, tmp_path):
    out = tmp_path / "x.xyz"
    line = _one_line(_run("report", files["run"], "--path", files["path"], "--figure", out))
    assert line == f"teachrepeat: --figure {out}: a figure is .png, .pdf or .svg, not .xyz"
    assert not out.exists()
    # before any work: not even the run log is read
    line = _one_line(_run("report", tmp_path / "none.csv", tmp_path / "none2.csv", "--path", files["path"],
                          "--figure", out))
    assert "a figure is .png, .pdf or .svg" in line
