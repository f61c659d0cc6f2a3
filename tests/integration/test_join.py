"""Issue 29 item 1: ``repeat --join nearest`` from wherever the rover stands, ``repeat --resume LOG`` after a stop.

On the simulator, placed with ``--sim-start-s-m/-offset-m/-heading-deg`` (or, for ``--resume``, where the
resumed log left it): the rover, its sensors and the estimator start as for any pass.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import tr
from sim_passes import teach_on_sim
from teachrepeat.logs import read_table, sha256_file
from teachrepeat.path import project_many
from teachrepeat.pathio import load_path
from teachrepeat.profile import load_profile
from teachrepeat.runtime import services
from teachrepeat.runtime.options import PassOptions, SimOptions, SplineOptions
from teachrepeat.sim.rig import sim_repeat_rig, sim_start

ESTOP = str(Path(__file__).resolve().parents[2] / "profiles" / "scenarios" / "fault-estop-10ms.toml")
TAP = [sys.executable, str(Path(__file__).with_name("wire_tap.py"))]


@pytest.fixture(scope="module")
def path_file(tmp_path_factory, shared_dir):
    return teach_on_sim(load_profile(), tmp_path_factory.mktemp("join"), 1, shared_dir=shared_dir)


@pytest.fixture(scope="module")
def stopped(path_file, tmp_path_factory):
    """A pass stopped mid-way by a 10 ms e-stop press (a.csv), and its resumption from where it stood (b.csv)."""
    work = tmp_path_factory.mktemp("resume")
    a, b = work / "a.csv", work / "b.csv"
    first = tr(["repeat", "--sim", "--quiet", "--path", path_file, "--log", a, "--sim-scenario", ESTOP], work)
    assert first.returncode == 1, first.stderr
    second = tr(["repeat", "--sim", "--quiet", "--path", path_file, "--log", b, "--resume", a], work)
    return work, a, b, first, second


def _true_cross_track(path_file: str, log: Path) -> np.ndarray:
    path, _ = load_path(path_file)
    t = read_table(str(log))
    _, ct, _ = project_many(path, t.floats("true_easting_m"), t.floats("true_northing_m"))
    return ct


def test_a_join_0_8_m_and_20_degrees_off_at_20_m_converges_and_completes(path_file, tmp_path):
    p = load_profile()
    taught = services.load_pass_path(path_file)
    log = tmp_path / "join.csv"
    sim = SimOptions(11, start_s_m=20.0, start_offset_m=0.8, start_heading_deg=20.0)
    with sim_repeat_rig(p, sim_start(taught, sim), taught.zone, sim) as rig:
        s = services.repeat(p, taught, PassOptions(path_file, str(log), join="nearest").resolve(p), rig)
    assert s.completed, s.line
    table = read_table(str(log))
    join = table.meta["join"]  # "nearest, s = 19.99 m, the rover 0.81 m left of the path, ..."
    assert join.startswith("nearest, s = ") and float(join.split("s = ")[1].split(" m")[0]) == pytest.approx(20.0, abs=0.1), join
    assert "0.8" in table.meta["join"] and "left" in table.meta["join"]
    assert table.floats("path_s_m")[0] == pytest.approx(20.0, abs=0.3)
    ct = _true_cross_track(path_file, log)
    assert np.nanmax(np.abs(ct)) < p.safety.max_cross_track_m  # never near the stop
    assert np.nanmax(np.abs(ct[-200:])) < 0.1  # converged: on the path long before the end
    # report: the approach is join-1, and the rows and turns are not charged with it
    from teachrepeat.report import report_run

    rep = report_run(str(log), path_file)
    true = rep.errors["true"]
    assert [j["segment"] for j in rep.joins] == ["join-1"] and rep.joins[0]["from_s_m"] == pytest.approx(20.0, abs=0.3)
    assert true["join-1"].max_m > 0.5  # the approach from 0.8 m
    assert rep.joins[0]["to_s_m"] - rep.joins[0]["from_s_m"] <= 15.0 + 0.5
    assert true["rows"].max_m < 0.1 and true["turns"].max_m < 0.1


@pytest.mark.parametrize("offset_m", [1.5, 2.4])  # 1.5 m: the case; 2.4 m: well beyond
def test_a_rover_too_far_off_is_refused_in_one_line_and_nothing_was_enabled(path_file, tmp_path, offset_m):
    from wire_tap import commands

    log, wire = tmp_path / "far.csv", tmp_path / "wire.bin"
    res = subprocess.run(TAP + ["repeat", "--sim", "--quiet", "--path", path_file, "--log", str(log), "--join", "nearest",
                                "--sim-start-s-m", "20", "--sim-start-offset-m", str(-offset_m)],
                         cwd=tmp_path, env={**os.environ, "TR_WIRE_TAP": str(wire)}, capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2, res.stderr
    lines = [x for x in res.stderr.splitlines() if x.strip()]
    assert lines == [f"teachrepeat: the rover is {offset_m:.1f} m right of the path at s = 20.0 m (limit 1 m): "
                     "drive it closer"]
    bytes_sent = wire.read_bytes()
    assert b"PTRCF" in bytes_sent and b"PTRRA" in bytes_sent  # the link was up: configured and re-armed
    assert not any(c.enable for c in commands(bytes_sent))  # and the drive never enabled
    assert not log.exists()


def test_a_rover_facing_40_degrees_off_is_refused(path_file, tmp_path):
    res = tr(["repeat", "--sim", "--quiet", "--path", path_file, "--log", tmp_path / "x.csv", "--join", "nearest",
              "--sim-start-s-m", "5", "--sim-start-heading-deg", "-40"], tmp_path)
    assert res.returncode == 2
    assert res.stderr.strip() == ("teachrepeat: the rover faces 40 degrees right of the path's direction at s = 5.0 m "
                                  "(limit 30 degrees): line it up")


def test_a_start_placed_off_the_path_needs_join(path_file, tmp_path):
    res = tr(["repeat", "--sim", "--quiet", "--path", path_file, "--log", tmp_path / "x.csv",
              "--sim-start-offset-m", "0.5"], tmp_path)
    assert res.returncode == 2 and "give --join nearest or --resume LOG" in res.stderr


def test_resume_after_a_stopped_pass_continues_to_the_end(stopped, path_file):
    _, a, b, first, second = stopped
    assert second.returncode == 0, second.stderr
    assert "end of path" in second.stdout
    ta, tb = read_table(str(a)), read_table(str(b))
    stopped_s = float(ta.floats("path_s_m")[-1])
    assert 0.0 < stopped_s < 30.0
    assert tb.meta["continues"] == f"{a} ({sha256_file(str(a))}), from s = {stopped_s:.2f} m"
    assert tb.meta["source_sha256"] == ta.meta["source_sha256"]
    assert tb.floats("path_s_m")[0] >= stopped_s - 0.05  # joined no earlier than where a.csv stopped
    ct = _true_cross_track(path_file, b)
    assert np.nanmax(np.abs(ct)) < load_profile().safety.max_cross_track_m


def test_resume_refuses_a_log_of_another_path_and_a_completed_one(stopped, path_file):
    work, a, b, _, _ = stopped
    other = work / "other.csv"
    wp = Path(path_file).with_name("wp1.csv")
    services.spline(load_profile(), SplineOptions(str(wp), str(other), 0.2, 0.02))  # the same teach, another path file
    res = tr(["repeat", "--sim", "--quiet", "--path", other, "--log", work / "c.csv", "--resume", a], work)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "is a pass of the path" in lines[0] and "not of this one" in lines[0], lines
    res = tr(["repeat", "--sim", "--quiet", "--path", path_file, "--log", work / "d.csv", "--resume", b], work)
    assert res.returncode == 2
    assert res.stderr.strip() == f"teachrepeat: {b} (the pass to resume): that pass reached the path's end; nothing to resume"
    assert not (work / "c.csv").exists() and not (work / "d.csv").exists()


def test_resume_never_writes_over_the_log_it_resumes(stopped, path_file):
    work, a, _, _, _ = stopped
    before = sha256_file(str(a))
    res = tr(["repeat", "--sim", "--quiet", "--path", path_file, "--log", a, "--resume", a, "--force"], work)
    assert res.returncode == 2 and sha256_file(str(a)) == before


def test_report_of_the_stopped_log_and_its_resumption_is_one_pass(stopped, path_file):
    import json

    work, a, b, _, _ = stopped
    out, png = work / "ab.json", work / "ab.png"
    res = tr(["report", a, b, "--path", path_file, "--json", out, "--figure", png, "--force"], work)
    assert res.returncode == 0, res.stderr
    assert "one pass in 2 logs: a.csv (s = 0.0–" in res.stdout and "join-1" in res.stdout
    doc = json.loads(out.read_text())
    parts = doc["parts"]
    assert [Path(p["runlog"]).name for p in parts] == ["a.csv", "b.csv"]
    assert parts[1]["continues"].startswith(f"{a} (") and parts[1]["join"].startswith("nearest, s = ")
    assert parts[0]["to_s_m"] <= parts[1]["from_s_m"] + 0.05 and parts[1]["to_s_m"] > 55.0  # the union: all the path
    figure = {p["part"]: p for p in doc["figure"]["parts"]}
    assert figure["seams"]["s_m"] == [parts[1]["from_s_m"]]
    assert [j["segment"] for j in doc["joins"]] == ["join-1"] and figure["join segments"]["joins"] == doc["joins"]
    true = doc["errors"]["true"]
    assert {"row-1", "turn-1", "row-2"} <= set(true)  # every segment, from both logs
    assert true["rows"]["mae_m"] <= 0.02 and true["turns"]["mae_m"] <= 0.05  # the tracking targets, over the union
    # b.csv alone: its header's continues: finds a.csv; a.csv alone: b.csv beside it continues it
    for given in (b, a):
        res = tr(["report", given, "--path", path_file], work)
        assert res.returncode == 0 and "one pass in 2 logs" in res.stdout, res.stdout
