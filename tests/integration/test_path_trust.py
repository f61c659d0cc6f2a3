"""``repeat`` drives only the path spline wrote, drivable, with a base to check (since issue 27 items 2 and 3).

Through the command, on a teach of the paper's field on the simulator (seed 1). Each refusal is
one line, exit 2, before any device opens: no run log.
"""

from __future__ import annotations

import math

import pytest

from cli_files import REPO, run, taught_files
from teachrepeat.logs import read_table

SCENARIO = REPO / "profiles" / "scenarios" / "base-moved.toml"


@pytest.fixture(scope="module")
def taught(tmp_path_factory, shared_dir):
    return taught_files(tmp_path_factory.mktemp("trust"), shared_dir=shared_dir)


def _refused(r, log, *phrases):
    """One line on stderr, exit 2, no run log, each phrase in the line."""
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert not log.exists()
    for p in phrases:
        assert p in lines[0], lines[0]
    return lines[0]


def _rewrite_column(src, dst, column, fn):
    """Every data row's ``column`` through ``fn``, as a spreadsheet or editor would, header kept."""
    lines = src.read_text().splitlines(True)
    head = next(i for i, line in enumerate(lines) if line.startswith("s_m,"))
    c = lines[head].strip().split(",").index(column)
    for i in range(head + 1, len(lines)):
        cells = lines[i].rstrip("\n").split(",")
        cells[c] = repr(fn(float(cells[c])))
        lines[i] = ",".join(cells) + "\n"
    dst.write_text("".join(lines))
    return dst


def test_a_path_with_every_easting_shifted_1_m_is_refused_whatever_the_flags(taught):
    # The measured bug: every column still agrees with the others, so only the seal sees it.
    tmp, _, path = taught
    shifted = _rewrite_column(path, tmp / "east.csv", "easting_m", lambda v: v + 1.0)
    log = tmp / "east-run.csv"
    for flags in ((), ("--force", "--accept-base-shift")):
        r = run("repeat", "--sim", "--seed", 1, "--path", shifted, "--log", log, *flags)
        line = _refused(r, log, "edited since spline wrote it (its content does not match the header's data_sha256)",
                        "re-run teachrepeat spline on the waypoints")
        assert line.startswith(f"teachrepeat: {shifted}: ")
    # A path from before the seal, or made by hand: cannot be known unedited either.
    bare = tmp / "unsealed.csv"
    bare.write_text("".join(x for x in path.read_text().splitlines(True) if not x.startswith("# data_sha256")))
    _refused(run("repeat", "--sim", "--path", bare, "--log", log), log, "no data_sha256 line in its header")
    # The same bytes with Windows line endings are still the file spline wrote: not refused for that.
    crlf = tmp / "crlf.csv"
    crlf.write_bytes(path.read_bytes().replace(b"\n", b"\r\n"))
    assert read_table(crlf).rows == read_table(path).rows
    from teachrepeat.pathio import read_sealed_path
    assert read_sealed_path(crlf)[3].intact


def test_a_gap_over_max_path_gap_is_written_only_when_accepted_and_never_driven(taught):
    # The measured bug: spline --force wrote a path with a 31.7 km jump and repeat drove it. Here
    # 12 m of row 1 is taken out of the teach (over spline's 3 m and the profile's 5 m).
    tmp, wp, _ = taught
    t = read_table(wp)
    text = wp.read_text().splitlines(True)
    head = next(i for i, line in enumerate(text) if line.startswith("time_utc,"))
    n0, e0 = float(t.rows[0][t.columns.index("northing_m")]), float(t.rows[0][t.columns.index("easting_m")])
    ni, ei = t.columns.index("northing_m"), t.columns.index("easting_m")
    keep = [line for line, row in zip(text[head + 1:], t.rows)
            if not 10.0 < math.hypot(float(row[ei]) - e0, float(row[ni]) - n0) < 22.0]
    gap_wp = tmp / "gap-wp.csv"
    gap_wp.write_text("".join(text[:head + 1] + keep))
    out = tmp / "gap.csv"
    for flags in ((), ("--force",)):  # --force only writes over a file
        r = run("spline", gap_wp, "--out", out, *flags)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "between waypoints at s = " in r.stderr and "--accept-undrivable writes it anyway" in r.stderr
        assert not out.exists()
    r = run("spline", gap_wp, "--out", out, "--accept-undrivable")
    assert r.returncode == 0, r.stderr
    assert "spline: warning: not drivable, accepted with --accept-undrivable (gap at s = " in r.stderr
    assert "spline: warning: repeat will refuse it: 12." in r.stderr and "[safety] max_path_gap_m 5 m" in r.stderr
    meta = read_table(out).meta
    assert meta["warning"].startswith("not drivable, accepted with --accept-undrivable (gap at s = ")
    assert meta["longest_waypoint_gap_m"].startswith("12.")
    log = tmp / "gap-run.csv"
    for flags in ((), ("--force", "--accept-base-shift")):
        _refused(run("repeat", "--sim", "--path", out, "--log", log, *flags), log,
                 "path not drivable: 12.", "over [safety] max_path_gap_m 5 m, which no flag drives past")


def test_a_path_without_a_base_is_refused_unless_accept_base_shift(taught):
    # The measured bug: the waypoints saved by a spreadsheet, header gone, splined, and repeat
    # drove it past a moved base, exit 0.
    tmp, wp, _ = taught
    sheet = tmp / "sheet.csv"
    sheet.write_text("".join(x for x in wp.read_text().splitlines(True) if not x.startswith("#")))
    path = tmp / "sheet-path.csv"
    r = run("spline", sheet, "--out", path)
    assert r.returncode == 0, r.stderr
    assert ("spline: warning: the waypoints name no base station (no base_station header line): repeat refuses "
            "the path unless --accept-base-shift") in r.stderr
    log = tmp / "sheet-run.csv"
    line = _refused(run("repeat", "--sim", "--seed", 1, "--path", path, "--log", log, "--sim-scenario", SCENARIO,
                        "--force"), log)
    assert line == (f"teachrepeat: {path}: names no base station (its teach recorded none), so a base moved since "
                    "the teach cannot be seen; not starting the pass (--accept-base-shift drives anyway)")
    r = run("repeat", "--sim", "--seed", 1, "--path", path, "--log", log, "--sim-scenario", SCENARIO,
            "--accept-base-shift")
    assert r.returncode == 0, r.stderr
    said = "the path names no base station (its teach recorded none): a moved base cannot be seen"
    assert read_table(log).meta["base_check"] == "accepted with --accept-base-shift: " + said
    assert f"teachrepeat: warning: started with --accept-base-shift: {said}" in r.stderr.splitlines()


# ------------------------------------------------------------------ issue 27 item 8, through the command

def test_a_profile_the_firmware_would_refuse_is_refused_at_load_and_one_with_a_bom_is_used(taught):
    # swash_neutral_pct = 95 loaded, and the (simulated) firmware refused it at the handshake, exit 3.
    tmp, wp, path = taught
    text = (REPO / "profiles" / "mpr.toml").read_text(encoding="utf-8")
    bad = tmp / "neutral95.toml"
    bad.write_text(text.replace("\nswash_neutral_pct = 50.0 ", "\nswash_neutral_pct = 95.0 ", 1), encoding="utf-8")
    log = tmp / "neutral95-run.csv"
    line = _refused(run("repeat", "--sim", "--path", path, "--log", log, "--profile", bad), log)
    assert line.startswith(f"teachrepeat: {bad}: [controller] swash_neutral_pct: 95.0 is outside [45.0, 55.0]")
    bom = tmp / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))  # as Notepad saves it: "not valid TOML" before
    r = run("spline", wp, "--out", tmp / "bom-path.csv", "--profile", bom)
    assert r.returncode == 0, r.stderr
