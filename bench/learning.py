"""Passes that learn (issue 30): ``repeat --learn`` over a family of fields with repeatable disturbances.

A *field* here: two or three rows of 30-50 m joined by semicircle U-turns (the route family's
machinery, ``bench/families.py``), driven by a rover of the rover family (its ``[sim]`` overlay),
with repeatable disturbances where the simulator has them (a ``[field]`` table: a cross-slope of
3-10 degrees, one to four patches of traction 0.4-0.8). Each field is taught once by the scripted
person on the nominal rover; then for each of 3 seeds, 6 passes with ``--learn``, each pass with its
own seed (the GNSS noise and the valves' spread differ from pass to pass, the field does not), all
on one memory per (field, seed) series; and the same series again without ``--learn`` (plain
passes) on the first seed only (``--plain-seeds`` drives more: they are there for the honest ceiling
and the plain count alone, and on every seed they were 180 of the bench's 528 passes); the flat
nominal fields' plain series on every seed (their +5 % target is a mean over the seeds). Figures
are of the simulator's true pose against the path
(``bench.families.pass_figures``): the learner itself only ever sees the rover's own fixes.

Per field: the median over the seeds of rows MAE and of the largest error in the first 5 m after a
turn, pass by pass, and their ratio pass 6 / pass 1; the worst pass 2-6 against pass 1, learned (the
median over the seeds, and on the plain seeds alone) and plain (a single pass's spread from seed to
seed is itself 5-40 %: the plain count is what noise alone gives, and it is of one seed, so the learned
count to read beside it is the same seed's); switching on rows; and the *honest learnable ceiling*: the
rows MAE and the exit's largest error left if the part repeated across the plain passes were removed
(:func:`series_ceiling`), over that series' own pass 1, next to what was learned.

    python -m bench.learning                  # the whole family (bench/results/learning.md, .json)
    python -m bench.learning --fields 2 --passes 3 --seeds 31   # a slice
    python -m bench.learning --fields 0 --nominal 4 --seeds 31 32 33   # the flat nominal fields alone
    python -m bench.learning --plain-seeds 31 32 33   # the disturbed fields' plain series on every seed
    python -m bench.learning --fields 4 --seeds 31 --profile my.toml --out variant   # a [learn] variant
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from concurrent.futures import as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bench.common import add_workers_argument
from bench.families import (EXIT_WINDOW_M, RoverSpec, RouteSpec, pass_figures, rover_family, write_route_file)

FAMILY_SEED = 3030
N_FIELDS = 12
PASSES = 6
SEEDS = (31, 32, 33)
#: The disturbed fields' plain series (no --learn) are driven on the first this many seeds by default
#: (``--plain-seeds`` drives more): they are there for the honest ceiling and the plain 'worse' count only, and
#: are 180 of the bench's 528 passes on every seed. The nominal fields' plain series are on every seed.
PLAIN_SEEDS = 1
SPEED_MPS = 1.2
#: Issue 30's targets: the median field's pass 6 over its pass 1, at most (rows MAE, exit 5 m).
TARGET_RATIO = 0.5
#: No field's pass 2-6 may be worse than its pass 1 by more than this share.
WORSE_SHARE = 0.05
SWITCH_TARGET_PER_M = 1.0
#: The true-pose figures of each pass (bench.families.pass_figures), and the estimate's (estimated_figures).
FIGURES = ("rows_mae_m", "exit_max_m", "turns_mae_m", "rows_p95_m", "switches_per_m_rows", "end_true_m")
EST_FIGURES = ("est_rows_mae_m", "est_exit_max_m")


@dataclass(frozen=True)
class FieldSpec:
    """One field of the family: the route, the rover that drives it, and its repeatable disturbances."""

    name: str
    route: RouteSpec
    rover: RoverSpec
    disturbance: dict = field(default_factory=dict)  # the [field] table (cross_slope_deg, ..., patch list)

    def describe(self) -> str:
        d = self.disturbance
        text = f"{self.route.describe()}; {self.rover.name}"
        if d:
            text += f"; slope {d.get('cross_slope_deg', 0):.1f} deg, {len(d.get('patch', []))} patches"
        return text


def field_family(seed: int = FAMILY_SEED, n: int = N_FIELDS, with_disturbances: bool = True) -> list[FieldSpec]:
    """``n`` seeded fields: rows of 30-50 m (two or three), semicircle U-turns, a rover each, disturbances."""
    rng = np.random.default_rng(seed)
    rovers = rover_family(seed, n)
    out = []
    for i in range(n):
        lat = rng.uniform(25.0, 40.0)
        zone = int(rng.integers(10, 20))
        lon = -183.0 + 6.0 * zone + rng.uniform(-1.5, 1.5)
        heading = rng.uniform(-math.pi, math.pi)
        spacing = rng.uniform(5.0, 9.0)
        n_rows = 2 + int(rng.random() < 0.5)
        left = bool(rng.random() < 0.5)
        parts, lengths = [], []
        for k in range(n_rows):
            length = rng.uniform(30.0, 50.0)
            lengths.append(length)
            parts.append((length, None, False))
            if k < n_rows - 1:
                parts.append((spacing, rng.uniform(2.4, spacing / 2.0), left, "semicircle"))
                left = not left
        slope = rng.uniform(3.0, 10.0)
        downhill = rng.uniform(0.0, 360.0)
        n_patches = int(rng.integers(1, 5))
        xy = _route_points(heading, parts)
        # Each patch centred on the route, anywhere along it (a row, or a headland turn): east and north of
        # its first point, as a scenario's [[field.patch]] places it.
        patches = []
        for _ in range(n_patches):
            x, y = xy[int(rng.integers(0, len(xy)))]
            patches.append({"east_m": round(float(x), 2), "north_m": round(float(y), 2),
                            "radius_m": round(float(rng.uniform(2.0, 6.0)), 2),
                            "traction": round(float(rng.uniform(0.4, 0.8)), 3)})
        dist = {"cross_slope_deg": round(float(slope), 2), "downhill_heading_deg": round(float(downhill), 1),
                "patch": patches} if with_disturbances else {}
        out.append(FieldSpec(f"field-{i + 1:02d}", RouteSpec(f"field-{i + 1:02d}", lat, lon, heading, tuple(parts)),
                             rovers[i], dist))
    return out


def slice_field() -> FieldSpec:
    """The field of the slice in ``make test``: two 30 m rows across a 10 degree slope, a 3 m semicircle, a wet
    patch on the first row and one at the turn's exit, driven by rover 1 of the family."""
    heading = math.pi / 2  # rows north and south; the slope falls east, across them
    parts = ((30.0, None, False), (6.0, 3.0, False, "semicircle"), (30.0, None, False))
    patches = [{"east_m": 0.0, "north_m": 15.0, "radius_m": 3.0, "traction": 0.4},
               {"east_m": 6.0, "north_m": 27.0, "radius_m": 3.0, "traction": 0.5}]
    return FieldSpec("slice", RouteSpec("slice", 31.47, -83.53, heading, parts), rover_family(FAMILY_SEED, 1)[0],
                     {"cross_slope_deg": 10.0, "downhill_heading_deg": 90.0, "patch": patches})


def _route_points(heading_rad: float, parts) -> list[tuple[float, float]]:
    """The route's points in metres east and north of its first point (``sim.routes.field_route_latlon``'s)."""
    from teachrepeat.sim.routes import RouteBuilder, row, u_turn

    b = RouteBuilder(0.5, heading_rad)
    for i, part in enumerate(parts):
        (row if i % 2 == 0 else u_turn)(b, *part)
    return b.points


def series_ceiling(passes: list[tuple[np.ndarray, np.ndarray]], path) -> dict:
    """The learnable ceiling of one series (``teachrepeat/report/ceiling.py``): the rows MAE and the largest exit
    error left if the part repeated across its passes (their mean at each place) were removed, m.

    ``passes``: each pass's ``(s_m, cross_track_m)``. Of a series with ``--learn`` the learning's own change
    from pass to pass counts as "not repeated"; of plain passes (no ``--learn``, the same field and seeds) it is
    the honest ceiling: what a learner that knew the repeated part exactly would leave.
    """
    from teachrepeat.report.ceiling import learnable_ceiling

    try:
        c = learnable_ceiling(passes, path.s_m, list(path.segment), EXIT_WINDOW_M)
    except ValueError:
        return {"rows_m": math.nan, "exit_m": math.nan}
    return {"rows_m": c.ceiling_rows_mae_m, "exit_m": c.ceiling_exit_max_m}


# ------------------------------------------------------------------------ running

def _scenario(spec: FieldSpec, file: Path) -> str:
    lines = [f'name = "{spec.name}"', f'description = "a field of the learning family (issue 30), {spec.rover.name}"',
             "", "[sim]"]
    lines += [f"{k} = {v!r}" for k, v in spec.rover.sim.items()]
    lines += _field_table(spec)
    file.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return str(file)


def _field_table(spec: FieldSpec) -> list[str]:
    """The scenario's ``[field]`` table: the cross-slope and each ``[[field.patch]]`` (``sim/session.py``)."""
    d = spec.disturbance
    if not d:
        return []
    lines = ["", "[field]", f"cross_slope_deg = {d['cross_slope_deg']!r}",
             f"downhill_heading_deg = {d['downhill_heading_deg']!r}"]
    for p in d["patch"]:
        lines += ["", "[[field.patch]]"] + [f"{k} = {p[k]!r}" for k in ("east_m", "north_m", "radius_m", "traction")]
    return lines


def _teach(profile, route_file: str, seed: int, wp: str, pf: str) -> str:
    from bench.families import _teach_one

    return _teach_one(profile, route_file, seed, wp, pf)


def _series(profile, name: str, path_file: str, scenario_file: str, seed: int, passes: int, learn: bool,
            work: str, given: tuple = (), keep: list | None = None) -> dict:
    """One series: ``passes`` passes of one field, one memory, pass k seeded ``seed * 100 + k``.

    ``given``: (row, true grid, estimate grid) of its first passes, driven already (:func:`_pair`), taken
    instead of driven; ``keep``, a list, gets each pass's (row, true grid or None, estimate grid or None).
    """
    import shutil

    from teachrepeat.logs import read_table
    from teachrepeat.path import project_many
    from teachrepeat.runtime import services
    from teachrepeat.runtime.options import LearnOptions, PassOptions, SimOptions
    from teachrepeat.sim.rig import sim_repeat_rig, start_on_path

    own = Path(work) / f"{name}_{seed}_{'learn' if learn else 'plain'}"
    own.mkdir(parents=True, exist_ok=True)
    pf = str(own / "path.csv")
    shutil.copyfile(path_file, pf)  # its own copy: its own memory beside it
    taught = services.load_pass_path(pf)
    out, truths, ests = [], [], []
    for k in range(1, passes + 1):
        if k <= len(given):
            row, g, e = given[k - 1]
            out.append(row)
            truths.append(g)
            ests.append(e)
            continue
        log = str(own / f"pass{k}.csv")
        t0 = time.monotonic()
        plan = PassOptions(pf, log, speed_mps=SPEED_MPS, force=True).resolve(profile, LearnOptions() if learn else None)
        try:
            with sim_repeat_rig(profile, start_on_path(taught), taught.zone, SimOptions(seed * 100 + k, scenario_file)) as rig:
                s = services.repeat(profile, taught, plan, rig)
            f = pass_figures(log, taught.path, s.completed, s.distance_to_end_m)
            t = read_table(log)
            ss, ct, _ = project_many(taught.path, t.floats("true_easting_m"), t.floats("true_northing_m"))
            made = (ss, ct), (t.floats("path_s_m"), t.floats("cross_track_m"))
            truths.append(made[0])
            ests.append(made[1])
            # The memory by its name: the results name no scratch folder of the machine they were run on.
            row = {"pass": k, "completed": s.completed, "stop": s.stop_reason,
                   "learning": s.learning.replace(str(own) + "/", ""),
                   **{key: getattr(f, key) for key in FIGURES},
                   **estimated_figures(t, taught.path), **_memory_max(pf)}
        except Exception as exc:  # noqa: BLE001 - a broken pass is a miss in the table, not the end of the run
            row = {"pass": k, "completed": False, "stop": f"raised {type(exc).__name__}: {exc}", "learning": "",
                   **{key: math.nan for key in (*FIGURES, *EST_FIGURES)}, "memory_max_deg": math.nan,
                   "memory_max_cm": math.nan}
            made = (None, None)
        row["wall_s"] = round(time.monotonic() - t0, 1)
        out.append(row)
        if keep is not None:
            keep.append((row, *made))
    full = len(truths) == passes
    nan = {"rows_m": math.nan, "exit_m": math.nan}
    true_c = series_ceiling(truths, taught.path) if full else nan
    est_c = series_ceiling(ests, taught.path) if full else nan
    return {"field": name, "seed": seed, "learn": learn, "passes": out,
            "ceiling_m": true_c["rows_m"], "ceiling_exit_m": true_c["exit_m"], "est_ceiling_m": est_c["rows_m"]}


def _pair(profile, name: str, path_file: str, scenario_file: str, seed: int, passes: int, work_learn: str,
          work_plain: str) -> tuple[dict, dict]:
    """The learned and the plain series of one field and seed in one job, the passes the two share driven once.

    A ``--learn`` pass that drives with a memory holding nothing (pass 1's new one; a later one only if
    no pass before it learned any offset or feed-forward: the offset learns from pass 1 on wherever the
    error stands out of the prior's spread, so that is rare) steers as the pass without it, and pass k of
    either series has the same seed: the plain series takes those passes of the learned one (their rows
    with a plain pass's ``learning``, ``memory_max_deg`` and ``memory_max_cm``, ``taken_from``) and drives
    the rest. A pass that drove with a memory of any offset or feed-forward, or that broke, ends what is
    shared.
    """
    kept: list = []
    learned = _series(profile, name, path_file, scenario_file, seed, passes, True, work_learn, keep=kept)
    same = []
    for k, (row, g, e) in enumerate(kept):
        # The memory after the pass before: what this pass drove with.
        drove_with = 0.0 if k == 0 else max(kept[k - 1][0]["memory_max_deg"], kept[k - 1][0]["memory_max_cm"])
        if g is None or drove_with != 0.0:
            break
        # A pass without --learn: no learning line, no memory beside its path (_memory_max's 0).
        same.append(({**row, "learning": "", "memory_max_deg": 0.0, "memory_max_cm": 0.0,
                      "taken_from": "learned series"}, g, e))
    return learned, _series(profile, name, path_file, scenario_file, seed, passes, False, work_plain, given=tuple(same))


def estimated_figures(t, path) -> dict:
    """The rows MAE and the exit's largest error as the rover's own estimate saw them (what the learner sees), m."""
    s, e, seg = t.floats("path_s_m"), np.abs(t.floats("cross_track_m")), t.text("segment")
    rows = np.array([g.startswith("row") for g in seg])
    exits = np.zeros(len(s), dtype=bool)
    for label, a, b in path.segment_spans():
        if label.startswith("turn"):
            exits |= rows & (s >= path.s_m[b]) & (s <= path.s_m[b] + EXIT_WINDOW_M)
    ok = np.isfinite(e)
    return {"est_rows_mae_m": float(np.mean(e[rows & ok])) if np.any(rows & ok) else math.nan,
            "est_exit_max_m": float(np.max(e[exits & ok])) if np.any(exits & ok) else math.nan}


def _memory_max(path_file: str) -> dict:
    """The largest |feed-forward| (degrees) and |offset| (cm) of the memory beside the path after the pass (0: none)."""
    from teachrepeat.learnio import memory_file
    from teachrepeat.logs import read_table

    f = memory_file(path_file)
    if not f.exists():
        return {"memory_max_deg": 0.0, "memory_max_cm": 0.0}
    t = read_table(f)
    return {"memory_max_deg": float(np.max(np.abs(t.floats("articulation_deg")))),
            "memory_max_cm": 100.0 * float(np.max(np.abs(t.floats("offset_m"))))}


def run_series(fields: list[FieldSpec], seeds=SEEDS, passes: int = PASSES, learn: bool = True,
               work: Path | None = None, workers: int | None = None, progress: bool = True, profile=None) -> list[dict]:
    """Teach each field, then run every (field, seed) series of ``passes`` passes; results sorted."""
    return run_groups([(fields, learn, work)], seeds, passes, workers, progress, profile)[0]


def run_groups(groups: list[tuple], seeds=SEEDS, passes: int = PASSES,
               workers: int | None = None, progress: bool = True, profile=None) -> list[list[dict]]:
    """Several :func:`run_series` at once, in one pool: ``groups`` of (fields, learn, work) or (fields, learn,
    work, its own seeds); each group's results.

    A field in two groups (the nominal fields, learned and plain) is taught once, for both, into the first
    group's folder (on ``seeds[0]``); in a learned group and a plain one, each seed the two share is one job
    (:func:`_pair`: the passes they share driven once), a seed of the learned group's alone a learned series
    alone; every series of every group is submitted together, longest field first, so that no group waits
    for another's teaches or last series.
    """
    from teachrepeat.profile import load_profile

    profile = profile or load_profile()
    t0 = time.monotonic()
    groups = [(g[0], g[1], g[2], tuple(g[3]) if len(g) > 3 else tuple(seeds)) for g in groups]
    works = [Path(w or tempfile.mkdtemp(prefix="tr-learning-")) for _, _, w, _ in groups]
    for w in works:
        w.mkdir(parents=True, exist_ok=True)
    first: dict[str, tuple[FieldSpec, Path]] = {}
    for (fields, _, _, _), w in zip(groups, works):
        for f in fields:
            if first.setdefault(f.name, (f, w))[0] != f:
                raise ValueError(f"two fields named {f.name} that differ")
    results: list[list[dict]] = [[] for _ in groups]
    from bench.common import pool as bench_pool

    with bench_pool(workers) as pool:
        teaches = {n: pool.submit(_teach, profile, write_route_file(f.route, w / f"{n}_route.csv"), seeds[0],
                                  str(w / f"{n}_wp.csv"), str(w / f"{n}_path.csv")) for n, (f, w) in first.items()}
        scen = {n: _scenario(f, w / f"{n}.toml") for n, (f, w) in first.items()}
        paths = {n: fut.result() for n, fut in teaches.items()}
        # A field in a learned group and in a plain one: each seed's two series in one job (_pair).
        # (Which seeds a plain group drives: its own; a seed of the learned group's it lacks is not paired.)
        plain_of = {(f.name, seed): g for g, (fields, learn, _, own) in enumerate(groups) if not learn
                    for f in fields for seed in own}
        paired = {(f.name, seed) for fields, learn, _, own in groups if learn for f in fields for seed in own} \
            & set(plain_of)
        jobs = sorted(((f, seed, g) for g, (fields, learn, _, own) in enumerate(groups) for f in fields
                       for seed in own if learn or (f.name, seed) not in paired),
                      key=lambda j: -j[0].route.length_m())
        futs = {}
        for f, seed, g in jobs:
            if (f.name, seed) in paired:
                h = plain_of[(f.name, seed)]
                futs[pool.submit(_pair, profile, f.name, paths[f.name], scen[f.name], seed, passes, str(works[g]),
                                 str(works[h]))] = (g, h)
            else:
                futs[pool.submit(_series, profile, f.name, paths[f.name], scen[f.name], seed, passes, groups[g][1],
                                 str(works[g]))] = (g,)
        done, total = 0, sum(map(len, futs.values()))
        for fut in as_completed(futs):
            got = fut.result()
            for g, r in zip(futs[fut], got if isinstance(got, tuple) else (got,)):
                results[g].append(r)
                done += 1
                if progress:
                    p = r["passes"]
                    print(f"[{done}/{total} {time.monotonic() - t0:.0f} s] {r['field']} seed {r['seed']}"
                          f"{'' if r['learn'] else ' (plain)'}: rows " + " ".join(f"{x['rows_mae_m']:.3f}" for x in p)
                          + " | exit " + " ".join(f"{x['exit_max_m']:.3f}" for x in p)
                          + f" | ceiling {r['ceiling_m']:.3f}", flush=True)
    return [sorted(rs, key=lambda r: (r["field"], r["seed"], r["learn"])) for rs in results]


# ------------------------------------------------------------------------ the nominal fields

#: The flat nominal fields: the first routes of the route family (bench/families.py), each with its rover and
#: no [field]; --learn passes against plain ones of the same seeds.
N_NOMINAL = 4


def nominal_fields(n: int = N_NOMINAL) -> list[FieldSpec]:
    """The first ``n`` routes of the route family with their rovers, no disturbances."""
    from bench.families import FAMILY_SEED as ROUTES_SEED, route_family

    routes = route_family(ROUTES_SEED, max(n, 20))[:n]
    rovers = rover_family(ROUTES_SEED, len(routes))
    return [FieldSpec(r.name, r, v, {}) for r, v in zip(routes, rovers)]


# ------------------------------------------------------------------------ summaries

def _median(values) -> float:
    v = [x for x in values if not math.isnan(x)]
    return float(statistics.median(v)) if v and len(v) == len(list(values)) else math.nan


def per_field(series: list[dict], passes: int) -> list[dict]:
    """Each field's figures pass by pass: the median over its seeds of each figure (NaN if any pass could not give it)."""
    out = []
    for name in sorted({r["field"] for r in series}):
        rs = [r for r in series if r["field"] == name]
        row: dict = {"field": name, "seeds": len(rs), "completed": all(p["completed"] for r in rs for p in r["passes"])}
        for f in (*FIGURES, *EST_FIGURES, "memory_max_deg", "memory_max_cm"):
            row[f] = [_median([r["passes"][k][f] for r in rs]) for k in range(passes)]
        row["rows_ratio"] = row["rows_mae_m"][-1] / row["rows_mae_m"][0]
        row["exit_ratio"] = row["exit_max_m"][-1] / row["exit_max_m"][0]
        row["est_rows_ratio"] = row["est_rows_mae_m"][-1] / row["est_rows_mae_m"][0]
        # The worst of passes 2-6 against pass 1, figure by figure (rows MAE, exit 5 m): > 1.05 is a miss.
        row["worst_later"] = max(max(row[f][k] / row[f][0] for k in range(1, passes)) for f in ("rows_mae_m", "exit_max_m"))
        row["switches_max"] = max(p["switches_per_m_rows"] for r in rs for p in r["passes"])
        row["ceiling_m"] = _median([r["ceiling_m"] for r in rs])
        row["ceiling_exit_m"] = _median([r.get("ceiling_exit_m", math.nan) for r in rs])
        row["est_ceiling_m"] = _median([r["est_ceiling_m"] for r in rs])
        row["stops"] = sorted({p["stop"] for r in rs for p in r["passes"] if not p["completed"]})
        out.append(row)
    return out


def nominal_table(learned: list[dict], plain: list[dict], passes: int) -> list[dict]:
    """Per nominal field: rows MAE (and exit) of --learn passes over plain ones, the mean over seeds and the passes
    the memory could act in (2 on: pass 1 drives with an empty memory)."""
    out = []
    for name in sorted({r["field"] for r in learned}):
        lv = [p for r in learned if r["field"] == name for p in r["passes"][1:]]
        pv = [p for r in plain if r["field"] == name for p in r["passes"][1:]]
        row = {"field": name}
        for f in ("rows_mae_m", "exit_max_m", "switches_per_m_rows"):
            a, b = float(np.mean([p[f] for p in lv])), float(np.mean([p[f] for p in pv]))
            row[f"learn_{f}"], row[f"plain_{f}"], row[f"ratio_{f}"] = a, b, a / b
        row["completed"] = all(p["completed"] for p in lv)
        out.append(row)
    return out


def summarise(fields: list[dict], nominal: list[dict], plain: list[dict] | None = None,
              same_seeds: list[dict] | None = None) -> dict:
    """The issue's targets over the family, and beside them the same figures of plain passes (``plain``: the
    fields driven without ``--learn`` on the plain seeds) and the honest ceiling (of those plain passes, over
    their own pass 1); ``same_seeds``: the learned fields on the plain seeds alone (:func:`per_field`), whose
    'worse than pass 1' count is the one to read beside the plain count (a median over 3 seeds is worse less
    often than one seed is)."""
    med = lambda key, rows=fields: float(statistics.median([f[key] for f in rows])) if rows else math.nan  # noqa: E731
    worse = lambda rows: sum(f["worst_later"] > 1.0 + WORSE_SHARE for f in rows)  # noqa: E731
    side = {}
    if plain:
        by = {f["field"]: f for f in plain}
        side = {"plain_median_rows_ratio": med("rows_ratio", plain), "plain_median_exit_ratio": med("exit_ratio", plain),
                "plain_fields_worse_than_pass1": worse(plain),
                "plain_switches_max": max(f["switches_max"] for f in plain),
                # The honest ceiling over the plain seeds' own pass 1 (the learned series' pass 1 of those seeds is
                # the same pass): the rows ratio a learner that knew the repeated part exactly would reach.
                "median_ceiling_rows_ratio": float(statistics.median(
                    [by[f["field"]]["ceiling_m"] / by[f["field"]]["rows_mae_m"][0] for f in fields])),
                "median_ceiling_exit_ratio": float(statistics.median(
                    [by[f["field"]]["ceiling_exit_m"] / by[f["field"]]["exit_max_m"][0] for f in fields]))}
    if same_seeds:
        side["same_seeds_fields_worse_than_pass1"] = worse(same_seeds)
    return {**side, "fields": len(fields), "median_rows_ratio": med("rows_ratio"), "median_exit_ratio": med("exit_ratio"),
            "median_est_rows_ratio": med("est_rows_ratio"),
            "fields_worse_than_pass1": worse(fields),
            "switches_max": max((f["switches_max"] for f in fields), default=math.nan),
            "nominal_worst_rows_ratio": max((n["ratio_rows_mae_m"] for n in nominal), default=math.nan),
            "fields_completed": sum(f["completed"] for f in fields)}


def _seeds_text(seeds) -> str:
    """"seed 31" or "seeds 31, 32, 33"."""
    return f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}"


def _targets(summary: dict, plain_seeds=()) -> list[tuple[str, bool, str, str]]:
    """Each target: what, met, the learned passes' value, and the plain passes' (no --learn) beside it (of
    ``plain_seeds``; the worse count's value also of the learned passes of those seeds alone)."""
    s = summary
    plain = "plain_median_rows_ratio" in s
    on = _seeds_text(plain_seeds)
    alone = (f"; on {on} alone {s['same_seeds_fields_worse_than_pass1']} of {s['fields']}"
             if "same_seeds_fields_worse_than_pass1" in s else "")
    side = lambda text: text if plain else ""  # noqa: E731
    return [
        (f"median field's pass 6 rows MAE <= {TARGET_RATIO:g} x its pass 1", s["median_rows_ratio"] <= TARGET_RATIO,
         f"{s['median_rows_ratio']:.2f} x",
         side(f"{s.get('plain_median_rows_ratio', math.nan):.2f} x; honest ceiling "
              f"{s.get('median_ceiling_rows_ratio', math.nan):.2f} x")),
        (f"median field's pass 6 exit 5 m <= {TARGET_RATIO:g} x its pass 1", s["median_exit_ratio"] <= TARGET_RATIO,
         f"{s['median_exit_ratio']:.2f} x",
         side(f"{s.get('plain_median_exit_ratio', math.nan):.2f} x; honest ceiling "
              f"{s.get('median_ceiling_exit_ratio', math.nan):.2f} x")),
        (f"no field's pass 2-6 worse than its pass 1 by more than {WORSE_SHARE:.0%}", s["fields_worse_than_pass1"] == 0,
         f"{s['fields_worse_than_pass1']} of {s['fields']} fields{alone}",
         side(f"{s.get('plain_fields_worse_than_pass1', 0)} of {s['fields']} fields (on {on})")),
        ("nominal fields: --learn within +5 % of plain passes (rows MAE)", s["nominal_worst_rows_ratio"] <= 1.05,
         f"worst {s['nominal_worst_rows_ratio']:.3f} x", ""),
        (f"relay switches on rows <= {SWITCH_TARGET_PER_M:g} per metre", s["switches_max"] <= SWITCH_TARGET_PER_M,
         f"largest {s['switches_max']:.2f} /m", side(f"largest {s.get('plain_switches_max', math.nan):.2f} /m")),
    ]


def _series_text(values, digits: int = 3) -> str:
    return " ".join("nan" if math.isnan(v) else f"{v:.{digits}f}" for v in values)


def markdown(fields: list[dict], nominal: list[dict], summary: dict, specs: dict, meta: dict,
             plain: list[dict] | None = None, same_seeds: list[dict] | None = None) -> str:
    by_plain = {f["field"]: f for f in plain or []}
    by_same = {f["field"]: f for f in same_seeds or []}
    ps = meta.get("plain_seeds", meta["seeds"])
    on = _seeds_text(ps)
    md = ["# Passes that learn (issue 30): `repeat --learn` over a family of fields", "",
          f"Measured on: {meta['measured_on']}. Written by `{meta['command']}` in "
          f"{meta['wall_s']:.0f} s. {summary['fields']} fields (family seed {FAMILY_SEED}: rows of 30-50 m, semicircle "
          f"U-turns, a cross-slope of 3-10 degrees, 1-4 patches of traction 0.4-0.8, each driven by a rover of the rover "
          f"family), {meta['passes']} passes with `--learn` per series, seeds {', '.join(map(str, meta['seeds']))} "
          f"(pass k of seed n seeded 100 n + k), {SPEED_MPS} m/s, the default tracker, `[learn]` "
          f"{meta['learn_parameters']}. Each figure is the median over "
          "the seeds of the simulator's true cross-track error at the reference point; the learner only ever sees "
          "what the rover itself measured (its RTK fixed fixes carried to the reference point; "
          "runtime/learner.py), and the tracker steers the filter's estimate (below the targets: the estimate's "
          "own figure, as the tracker saw itself). Beside each target, the same figure of *plain* passes: "
          f"the same fields and rovers without `--learn`, on {on} only (pass 1 is the same pass either way; the "
          "plain series of the disturbed fields are there for the ceiling and the plain count alone, and "
          "`--plain-seeds` drives more), and the "
          f"*honest ceiling*: the rows MAE (the exit's largest error) left if the part repeated across those "
          f"{meta['passes']} plain passes (their mean at each place, teachrepeat/report/ceiling.py) were removed, "
          f"over that series' pass 1 (the median field's): what a "
          "learner that knew the repeated part exactly would reach. A single pass's figures spread from seed to "
          "seed; the plain passes' own count of 'worse than pass 1' is that spread alone. That count is of "
          f"{on}, and a median over 3 seeds is worse than its pass 1 less often than one seed is, so beside it "
          f"stands the learned series' count on {on} alone: like with like. "
          f"{meta.get('driven_passes', 'n/a')} passes driven (the passes' own wall times add up to "
          f"{meta.get('passes_wall_s', math.nan):.0f} s).", "",
          "## Targets", "", "| target | met | value | plain passes (no --learn) |", "|---|---|---|---|"]
    md += [f"| {t} | {'yes' if ok else '**no**'} | {v} | {pv} |" for t, ok, v, pv in _targets(summary, ps)]
    md += ["", f"The estimate's own rows MAE, pass 6 over pass 1, median field: {summary['median_est_rows_ratio']:.2f} x.", "",
           "## Per field", "",
           "Rows MAE and the largest error in the first 5 m after a turn, passes 1 to 6 (m); the ratio pass 6 / pass 1; "
           f"the worst of passes 2-6 over pass 1 (either figure), learned (the median over the seeds; on {on} alone) "
           f"and plain (on {on}); the honest ceiling of the rows MAE "
           "and of the exit (of the plain passes, m) next to pass 6's; the memory's largest offset after pass 6 "
           f"(bound {meta['offset_bound_m'] * 100:.0f} cm) and largest feed-forward (bound {meta['bound_deg']:.2f} "
           "degrees).", "",
           "| field | field and rover | rows MAE 1..6 | x | exit 5 m 1..6 | x | worst 2-6 learn / learn same seed / plain | "
           "plain rows MAE 1..6 | ceiling rows / exit | memory cm / deg | switches /m max learn / plain |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for f in fields:
        q = by_plain.get(f["field"])
        same = by_same.get(f["field"])
        nan6 = [math.nan] * len(f["rows_mae_m"])
        md.append(f"| {f['field']} | {specs[f['field']]} | {_series_text(f['rows_mae_m'])} | {f['rows_ratio']:.2f} | "
                  f"{_series_text(f['exit_max_m'])} | {f['exit_ratio']:.2f} | {f['worst_later']:.2f} / "
                  f"{same['worst_later'] if same else math.nan:.2f} / "
                  f"{q['worst_later'] if q else math.nan:.2f} | {_series_text(q['rows_mae_m'] if q else nan6)} | "
                  f"{q['ceiling_m'] if q else math.nan:.3f} / {q['ceiling_exit_m'] if q else math.nan:.3f} | "
                  f"{f['memory_max_cm'][-1]:.1f} / {f['memory_max_deg'][-1]:.2f} | {f['switches_max']:.2f} / "
                  f"{q['switches_max'] if q else math.nan:.2f} |")
    stops = sorted({s for f in fields for s in f["stops"]})
    if stops:
        md += ["", "Passes that stopped early: " + "; ".join(stops) + "."]
    md += ["", "## Flat nominal fields", "",
           f"The first {len(nominal)} routes of the route family (bench/families.py) with their rovers, no [field]: "
           "`--learn` passes against passes without it of the same seeds, the mean over the seeds of passes 2-6 (pass "
           "1 drives with an empty memory: it is the same pass either way).", "",
           "| route | rows MAE learn / plain (m) | x | exit 5 m learn / plain (m) | x | switches /m learn / plain |",
           "|---|---|---|---|---|---|"]
    for n in nominal:
        md.append(f"| {n['field']} | {n['learn_rows_mae_m']:.4f} / {n['plain_rows_mae_m']:.4f} | {n['ratio_rows_mae_m']:.3f} | "
                  f"{n['learn_exit_max_m']:.3f} / {n['plain_exit_max_m']:.3f} | {n['ratio_exit_max_m']:.2f} | "
                  f"{n['learn_switches_per_m_rows']:.2f} / {n['plain_switches_per_m_rows']:.2f} |")
    return "\n".join(md) + "\n"


def measure_all(n_fields: int, seeds, passes: int, n_nominal: int, workers: int | None, work: Path | None,
                progress: bool = True, profile_file: Path | None = None, plain_seeds=None) -> dict:
    """The whole benchmark's data: the field family learned (and plain on ``plain_seeds``, by default the first
    seed alone: :data:`PLAIN_SEEDS`), the nominal fields learned and plain on every seed."""
    from bench.common import machine
    from teachrepeat.profile import load_profile

    profile = load_profile(profile_file)
    t0 = time.monotonic()
    work = Path(work or tempfile.mkdtemp(prefix="tr-learning-"))
    specs = field_family(FAMILY_SEED, n_fields)
    nominal = nominal_fields(n_nominal)
    plain_seeds = tuple(seeds[:PLAIN_SEEDS] if plain_seeds is None else plain_seeds)
    if not set(plain_seeds) <= set(seeds):
        raise ValueError(f"plain seeds {list(plain_seeds)} not all among the seeds {list(seeds)}")
    # One pool for the four: each field taught once for both its series, no group's tail idling a core. The
    # fields again without --learn, on the plain seeds: the honest ceiling, and how often plain passes alone are
    # worse than their pass 1 (the noise the 'worse than pass 1' count is read against). The nominal fields'
    # plain passes on every seed: their +5 % target is a mean of passes 2-6 over the seeds, against these.
    learned, plain, nom_l, nom_p = run_groups([(specs, True, work / "fields"),
                                               (specs, False, work / "fields-plain", plain_seeds),
                                               (nominal, True, work / "nominal-learn"),
                                               (nominal, False, work / "nominal-plain")], seeds, passes, workers,
                                              progress, profile)
    fields = per_field(learned, passes)
    plain_fields = per_field(plain, passes)
    # The learned series on the plain seeds alone: its 'worse than pass 1' count, like for like with the plain one.
    same_seeds = per_field([r for r in learned if r["seed"] in plain_seeds], passes)
    nom = nominal_table(nom_l, nom_p, passes) if nominal else []
    full = (n_fields, tuple(seeds), passes, n_nominal, plain_seeds) == (N_FIELDS, SEEDS, PASSES, N_NOMINAL,
                                                                        SEEDS[:PLAIN_SEEDS])
    command = ("make bench (python -m bench learning)" if full and profile_file is None else
               f"python -m bench.learning --fields {n_fields} --passes {passes} --seeds {' '.join(map(str, seeds))} "
               f"--plain-seeds {' '.join(map(str, plain_seeds))} --nominal {n_nominal}"
               + (f" --profile {profile_file}" if profile_file is not None else ""))
    driven = sum(1 for key in (learned, plain, nom_l, nom_p) for r in key for p in r["passes"] if "taken_from" not in p)
    meta = {"measured_on": machine(), "wall_s": time.monotonic() - t0, "passes": passes, "seeds": list(seeds),
            "plain_seeds": list(plain_seeds), "driven_passes": driven,
            "passes_wall_s": round(sum(p["wall_s"] for key in (learned, plain, nom_l, nom_p) for r in key
                                    for p in r["passes"] if "taken_from" not in p), 1),
            "command": command,
            "bound_deg": profile.learn.bound_share * profile.rover.max_articulation_deg,
            "offset_bound_m": profile.learn.offset_bound_m,
            "learn_parameters": profile.learn.text()}
    return {"meta": meta, "summary": summarise(fields, nom, plain_fields, same_seeds), "fields": fields,
            "plain_fields": plain_fields, "same_seed_fields": same_seeds,
            "nominal": nom, "specs": {f.name: f.describe() for f in specs}, "series": learned, "plain_series": plain,
            "nominal_series": nom_l + nom_p}


def run_bench(out_dir: Path, n_fields: int = N_FIELDS, seeds=SEEDS, passes: int = PASSES, n_nominal: int = N_NOMINAL,
              workers: int | None = None, work: Path | None = None, name: str = "learning",
              profile_file: Path | None = None, plain_seeds=None) -> bool:
    """Measure and write ``out_dir/NAME.md`` and ``.json``; whether every target held."""
    from bench.common import workers as default_workers, write_results

    Path(out_dir).mkdir(parents=True, exist_ok=True)
    data = measure_all(n_fields, seeds, passes, n_nominal, workers, work, profile_file=profile_file,
                       plain_seeds=plain_seeds)
    md = markdown(data["fields"], data["nominal"], data["summary"], data["specs"], data["meta"], data["plain_fields"],
                  data["same_seed_fields"])
    write_results(out_dir, name, md, data, wall_s=data["meta"]["wall_s"], n_workers=workers or default_workers())
    return all(ok for _, ok, _, _ in _targets(data["summary"], data["meta"]["plain_seeds"]))


def run(out_dir: Path) -> bool:
    """``python -m bench learning`` (``make bench``): the whole benchmark into ``out_dir`` (:func:`run_bench`)."""
    return run_bench(Path(out_dir))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fields", type=int, default=N_FIELDS)
    ap.add_argument("--passes", type=int, default=PASSES)
    ap.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    ap.add_argument("--plain-seeds", type=int, nargs="+", default=None,
                    help=f"the seeds the disturbed fields' plain series drive, among --seeds (default: the first "
                         f"{PLAIN_SEEDS}); the nominal fields' plain series drive every seed")
    ap.add_argument("--nominal", type=int, default=N_NOMINAL, help="flat nominal routes of the route family")
    add_workers_argument(ap)
    ap.add_argument("--work", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results")
    ap.add_argument("--name", default="learning", help="results file stem (a slice: another name)")
    ap.add_argument("--profile", type=Path, default=None, help="rover profile (default profiles/mpr.toml): [learn] variants")
    a = ap.parse_args(argv)
    if a.passes < 2:
        ap.error(f"--passes {a.passes}: at least 2 (each figure is a later pass over pass 1)")
    if a.fields < 0 or a.nominal < 0:
        ap.error("--fields and --nominal: 0 or more")
    if a.plain_seeds is not None and not set(a.plain_seeds) <= set(a.seeds):
        ap.error(f"--plain-seeds {' '.join(map(str, a.plain_seeds))}: each must be one of --seeds")
    ok = run_bench(a.out, a.fields, tuple(a.seeds), a.passes, a.nominal, a.workers, a.work, a.name, a.profile,
                   a.plain_seeds)
    print(f"bench learning: {'all targets met' if ok else 'some targets NOT met'}")


if __name__ == "__main__":
    main()
