"""The CLI's conventions, as a user meets them (issue 32 item 3): ``-h`` everywhere, the choices of every
enumerated option in its help, no library's wording on stderr, ``-`` for standard output, the same device
options on ``record`` and ``repeat``, a file of the wrong kind in one line, the HIL message naming its target.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from cli_files import REPO, made, run

COMMANDS = (("record",), ("spline",), ("repeat",), ("report",), ("export",), ("calibrate",), ("calibrate", "pot"),
            ("calibrate", "encoders"), ("calibrate", "compass"))


@pytest.fixture(scope="module")
def files(tmp_path_factory, shared_dir):
    return made(tmp_path_factory.mktemp("conventions"), shared_dir=shared_dir)


def _one_line(r: subprocess.CompletedProcess) -> str:
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    return lines[0]


def test_h_is_help_for_the_app_and_every_command():
    for args in ((), *COMMANDS):
        r = run(*args, "-h")
        assert r.returncode == 0, (args, r.stderr)
        assert r.stdout.startswith("Usage: teachrepeat"), (args, r.stdout[:200])
        assert "-h, --help" in r.stdout, (args, r.stdout)


def test_the_choices_of_every_enumerated_option_are_in_its_help():
    from teachrepeat.calibrate.options import COMPASS_MODES, ENCODER_METHODS
    from teachrepeat.devices.nmea import MIN_QUALITY_NAMES
    from teachrepeat.export import FORMATS

    for args, flag, choices in ((("repeat",), "--tracker", ("preview", "paper", "pure-pursuit", "stanley")),
                                (("repeat",), "--join", ("nearest",)),
                                (("record",), "--min-quality", MIN_QUALITY_NAMES),
                                (("export",), "--to", tuple(FORMATS)),
                                (("calibrate", "encoders"), "--method", ENCODER_METHODS),
                                (("calibrate", "compass"), "--mode", COMPASS_MODES)):
        out = run(*args, "--help").stdout
        assert f"{flag} <{'|'.join(choices)}>" in out, (args, flag, out)


def test_the_tracker_choices_are_the_tracker_table():
    """cli.py writes the names out so that ``repeat --help`` need not import numpy: the same as TRACKERS."""
    from teachrepeat.cli import TRACKER_NAMES
    from teachrepeat.control.trackers import TRACKERS

    assert TRACKER_NAMES == tuple(TRACKERS)


def test_repeat_help_imports_no_numpy(tmp_path):
    r = subprocess.run([sys.executable, "-X", "importtime", "-m", "teachrepeat.cli", "repeat", "--help"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert r.returncode == 0, r.stderr
    assert not re.search(r"\|\s+numpy\s*$", r.stderr, re.M), "repeat --help imported numpy"


def test_python_m_teachrepeat_is_the_command(tmp_path):
    """``python -m teachrepeat`` (teachrepeat/__main__.py) is the installed command: its usage, its one-line errors."""
    r = subprocess.run([sys.executable, "-m", "teachrepeat", "spline", "missing.csv", "--out", "p.csv"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert (r.returncode, r.stdout, r.stderr) == (2, "", "teachrepeat: missing.csv: no such file\n")
    assert not (tmp_path / "p.csv").exists()


@pytest.mark.parametrize("args, line", [
    (("export", "x.csv", "--to", "great"), "--to must be one of geojson, kml, gpx, got 'great'"),
    (("record", "--sim", "--min-quality", "great"), "--min-quality must be one of rtk-fixed, rtk-float, dgps, single, "
                                                    "got 'great'"),
    (("repeat", "--sim", "--path", "p.csv", "--log", "r.csv", "--tracker", "great"),
     "--tracker must be one of preview, paper, pure-pursuit, stanley, got 'great'"),
    (("calibrate", "encoders", "--method", "great"), "--method must be one of revolution, distance, rtk, got 'great'"),
    (("calibrate", "compass", "--mode", "great"), "--mode must be one of auto, 2d, 3d, got 'great'"),
    (("record", "--sim", "--seed", "x"), "--seed must be a whole number, got 'x'"),
    (("record", "--sim", "--duration", "abc"), "--duration must be a number, got 'abc'"),
])
def test_a_bad_value_is_one_line_in_the_projects_words(tmp_path, args, line):
    r = run(*args, cwd=tmp_path)
    assert r.returncode == 2
    said = _one_line(r)
    assert said == f"teachrepeat: {line}  (see --help)", said
    assert "Value error" not in said and "Input should be" not in said


def test_report_json_dash_is_standard_output(files, tmp_path):
    r = run("report", files["run"], "--path", files["path"], "--json", "-", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)  # the JSON alone: the tables went to stderr
    assert "errors" in doc and "Cross-track error" in r.stderr
    assert not (tmp_path / "-").exists() and list(tmp_path.iterdir()) == []


def test_export_out_dash_is_standard_output(files, tmp_path):
    r = run("export", files["path"], "--to", "geojson", "--out", "-", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["type"] == "FeatureCollection"
    assert "written to standard output" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_dash_for_an_output_that_is_no_json_or_export_is_refused(files, tmp_path):
    r = run("spline", files["wp"], "--out", "-", cwd=tmp_path)
    assert r.returncode == 2
    assert "--out -: only JSON and exports go to standard output" in _one_line(r)
    assert list(tmp_path.iterdir()) == []


def test_record_and_repeat_take_the_same_device_options():
    rec, rep = run("record", "--help").stdout, run("repeat", "--help").stdout
    for flag in ("--gnss", "--baud", "--ntrip", "--ntrip-password-file"):
        assert flag in rec and flag in rep, flag
    assert "--controller-baud" in rep


def test_repeat_refuses_a_baud_out_of_range_before_opening_a_device(files, tmp_path):
    r = run("repeat", "--gnss", tmp_path / "no-receiver", "--controller", tmp_path / "no-controller", "--baud", "5",
            "--path", files["path"], "--log", tmp_path / "run.csv", cwd=tmp_path)
    assert r.returncode == 2
    assert _one_line(r) == "teachrepeat: --baud must be a serial bit rate between 300 and 4000000, got 5"


def test_a_profile_given_as_the_scenario_is_one_line(tmp_path):
    r = run("record", "--sim", "--sim-scenario", REPO / "profiles" / "mpr.toml", "--out", tmp_path / "wp.csv")
    assert r.returncode == 2
    line = _one_line(r)
    assert "this is a rover profile, expected a scenario" in line, line


def test_a_scenario_given_as_the_profile_is_one_line(tmp_path):
    r = run("record", "--sim", "--profile", REPO / "profiles" / "scenarios" / "outage-10s.toml",
            "--out", tmp_path / "wp.csv")
    assert r.returncode == 2
    assert "this is a scenario (its [[events]]), expected a rover profile" in _one_line(r)


def test_a_path_given_as_the_scenario_is_one_line(files, tmp_path):
    r = run("record", "--sim", "--sim-scenario", files["path"], "--out", tmp_path / "wp.csv")
    assert r.returncode == 2
    assert "this is a path file (CSV), expected a scenario" in _one_line(r)


def test_a_run_log_given_as_the_path_is_one_line(files, tmp_path):
    r = run("repeat", "--sim", "--path", files["run"], "--log", tmp_path / "run.csv")
    assert r.returncode == 2
    assert "this is a runlog file, expected path" in _one_line(r)


def test_hil_names_the_make_target_of_what_is_missing(files, tmp_path):
    harness = tmp_path / "tr_harness"
    r = run("repeat", "--sim", "--hil-elf", tmp_path / "none.elf", "--hil-harness", harness,
            "--path", files["path"], "--log", tmp_path / "run.csv")
    assert r.returncode == 2
    assert _one_line(r).endswith("build the firmware first: make -C firmware"), r.stderr
    elf = tmp_path / "fw.elf"
    elf.write_bytes(b"\x7fELF")
    r = run("repeat", "--sim", "--hil-elf", elf, "--hil-harness", harness, "--path", files["path"],
            "--log", tmp_path / "run.csv")
    assert r.returncode == 2
    assert _one_line(r).endswith("build the firmware first: make -C firmware harness"), r.stderr


def test_the_firmware_default_target_builds_what_hil_needs():
    """``make -C firmware`` (no target) builds the ELF and the harness: ``make -n`` shows both."""
    r = subprocess.run(["make", "-n", "-B", "-C", str(REPO / "firmware")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "-o build/teachrepeat_nav.elf" in r.stdout and "-o build/tr_harness" in r.stdout
