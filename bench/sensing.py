"""How much of the valve switching the sensing makes: the family's missing routes steered by the true pose.

Issue 13's switching target (relay switches on rows <= 1 per metre) is the one the family
benchmark misses (bench/results/families.md, "Why routes miss"). This benchmark splits the
"why" in two by measurement. Every (route, speed) that misses the target in
``bench/results/families.json`` is driven again, seeds 21-23, twice:

* as the product drives it: the tracker steers by the estimate (RTK fixes, compasses, gyros,
  wheel odometry and the pot, fused by the EKF);
* steered by the true pose: the loop sees the simulator's true position and heading in
  place of the estimate's (:func:`bench.families.steer_by_true_pose`), the rest of the
  estimate (speed, articulation, 1-sigma) as the filter has it.

Same rover, valves, law, seeds and noise everywhere else, so the difference is what the
position and heading errors of a single-antenna RTK rover cost in switching (and in cross-track,
shown too). What is left with the true pose is the law's and the valves'.

    python -m bench sensing        # part of make bench; bench/results/sensing.md and .json
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from bench.families import (FAMILY_SEED, FIGURES, N_ROUTES, PASS_SEEDS, SWITCHING_TARGET, PassJob, _f,
                            measure, per_route)

FAMILIES_JSON = Path(__file__).resolve().parent / "results" / "families.json"
STEERINGS = ("estimate", "true pose")


def missing_configs(families: dict) -> list[tuple[str, float, list[str]]]:
    """(tracker, speed, [routes]) of the default tracker's configurations with routes over the switching target."""
    limit, _ = SWITCHING_TARGET
    default = families["plan"]["default"]
    out = []
    for c in families["results"].values():
        if c["tracker"] != default:
            continue
        names = [r["route"] for r in c["routes"] if not r["switches_per_m_rows"] <= limit]
        if names:
            out.append((c["tracker"], c["speed_mps"], names))
    return sorted(out, key=lambda x: x[1])


def jobs_for(configs, seeds=PASS_SEEDS) -> list[PassJob]:
    return sorted(PassJob(route, tracker, speed, seed, (), steer) for tracker, speed, routes in configs
                  for route in routes for seed in seeds for steer in STEERINGS)


def compare(passes: list[dict], configs) -> list[dict]:
    """Per (route, speed): each steering's worst-of-seeds figures and the targets it misses."""
    rows = []
    for tracker, speed, routes in configs:
        for route in routes:
            row = {"route": route, "speed_mps": speed, "tracker": tracker}
            for steer in STEERINGS:
                ps = [p for p in passes if p["route"] == route and p["speed_mps"] == speed
                      and p.get("steer_by", "estimate") == steer]
                (r,) = per_route(ps)
                row[steer] = {**{f: r[f] for f in FIGURES}, "missed": r["missed"], "seeds": len(ps),
                              "per_seed_switches": [p["switches_per_m_rows"] for p in sorted(ps, key=lambda p: p["seed"])]}
            rows.append(row)
    return rows


def reproduced(passes: list[dict], families: dict) -> tuple[int, int]:
    """(same, compared): estimate-steered passes whose figures equal families.json's for the same job.

    All equal says the family's results still stand for the code measured here.
    """
    def key(p):
        return p["route"], p["tracker"], p["speed_mps"], p["seed"]

    theirs = {key(p): p for p in families["passes"] if not p["overrides"]}
    ours = [p for p in passes if p.get("steer_by", "estimate") == "estimate" and key(p) in theirs]
    same = sum(all(p[f] == theirs[key(p)][f] or (p[f] != p[f] and theirs[key(p)][f] != theirs[key(p)][f])
                   for f in FIGURES) for p in ours)
    return same, len(ours)


def _table(rows: list[dict]) -> list[str]:
    limit, label = SWITCHING_TARGET
    md = ["| route, speed | switches /m on rows, worst of 3: estimate / true pose (seeds 21, 22, 23) | rows MAE m | "
          "rows p95 m | exit 5 m | targets missed with the true pose |", "|---|---|---|---|---|---|"]
    for r in rows:
        e, t = r["estimate"], r["true pose"]
        per = lambda x: ", ".join(_f(v, 3) for v in x["per_seed_switches"])  # noqa: E731
        # Three decimals: 1.003 is over the target, and two would show it as 1.00.
        md.append(f"| {r['route']} {r['speed_mps']:g} m/s | **{_f(e['switches_per_m_rows'], 3)}** ({per(e)}) / "
                  f"**{_f(t['switches_per_m_rows'], 3)}** ({per(t)}) | {_f(e['rows_mae_m'])} / {_f(t['rows_mae_m'])} | "
                  f"{_f(e['rows_p95_m'])} / {_f(t['rows_p95_m'])} | {_f(e['exit_max_m'])} / {_f(t['exit_max_m'])} | "
                  f"{', '.join(t['missed']) or 'none'} |")
    return md


def _what_it_says(rows: list[dict], limit: float) -> str:
    """The reading of the table, from its figures."""
    def name(r):
        return f"{r['route']} at {r['speed_mps']:g} m/s"

    under = [name(r) for r in rows if r["true pose"]["switches_per_m_rows"] <= limit]
    over = [f"{name(r)} ({_f(r['true pose']['switches_per_m_rows'], 3)})" for r in rows
            if not r["true pose"]["switches_per_m_rows"] <= limit]
    gone = [r["estimate"]["switches_per_m_rows"] - r["true pose"]["switches_per_m_rows"] for r in rows]
    text = (f"What it says: steered by the true pose, every pair switches less, by {_f(min(gone), 2)}-"
            f"{_f(max(gone), 2)} per metre: that much is the law correcting the estimate's position and heading "
            "errors, those of a single-antenna RTK receiver (1 cm per axis, half of it correlated over 5 s: "
            "bench/results/estimate.md, \"What limits the RTK fixed figure\") as if they were the rover's.")
    if under:
        text += f" For {', '.join(under)} that is the whole miss."
    if over:
        text += (f" {', '.join(over)} stay{'s' if len(over) == 1 else ''} over with perfect positioning: that "
                 "switching is the law's and the on/off valves' own (bench/results/families.md, \"Why routes miss\").")
    return text


def report(out_dir: Path, rows: list[dict], passes: list[dict], wall_s: float, families_on: str,
           same: tuple = (0, 0), measured_on: str | None = None, n_workers: int = 1) -> bool:
    """Write sensing.md and .json; True when the true pose brings every route under the switching target.

    ``same``: (same, compared) of :func:`reproduced`, or (n, n, True) when the n estimate-steered passes were
    families.json's own of this run (:func:`run`'s ``families_of_this_run``).

    ``measured_on``: what the passes ran on, when they did not run here and now (``--render``).
    """
    from bench.common import machine, write_results

    measured_on = measured_on or machine()
    limit, label = SWITCHING_TARGET
    under = [r for r in rows if r["true pose"]["switches_per_m_rows"] <= limit]
    worse = [f"{r['route']} {r['speed_mps']:g} m/s" for r in rows
             if [m for m in r["true pose"]["missed"] if m != label]]
    ok = len(under) == len(rows)
    md = ["# Switching and sensing: the family's missing routes steered by the true pose (issue 13)", "",
          f"Measured on: {measured_on}. Written by `python -m bench sensing` (part of `make bench`), "
          f"{len(passes)} passes.", "",
          f"The (route, speed) pairs over `{label}` in bench/results/families.json (measured on {families_on}), "
          f"driven again with seeds {', '.join(map(str, PASS_SEEDS))} on the same rover of `rover_family("
          f"{FAMILY_SEED})`: once steered by the estimate, as the product drives, and once steered by the "
          "simulator's true position and heading (speed, articulation and 1-sigma still the filter's; "
          "`bench.families.steer_by_true_pose`). Cells: estimate / true pose, a route's worst pass.", "",
          (f"The estimate-steered passes are families.json's own {same[0]} passes of the same jobs, driven once in "
           "the same `python -m bench` run (`python -m bench sensing` alone drives them again and compares)."
           if len(same) > 2 and same[2] else
           f"The estimate-steered passes give families.json's figures for the same jobs in {same[0]} of {same[1]} "
           "passes" + (" (identical: the family's results stand for this code)." if same[0] == same[1] else
                       ": the family's results are not this code's; run `python -m bench families` again.")), "",
          f"**{len(under)} of {len(rows)} under {limit:g} per metre with the true pose.**"
          + (f" With it, other targets missed: {'; '.join(worse)}." if worse else ""), ""] + _table(rows) + [
          "", _what_it_says(rows, limit)]
    data = {"measured_on": measured_on, "families_measured_on": families_on,
            "families_reproduced": {"same": same[0], "compared": same[1],
                                    **({"taken_from_this_run": True} if len(same) > 2 and same[2] else {})},
            "limit_switches_per_m": limit, "ok": ok, "rows": rows, "passes": passes}
    write_results(out_dir, "sensing", "\n".join(md) + "\n", data, wall_s=wall_s, n_workers=n_workers)
    return ok


def run(out_dir: Path, families_of_this_run: bool = False) -> bool:
    """The benchmark of ``make bench``: needs bench/results/families.json (``python -m bench families``).

    ``families_of_this_run``: that file was just written by this same run (``python -m bench``, the same code):
    the estimate-steered passes are then its own passes of the same jobs, taken from it, not driven again (each
    pass is seeded: driven twice, it gives the same figures; run alone, this bench drives them and checks).
    """
    from teachrepeat.profile import load_profile

    families = json.loads(FAMILIES_JSON.read_text(encoding="utf-8"))
    configs = missing_configs(families)
    if not configs:
        print("bench sensing: no route misses the switching target in families.json; nothing to split")
        return True
    from bench.common import workers

    t0 = time.monotonic()
    n = workers()
    jobs = jobs_for(configs)
    taken = families_passes(families, jobs) if families_of_this_run else []
    driven = [j for j in jobs if not (taken and j.steer_by == "estimate")]
    print(f"bench sensing: {len(jobs)} passes ({', '.join(f'{v:g} m/s: {len(r)}' for _, v, r in configs)} routes), "
          f"{len(driven)} driven, {n} workers", flush=True)
    with tempfile.TemporaryDirectory(prefix="tr-sensing-") as tmp:
        passes = measure(driven, Path(tmp), N_ROUTES, PASS_SEEDS[0], FAMILY_SEED, n, profile=load_profile())
    passes = sorted(taken + passes, key=_job_order)
    same = (len(taken), len(taken), True) if taken else reproduced(passes, families)
    return report(out_dir, compare(passes, configs), passes, time.monotonic() - t0, families["measured_on"],
                  same, n_workers=n)


def _job_order(p: dict) -> tuple:
    """A pass's place in :class:`~bench.families.PassJob` order (route, tracker, speed, seed, steering)."""
    return p["route"], p["tracker"], p["speed_mps"], p["seed"], p.get("steer_by", "estimate")


def families_passes(families: dict, jobs: list[PassJob]) -> list[dict]:
    """families.json's own passes of the estimate-steered ``jobs`` (the same route, tracker, speed and seed, no
    overrides), in job order; every one must be there."""
    theirs = {(p["route"], p["tracker"], p["speed_mps"], p["seed"]): p for p in families["passes"] if not p["overrides"]}
    return [theirs[(j.route, j.tracker, j.speed_mps, j.seed)] for j in jobs if j.steer_by == "estimate"]


def main(argv=None) -> int:
    import argparse

    from bench.common import add_workers_argument, set_workers

    ap = argparse.ArgumentParser(prog="python -m bench.sensing")
    add_workers_argument(ap)
    ap.add_argument("--render", type=Path, metavar="JSON",
                    help="write sensing.md again from a sensing.json, without running a pass")
    args = ap.parse_args(argv)
    set_workers(args.workers)
    if args.render:
        d = json.loads(args.render.read_text(encoding="utf-8"))
        same = d["families_reproduced"]
        report(args.render.parent, d["rows"], d["passes"], d["wall_time_s"], d["families_measured_on"],
               (same["same"], same["compared"], same.get("taken_from_this_run", False)), d["measured_on"],
               d.get("workers", 2))
        return 0
    return 0 if run(Path(__file__).resolve().parent / "results") else 1


if __name__ == "__main__":
    import sys

    sys.exit(main())
