"""File headers: every file says where it came from, and a header that disagrees is refused (since issue 11 items
2 and 5)."""

from __future__ import annotations

import re

import pytest

from cli_files import REPO, made, run
from teachrepeat.errors import InputFileError
from teachrepeat.logs import read_table, sha256_file, software_version
from teachrepeat.pathio import load_path, spline_waypoints
from teachrepeat.report import report_run


@pytest.fixture(scope="module")
def files(tmp_path_factory, shared_dir):
    return made(tmp_path_factory.mktemp("headers"), shared_dir=shared_dir)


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
    assert runlog["tracker"] == "preview" and runlog["rate_hz"] == "10" and runlog["overrides"] == "none"
    # every parameter the law drove with, as its [control.preview] table has it
    assert runlog["tracker_parameters"].startswith("[control.preview] rate_hz = 10.0, delay_s = 0.35, ")
    assert runlog["tracker_parameters"].endswith(", still_rate_share = 0.1, learn_coast = true")
    # the simulated controller's boot sentence: firmware 3.0.1 speaking link protocol 3, power-on reset
    assert runlog["firmware"] == "3.0.1, link protocol 3, reset cause 0"


def test_run_log_header_lists_every_override(files, tmp_path):
    log = tmp_path / "run.csv"
    r = run("repeat", "--sim", "--path", files["path"], "--log", log, "--speed", "0.8", "--lookahead", "2.5",
            "--tracker", "paper", "--k", "2")
    assert log.exists(), r.stderr
    meta = read_table(log).meta
    assert meta["overrides"] == "--tracker paper, --lookahead 2.5, --k 2, --speed 0.8"
    # the law that drove and the parameters it used, the overrides in their places
    assert (meta["tracker"], meta["rate_hz"]) == ("paper", "1")
    assert meta["tracker_parameters"] == "[control.paper] rate_hz = 1.0, lookahead_m = 2.5, k_path_error = 2.0"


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
