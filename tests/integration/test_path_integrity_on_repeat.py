"""Path files read for driving (pathio.check_for_driving) on spline's own output, seeded teaches on the simulator."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sim_passes import teach_on_sim
from teachrepeat import logs
from teachrepeat.errors import InputFileError
from teachrepeat.geo import to_utm
from teachrepeat.pathio import check_for_driving, check_geometry, load_path, min_turn_radius_m, read_path, read_sealed_path
from teachrepeat.profile import DEFAULT_PROFILE, load_profile
from teachrepeat.runtime import services
from teachrepeat.runtime.options import SplineOptions
from teachrepeat.sim.routes import PAPER_FIELD_LAT_DEG, PAPER_FIELD_LON_DEG, field_route_latlon

RESPLINE = "the file was edited or damaged; re-run teachrepeat spline on the waypoints"


def check_file_for_driving(file, profile):
    """What repeat checks of a path file before any device opens (its seal, gaps and geometry)."""
    path, _, _, seal = read_sealed_path(file)
    check_for_driving(path, file, min_turn_radius_m(profile.rover), seal, profile.safety.max_path_gap_m)


@pytest.fixture(scope="module")
def profile():
    return load_profile(DEFAULT_PROFILE)


@pytest.fixture(scope="module")
def taught(tmp_path_factory, profile, shared_dir):
    """The paper's field taught by the scripted person, seed 1, splined at the defaults."""
    work = tmp_path_factory.mktemp("taught")
    return teach_on_sim(profile, work, 1, shared_dir=shared_dir)


def edit(src, dst, column, rows, fn):
    """Rewrite ``column`` of data rows ``rows`` of a path file, as a text editor would."""
    lines = src.read_text().splitlines(True)
    head = next(i for i, line in enumerate(lines) if line.startswith("s_m,"))
    c = lines[head].strip().split(",").index(column)
    for r in rows:
        cells = lines[head + 1 + r].rstrip("\n").split(",")
        cells[c] = repr(fn(float(cells[c])))
        lines[head + 1 + r] = ",".join(cells) + "\n"
    dst.write_text("".join(lines))
    return dst


@pytest.mark.parametrize("seed", [2, 3])
def test_spline_output_of_seeded_teaches_is_driven(tmp_path, profile, seed, shared_dir):
    path_file = teach_on_sim(profile, tmp_path, seed, shared_dir=shared_dir)
    path, _, _ = read_path(path_file)
    assert path.warnings == ()
    check_file_for_driving(path_file, profile)


@pytest.mark.parametrize("spacing, smoothing", [(0.1, 0.02), (0.05, 0.02), (0.5, 0.1), (1.0, 0.02), (2.0, 0.02)])
def test_spline_output_at_other_settings_is_driven(tmp_path, profile, taught, spacing, smoothing):
    out = tmp_path / "p.csv"
    services.spline(profile, SplineOptions(str(Path(taught).parent / "wp1.csv"), str(out), spacing, smoothing))
    check_file_for_driving(out, profile)


def test_the_probe_corruptions_are_refused_in_one_line_and_still_read_for_report(tmp_path, profile, taught):
    clean = Path(taught)
    r_min = min_turn_radius_m(profile.rover)
    head = edit(clean, tmp_path / "head.csv", "heading_rad", range(50, 150), lambda v: v + 0.5)
    curv = edit(clean, tmp_path / "curv.csv", "curvature_1pm", range(50, 150), lambda v: 0.3)
    for f, start in ((head, "heading_rad from s = 5.0 m (row-1) is up to 0.50 rad off the direction of the path's "
                            "own coordinates, over 10.0 m (tolerance 0.02 rad)"),
                     (curv, "curvature_1pm from s = 5.0 m (row-1) is up to 0.3")):
        with pytest.raises(InputFileError) as exc:
            check_geometry(read_path(f)[0], f, r_min)
        text = str(exc.value)
        assert "\n" not in text and text.startswith(f"{f}: {start}") and text.endswith(RESPLINE)
        # repeat: no longer what spline sealed, and what the columns show of the edit.
        with pytest.raises(InputFileError) as exc:
            check_file_for_driving(f, profile)
        text = str(exc.value)
        assert "\n" not in text and text.startswith(f"{f}: edited since spline wrote it (its content does not "
                                                    f"match the header's data_sha256; {start}")
        load_path(f)  # report and export read it as it is
    # 0.3 1/m written over a straight row that turns a few mrad per metre; the tolerance 0.035 1/m.
    with pytest.raises(InputFileError, match=r"off the turn of the path's own heading, over 10\.0 m "
                                             r"\(tolerance 0\.035 1/m\)"):
        check_geometry(read_path(curv)[0], curv, r_min)


def test_an_accepted_path_without_its_warning_line_is_refused(tmp_path, profile):
    """The probe's third case: a 0.6 m U-turn that spline --accept-undrivable wrote, its `# warning` line deleted."""
    zone, lat, lon = field_route_latlon(PAPER_FIELD_LAT_DEG, PAPER_FIELD_LON_DEG, math.pi / 2,
                                        [(18.5, None, False), (1.3, 0.6, False, "semicircle"), (18.5, None, False)])
    wp = tmp_path / "wp.csv"
    with logs.CsvWriter(wp, kind="waypoints", columns=logs.WAYPOINT_COLUMNS, meta={"utm_zone": str(zone)}) as w:
        for i, (a, b) in enumerate(zip(lat[::2], lon[::2])):
            e, n = to_utm(float(a), float(b), zone)
            w.write({"time_utc": f"{120000 + i * 0.2:.2f}", "lat_deg": float(a), "lon_deg": float(b), "alt_m": 30.0,
                     "fix_quality": 4, "num_sats": 12, "hdop": 0.8, "easting_m": float(e), "northing_m": float(n)})
    forced = tmp_path / "forced.csv"
    with pytest.raises(InputFileError, match=r"path not drivable: radius 0\.5"):  # --force only overwrites
        services.spline(profile, SplineOptions(str(wp), str(forced), 0.1, 0.02, force=True))
    s = services.spline(profile, SplineOptions(str(wp), str(forced), 0.1, 0.02, accept_undrivable=True))
    assert s.warnings[0].startswith("not drivable, accepted with --accept-undrivable (radius at s = ")
    radius = s.warnings[0].split("): ", 1)[1]
    assert radius.startswith("radius 0.5") and "(turn-1)" in radius
    r_min = min_turn_radius_m(profile.rover)
    check_file_for_driving(forced, profile)  # with its warning: driven (repeat repeats the warning)
    bare = tmp_path / "bare.csv"
    bare.write_text("".join(line for line in forced.read_text().splitlines(True) if not line.startswith("# warning")))
    with pytest.raises(InputFileError) as exc:
        check_file_for_driving(bare, profile)
    assert str(exc.value).startswith(f"{bare}: edited since spline wrote it")
    # And without the seal to catch it, the radius check still would.
    with pytest.raises(InputFileError) as exc:
        check_geometry(read_path(bare)[0], bare, r_min)
    assert str(exc.value) == (f"{bare}: path not drivable: {radius}, and re-run teachrepeat spline on the "
                              "waypoints (not accepted with spline --accept-undrivable in its header)")
    assert load_path(bare)[0].warnings == ()  # report and export read it


def test_repeat_refuses_an_edited_path_before_any_device_opens(tmp_path, taught):
    # Through the command, as the probe drove it: exit 2, one line, no run log. With --gnss and
    # --controller naming ports that do not exist, the path is refused before either is opened.
    import subprocess
    import sys

    head = edit(Path(taught), tmp_path / "head.csv", "heading_rad", range(50, 150), lambda v: v + 0.5)
    for devices in (["--sim"], ["--gnss", "/dev/no-such-receiver", "--controller", "/dev/no-such-controller"]):
        r = subprocess.run([sys.executable, "-m", "teachrepeat.cli", "repeat", *devices, "--path", str(head),
                            "--log", str(tmp_path / "run.csv")], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, r.stderr
        (line,) = r.stderr.splitlines()
        assert line.startswith(f"teachrepeat: {head}: edited since spline wrote it (its content does not match "
                               "the header's data_sha256; heading_rad from s = 5.0 m (row-1)")
        assert line.endswith("re-run teachrepeat spline on the waypoints")
        assert not (tmp_path / "run.csv").exists()
