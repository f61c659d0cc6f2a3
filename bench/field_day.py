"""A field day measured (issue 29): reverse, offset, resume and join passes against a forward pass, on the
route family.

For each route of :data:`ROUTES` (of ``route_family(FAMILY_SEED)``, bench/families.py) and each seed of
:data:`SEEDS`, on the nominal rover (no ``[sim]`` overlay), the default tracker at the profile's
1.2 m/s, each as the ``teachrepeat`` command named does it (its ``runtime/services`` calls, in the worker's
process: a CLI process per pass would spend ~0.45 s of CPU starting up, ~130 times):

* the route taught once (``record --sim --route``, seed = the first seed) and splined, and splined
  again with ``--offset-m`` each of :data:`OFFSETS_M` (a refusal is a row saying so, counted);
* ``forward``: ``repeat`` of the taught path;
* ``reverse``: ``repeat --reverse``;
* ``offset +0.76`` ...: ``repeat`` of each offset path (its figures against that path);
* ``resume``: a pass stopped by an e-stop press at 10 s (profiles/scenarios/fault-estop-10ms.toml),
  then ``repeat --resume`` of its log, reported as one pass over both logs;
* ``join``: ``repeat --join nearest`` with the rover placed :data:`JOIN_OFFSET_M` left of the path and
  :data:`JOIN_HEADING_DEG` off its heading at the middle of row-1 (the approach is ``join-N``, in
  neither rows nor turns: "join segments aside").

Every figure is of the true pose (``teachrepeat report``'s ``true`` errors): rows MAE, turns MAE, rows
and turns max, relay switches per metre (overall). Targets (issue 29): rows MAE <= 0.02 m, turns MAE
<= 0.05 m, and the pass reaches the path's end. Writes bench/results/field_day.md and .json.

    python -m bench field_day                    # the whole bench
    python -m bench.field_day --quick            # one route, one seed: forward, reverse, offset +0.76
    python -m bench.field_day --workers 1        # in this process's one worker
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from bench.common import add_workers_argument, machine, pool, set_workers, workers as default_workers, write_results

#: The routes of the family (bench/families.py, FAMILY_SEED) and the seeds: a subset of families'
#: 20 routes x PASS_SEEDS, so that the whole bench takes under ~25 min on two shared cores. Route 1
#: (semicircles r3.0 and r2.3, rows 8.5 m apart), 4 (a semicircle r2.9 and an omega, 6.8 m), 6 (a
#: bulb and an omega, 4.6 m) and 8 (an omega and a bulb, 4.0 m): the tight turns, where an offset bites.
ROUTES = ("route-01", "route-04", "route-06", "route-08")
SEEDS = (21, 22, 23)  # families' PASS_SEEDS: every pass seed of the family on these routes
OFFSETS_M = (0.76, -0.76, 3.0, -3.0)
MODES = ("forward", "reverse", *(f"offset {o:+g}" for o in OFFSETS_M), "resume", "join")
QUICK = (("route-01",), (21,), ("forward", "reverse", "offset +0.76"))
JOIN_OFFSET_M = 0.8
JOIN_HEADING_DEG = 20.0
ESTOP = str(Path(__file__).resolve().parent.parent / "profiles" / "scenarios" / "fault-estop-10ms.toml")
#: (figure, largest allowed, label) of issue 29's "Done when".
TARGETS = (("rows_mae_m", 0.02, "rows MAE <= 0.02 m"), ("turns_mae_m", 0.05, "turns MAE <= 0.05 m"))
def _profile():
    from teachrepeat.profile import load_profile

    return load_profile()  # the CLI's default --profile (profiles/mpr.toml)


def _offset_file(work: Path, route: str, offset_m: float) -> Path:
    return work / f"{route}_path_{offset_m:+g}.csv"


def teach(route_name: str, seed: int, work: Path) -> dict:
    """Record and spline a route (and its offsets) in a worker; ``{mode: refusal line}`` for offsets refused,
    and each offset's ``bulb_turns`` header line.

    ``record --sim --seed SEED --route ROUTE --out WP``, ``spline WP --out PATH`` and ``spline WP --out
    PATH_O --offset-m O`` with the CLI's defaults; a refused offset (the CLI's exit 2) is the last line
    the CLI would print after ``teachrepeat: ``.
    """
    from bench.families import FAMILY_SEED, route_family, write_route_file
    from teachrepeat.errors import TeachRepeatError
    from teachrepeat.logs import read_table
    from teachrepeat.runtime import services
    from teachrepeat.runtime.options import SimOptions, SplineOptions, TeachOptions
    from teachrepeat.sim.rig import sim_teach_rig

    profile = _profile()
    route = next(r for r in route_family(FAMILY_SEED, 20) if r.name == route_name)
    rf = write_route_file(route, work / f"{route_name}_route.csv")
    wp, pf = work / f"{route_name}_wp.csv", work / f"{route_name}_path.csv"
    with sim_teach_rig(profile, SimOptions(seed, route_file=rf)) as rig:
        services.record(profile, TeachOptions(str(wp)), rig)
    services.spline(profile, SplineOptions(str(wp), str(pf)))
    refused, bulbs = {}, {}
    for o in OFFSETS_M:
        out = _offset_file(work, route_name, o)
        try:
            services.spline(profile, SplineOptions(str(wp), str(out), offset_m=o))
        except TeachRepeatError as exc:
            if exc.exit_code != 2:
                raise
            refused[f"offset {o:+g}"] = str(exc).strip().splitlines()[-1]
        else:
            bulbs[f"offset {o:+g}"] = read_table(str(out)).meta.get("bulb_turns", "")
    return {"describe": route.describe(), "path": str(pf), "refused": refused, "bulbs": bulbs}


def _mid_row_1_s_m(path_file: str) -> float:
    from teachrepeat.pathio import load_path

    path, _ = load_path(path_file)
    label, a, b = path.segment_spans()[0]
    return round(0.5 * float(path.s_m[a] + path.s_m[b]), 1)


def figures(logs: list[str], path_file: str) -> dict:
    """The pass's figures from ``teachrepeat report``'s errors of the true pose (one pass over ``logs``)."""
    from teachrepeat.report import report_run

    rep = report_run(logs if len(logs) > 1 else logs[0], path_file)
    true = rep.errors["true"]

    def get(group, attr):
        st = true.get(group)
        return float(getattr(st, attr)) if st is not None else math.nan

    sw = rep.switching.get("overall")
    return {"rows_mae_m": get("rows", "mae_m"), "turns_mae_m": get("turns", "mae_m"), "rows_max_m": get("rows", "max_m"),
            "turns_max_m": get("turns", "max_m"), "switches_per_m": float(sw.per_m) if sw is not None else math.nan}


def _repeat(profile, path_file: str, log: Path, seed: int, scenario: str | None = None, reverse: bool = False,
            resume: Path | None = None, join: bool = False, start: tuple | None = None):
    """``repeat --sim --quiet --seed SEED --path PATH --log LOG --force`` with the mode's flags, as the CLI runs it
    (``cli.repeat``): the path checked, the start placed by ``sim_start``, the field from the path's first point.
    ``start``: (``--sim-start-s-m``, ``--sim-start-offset-m``, ``--sim-start-heading-deg``). The pass's summary."""
    from teachrepeat.runtime import services
    from teachrepeat.runtime.options import PassOptions, SimOptions
    from teachrepeat.sim.rig import field_origin, sim_repeat_rig, sim_start

    options = PassOptions(path_file, str(log), force=True, join="nearest" if join else None,
                          resume_log=None if resume is None else str(resume), reverse=reverse)
    plan = options.resolve(profile, None)
    taught = services.load_pass_path(path_file, profile)
    resumed = services.resumed(profile, taught, options) if resume is not None else None
    s_m, offset_m, heading_deg = start or (None, None, None)
    sim = SimOptions(seed, scenario, start_s_m=s_m, start_offset_m=offset_m, start_heading_deg=heading_deg)
    with sim_repeat_rig(profile, sim_start(taught, sim, resumed, reverse), taught.zone, sim,
                        field_origin=field_origin(taught)) as rig:
        return services.repeat(profile, taught, plan, rig)


def run_pass(route: str, seed: int, mode: str, work: Path, path_file: str) -> dict:
    """One mode of one route and seed, in a worker: its figures, whether it reached the end, its stop line."""
    tag = f"{route}_{seed}_{mode.replace(' ', '')}"
    log = work / f"{tag}.csv"
    logs, path = [str(log)], path_file
    profile = _profile()
    t0 = time.monotonic()
    if mode == "reverse":
        s = _repeat(profile, path, log, seed, reverse=True)
    elif mode.startswith("offset"):
        path = str(_offset_file(work, route, float(mode.split()[1])))
        s = _repeat(profile, path, log, seed)
    elif mode == "resume":
        first = work / f"{tag}_stopped.csv"
        stopped = _repeat(profile, path, first, seed, scenario=ESTOP)
        if stopped.completed:  # the CLI's exit 0 where the e-stop must stop it (exit 1)
            raise RuntimeError(f"{route} seed {seed}: the pass with {ESTOP} was not stopped: {stopped.line}")
        s = _repeat(profile, path, log, seed, resume=first)
        logs = [str(first), str(log)]
    elif mode == "join":
        s = _repeat(profile, path, log, seed, join=True,
                    start=(_mid_row_1_s_m(path), JOIN_OFFSET_M, JOIN_HEADING_DEG))
    else:
        s = _repeat(profile, path, log, seed)
    # "repeat: end of path after 149.9 s, 0.03 m from the path's end; 1487 rows logged to ...": its first clause.
    stop = s.line.split("; ")[0]
    return {"route": route, "seed": seed, "mode": mode, "completed": bool(s.completed), "stop": stop,
            "wall_s": round(time.monotonic() - t0, 1), **figures(logs, path)}


def misses(row: dict) -> list[str]:
    """The targets a pass misses (NaN is a miss; a pass that did not reach its end misses)."""
    out = [label for f, limit, label in TARGETS if not row[f] <= limit]
    if not row["completed"]:
        out.append("stopped early")
    return out


def build_table(passes: list[dict], refused: dict[tuple[str, int, str], str]) -> tuple[list[str], dict]:
    """Markdown rows (each mode beside forward on its route and seed) and the counts.

    Parameters
    ----------
    passes : one dict per pass run (``route``, ``seed``, ``mode``, ``completed`` and the figures).
    refused : ``{(route, seed, mode): the spline's one line}`` for offset paths ``spline`` refused.

    Returns
    -------
    (lines, counts): ``counts`` has ``passes``, ``met``, ``missed``, ``refused``. Ordered by route, seed
    and :data:`MODES`, whatever order the passes finished in.
    """
    by = {(p["route"], p["seed"], p["mode"]): p for p in passes}
    keys = sorted({(r, s) for r, s, _ in [*by, *refused]})
    order = {m: i for i, m in enumerate(MODES)}
    lines = ["| route | seed | mode | rows MAE (m) | forward | turns MAE (m) | forward | rows max (m) | turns max (m) "
             "| switches /m | forward | targets |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    counts = {"passes": 0, "met": 0, "missed": 0, "refused": 0}
    for route, seed in keys:
        fwd = by.get((route, seed, "forward"), {})
        modes = sorted({m for r, s, m in [*by, *refused] if (r, s) == (route, seed)}, key=lambda m: order.get(m, 99))
        for mode in modes:
            if (route, seed, mode) in refused:
                counts["refused"] += 1
                lines.append(f"| {route} | {seed} | {mode} | refused: {refused[(route, seed, mode)]} |||||||||")
                continue
            p = by[(route, seed, mode)]
            miss = misses(p)
            counts["passes"] += 1
            counts["missed" if miss else "met"] += 1

            def f(d, k, digits=3):
                v = d.get(k, math.nan)
                return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"

            same = mode == "forward"
            lines.append(f"| {route} | {seed} | {mode} | {f(p, 'rows_mae_m')} | {'' if same else f(fwd, 'rows_mae_m')} "
                         f"| {f(p, 'turns_mae_m')} | {'' if same else f(fwd, 'turns_mae_m')} | {f(p, 'rows_max_m')} "
                         f"| {f(p, 'turns_max_m')} | {f(p, 'switches_per_m', 2)} "
                         f"| {'' if same else f(fwd, 'switches_per_m', 2)} | {'met' if not miss else ', '.join(miss)} |")
    return lines, counts


def measure(routes=ROUTES, seeds=SEEDS, modes=MODES, work: Path | None = None, workers: int | None = None,
            progress: bool = True) -> dict:
    """Teach, spline and run every pass; the passes sorted, the refusals, bulbs and descriptions."""
    work = Path(work or tempfile.mkdtemp(prefix="tr-fieldday-"))
    passes, refused = [], {}
    t0 = time.monotonic()
    workers = workers or default_workers()
    with pool(workers) as ex:
        for r in routes:
            (work / r).mkdir(parents=True, exist_ok=True)
        teaches = {r: ex.submit(teach, r, seeds[0], work / r) for r in routes}
        taught = {r: fut.result() for r, fut in teaches.items()}
        futs = {}
        for r in routes:
            for s in seeds:
                for m in modes:
                    if m in taught[r]["refused"]:
                        refused[(r, s, m)] = taught[r]["refused"][m]
                        continue
                    futs[(r, s, m)] = ex.submit(run_pass, r, s, m, work / r, taught[r]["path"])
        for key, fut in futs.items():
            passes.append(fut.result())
            if progress:
                p = passes[-1]
                print(f"[{len(passes)}/{len(futs)} {time.monotonic() - t0:.0f} s] {p['route']} {p['seed']} {p['mode']}: "
                      f"rows {p['rows_mae_m']:.3f} turns {p['turns_mae_m']:.3f} | {p['stop']}", flush=True)
    return {"passes": passes, "refused": refused, "taught": taught, "wall_s": time.monotonic() - t0,
            "workers": workers}


def write(out_dir: Path, m: dict, routes, seeds, modes, name: str = "field_day") -> bool:
    """Write ``name``.md and .json from :func:`measure`'s result; True if every pass run met the targets."""
    lines, counts = build_table(m["passes"], m["refused"])
    bulbs = [f"{r} {mode}: {text}" for r, t in m["taught"].items() for mode, text in t["bulbs"].items() if text]
    head = ["# A field day measured (issue 29): reverse, offset, resume and join against forward", "",
            f"Measured on: {machine()}. Written by `python -m bench field_day{'' if name == 'field_day' else ' --quick'}` "
            f"in {m['wall_s'] / 60:.1f} min of wall time with {m['workers']} worker processes.", "",
            f"Routes {', '.join(routes)} of `route_family(2024)` (bench/families.py), seed(s) "
            f"{', '.join(map(str, seeds))}: a subset of families' 20 routes x seeds 21-23, for a bench under ~25 min "
            "on two shared cores. The nominal rover (no `[sim]` overlay), the default tracker, 1.2 m/s. Each route "
            "taught once (`record --sim --route`, the first seed) and splined; offsets `spline --offset-m` "
            f"{', '.join(f'{o:+g}' for o in OFFSETS_M)} m (+: right of the direction of travel). `resume`: a pass "
            "stopped by a 10 ms e-stop press at 10 s (profiles/scenarios/fault-estop-10ms.toml) and `repeat --resume` "
            "of its log, reported as one pass over both logs. `join`: `repeat --join nearest` from "
            f"{JOIN_OFFSET_M:g} m left and {JOIN_HEADING_DEG:g} deg off at the middle of row-1 (the approach is "
            "`join-N`, in neither rows nor turns). Figures: `teachrepeat report`'s true cross-track error "
            "(an offset pass against its offset path); switches: relay switches per metre over the whole pass. "
            "`forward` columns: the forward pass of the same route and seed.", "",
            f"**{counts['met']} of {counts['passes']} passes meet the targets (rows MAE <= 0.02 m, turns MAE <= 0.05 m, "
            f"reached the end); {counts['refused']} offset paths refused by `spline`.**", ""]
    if bulbs:
        head += ["Bulb turns the offsets made (`spline`'s `bulb_turns` header line):", "",
                 *[f"- {b}" for b in bulbs], ""]
    head += ["Routes: " + "; ".join(f"{r}: {t['describe']}" for r, t in m["taught"].items()), ""]
    data = {"machine": machine(), "routes": list(routes), "seeds": list(seeds), "modes": list(modes),
            "wall_s": round(m["wall_s"], 1), "workers": m["workers"], "counts": counts,
            "passes": sorted(m["passes"], key=lambda p: (p["route"], p["seed"], MODES.index(p["mode"]))),
            "refused": [{"route": r, "seed": s, "mode": mo, "line": t} for (r, s, mo), t in sorted(m["refused"].items())],
            "bulbs": bulbs}
    for p in data["passes"]:
        p.pop("wall_s", None)  # the results do not depend on the machine's speed; the header says the wall time
    write_results(out_dir, name, "\n".join(head + lines) + "\n", data, wall_s=m["wall_s"], n_workers=m["workers"])
    print("\n".join(lines))
    return counts["missed"] == 0


def run(out_dir: Path, quick: bool = False, workers: int | None = None) -> bool:
    """``python -m bench field_day``."""
    routes, seeds, modes = QUICK if quick else (ROUTES, SEEDS, MODES)
    with tempfile.TemporaryDirectory(prefix="tr-fieldday-") as tmp:
        m = measure(routes, seeds, modes, Path(tmp), workers=workers)
    return write(out_dir, m, routes, seeds, modes, "field_day_quick" if quick else "field_day")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.field_day", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="one route, one seed: forward, reverse, offset +0.76")
    add_workers_argument(ap)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results", help="results folder")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    set_workers(a.workers)
    ok = run(a.out, a.quick)
    print(f"bench field_day: {'all targets met' if ok else 'some targets NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
