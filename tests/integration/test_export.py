"""``teachrepeat export``: a waypoint file, a path and a run log as GeoJSON, KML and GPX, read back.

The files come from the product (a teach and a pass on the simulator). Each
export is parsed back with a maintained reader of its format (``geojson``,
``fastkml``, ``gpxpy``), never by matching strings, and its points compared
with what ``record`` wrote (waypoints: its lat_deg/lon_deg) or with an
independent pyproj transform of the file's UTM columns in its own zone.
"""

import csv
import io
import math
import warnings

import numpy as np
import pytest
from helpers import tr
from pyproj import Transformer
from sim_passes import sim_pass, teach_on_sim

from teachrepeat.errors import OutputRefused
from teachrepeat.export import export_file
from teachrepeat.profile import load_profile

TOL_DEG = 1e-7
FORMATS = ("geojson", "kml", "gpx")


def _rows(file):
    lines = [x for x in open(file, encoding="utf-8").read().splitlines() if not x.startswith("#")]
    return list(csv.DictReader(io.StringIO("\n".join(lines))))


def _zone(file):
    for line in open(file, encoding="utf-8"):
        if line.startswith("# utm_zone:"):
            return line.split(":", 1)[1].strip()
    raise AssertionError(f"{file} has no zone")


def _latlon(file, ecol, ncol):
    """lat, lon of the rows with both cells, by pyproj straight from the zone's EPSG code (not teachrepeat.geo)."""
    z = _zone(file)
    epsg = (32600 if z.endswith("N") else 32700) + int(z[:-1])
    rows = [r for r in _rows(file) if r[ecol] and r[ncol]]
    e, n = [], []
    for r in rows:  # a rover standing still repeats its position: the export draws it once
        if not e or (float(r[ecol]), float(r[ncol])) != (e[-1], n[-1]):
            e.append(float(r[ecol]))
            n.append(float(r[ncol]))
    lon, lat = Transformer.from_crs(epsg, 4326, always_xy=True).transform(np.array(e), np.array(n))
    return np.asarray(lat), np.asarray(lon)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    work = tmp_path_factory.mktemp("export")
    profile = load_profile()
    path = teach_on_sim(profile, work, 3)
    run = work / "run.csv"
    sim_pass(profile, path, str(run), seed=21)
    return {"waypoints": work / "wp3.csv", "path": work / "path3.csv", "runlog": run, "work": work}


def read_back(file, fmt):
    """[(name, kind 'line' | 'point', [(lat, lon), ...])] parsed by the format's own library."""
    text = open(file, encoding="utf-8").read()
    out = []
    if fmt == "geojson":
        import geojson

        # geojson's reader rounds coordinates to 6 decimals unless told (its default precision): keep 15
        doc = geojson.loads(text, object_hook=lambda d: geojson.GeoJSON.to_instance(
            {**d, "precision": 15} if "coordinates" in d else d))
        assert doc.is_valid, doc.errors()
        for f in doc["features"]:
            g = f["geometry"]
            pts = [g["coordinates"]] if g["type"] == "Point" else g["coordinates"]
            out.append((f["properties"]["name"], "point" if g["type"] == "Point" else "line",
                        [(c[1], c[0]) for c in pts]))
    elif fmt == "kml":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # fastkml says lxml is missing: pretty printing only
            from fastkml import kml
        doc = kml.KML.from_string(text.encode()).features[0]
        for pm in doc.features:
            g = pm.geometry
            kind = "point" if type(g).__name__ == "Point" else "line"
            out.append((pm.name, kind, [(c[1], c[0]) for c in g.coords]))
    else:
        import gpxpy

        g = gpxpy.parse(text)
        for t in g.tracks:
            assert len(t.segments) == 1
            out.append((t.name, "line", [(p.latitude, p.longitude) for p in t.segments[0].points]))
        for w in g.waypoints:
            out.append((w.name, "point", [(w.latitude, w.longitude)]))
    return out


def _close(pts, lat, lon):
    got = np.array(pts, dtype=float)
    assert got.shape == (len(lat), 2)
    return float(np.max(np.abs(got - np.column_stack([lat, lon]))))


@pytest.mark.parametrize("fmt", FORMATS)
def test_waypoints(files, fmt, tmp_path):
    out = tmp_path / f"wp.{fmt}"
    s = export_file(files["waypoints"], fmt, out)
    rows = _rows(files["waypoints"])
    assert (s.kind, s.lines, s.markers, s.points) == ("waypoints", 1, 0, len(rows))
    feats = read_back(out, fmt)
    assert [(n, k) for n, k, _ in feats] == [("taught track", "line")]
    lat = np.array([float(r["lat_deg"]) for r in rows])
    lon = np.array([float(r["lon_deg"]) for r in rows])
    assert len(rows) > 100
    assert _close(feats[0][2], lat, lon) < TOL_DEG


@pytest.mark.parametrize("fmt", FORMATS)
def test_path_by_segment(files, fmt, tmp_path):
    out = tmp_path / f"path.{fmt}"
    export_file(files["path"], fmt, out)
    rows = _rows(files["path"])
    labels = list(dict.fromkeys(r["segment"] for r in rows))
    assert labels == ["row-1", "turn-1", "row-2"]  # the paper's field
    feats = read_back(out, fmt)
    lines = [(n, p) for n, k, p in feats if k == "line"]
    points = {n: p for n, k, p in feats if k == "point"}
    assert [n for n, _ in lines] == labels
    # consecutive segments share their junction sample: drop it once and the path's rows come back in order
    joined = lines[0][1] + [pt for _, p in lines[1:] for pt in p[1:]]
    assert len(joined) == len(rows)
    for (name, p), a in zip(lines, [sum(r["segment"] == x for r in rows) for x in labels]):
        assert len(p) == a + (name != labels[-1])
    lat, lon = _latlon(files["path"], "easting_m", "northing_m")
    assert _close(joined, lat, lon) < TOL_DEG
    assert set(points) == {"start", "end"}
    assert _close(points["start"], lat[:1], lon[:1]) < TOL_DEG
    assert _close(points["end"], lat[-1:], lon[-1:]) < TOL_DEG


@pytest.mark.parametrize("fmt", FORMATS)
def test_runlog_traces_and_stop(files, fmt, tmp_path):
    out = tmp_path / f"run.{fmt}"
    export_file(files["runlog"], fmt, out)
    feats = read_back(out, fmt)
    lines = {n: p for n, k, p in feats if k == "line"}
    assert list(lines) == ["true pose", "GNSS", "estimate"]
    for name, (ecol, ncol) in {"true pose": ("true_easting_m", "true_northing_m"),
                               "GNSS": ("gnss_easting_m", "gnss_northing_m"),
                               "estimate": ("est_easting_m", "est_northing_m")}.items():
        lat, lon = _latlon(files["runlog"], ecol, ncol)
        assert len(lat) > 100
        assert _close(lines[name], lat, lon) < TOL_DEG
    from teachrepeat.logs import sha256_file

    assert f"(SHA-256 {sha256_file(files['runlog'])})" in out.read_text()  # where it came from
    stops = [(n, p) for n, k, p in feats if k == "point"]
    reasons = [r["stop_reason"] for r in _rows(files["runlog"]) if r["stop_reason"]]
    assert stops[0][0] == f"stop: {reasons[-1]}" and reasons[-1] == "end of path"
    assert stops[0][1] == [lines["true pose"][-1]]


def test_cli_default_name_force_and_bad_input(files):
    work = files["work"]
    res = tr(["export", files["path"].name, "--to", "gpx"], work)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == (f"export: path {files['path'].name} as gpx: 3 line(s), "
                                  f"{len(_rows(files['path'])) + 2} points, 2 marker(s); written to path3.gpx")
    again = tr(["export", files["path"].name, "--to", "gpx"], work)
    assert again.returncode == 2 and again.stderr.strip() == (
        "teachrepeat: --out path3.gpx exists; choose another name, or give --force to write over it")
    assert tr(["export", files["path"].name, "--to", "gpx", "--force"], work).returncode == 0
    bad = tr(["export", files["path"].name, "--to", "shp"], work)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    with pytest.raises(OutputRefused, match="is the input"):
        export_file(files["path"], "kml", files["path"])
    assert math.isfinite(float(_rows(files["path"])[0]["s_m"]))


def test_a_damaged_cell_is_no_position_in_an_export(files, tmp_path):
    # A probe: one true_easting_m of 1e300 in a run log became "inf,inf" in the KML.
    text = files["runlog"].read_text() if hasattr(files["runlog"], "read_text") else open(files["runlog"]).read()
    lines = text.splitlines(keepends=True)
    head = next(i for i, x in enumerate(lines) if not x.startswith("#"))
    cols = lines[head].strip().split(",")
    k = cols.index("true_easting_m")
    row = lines[head + 50].rstrip("\n").split(",")
    row[k] = "1e300"
    lines[head + 50] = ",".join(row) + "\n"
    damaged = tmp_path / "damaged.csv"
    damaged.write_text("".join(lines))
    out = tmp_path / "run.kml"
    export_file(str(damaged), "kml", out)
    assert "inf" not in out.read_text()
    (true_line,) = [p for n, kind, p in read_back(out, "kml") if n == "true pose" and kind == "line"]
    lat, _ = _latlon(files["runlog"], "true_easting_m", "true_northing_m")
    assert len(true_line) == len(lat) - 1
