"""The whole teach-and-repeat pass through the CLI on the simulated rover (issue 2, items 3-8 and "Done when").

teach (record --sim) -> spline -> repeat --sim -> report, asserting the
paper's floor on the TRUE error: mean absolute cross-track error under
0.10 m on rows and 0.35 m in turns, and that the pass reaches the path's
end. Then the same on a route of a different shape in the southern
hemisphere, and determinism for a given seed.
"""

import json
import math
from pathlib import Path

import pytest

import helpers
from helpers import read_csv

ROW_FLOOR_M = 0.10  # issue 2: the paper's level, the floor
TURN_FLOOR_M = 0.35

RUNLOG_COLUMNS = (  # issue 2 item 6
    "t_s", "est_easting_m", "est_northing_m", "est_heading_rad", "est_speed_mps", "gnss_easting_m",
    "gnss_northing_m", "fix_quality", "path_s_m", "cross_track_m", "articulation_target_deg", "articulation_deg",
    "speed_command", "stop_reason",
)
TRUE_COLUMNS = ("true_easting_m", "true_northing_m", "true_heading_rad", "true_articulation_deg")


def tr(args, cwd, timeout=180):
    return helpers.tr(args, cwd, timeout, columns=160)


def chain(d: Path, seed=3, route=None):
    """record -> spline -> repeat -> report in directory d; returns the four CompletedProcess."""
    rec = ["record", "--sim", "--seed", seed, "--out", "wp.csv"] + (["--route", route] if route else [])
    out = [tr(rec, d)]
    assert out[-1].returncode == 0, out[-1].stderr
    out.append(tr(["spline", "wp.csv", "--out", "path.csv"], d))
    assert out[-1].returncode == 0, out[-1].stderr
    out.append(tr(["repeat", "--sim", "--seed", seed, "--path", "path.csv", "--log", "run.csv"], d))
    out.append(tr(["report", "run.csv", "--path", "path.csv", "--json", "r.json"], d))
    assert out[-1].returncode == 0, out[-1].stderr
    return out


@pytest.fixture(scope="module")
def paper_field(tmp_path_factory):
    d = tmp_path_factory.mktemp("paper-field")
    res = chain(d)
    return d, res, json.loads((d / "r.json").read_text())


def _assert_floor(d, res, rep):
    rec, spl, rpt, rep_out = res
    assert rpt.returncode == 0, (rpt.stdout, rpt.stderr)  # a pass that stops early exits 1
    assert rep["stop_reason"] == "end of path", rep["stop_reason"]
    assert rep["end_distance_m"] <= 0.3
    true = rep["errors"]["true"]
    assert true["rows"]["n"] > 50 and true["turns"]["n"] > 10
    assert true["rows"]["mae_m"] < ROW_FLOOR_M, true["rows"]
    assert true["turns"]["mae_m"] < TURN_FLOOR_M, true["turns"]
    # every segment is reported, and the segments add up to the whole
    segs = [k for k in true if k.startswith(("row-", "turn-"))]
    assert any(s.startswith("row-") for s in segs) and any(s.startswith("turn-") for s in segs)
    assert sum(true[s]["n"] for s in segs) == true["overall"]["n"]


def test_pass_reaches_the_end_within_the_floor(paper_field):
    d, res, rep = paper_field
    _assert_floor(d, res, rep)
    # the default field: row, U-turn, row
    true = rep["errors"]["true"]
    assert {"row-1", "turn-1", "row-2"} <= set(true)


def test_record_and_spline_summaries(paper_field):
    d, (rec, spl, _, _), _ = paper_field
    assert rec.stdout.startswith("record:") and "ended by end of route" in rec.stdout
    assert "bad sentences" in rec.stdout
    assert "row-1" in spl.stdout and "turn-1" in spl.stdout
    meta, rows = read_csv(d / "wp.csv")
    assert meta["utm_zone"] == "17N"  # Tifton
    assert len(rows) > 100
    assert all(r["fix_quality"] in ("4", "5") for r in rows)  # default --min-quality rtk-float
    # the simulated receiver sends RMC: the taught speed is kept, and the person slows for the turn
    speeds = [float(r["speed_mps"]) for r in rows if r["speed_mps"]]
    assert len(speeds) >= 0.9 * len(rows)
    assert max(speeds) > 0.9 and min(speeds[len(speeds) // 4: -len(speeds) // 4]) < 0.8


def test_report_table_printed(paper_field):
    _, res, _ = paper_field
    out = res[3].stdout
    for word in ("row-1", "turn-1", "row-2", "Rows", "Turns", "Overall", "MAE", "end of path"):
        assert word in out, word
    # under the table: the fixes and outages, and the valves' switching per segment
    assert "GNSS: " in out and " fixes over " in out and "no outage" in out
    assert "relay switches per metre: row-1 " in out and "; rows " in out and "; turns " in out


def test_report_counts_the_controllers_relay_switches(paper_field):
    d, res, rep = paper_field
    _, rows = read_csv(d / "run.csv")
    counts = [float(r["relay_switches"]) for r in rows if r["relay_switches"]]
    sw = rep["relay_switches"]
    # one controller boot: every switch of the pass is counted once, in the segment it was made in
    assert sw["overall"]["switches"] == counts[-1] - counts[0] > 20
    assert sum(sw[k]["switches"] for k in ("row-1", "turn-1", "row-2")) == sw["overall"]["switches"]
    assert sw["rows"]["switches"] == sw["row-1"]["switches"] + sw["row-2"]["switches"]
    # the distance is the path driven: about the path's length (row, U-turn, row)
    s = [float(r["s_m"]) for r in read_csv(d / "path.csv")[1]]
    assert sw["overall"]["distance_m"] == pytest.approx(s[-1] - s[0], abs=0.5)
    assert sw["rows"]["per_m"] == pytest.approx(sw["rows"]["switches"] / sw["rows"]["distance_m"])
    # repeat's own summary line counts the same switches, from the pass's start
    assert f"; {sw['overall']['switches']} relay switches (" in res[2].stdout


def test_runlog_columns(paper_field):
    d, res, rep = paper_field
    meta, rows = read_csv(d / "run.csv")
    assert meta["utm_zone"] == "17N"
    cols = rows[0].keys()
    missing = [c for c in RUNLOG_COLUMNS + TRUE_COLUMNS if c not in cols]
    assert not missing, missing
    assert len(rows) > 100
    t = [float(r["t_s"]) for r in rows]
    assert all(b > a for a, b in zip(t, t[1:]))
    # the last row says why the pass stopped; before the stop the reason is empty
    reasons = [r["stop_reason"] for r in rows]
    assert reasons[-1] == "end of path"
    first = next(i for i, x in enumerate(reasons) if x)
    assert all(x == "end of path" for x in reasons[first:])
    assert first > 0.9 * len(rows)
    for r in rows[:: max(1, len(rows) // 20)]:
        for c in ("est_easting_m", "est_northing_m", "true_easting_m", "true_northing_m", "cross_track_m"):
            assert math.isfinite(float(r[c])), (c, r[c])
        # estimate and truth agree to well under a metre
        assert math.hypot(float(r["est_easting_m"]) - float(r["true_easting_m"]),
                          float(r["est_northing_m"]) - float(r["true_northing_m"])) < 0.5
        assert abs(float(r["articulation_target_deg"])) <= 45.0 + 1e-9


def _but_when(file):
    """A file's bytes without its ``# written_utc:`` header line (the wall-clock time it was written)."""
    return b"".join(x for x in file.read_bytes().splitlines(keepends=True) if not x.startswith(b"# written_utc: "))


def test_record_is_deterministic(paper_field, tmp_path):
    d, _, _ = paper_field
    res = tr(["record", "--sim", "--seed", "3", "--out", "wp.csv"], tmp_path)
    assert res.returncode == 0
    assert _but_when(tmp_path / "wp.csv") == _but_when(d / "wp.csv")


def test_repeat_is_deterministic(paper_field, tmp_path):
    d, _, _ = paper_field
    (tmp_path / "path.csv").write_bytes((d / "path.csv").read_bytes())
    res = tr(["repeat", "--sim", "--seed", "3", "--path", "path.csv", "--log", "run.csv"], tmp_path)
    assert res.returncode == 0, res.stderr
    assert _but_when(tmp_path / "run.csv") == _but_when(d / "run.csv")


def test_a_different_seed_gives_a_different_teach(paper_field, tmp_path):
    d, _, _ = paper_field
    res = tr(["record", "--sim", "--seed", "4", "--out", "wp.csv"], tmp_path)
    assert res.returncode == 0
    assert _but_when(tmp_path / "wp.csv") != _but_when(d / "wp.csv")


# --------------------------------------------------------------------------- a new shape, southern hemisphere


def _l_then_s_route(lat0=-33.9, lon0=18.4, step=0.5):
    """North 15 m, a 90 degree LEFT turn of radius 6 m (now heading west), 6 m, a gentle S
    (25 degrees left then 25 degrees right on 15 m arcs), 6 m: as (lat, lon) near Cape Town (UTM 34S)."""
    from teachrepeat.geo import from_utm, to_utm, utm_zone_for
    from teachrepeat.sim.routes import RouteBuilder

    zone = utm_zone_for(lat0, lon0)
    e0, n0 = to_utm(lat0, lon0, zone)
    pts = (RouteBuilder(step).straight(15.0).arc(6.0, math.pi / 2).straight(6.0)
           .arc(15.0, math.radians(25.0)).arc(15.0, -math.radians(25.0)).straight(6.0).points)
    lat, lon = from_utm([e0 + p[0] for p in pts], [n0 + p[1] for p in pts], zone)
    return zone, list(lat), list(lon)


@pytest.fixture(scope="module")
def southern(tmp_path_factory):
    d = tmp_path_factory.mktemp("southern")
    zone, lat, lon = _l_then_s_route()
    assert str(zone) == "34S"
    with open(d / "route.csv", "w", encoding="utf-8") as f:
        f.write("name,lat_deg,lon_deg,note\n")  # other columns are ignored
        for i, (a, b) in enumerate(zip(lat, lon)):
            f.write(f"p{i},{a:.9f},{b:.9f},x\n")
    res = chain(d, seed=5, route="route.csv")
    return d, res, json.loads((d / "r.json").read_text())


def test_southern_l_and_s_route_repeats_to_the_floor(southern):
    d, res, rep = southern
    _assert_floor(d, res, rep)
    meta, wps = read_csv(d / "wp.csv")
    assert meta["utm_zone"] == "34S"
    assert all(float(r["lat_deg"]) < 0 for r in wps)
    assert all(6.0e6 < float(r["northing_m"]) < 10.0e6 for r in wps)  # southern false northing
    pmeta, path = read_csv(d / "path.csv")
    assert pmeta["utm_zone"] == "34S"
    # the path turns LEFT through about 90 degrees in its turn (ENU yaw: north pi/2 -> west pi)
    h0, h1 = float(path[0]["heading_rad"]), float(path[-1]["heading_rad"])
    turned = math.degrees((h1 - h0 + math.pi) % (2 * math.pi) - math.pi)
    assert 70.0 < turned < 110.0, turned
    assert any(r["segment"].startswith("turn-") for r in path)


# --------------------------------------------------------------------------- ends by duration


def test_record_ends_by_duration(tmp_path):
    res = tr(["record", "--sim", "--duration", "5", "--min-spacing", "0", "--out", "wp.csv"], tmp_path)
    assert res.returncode == 0, res.stderr
    assert "--duration 5" in res.stdout
    _, rows = read_csv(tmp_path / "wp.csv")
    # 5 s of fixes at 5 Hz
    assert 22 <= len(rows) <= 27, len(rows)
    assert f"{len(rows)} rows" in res.stdout
