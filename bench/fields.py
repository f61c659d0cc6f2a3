"""Fields with repeatable disturbances (issue 30 item 1): a seeded family of ``[field]`` scenarios, and
how much of a pass's error repeats from pass to pass with and without one.

A *field family*: for each route of the route family (:func:`bench.families.route_family`, or the
paper's field), a plane cross-slope of 3-10 degrees falling any way, and one to four patches of
lower traction (0.4-0.8 of nominal grip, radius 1-4 m) centred on the route (within half a radius of
one of its points), placed from the route's first point: the route's local metres are exactly the
offsets from that point (:class:`teachrepeat.sim.routes.RouteBuilder` starts at the origin), and
the path taught on it starts there, which is where the simulator places a ``[field]`` from.
:func:`scenario_dict` and :func:`scenario_toml` give each as a scenario (``--sim-scenario``).

:func:`run` (``python -m bench fields``) measures the learnable ceiling
(:mod:`teachrepeat.report.ceiling`) of five passes (seeds 1-5) of the paper's field as ``make demo``
builds it, on the flat and on a 5 degree side hill with two patches, and writes
bench/results/fields.md and .json.

    python -m bench.fields --family 4 --seed 30      # print four scenarios of the family as TOML
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.common import machine, run_jobs, workers, write_results

FIELD_SEED = 30
CROSS_SLOPE_DEG = (3.0, 10.0)
PATCHES = (1, 4)
TRACTION = (0.4, 0.8)
PATCH_RADIUS_M = (1.0, 4.0)
PASS_SEEDS = (1, 2, 3, 4, 5)
#: The side hill the ceiling is measured on: 5 degrees falling east, across the paper's north-south rows,
#: a wet patch on row 1 and a sandy one in the turn (as profiles/scenarios/side-hill-6deg.toml, but 5 deg).
SIDE_HILL = {"cross_slope_deg": 5.0, "downhill_heading_deg": 90.0,
             "patch": [{"east_m": 0.0, "north_m": 9.0, "radius_m": 1.5, "traction": 0.5},
                       {"east_m": 1.8, "north_m": 20.5, "radius_m": 2.0, "traction": 0.7}]}


@dataclass(frozen=True)
class FieldSpec:
    """One field of the family: the route it lies on and its ground (a ``[field]`` table's values)."""

    name: str
    route: str
    cross_slope_deg: float
    downhill_heading_deg: float
    patches: tuple[tuple[float, float, float, float], ...]  # (east_m, north_m, radius_m, traction)


def route_points_m(route) -> np.ndarray:
    """A route of the family's points in metres east and north of its first point, (n, 2)."""
    from teachrepeat.sim.routes import RouteBuilder, row, u_turn

    b = RouteBuilder(0.1, route.heading_rad)
    for i, part in enumerate(route.parts):
        (row if i % 2 == 0 else u_turn)(b, *part)
    return np.array(b.points)


def paper_field_points_m() -> np.ndarray:
    """The paper's field (the default route) in metres east and north of its first point, (n, 2)."""
    from teachrepeat.sim.routes import paper_field_route

    _, e, n = paper_field_route()
    return np.column_stack([e - e[0], n - n[0]])


def field_family(seed: int, n: int, routes: list | None = None) -> list[FieldSpec]:
    """``n`` seeded fields, the i-th on route ``i % len(routes)`` (default: the route family of
    :data:`bench.families.FAMILY_SEED`, ``n`` routes); ``routes`` may hold ``"paper"`` for the paper's field."""
    from bench.families import FAMILY_SEED, route_family

    routes = routes if routes is not None else route_family(FAMILY_SEED, n)
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        route = routes[i % len(routes)]
        pts = paper_field_points_m() if route == "paper" else route_points_m(route)
        slope = round(float(rng.uniform(*CROSS_SLOPE_DEG)), 2)
        downhill = round(float(rng.uniform(0.0, 360.0)), 1) % 360.0
        patches = []
        for _ in range(int(rng.integers(PATCHES[0], PATCHES[1] + 1))):
            radius = float(rng.uniform(*PATCH_RADIUS_M))
            e, nn = pts[int(rng.integers(0, len(pts)))]
            bearing, off = rng.uniform(0.0, 2.0 * math.pi), rng.uniform(0.0, 0.5 * radius)  # still over the route
            patches.append((round(float(e + off * math.cos(bearing)), 2), round(float(nn + off * math.sin(bearing)), 2),
                            round(radius, 2), round(float(rng.uniform(*TRACTION)), 2)))
        out.append(FieldSpec(f"field-{i + 1:02d}", "paper" if route == "paper" else route.name, slope, downhill,
                             tuple(patches)))
    return out


def scenario_dict(spec: FieldSpec) -> dict:
    """The field as a scenario's tables (what ``tomllib`` reads from :func:`scenario_toml`)."""
    return {"name": spec.name, "description": f"a field of the family on {spec.route} (issue 30)",
            "field": {"cross_slope_deg": spec.cross_slope_deg, "downhill_heading_deg": spec.downhill_heading_deg,
                      "patch": [dict(zip(("east_m", "north_m", "radius_m", "traction"), q)) for q in spec.patches]}}


def _toml(d: dict, source: str) -> str:
    """A scenario's tables as TOML text, headed by where it came from."""
    f = d["field"]
    lines = [f"# {source}", f'name = "{d["name"]}"', f'description = "{d["description"]}"', "", "[field]",
             f"cross_slope_deg = {f['cross_slope_deg']!r}  # degrees",
             f"downhill_heading_deg = {f['downhill_heading_deg']!r}  # compass heading of the fall line, degrees"]
    for q in f["patch"]:
        lines += ["", "[[field.patch]]  # east_m, north_m from the path's first point, m; radius_m, m; traction, fraction"]
        lines += [f"{k} = {float(v)!r}" for k, v in q.items()]
    return "\n".join(lines) + "\n"


def scenario_toml(spec: FieldSpec, seed: int | None = None) -> str:
    """The field as a ``--sim-scenario`` file's text."""
    made = f"bench/fields.py field_family(seed={seed})" if seed is not None else "bench/fields.py"
    return _toml(scenario_dict(spec), f"written by {made}: {spec.name} on {spec.route}")


# ------------------------------------------------------------------------ the learnable ceiling

#: The installed command beside this Python (as bench/cli_timing.py and tests/helpers.py run it).
EXE = Path(sys.executable).parent / "teachrepeat"


def _cli(*args: str) -> None:
    """One ``teachrepeat`` command, as a person types it; its stderr is the error if it fails."""
    r = subprocess.run([str(EXE), *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"teachrepeat {' '.join(args)}: exit {r.returncode}: {r.stderr.strip()}")


def _one_pass(job: tuple[str, str, int, str | None]) -> Path:
    """One seeded repeat of the demo's path in the job's folder (a pool worker's job); its run log."""
    work, tag, seed, scenario_file = job
    log = Path(work) / f"run-{tag}-{seed}.csv"
    _cli("repeat", "--sim", "--seed", str(seed), "--path", str(Path(work) / "path.csv"), "--log", str(log),
         *(("--sim-scenario", scenario_file) if scenario_file else ()))
    return log


def passes_ceiling(work: Path, scenario_file: str | None, seeds=PASS_SEEDS) -> dict:
    """The learnable ceiling of passes ``seeds`` of the demo's path in ``work`` (from the true pose), and each
    pass's stop."""
    from teachrepeat.logs import read_table
    from teachrepeat.path import project_many
    from teachrepeat.pathio import load_path
    from teachrepeat.report.ceiling import learnable_ceiling

    path, _ = load_path(work / "path.csv")
    tag = "flat" if scenario_file is None else Path(scenario_file).stem
    runs = run_jobs(_one_pass, [(str(work), tag, seed, scenario_file) for seed in seeds])
    passes, stops = [], []
    for log in runs:
        t = read_table(log)
        s, ct, _ = project_many(path, t.floats("true_easting_m"), t.floats("true_northing_m"))
        passes.append((s, ct))
        stops.append(next((r for r in reversed(t.text("stop_reason")) if r), ""))
    c = learnable_ceiling(passes, path.s_m, list(path.segment))
    return {**c.as_dict(), "stops": stops}


def run(out_dir: Path) -> bool:
    """Measure the repeated fraction of the demo field's rows error on the flat and on a side hill."""
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        # The demo's own commands (Makefile `demo`): the path every pass follows.
        _cli("record", "--sim", "--seed", "1", "--out", str(work / "waypoints.csv"))
        _cli("spline", str(work / "waypoints.csv"), "--out", str(work / "path.csv"))
        hill = work / "side-hill-5deg.toml"
        hill.write_text(_toml({"name": "side-hill-5deg", "description": "5 deg falling east, two patches",
                               "field": SIDE_HILL}, "written by bench/fields.py run: SIDE_HILL"), encoding="utf-8")
        results = {"flat": passes_ceiling(work, None), "side-hill-5deg": passes_ceiling(work, str(hill))}
    lines = ["# How much of a pass's error repeats (issue 30)", "",
             f"Measured on: {machine()}.", "",
             "Written by `python -m bench fields`. Five passes (seeds 1-5) of the paper's field as `make demo`",
             "builds it (record --sim --seed 1, spline), each pass's true cross-track error on the path's own",
             "points; the repeated part is the mean over the passes at each s, the ceiling what is left",
             "with it removed (teachrepeat/report/ceiling.py). With 5 passes a purely random error shows",
             "a repeated fraction of about 0.11 (the mean holds 1/5 of each pass's own noise).", "",
             f"Side hill: {SIDE_HILL['cross_slope_deg']:g} deg falling {SIDE_HILL['downhill_heading_deg']:g} deg "
             f"(east, across the rows), patches {SIDE_HILL['patch']}.", "",
             "| field | rows MAE (m) | ceiling rows MAE (m) | repeated fraction | exit max (m) | ceiling exit max (m) | stops |",
             "|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        stops = ", ".join(sorted(set(r["stops"])))
        lines.append(f"| {name} | {r['rows_mae_m']:.4f} | {r['ceiling_rows_mae_m']:.4f} | {r['repeated_fraction']:.2f} "
                     f"| {r['exit_max_m']:.3f} | {r['ceiling_exit_max_m']:.3f} | {stops} |")
    write_results(out_dir, "fields", "\n".join(lines) + "\n", {"machine": machine(), "results": results,
                                                                "side_hill": SIDE_HILL},
                  wall_s=time.monotonic() - t0, n_workers=workers())
    print("\n".join(lines[-4:]))
    return all(s == "end of path" for r in results.values() for s in r["stops"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.fields", description=__doc__.split("\n\n")[0])
    ap.add_argument("--family", type=int, default=4, help="print this many fields of the family as TOML")
    ap.add_argument("--seed", type=int, default=FIELD_SEED, help="the family's seed")
    a = ap.parse_args(argv)
    for spec in field_family(a.seed, a.family):
        print(scenario_toml(spec, a.seed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
