"""Tracking benchmark (issue 4): every tracker, one process, the same seeded scenarios.

(a) the paper's preliminary conditions with its own law: 10 Hz against 1 Hz,
    L = 1 m against 3 m, K = 0 against 1.5 (the rover started 0.3 m off the path);
(b) the paper's field test: three passes of row, turn, row per tracker, in the
    form of its Table 1, with the paper's own figures beside the `paper` tracker;
(c) the same on a second route with turns both ways and a curved row.

Writes bench/results/tracking.md and tracking.json. True cross-track error at
the reference point, RTK fixed.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bench.common import add_workers_argument, machine, run_jobs, set_workers, teach, workers, write_results
from teachrepeat.control.trackers import TRACKERS
from teachrepeat.geo import UtmZone, from_utm, to_utm
from teachrepeat.pathio import load_path
from teachrepeat.profile import Profile, load_profile
from teachrepeat.report import report_run
from teachrepeat.runtime import services
from teachrepeat.runtime.options import PassOptions, SimOptions
from teachrepeat.sim.rig import sim_repeat_rig, start_on_path

PASS_SEEDS = (11, 12, 13)  # three passes, as the paper's Table 1
TEACH_SEED = 7
START_OFFSET_M = 0.12  # Eq. 10 with K = 0 asks 2 atan(2 Lf x / L^2) = 2.8 deg < E_t = 3.5 deg for this offset
PAPER_TABLE1 = {  # Fue et al. 2020, Table 1: MAE (m) per pass
    "row-1": (0.048, 0.048, 0.066), "turns": (0.233, 0.227, 0.244), "row-2": (0.036, 0.081, 0.115),
    "rows": (0.042, 0.062, 0.091),
}


#: What the speed loop's own rate moved (issue 32 item 4), figures from the runs before and after it.
#: What moved when the speed loop left the law's rate is a measurement of its day, kept in its own file
#: (docs/history/speed-loop.md), not a paragraph every rerun would print again with stale figures.
SPEED_LOOP_NOTE = ["The speed loop runs at max(law rate, `[control] speed_loop_rate_hz`) since issue 32 item 4; "
                   "what that moved in this file's figures, and why, is in `docs/history/speed-loop.md`.", ""]


@dataclass
class PassResult:
    stop_reason: str
    completed: bool  # ended at the path's end (StopReason.normal)
    end_distance_m: float
    duration_s: float
    errors: dict  # segment -> stats dict (true error)
    late_row_mae_m: float = math.nan
    late_row_offset_m: float = math.nan  # |mean signed error| over the second half of row 1
    crossings_per_10m: float = math.nan  # sign changes of the true cross-track error
    switches_per_m: dict = field(default_factory=dict)  # "rows", "turns" -> relay switches per metre (report)


def run_pass(profile: Profile, path_file: str, seed: int, tracker: str, work: Path, tag: str,
             rate_hz: float | None = None, lookahead_m: float | None = None, k: float | None = None,
             speed_mps: float | None = None, lateral_offset_m: float = 0.0) -> PassResult:
    """One pass on the simulator; the rover may start ``lateral_offset_m`` left of the path's start."""
    taught = services.load_pass_path(path_file)
    path = taught.path
    log = work / f"run_{tag}.csv"
    options = PassOptions(path_file, str(log), tracker, rate_hz, lookahead_m, k, speed_mps)
    with sim_repeat_rig(profile, start_on_path(taught, lateral_offset_m), taught.zone, SimOptions(seed)) as rig:
        s = services.repeat(profile, taught, options.resolve(profile), rig)
    rep = report_run(str(log), path_file).as_dict()
    res = PassResult(s.stop_reason, s.completed, s.distance_to_end_m, s.duration_s, rep["errors"].get("true", {}))
    res.switches_per_m = {k: rep["relay_switches"][k]["per_m"] for k in ("rows", "turns") if k in rep["relay_switches"]}
    # The second half of row 1: has the rover removed its starting offset?
    from teachrepeat.logs import read_table
    from teachrepeat.path import project_many

    t = read_table(str(log))
    s_true, ct, seg = project_many(path, t.floats("true_easting_m"), t.floats("true_northing_m"))
    row1 = [name for name, _ in path.segment_lengths() if name.startswith("row")][0]
    row1_len = dict(path.segment_lengths())[row1]
    m = np.array([g == row1 for g in seg]) & (s_true > 0.5 * row1_len)
    res.late_row_mae_m = float(np.nanmean(np.abs(ct[m]))) if m.any() else math.nan
    res.late_row_offset_m = float(abs(np.nanmean(ct[m]))) if m.any() else math.nan
    c = ct[~np.isnan(ct)]
    c = c[np.abs(c) > 0.01]  # ignore the noise about zero
    flips = int(np.sum(np.sign(c[1:]) != np.sign(c[:-1]))) if len(c) > 1 else 0
    driven = float(np.nanmax(s_true) - np.nanmin(s_true)) if len(s_true) else 0.0
    res.crossings_per_10m = 10.0 * flips / max(driven, 1.0)
    return res


def second_route(work: Path) -> str:
    """A serpentine of our own: straight row north, right bulb turn, a curved row (R 40 m), left bulb turn, row north.

    Near Mildura, Australia (-34.2, 142.1): southern hemisphere, another UTM zone.
    """
    from teachrepeat.sim.routes import _arc, bulb_turn

    zone = UtmZone(54, "S")
    e0, n0 = to_utm(-34.2, 142.1, zone)
    step = 0.1
    pts = [(0.0, y) for y in np.arange(0.0, 20.0, step)]
    turn, _ = bulb_turn(3.66, 3.0, 5.0, step, right=True)
    top = pts[-1]
    pts += [(top[0] + x, top[1] + y) for x, y in turn]
    # Curved row southwards, bending gently left (radius 40 m) for 20 m.
    psi = -math.pi / 2
    arc, psi = _arc(*pts[-1], psi, 40.0, 20.0 / 40.0, step)
    pts += arc
    # Left bulb turn from heading psi: rotate a north-heading turn into this frame.
    turn, _ = bulb_turn(3.66, 3.0, 5.0, step, right=False)
    c, s_ = math.cos(psi - math.pi / 2), math.sin(psi - math.pi / 2)
    bx, by = pts[-1]
    pts += [(bx + c * x - s_ * y, by + s_ * x + c * y) for x, y in turn]
    psi_end = psi + math.pi
    bx, by = pts[-1]
    pts += [(bx + d * math.cos(psi_end), by + d * math.sin(psi_end)) for d in np.arange(step, 18.0, step)]
    xy = np.array(pts)
    lat, lon = from_utm(e0 + xy[:, 0], n0 + xy[:, 1], zone)
    f = work / "serpentine_route.csv"
    f.write_text("lat_deg,lon_deg\n" + "".join(f"{a:.9f},{b:.9f}\n" for a, b in zip(lat, lon)))
    return str(f)


def pass_errors(log_file: str, path_file: str) -> tuple[np.ndarray, list[str]]:
    """True absolute cross-track error of every logged row and its segment label."""
    from teachrepeat.logs import read_table
    from teachrepeat.path import project_many

    path, _ = load_path(path_file)
    t = read_table(log_file)
    _, ct, seg = project_many(path, t.floats("true_easting_m"), t.floats("true_northing_m"))
    ok = ~np.isnan(ct)
    return np.abs(ct[ok]), [s for s, k in zip(seg, ok) if k]


def pooled(errors: list[tuple[np.ndarray, list[str]]]) -> dict:
    """Segment statistics over several passes together."""
    from teachrepeat.report.metrics import segment_stats

    e = np.concatenate([a for a, _ in errors]) if errors else np.zeros(0)
    labels = [s for _, ls in errors for s in ls]
    return {k: v.as_dict() for k, v in segment_stats(e, labels).items()}


def _fmt(st: dict | None) -> str:
    return "—" if not st else f"{st['mae_m']:.3f} ± {st['sd_m']:.3f}"


def _table1(title: str, per_pass: list[dict], overall: dict, groups: list[str], paper: dict | None = None) -> list[str]:
    head = "| MAE ± SD (m) | " + " | ".join(f"pass {i + 1}" for i in range(len(per_pass))) + " | overall | 95th pct overall |"
    if paper:
        head += " paper (passes 1-3) |"
    lines = [f"**{title}**", "", head, "|" + "---|" * (head.count("|") - 1)]
    for g in groups:
        name = {"rows": "Overall (rows)", "turns": "Turning"}.get(g, g)
        row = f"| {name} | " + " | ".join(_fmt(p.get(g)) for p in per_pass)
        row += f" | {_fmt(overall.get(g))} | {overall[g]['p95_m']:.3f} |" if g in overall else " | — | — |"
        if paper:
            pv = paper.get(g)
            row += f" {', '.join(f'{x:.3f}' for x in pv)} |" if pv else " — |"
        lines.append(row)
    return lines + [""]


def _groups(path_file: str) -> list[str]:
    path, _ = load_path(path_file)
    names = [n for n, _ in path.segment_lengths()]
    rows = [n for n in names if n.startswith("row")]
    turns = [n for n in names if n.startswith("turn")]
    if len(turns) == 1:  # the paper's table has one turning line
        return [rows[0], "turns", *rows[1:], "rows"]
    return [*names, "turns", "rows"]


def _field_job(job) -> tuple[PassResult, tuple]:
    """One pass of :func:`_field` (in a worker): its result and its true errors."""
    profile, path_file, seed, tracker, work, tag = job
    r = run_pass(profile, path_file, seed, tracker, work, tag)
    return r, pass_errors(str(work / f"run_{tag}.csv"), path_file)


def _preliminary_job(job) -> tuple[PassResult, float]:
    """One pass of :func:`_preliminary` (in a worker): the paper's law started off the path, and its reversals."""
    profile, path_file, seed, work, tag, kw = job
    r = run_pass(profile, path_file, seed, "paper", work, tag, lateral_offset_m=START_OFFSET_M, **kw)
    return r, _reversals_per_10m(str(work / f"run_{tag}.csv"))


def _field(profile, path_file: str, work: Path, tag: str, out: dict, md: list[str], paper_table: dict | None) -> dict:
    """Every tracker, three passes each, on one taught path."""
    results = {}
    jobs = [(profile, path_file, seed, tracker, work, f"{tag}_{tracker}_{seed}") for tracker in TRACKERS
            for seed in PASS_SEEDS]
    done = dict(zip([(j[3], j[2]) for j in jobs], run_jobs(_field_job, jobs)))  # in the benches' pool, kept by job
    for tracker in TRACKERS:
        per_pass, raw, ends = [], [], []
        for seed in PASS_SEEDS:
            r, e = done[(tracker, seed)]
            raw.append(e)
            per_pass.append(pooled([e]))
            ends.append({"stop_reason": r.stop_reason, "completed": r.completed, "end_distance_m": r.end_distance_m,
                         "duration_s": r.duration_s, "switches_per_m": r.switches_per_m})
        overall = pooled(raw)
        results[tracker] = {"passes": per_pass, "overall": overall, "ends": ends}
        md += _table1(f"{tracker}" + (" (the paper's law, L 3 m, K 1.5, 1 Hz, 1.2 m/s)" if tracker == "paper" else ""),
                      per_pass, overall, _groups(path_file), paper_table if tracker == "paper" else None)
        md.append("Ends: " + "; ".join(f"{x['stop_reason']} {x['end_distance_m']:.2f} m from the end in {x['duration_s']:.0f} s"
                                       for x in ends))
        md.append("")
        md.append("Valves (relay switches per metre, passes 1-3, as `report` gives them): " + "; ".join(
            f"{where} " + " / ".join("—" if x["switches_per_m"].get(where) is None else f"{x['switches_per_m'][where]:.2f}"
                                     for x in ends) for where in ("rows", "turns")))
        md.append("")
    out[tag] = results
    return results


def _preliminary(profile, path_file: str, work: Path, out: dict, md: list[str]) -> list[tuple[str, bool, str]]:
    """The paper's preliminary conditions with its own law, the rover started 0.3 m off the path."""
    conditions = [
        ("10 Hz (L 3 m, K 1.5)", dict(rate_hz=10.0)),
        ("L 1 m (1 Hz, K 1.5)", dict(lookahead_m=1.0)),
        ("K 0 (1 Hz, L 3 m)", dict(k=0.0)),
        ("best: 1 Hz, L 3 m, K 1.5", dict()),
    ]
    md += ["## (a) The paper's preliminary conditions", "",
           f"The `paper` tracker at 1.2 m/s, rover started {START_OFFSET_M} m left of the path (inside the band where "
           "Eq. 10 alone asks for less than the relay threshold E_t). `late offset` is |mean signed true error| over "
           "the second half of row 1: an offset the rover has not removed. `crossings` counts sign changes of the "
           "true cross-track error per 10 m: oscillation. `reversals` counts direction changes of the articulation target.", "",
           "| condition | seed | rows MAE (m) | late offset (m) | turns MAE (m) | crossings /10 m | reversals /10 m | end |",
           "|---|---|---|---|---|---|---|---|"]
    res = {}
    jobs = [(profile, path_file, seed, work, f"pre_{name.split()[0]}_{kw}_{seed}".replace(" ", ""), kw)
            for name, kw in conditions for seed in PASS_SEEDS]
    done = dict(zip([j[4] for j in jobs], run_jobs(_preliminary_job, jobs)))  # in the benches' pool, kept by job
    for name, kw in conditions:
        rows = []
        for seed in PASS_SEEDS:
            tag = f"pre_{name.split()[0]}_{kw}_{seed}".replace(" ", "")
            r, rev = done[tag]
            e = r.errors
            rows.append({"rows_mae_m": e.get("rows", {}).get("mae_m", math.nan), "late_offset_m": r.late_row_offset_m,
                         "turns_mae_m": e.get("turns", {}).get("mae_m", math.nan), "reversals_per_10m": rev,
                         "crossings_per_10m": r.crossings_per_10m, "stop_reason": r.stop_reason})
            md.append(f"| {name} | {seed} | {rows[-1]['rows_mae_m']:.3f} | {r.late_row_offset_m:.3f} | "
                      f"{rows[-1]['turns_mae_m']:.3f} | {r.crossings_per_10m:.1f} | {rev:.1f} | {r.stop_reason} |")
        res[name] = rows
    md.append("")
    out["preliminary"] = res

    def mean(name, key):
        return float(np.nanmean([x[key] for x in res[name]]))

    best = conditions[3][0]
    findings = [
        ("10 Hz worse than 1 Hz (rows MAE)", mean(conditions[0][0], "rows_mae_m") > mean(best, "rows_mae_m"),
         f"{mean(conditions[0][0], 'rows_mae_m'):.3f} vs {mean(best, 'rows_mae_m'):.3f} m"),
        ("L 1 m oscillates (more cross-track sign changes than L 3 m)",
         mean(conditions[1][0], "crossings_per_10m") > mean(best, "crossings_per_10m"),
         f"{mean(conditions[1][0], 'crossings_per_10m'):.1f} vs {mean(best, 'crossings_per_10m'):.1f} per 10 m"),
        ("K 0 keeps the starting offset (late offset > 2x that with K 1.5)",
         mean(conditions[2][0], "late_offset_m") > 2.0 * mean(best, "late_offset_m"),
         f"{mean(conditions[2][0], 'late_offset_m'):.3f} vs {mean(best, 'late_offset_m'):.3f} m"),
    ]
    return findings


def _reversals_per_10m(log_file: str) -> float:
    """How often the articulation target changes direction, per 10 m driven: oscillation."""
    from teachrepeat.logs import read_table

    t = read_table(log_file)
    tick = t.floats("control_tick") > 0
    g = t.floats("articulation_target_deg")[tick]
    s = t.floats("path_s_m")[tick]
    d = np.diff(g)
    d = d[np.abs(d) > 0.5]
    flips = int(np.sum(np.sign(d[1:]) != np.sign(d[:-1]))) if len(d) > 1 else 0
    dist = max(float(np.nanmax(s) - np.nanmin(s)), 1.0)
    return 10.0 * flips / dist


def run(out_dir: Path) -> bool:
    """The whole tracking benchmark; returns whether every target held."""
    t0 = time.monotonic()
    profile = load_profile()
    work = Path(tempfile.mkdtemp(prefix="tr-bench-"))
    out: dict = {"measured_on": machine(), "teach_seed": TEACH_SEED, "pass_seeds": list(PASS_SEEDS)}
    md = ["# Tracking benchmark", "", f"Measured on: {out['measured_on']}. Written by `make bench` "
          "(`python -m bench tracking`). True cross-track error at the reference point (front axle centre), "
          f"RTK fixed, one teach (seed {TEACH_SEED}) per route, passes with seeds {', '.join(map(str, PASS_SEEDS))}.", ""]
    paper_path = teach(profile, TEACH_SEED, work, tag="paper")
    findings = _preliminary(profile, paper_path, work, out, md)
    md += ["## (b) The paper's field: 18.5 m row, bulb U-turn, return row", ""]
    field = _field(profile, paper_path, work, "field", out, md, PAPER_TABLE1)
    md += ["## (c) A second route: row, right bulb turn, curved row (R 40 m), left bulb turn, row (Mildura, 54S)", ""]
    serp_path = teach(profile, TEACH_SEED, work, route_file=second_route(work), tag="serp")
    serp = _field(profile, serp_path, work, "serpentine", out, md, None)

    d, pp, pa, st = (field[x]["overall"] for x in ("preview", "paper", "pure-pursuit", "stanley"))
    targets = [
        ("default rows MAE <= 0.025 m", d["rows"]["mae_m"] <= 0.025, f"{d['rows']['mae_m']:.3f} m"),
        ("default rows 95th pct <= 0.05 m", d["rows"]["p95_m"] <= 0.05, f"{d['rows']['p95_m']:.3f} m"),
        ("default turns MAE <= 0.08 m", d["turns"]["mae_m"] <= 0.08, f"{d['turns']['mae_m']:.3f} m"),
        ("default <= 0.5 x paper on rows", d["rows"]["mae_m"] <= 0.5 * pp["rows"]["mae_m"],
         f"{d['rows']['mae_m']:.3f} vs 0.5 x {pp['rows']['mae_m']:.3f} m"),
        ("default <= 0.5 x paper in turns", d["turns"]["mae_m"] <= 0.5 * pp["turns"]["mae_m"],
         f"{d['turns']['mae_m']:.3f} vs 0.5 x {pp['turns']['mae_m']:.3f} m"),
    ]
    for other, o in (("pure-pursuit", pa), ("stanley", st)):
        targets.append((f"default better than {other} on rows and turns",
                        d["rows"]["mae_m"] < o["rows"]["mae_m"] and d["turns"]["mae_m"] < o["turns"]["mae_m"],
                        f"rows {d['rows']['mae_m']:.3f} vs {o['rows']['mae_m']:.3f}, turns {d['turns']['mae_m']:.3f} vs {o['turns']['mae_m']:.3f} m"))
    sd, sp = serp["preview"]["overall"], serp["paper"]["overall"]
    targets.append(("second route: default better than paper on rows and turns",
                    sd["rows"]["mae_m"] < sp["rows"]["mae_m"] and sd["turns"]["mae_m"] < sp["turns"]["mae_m"],
                    f"rows {sd['rows']['mae_m']:.3f} vs {sp['rows']['mae_m']:.3f}, turns {sd['turns']['mae_m']:.3f} vs {sp['turns']['mae_m']:.3f} m"))
    # Item 3 is the product's promise: every default pass ends on the path's end. The
    # baselines may stop early on a safety limit; their ends are listed in the tables.
    ends = [e for r in (field, serp) for e in r["preview"]["ends"]]
    targets.append(("every default pass ends on the path's end (within 0.3 m)",
                    all(e["completed"] and e["end_distance_m"] <= 0.3 for e in ends),
                    f"worst {max(e['end_distance_m'] for e in ends):.2f} m"))
    early = [f"{tr} {e['stop_reason']}" for r in (field, serp) for tr, v in r.items() for e in v["ends"]
             if not e["completed"]]
    out["baseline_early_stops"] = early
    checks = [
        ("simulator vs paper: paper tracker rows MAE in 0.03-0.13 m (paper 0.042-0.091)",
         0.03 <= pp["rows"]["mae_m"] <= 0.13, f"{pp['rows']['mae_m']:.3f} m"),
        ("simulator vs paper: paper tracker turns MAE in 0.15-0.35 m (paper 0.227-0.244)",
         0.15 <= pp["turns"]["mae_m"] <= 0.35, f"{pp['turns']['mae_m']:.3f} m"),
    ] + [(f"simulator vs paper: {name}", ok, fig) for name, ok, fig in findings]
    md += ["Baseline passes stopped early by the safety supervisor: " + ("; ".join(early) if early else "none"), ""]
    md += ["## Targets (issue 4)", "", "| target | figure | holds |", "|---|---|---|"]
    md += [f"| {n} | {f} | {'yes' if ok else '**no**'} |" for n, ok, f in targets]
    md += ["", "## The simulator answers to the paper", "", "| check | figure | holds |", "|---|---|---|"]
    md += [f"| {n} | {f} | {'yes' if ok else '**no**'} |" for n, ok, f in checks]
    md.append("")
    md += SPEED_LOOP_NOTE
    out["targets"] = [{"target": n, "figure": f, "holds": bool(ok)} for n, ok, f in targets]
    out["simulator_checks"] = [{"check": n, "figure": f, "holds": bool(ok)} for n, ok, f in checks]
    write_results(out_dir, "tracking", "\n".join(md), out, wall_s=time.monotonic() - t0, n_workers=workers())
    for n, ok, f in targets + checks:
        print(f"  {'OK  ' if ok else 'MISS'} {n}: {f}")
    return all(ok for _, ok, _ in targets + checks)


def main(argv=None) -> int:
    """``python -m bench.tracking [--workers N]``: the benchmark into bench/results/ (a target missed exits 0)."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m bench.tracking", description="the tracking benchmark")
    add_workers_argument(ap)
    set_workers(ap.parse_args(argv).workers)
    run(Path(__file__).resolve().parent / "results")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
