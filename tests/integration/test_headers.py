"""Issue 11 items 2 and 5: files say where they came from, and a header that disagrees is refused."""

from __future__ import annotations

import re

import pytest

from issue11_files import REPO, made, run
from teachrepeat.errors import InputFileError
from teachrepeat.logs import read_table, sha256_file, software_version
from teachrepeat.pathio import load_path, spline_waypoints
from teachrepeat.report import report_run


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return made(tmp_path_factory.mktemp("headers"))


def test_every_file_says_when_by_what_and_from_which_file(files):
    from importlib.metadata import version

    assert software_version() == f"teachrepeat {version('teachrepeat')}"
    wp, path, runlog = (read_table(files[k]).meta for k in ("wp", "path", "run"))
    for meta in (wp, path, runlog):
        assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", meta["written_utc"])
        assert meta["software"] == software_version()
    assert path["source"] == "wp.csv" and path["source_sha256"] == sha256_file(files["wp"])
    assert runlog["source"] == "path.csv" and runlog["source_sha256"] == sha256_file(files["path"])
    assert runlog["profile_sha256"] == sha256_file(REPO / "profiles" / "mpr.toml")
    assert runlog["tracker"] == "PreviewPursuit" and runlog["rate_hz"] == "10" and runlog["overrides"] == "none"
    # the simulated controller's boot sentence: firmware 3.0.1 speaking link protocol 3, power-on reset
    assert runlog["firmware"] == "3.0.1, link protocol 3, reset cause 0"


def test_run_log_header_lists_every_override(files, tmp_path):
    log = tmp_path / "run.csv"
    r = run("repeat", "--sim", "--path", files["path"], "--log", log, "--speed", "0.8", "--lookahead", "2.5",
            "--tracker", "stanley")
    assert log.exists(), r.stderr
    assert read_table(log).meta["overrides"] == "--tracker stanley, --lookahead 2.5, --speed 0.8"


def test_report_refuses_a_run_log_that_followed_another_path(files, tmp_path):
    other = tmp_path / "other.csv"
    r = run("spline", files["wp"], "--out", other, "--spacing", "0.2")
    assert r.returncode == 0, r.stderr
    with pytest.raises(InputFileError, match=r"run.csv followed the path path.csv \(SHA-256 [0-9a-f]{12}…\), not "
                                             r".*other.csv .*give the path it followed, or --force") as exc:
        report_run(files["run"], other)
    assert exc.value.exit_code == 2
    assert report_run(files["run"], other, force=True).ticks > 0


def test_spline_refuses_a_waypoint_header_zone_that_is_not_its_coordinates(files, tmp_path):
    wp = tmp_path / "wp18.csv"
    wp.write_text(files["wp"].read_text().replace("# utm_zone: 17N", "# utm_zone: 18N"))
    with pytest.raises(InputFileError, match=r"header says utm_zone 18N, but its waypoints' lat/lon are in 17N"):
        spline_waypoints(wp, tmp_path / "p.csv")
    assert not (tmp_path / "p.csv").exists()


def test_a_path_whose_header_zone_was_changed_is_refused_before_the_simulator_runs_it(files, tmp_path):
    p18 = tmp_path / "path18.csv"
    p18.write_text(files["path"].read_text().replace("# utm_zone: 17N", "# utm_zone: 18N"))
    with pytest.raises(InputFileError, match=r"header says utm_zone 18N, but the path was made from waypoints in 17N"):
        load_path(p18)
    r = run("repeat", "--sim", "--path", p18, "--log", tmp_path / "run.csv")
    assert r.returncode == 2 and "utm_zone 18N" in r.stderr and not (tmp_path / "run.csv").exists()
