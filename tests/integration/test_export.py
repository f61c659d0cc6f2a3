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
def files(tmp_path_factory, shared_dir):
    work = tmp_path_factory.mktemp("export")
    profile = load_profile()
    path = teach_on_sim(profile, work, 3, shared_dir=shared_dir)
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


# -- GPX times (issue 32 item 5): every track point says when it was, from the file's own clock ----------------------


def _utc(text):
    from datetime import datetime, timezone

    return datetime.strptime(text, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=timezone.utc)


def _header(file, key):
    for line in open(file, encoding="utf-8"):
        if line.startswith(f"# {key}:"):
            return line.split(":", 1)[1].strip()
    raise AssertionError(f"{file} has no {key}")


def _gpx_tracks(file):
    import gpxpy

    g = gpxpy.parse(open(file, encoding="utf-8").read())
    return {t.name: t.segments[0].points for t in g.tracks}, g.waypoints


def test_gpx_waypoint_times_are_the_receivers_on_the_header_date(files, tmp_path):
    from datetime import datetime, timedelta, timezone

    out = tmp_path / "wp.gpx"
    s = export_file(files["waypoints"], "gpx", out)
    assert "times from time_utc" in s.line
    (points,), _ = _gpx_tracks(out)[0].values(), None
    rows = _rows(files["waypoints"])
    assert len(points) == len(rows) > 100
    # The teach's header has the receiver's own date (RMC), the simulated receiver's 2019-10-21, not the host's.
    assert _header(files["waypoints"], "receiver_date_utc") == "2019-10-21"
    day = datetime(2019, 10, 21, tzinfo=timezone.utc)
    for p, r in zip(points, rows):
        hh, mm, ss = int(r["time_utc"][:2]), int(r["time_utc"][2:4]), float(r["time_utc"][4:])
        expected = day + timedelta(hours=hh, minutes=mm, seconds=ss)
        assert p.time is not None and abs((p.time - expected).total_seconds()) < 1e-5
    # Without it (a file from before the line), the date nearest the header's written_utc.
    old = tmp_path / "wp-old.csv"
    old.write_text("".join(x for x in open(files["waypoints"], encoding="utf-8")
                           if not x.startswith("# receiver_date_utc:")), encoding="utf-8")
    export_file(old, "gpx", tmp_path / "wp-old.gpx")
    (points,), _ = _gpx_tracks(tmp_path / "wp-old.gpx")[0].values(), None
    written = _utc(_header(old, "written_utc"))
    for p, r in zip(points, rows):
        hh, mm, ss = int(r["time_utc"][:2]), int(r["time_utc"][2:4]), float(r["time_utc"][4:])
        expected = written.replace(hour=0, minute=0, second=0) + timedelta(hours=hh, minutes=mm, seconds=ss)
        if abs((expected - written).total_seconds()) > 43200:  # the date nearest the header's clock
            expected += timedelta(days=1 if expected < written else -1)
        assert p.time is not None and abs((p.time - expected).total_seconds()) < 1e-5


def test_gpx_runlog_times_are_the_pass_start_plus_t_s(files, tmp_path):
    out = tmp_path / "run.gpx"
    s = export_file(files["runlog"], "gpx", out)
    assert "times from the pass's start (written_utc) and t_s" in s.line
    tracks, wpts = _gpx_tracks(out)
    start = _utc(_header(files["runlog"], "written_utc"))
    rows = [r for r in _rows(files["runlog"]) if r["true_easting_m"]]
    t_s, e = [], []
    for r in rows:  # the export draws a standing rover once: keep the first row of each run of repeats
        if not e or (r["true_easting_m"], r["true_northing_m"]) != e[-1]:
            e.append((r["true_easting_m"], r["true_northing_m"]))
            t_s.append(float(r["t_s"]))
    got = [(p.time - start).total_seconds() for p in tracks["true pose"]]
    assert len(got) == len(t_s) > 100
    assert max(abs(a - b) for a, b in zip(got, t_s)) < 1e-5
    for name in ("GNSS", "estimate"):
        assert all(p.time is not None for p in tracks[name])
        assert all(b.time >= a.time for a, b in zip(tracks[name], tracks[name][1:]))
    assert (wpts[0].time - start).total_seconds() == pytest.approx(float(rows[-1]["t_s"]), abs=1e-5)


def _waypoint_file(file, times, header=""):
    lines = ["# teachrepeat waypoints v1", "# utm_zone: 17N", header,
             "time_utc,lat_deg,lon_deg,alt_m,fix_quality,num_sats,hdop,easting_m,northing_m,speed_mps,course_deg"]
    lines += [f"{t},31.4729{i:03d},-83.5312,110.0,4,16,0.6,,,," for i, t in enumerate(times)]
    file.write_text("\n".join(x for x in lines if x) + "\n")


def test_gpx_times_cross_midnight_and_take_the_receivers_date(tmp_path):
    from datetime import datetime, timezone

    f = tmp_path / "wp.csv"
    _waypoint_file(f, ["235959.60", "235959.80", "000000.00", "000000.20"], "# written_utc: 2024-05-01T23:59:58Z")
    export_file(f, "gpx", tmp_path / "a.gpx")
    (pts,) = _gpx_tracks(tmp_path / "a.gpx")[0].values()
    assert [p.time for p in pts] == [datetime(2024, 5, 1, 23, 59, 59, 600000, tzinfo=timezone.utc),
                                     datetime(2024, 5, 1, 23, 59, 59, 800000, tzinfo=timezone.utc),
                                     datetime(2024, 5, 2, 0, 0, 0, tzinfo=timezone.utc),
                                     datetime(2024, 5, 2, 0, 0, 0, 200000, tzinfo=timezone.utc)]
    # the file opened just after midnight by the host's clock, the first fix just before: still that evening's
    _waypoint_file(f, ["235959.60", "000000.00"], "# written_utc: 2024-05-02T00:00:01Z")
    export_file(f, "gpx", tmp_path / "b.gpx")
    (pts,) = _gpx_tracks(tmp_path / "b.gpx")[0].values()
    assert pts[0].time == datetime(2024, 5, 1, 23, 59, 59, 600000, tzinfo=timezone.utc)
    # the receiver's date, when the header has it, wins over a host clock that was wrong
    _waypoint_file(f, ["120000.00", "120000.20"], "# written_utc: 1970-01-01T00:00:05Z\n# receiver_date: 010524")
    export_file(f, "gpx", tmp_path / "c.gpx")
    (pts,) = _gpx_tracks(tmp_path / "c.gpx")[0].values()
    assert pts[0].time == datetime(2024, 5, 1, 12, tzinfo=timezone.utc)
    # no clock at all: the points have no time, and the export still works
    _waypoint_file(f, ["120000.00", "garbled"])
    s = export_file(f, "gpx", tmp_path / "d.gpx")
    assert "times from" not in s.line
    (pts,) = _gpx_tracks(tmp_path / "d.gpx")[0].values()
    assert [p.time for p in pts] == [None, None]


def test_gpx_runlog_takes_the_gnss_clock_when_the_log_has_one(files, tmp_path):
    from datetime import datetime, timedelta, timezone

    lines = files["runlog"].read_text().splitlines()
    head = next(i for i, x in enumerate(lines) if not x.startswith("#"))
    start = datetime(2024, 5, 1, 23, 59, 30, tzinfo=timezone.utc)  # the pass crosses midnight on the GNSS clock
    # the host's clock, which named the date, was 40 s ahead of the receiver's
    out = [x if not x.startswith("# written_utc:") else "# written_utc: 2024-05-02T00:00:10Z" for x in lines[:head]]
    out.append(lines[head] + ",gnss_time_utc")
    for x in lines[head + 1:]:
        t = start + timedelta(seconds=float(x.split(",", 1)[0]) - 0.08)  # the fix's epoch, 80 ms before its row
        out.append(x + "," + t.strftime("%H%M%S.") + f"{t.microsecond // 10000:02d}")
    f = tmp_path / "gnss.csv"
    f.write_text("\n".join(out) + "\n")
    s = export_file(f, "gpx", tmp_path / "g.gpx")
    assert "times from the GNSS clock" in s.line
    tracks, _ = _gpx_tracks(tmp_path / "g.gpx")
    first = tracks["true pose"][0].time
    assert abs((first - (start - timedelta(seconds=0.08))).total_seconds()) < 0.011
    assert tracks["true pose"][-1].time.date() == datetime(2024, 5, 2).date()
