"""The base station is checked between teach and repeat: a base that moved or changed is refused (since issue 14
item 4).

The simulated base (profile ``[sim] base_*``, id 0) is at 31.4725 N, 83.5325 W, 80 m; the
``base-moved`` scenario sets it up 0.05 m east and 0.03 m north: hypot(0.05, 0.03) = 0.0583 m,
over the 0.02 m limit of ``[safety] max_base_shift_m``.
"""

from __future__ import annotations

import math

import pytest

from cli_files import REPO, run, taught_files
from teachrepeat.devices.ntrip import (BaseStation, base_from_gga, base_shift_refusal, ecef_from_lla_m, ecef_shift_m,
                                       parse_base_header)
from teachrepeat.errors import InputFileError
from teachrepeat.logs import read_table
from teachrepeat.runtime.services import load_pass_path

SCENARIO = REPO / "profiles" / "scenarios" / "base-moved.toml"


@pytest.fixture(scope="module")
def taught(tmp_path_factory, shared_dir):
    return taught_files(tmp_path_factory.mktemp("base"), shared_dir=shared_dir)


def test_ecef_of_hand_worked_points():
    # On the equator at the prime meridian, X is the semi-major axis plus the height.
    assert ecef_from_lla_m(0.0, 0.0, 10.0) == pytest.approx((6378147.0, 0.0, 0.0), abs=1e-6)
    # At the pole Z is the semi-minor axis b = a (1 - f) = 6356752.3142 m.
    assert ecef_from_lla_m(90.0, 0.0, 0.0)[2] == pytest.approx(6356752.3142, abs=1e-4)
    # On the equator at 90 E, east is -X and north is +Z.
    assert ecef_shift_m(0.0, 90.0, 1.0, 2.0) == pytest.approx((-1.0, 0.0, 2.0), abs=1e-12)


def test_refusal_lines():
    a = BaseStation(7, (1000.0, 2000.0, 3000.0))
    assert base_shift_refusal(a, BaseStation(7, (1000.01, 2000.0, 3000.0)), 0.02) is None
    moved = base_shift_refusal(a, BaseStation(7, (1000.03, 2000.04, 3000.0)), 0.02)
    assert "moved 0.050 m" in moved and "limit 0.02 m" in moved
    assert "id 8, the teach's was id 7" in base_shift_refusal(a, BaseStation(8, a.ecef_m), 0.02)
    assert base_shift_refusal(a, BaseStation(7), 0.02) is None  # only the id known today: ids agree
    assert "cannot be checked" in base_shift_refusal(a, None, 0.02)
    assert base_from_gga("0023") == BaseStation(23) and base_from_gga("") is None and base_from_gga("5000") is None


def test_the_teach_stores_the_base_and_spline_carries_it(taught):
    _, wp, path = taught
    line = read_table(wp).meta["base_station"]
    assert read_table(path).meta["base_station"] == line
    base = parse_base_header(line)
    assert base.station_id == 0
    assert base.ecef_m == pytest.approx(ecef_from_lla_m(31.4725, -83.5325, 80.0), abs=1e-4)
    assert load_pass_path(str(path)).base == base


def test_a_path_with_a_broken_base_line_is_refused(taught, tmp_path):
    _, _, path = taught
    bad = tmp_path / "bad.csv"
    bad.write_text(path.read_text().replace("# base_station: id 0, ECEF", "# base_station: id 0, ECFF"))
    with pytest.raises(InputFileError, match="base_station header line"):
        load_pass_path(str(bad))


def test_repeat_refuses_a_moved_base_with_the_offset_and_only_accept_base_shift_drives(taught):
    tmp, _, path = taught
    log = tmp / "run.csv"
    r = run("repeat", "--sim", "--seed", 1, "--path", path, "--log", log, "--sim-scenario", SCENARIO)
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "moved 0.058 m since the teach (limit 0.02 m)" in lines[0], r.stderr
    assert not log.exists()  # refused before the drive is enabled: no pass, no log
    assert lines[0].endswith("not starting the pass (--accept-base-shift drives anyway)")
    # --force is about files: it writes over the log but sets no safety refusal aside.
    log.write_text("an old pass\n")
    r = run("repeat", "--sim", "--seed", 1, "--path", path, "--log", log, "--sim-scenario", SCENARIO, "--force")
    assert r.returncode == 1 and "moved 0.058 m since the teach" in r.stderr, r.stderr
    assert log.read_text() == "an old pass\n"
    r = run("repeat", "--sim", "--seed", 1, "--path", path, "--log", log, "--sim-scenario", SCENARIO, "--force",
            "--accept-base-shift")
    assert r.returncode == 0, r.stderr
    moved = "the base station (id 0) moved 0.058 m since the teach (limit 0.02 m): every taught row moves with it"
    meta = read_table(log).meta
    assert meta["base_check"] == "accepted with --accept-base-shift: " + moved
    # Said on the screen when the pass starts, and again in the summary.
    assert f"teachrepeat: warning: started with --accept-base-shift: {moved}" in r.stderr.splitlines()
    assert r.stdout.strip().endswith(f"; warning: started with --accept-base-shift: {moved}")
    moved = parse_base_header(meta["base_station"])
    assert math.dist(moved.ecef_m, parse_base_header(read_table(path).meta["base_station"]).ecef_m) == \
        pytest.approx(math.hypot(0.05, 0.03), abs=2e-4)


def test_repeat_on_the_same_base_starts(taught):
    tmp, _, path = taught
    log = tmp / "same.csv"
    r = run("repeat", "--sim", "--seed", 1, "--path", path, "--log", log)
    assert r.returncode == 0, r.stderr
    meta = read_table(log).meta
    assert "base_check" not in meta and meta["base_station"].startswith("id 0, ECEF")
