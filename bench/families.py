"""Route and rover families for the tracking benchmark (issue 13, item 1), and a runner for a slice of them.

A *route family*: seeded fields of three rows joined by two U-turns, varied in
row length (10-80 m), row spacing (2.5-10 m), turn radius (the rover's minimum
to 8 m), turn shape (semicircle, light bulb, omega), turn direction, straight,
contour (radius >= 15 m) and S-shaped rows, any heading, either hemisphere.
Each is taught by the scripted person and splined by the product's `spline`.

A *rover family*: the simulated rover's ``[sim]`` articulation rate (15-35
deg/s), valve delay (0.1-0.4 s) and slip, as a ``--sim-scenario`` overlay, while
the profile the tracker and the estimator use stays nominal: every real rover
differs from its profile. The simulated pump's deadband edges move too
(``[sim] pump_deadband_shift_deg``), while the host keeps the profile's
``[swashplate]`` ones.

:func:`run` is the benchmark of ``make bench`` (``python -m bench families``):
the default tracker and ``paper`` over 20 routes x 3 seeds at 1.2 m/s, the
default at 0.6 and 1.8 m/s (the same 3 seeds), and the trade-off of rows MAE against relay
switches (:data:`TRADEOFF`); it writes bench/results/families.md, .json and
families_tradeoff.png. Passes run in the benches' pool (``bench.common.pool``: every core, or
``--workers N``), each fully seeded, and are kept in job order, so the results do not depend on
how many processes ran them or the order they finish in.

    python -m bench.families --quick                               # 4 routes, 1 seed, 1.2 m/s
    python -m bench.families --routes 3 --seeds 21 --speed 1.2    # a short slice
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import tempfile
import time
from concurrent.futures import as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bench.common import add_workers_argument, set_workers, workers

#: The rover's tightest front-axle radius (Eq. 7 at 45 degrees, l1 = l2 = 0.91 m) is 2.20 m;
#: the scripted person turns at a little more, as a driver at full lock does.
MIN_TURN_RADIUS_M = 2.3
MAX_TURN_RADIUS_M = 8.0
#: Which family ``make bench`` draws (both the routes and the rovers).
FAMILY_SEED = 2024
N_ROUTES = 20
PASS_SEEDS = (21, 22, 23)
SPEED_MPS = 1.2
#: The other speeds of issue 13 item 4, for the default tracker only, and their seeds.
OTHER_SPEEDS_MPS = (0.6, 1.8)
OTHER_SPEED_SEEDS = PASS_SEEDS  # issue 13 asks for 3 seeds at every speed: one seed hid route-02's exit at 1.8 m/s
COMPARED_TRACKER = "paper"
#: The trade-off curve (issue 13 item 3): (section, key, values) swept for the default tracker,
#: over the first TRADEOFF_ROUTES routes, TRADEOFF_SEEDS, at SPEED_MPS. One constant, to change the key.
TRADEOFF = ("control.preview", "pulse_min_deg", (0.0, 1.0, 1.5, 2.0, 2.5, 3.0))
TRADEOFF_ROUTES = 8
TRADEOFF_SEEDS = (21,)
EXIT_WINDOW_M = 5.0
#: The window before each turn in which switching is counted apart (``switches_per_m_entries``), m.
ENTRY_WINDOW_M = 3.0
#: Issue 13 "Done when", per route: (figure, largest allowed value, how the table names it).
TARGETS = (
    ("rows_mae_m", 0.02, "rows MAE <= 0.02 m"),
    ("rows_p95_m", 0.05, "rows p95 <= 0.05 m"),
    ("turns_mae_m", 0.05, "turns MAE <= 0.05 m"),
    ("exit_max_m", 0.08, "exit 5 m <= 0.08 m"),
    ("switches_per_m_rows", 1.0, "switches <= 1 /m"),
    ("end_true_m", 0.05, "end <= 0.05 m"),
)
#: The figures of a pass where larger is worse, in table order.
FIGURES = tuple(t[0] for t in TARGETS)
#: Where on the rows the switching is (no target of their own; they say why a route misses
#: "switches <= 1 /m"): the first EXIT_WINDOW_M after each turn, the last ENTRY_WINDOW_M before
#: each turn, and the rest of the rows, each as switches over the arc length driven there.
WINDOW_FIGURES = ("switches_per_m_exits", "switches_per_m_entries", "switches_per_m_steady")
#: The switching target's (limit, label), which the window tables explain.
SWITCHING_TARGET = next((limit, label) for f, limit, label in TARGETS if f == "switches_per_m_rows")


@dataclass(frozen=True)
class RouteSpec:
    """One field of the family: where, which way, and its parts (see :func:`teachrepeat.sim.routes.field_route_latlon`)."""

    name: str
    lat_deg: float
    lon_deg: float
    heading_rad: float
    parts: tuple

    def length_m(self) -> float:
        """About how long the route is: its rows and half a circle per turn, m (to order the work)."""
        return sum(p[0] if i % 2 == 0 else math.pi * p[1] for i, p in enumerate(self.parts))

    def describe(self) -> str:
        rows = [p for i, p in enumerate(self.parts) if i % 2 == 0]
        turns = [p for i, p in enumerate(self.parts) if i % 2 == 1]
        r = ", ".join(f"{L:.0f} m" + ("" if R is None else f" {'S' if s else 'arc'} R{abs(R):.0f}") for L, R, s in rows)
        t = ", ".join(f"{shape} {'L' if left else 'R'} r{rad:.1f} d{d:.1f}" for d, rad, left, shape in turns)
        return f"{self.lat_deg:+.2f},{self.lon_deg:+.2f} hdg {math.degrees(self.heading_rad):.0f}: rows {r}; turns {t}"


def _turn(rng, spacing_m: float, left: bool):
    """A U-turn that fits rows ``spacing_m`` apart: semicircle if a diameter fits, else a bulb or an omega."""
    if spacing_m / 2.0 >= MIN_TURN_RADIUS_M and rng.random() < 0.6:
        radius = rng.uniform(MIN_TURN_RADIUS_M, min(MAX_TURN_RADIUS_M, spacing_m / 2.0))
        return (spacing_m, radius, left, "semicircle")
    radius = rng.uniform(max(MIN_TURN_RADIUS_M, spacing_m / 2.0 + 0.05), MAX_TURN_RADIUS_M)
    return (spacing_m, radius, left, "omega" if rng.random() < 0.4 else "bulb")


def route_family(seed: int, n: int = 20) -> list[RouteSpec]:
    """``n`` seeded fields (at least 20 per benchmark run)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        hemisphere = 1.0 if i % 2 == 0 else -1.0  # both hemispheres, alternately
        lat = hemisphere * rng.uniform(5.0, 55.0)
        zone = int(rng.integers(1, 61))
        lon = -183.0 + 6.0 * zone + rng.uniform(-1.5, 1.5)  # well inside the zone: a field never straddles two
        spacing = rng.uniform(2.5, 10.0)
        left = bool(rng.random() < 0.5)
        parts = []
        for k in range(3):
            length = rng.uniform(10.0, 80.0)
            kind = rng.random()
            if kind < 0.55:
                parts.append((length, None, False))
            else:
                radius = rng.uniform(15.0, 60.0) * (1 if rng.random() < 0.5 else -1)
                parts.append((length, radius, kind > 0.85))
            if k < 2:
                parts.append(_turn(rng, spacing, left))
                left = not left  # a serpentine: the next turn goes the other way
        out.append(RouteSpec(f"route-{i + 1:02d}", lat, lon, rng.uniform(-math.pi, math.pi), tuple(parts)))
    return out


@dataclass(frozen=True)
class RoverSpec:
    """A simulated rover that differs from the nominal profile: its ``[sim]`` overlay."""

    name: str
    sim: dict = field(default_factory=dict)


def rover_family(seed: int, n: int) -> list[RoverSpec]:
    """``n`` seeded rovers within what the paper's rover and its relatives could have."""
    rng = np.random.default_rng(seed + 1000)
    # The pump's deadband came later: its own stream, so the other values of rover i stay what they were.
    pump_rng = np.random.default_rng(seed + 2000)
    out = []
    for i in range(n):
        out.append(RoverSpec(f"rover-{i + 1:02d}", {
            "articulation_rate_dps": round(float(rng.uniform(15.0, 35.0)), 1),
            "valve_delay_s": round(float(rng.uniform(0.1, 0.4)), 3),
            "slip_base_frac": round(float(rng.uniform(0.01, 0.06)), 3),
            "turn_understeer_frac_per_rad": round(float(rng.uniform(0.15, 0.45)), 3),
            "side_slip_deg_per_rad": round(float(rng.uniform(1.5, 4.5)), 2),
            "pump_deadband_shift_deg": round(float(pump_rng.uniform(-3.0, 3.0)), 2),
        }))
    return out


def write_scenario(rover: RoverSpec, file: Path) -> str:
    lines = [f'name = "{rover.name}"', 'description = "a rover of the family (issue 13)"', "", "[sim]"]
    lines += [f"{k} = {v!r}" for k, v in rover.sim.items()]
    file.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return str(file)


def write_route_file(route: RouteSpec, file: Path) -> str:
    from teachrepeat.sim.routes import field_route_latlon, write_route

    _, lat, lon = field_route_latlon(route.lat_deg, route.lon_deg, route.heading_rad, route.parts)
    return write_route(file, lat, lon)


# ------------------------------------------------------------------------ measures

@dataclass
class PassFigures:
    completed: bool
    end_distance_m: float
    rows_mae_m: float
    rows_p95_m: float
    turns_mae_m: float
    exit_max_m: float  # largest |error| in the first 5 m of a row after a turn
    switches_per_m_rows: float
    end_true_m: float = math.nan  # the true pose's distance to the path's end at the last logged row
    switches_per_m_exits: float = math.nan  # switches per metre in the first EXIT_WINDOW_M of a row after a turn
    switches_per_m_entries: float = math.nan  # ... in the last ENTRY_WINDOW_M of a row before a turn
    switches_per_m_steady: float = math.nan  # ... on the rest of the rows


def pass_figures(log_file: str, path, completed: bool, end_distance_m: float, exit_m: float = EXIT_WINDOW_M,
                 entry_m: float = ENTRY_WINDOW_M) -> PassFigures:
    """The issue's figures for one pass, from the true pose in the run log.

    Parameters
    ----------
    log_file : the pass's run log (``true_easting_m``, ``true_northing_m``, ``relay_switches``).
    path : the taught :class:`~teachrepeat.path.Path` the pass followed.
    completed : whether the pass ended at the path's end (not stopped early).
    end_distance_m : the pass summary's distance to the end (the estimate's), m.
    exit_m : length of the window after each turn in which ``exit_max_m`` is taken, m.
    entry_m : length of the window before each turn whose switching is counted apart, m.

    Returns
    -------
    PassFigures
        Error figures are of the absolute true cross-track error; ``switches_per_m_rows`` is
        the growth of the controller's cumulative relay-switch count while on rows over the
        arc length driven on rows; the ``switches_per_m_exits``, ``_entries`` and ``_steady``
        split it into the exit windows, the entry windows and the rest (:data:`WINDOW_FIGURES`).
    """
    from teachrepeat.logs import read_table
    from teachrepeat.path import project_many
    from teachrepeat.report.metrics import relay_switch_increments, segment_switching

    t = read_table(log_file)
    s, ct, seg = project_many(path, t.floats("true_easting_m"), t.floats("true_northing_m"))
    err = np.abs(ct)
    rows = np.array([g.startswith("row") for g in seg])
    turns = np.array([g.startswith("turn") for g in seg])
    exits = np.zeros(len(s), dtype=bool)
    entries = np.zeros(len(s), dtype=bool)
    for label, a, b in path.segment_spans():
        if label.startswith("turn"):
            start, end = path.s_m[a], path.s_m[b]
            exits |= rows & (s >= end) & (s <= end + exit_m)
            entries |= rows & (s <= start) & (s >= start - entry_m)
    # The report's own count (teachrepeat.report.metrics), by window instead of by segment: its
    # "overall" is every row sample, as each sample carries one window's label or none.
    where = np.where(exits, "exits", np.where(entries, "entries", np.where(rows, "steady", "")))
    sw = segment_switching(relay_switch_increments(t.floats("relay_switches")), s, where.tolist())

    def per_m(key):
        return sw[key].per_m if key in sw else math.nan

    def stat(mask, f):
        e = err[mask & ~np.isnan(err)]
        return float(f(e)) if e.size else math.nan

    e_true, n_true = t.floats("true_easting_m"), t.floats("true_northing_m")
    last = np.flatnonzero(~np.isnan(e_true) & ~np.isnan(n_true))
    end_true = (math.hypot(e_true[last[-1]] - path.easting_m[-1], n_true[last[-1]] - path.northing_m[-1])
                if last.size else math.nan)
    return PassFigures(completed, end_distance_m, stat(rows, np.mean), stat(rows, lambda e: np.percentile(e, 95)),
                       stat(turns, np.mean), stat(exits, np.max), per_m("overall"), end_true, per_m("exits"),
                       per_m("entries"), per_m("steady"))


def profile_with_overrides(profile, overrides: dict[str, dict[str, float]] | None):
    """The profile with some keys replaced, checked as a loaded profile is.

    Parameters
    ----------
    profile : a validated :class:`~teachrepeat.profile.Profile`.
    overrides : ``{section: {key: value}}``, e.g. ``{"controller": {"threshold_deg": 2.5}}`` or
        ``{"control.preview": {"pulse_min_deg": 1.5}}``; None or empty for the profile itself.

    Raises
    ------
    ProfileError
        (a :class:`~teachrepeat.errors.TeachRepeatError`) naming every unknown section or key, value
        out of range and broken cross-field rule, exactly as ``load_profile`` would for the same TOML.
    """
    from teachrepeat.profile import profile_from_dict, profile_to_dict

    if not overrides:
        return profile
    data = profile_to_dict(profile)
    for section, changes in overrides.items():
        # An unknown section goes in as-is so that the validation names it.
        *outer, last = section.split(".")
        into = data
        for name in outer:
            into = into.setdefault(name, {})
        table = into.get(last)
        into[last] = {**table, **changes} if isinstance(table, dict) else changes
    return profile_from_dict(data, "profile overrides")


@dataclass(frozen=True, order=True)
class PassJob:
    """One pass to run: what it is keyed and sorted by. ``overrides`` are (section, key, value) triples."""

    route: str
    tracker: str
    speed_mps: float
    seed: int
    overrides: tuple = ()
    steer_by: str = "estimate"  # or "true pose": the loop sees the simulator's position and heading (bench/sensing.py)

    def tag(self) -> str:
        extra = "".join(f"_{k}{v:g}" for _, k, v in self.overrides)
        extra += "" if self.steer_by == "estimate" else "_" + self.steer_by.replace(" ", "-")
        return f"{self.route}_{self.tracker}_{self.speed_mps:g}_{self.seed}{extra}"


def steer_by_true_pose(_sensed, loop) -> None:
    """A pass observer: from its first step the loop sees the simulator's true position and heading.

    The estimate's other parts (speed, articulation from the pot, its 1-sigma) are left as the
    filter has them. What changes is only what a single-antenna RTK receiver, a compass and
    gyros tell the filter: so a pass steered this way is what the same law and valves would do
    with perfect positioning (bench/sensing.py). The product has no such mode; this reaches
    into the loop through the observer hook the benchmarks already have and the loop's
    ``pose`` (where it takes its pose from: the estimator's by default).
    """
    if loop.pose != loop.ekf.estimate:
        return  # steering by the truth already
    estimate, world = loop.ekf.estimate, loop.rig.world

    def true_pose():
        tp = world.truth()
        return dataclasses.replace(estimate(), easting_m=tp.easting_m, northing_m=tp.northing_m,
                                   heading_rad=tp.heading_rad)

    loop.pose = true_pose


def _as_triples(overrides: dict[str, dict[str, float]] | None, profile) -> tuple:
    """Overrides as sorted triples, leaving out those that equal the profile's value (the same pass)."""
    from teachrepeat.profile import section_of

    out = []
    for section, changes in (overrides or {}).items():
        current = section_of(profile, section)  # None: an unknown section, kept for the validation to name
        for k, v in changes.items():
            if current is None or getattr(current, k, object()) != v:
                out.append((section, k, v))
    return tuple(sorted(out))


def _teach_one(profile, route_file: str, teach_seed: int, wp: str, pf: str) -> str:
    """Record a route with the scripted person on the nominal rover and spline it (in a worker)."""
    from teachrepeat.runtime import services
    from teachrepeat.runtime.options import SimOptions, SplineOptions, TeachOptions
    from teachrepeat.sim.rig import sim_teach_rig

    with sim_teach_rig(profile, SimOptions(teach_seed, route_file=route_file)) as rig:
        services.record(profile, TeachOptions(wp, force=True), rig)
    # --force only writes over a path of a run before; a route the nominal rover cannot turn is
    # still a member of the family, driven as repeat drives an accepted place.
    services.spline(profile, SplineOptions(wp, pf, 0.1, 0.02, force=True, accept_undrivable=True))
    return pf


def _pass_one(profile, job: PassJob, path_file: str, scenario_file: str, log_file: str) -> dict:
    """Run one fully seeded pass (in a worker) and return its figures.

    A pass that raises is returned as one that stopped at once (every figure NaN, the error as its
    stop): one broken pass shows as a miss in the tables instead of ending a run of a hundred.
    """
    from teachrepeat.runtime import services
    from teachrepeat.runtime.options import PassOptions, SimOptions
    from teachrepeat.sim.rig import sim_repeat_rig, start_on_path

    overrides: dict[str, dict[str, float]] = {}
    for section, k, v in job.overrides:
        overrides.setdefault(section, {})[k] = v
    profile = profile_with_overrides(profile, overrides)
    taught = services.load_pass_path(path_file)
    t0, c0 = time.monotonic(), time.process_time()
    try:
        with sim_repeat_rig(profile, start_on_path(taught), taught.zone, SimOptions(job.seed, scenario_file)) as rig:
            s = services.repeat(profile, taught, PassOptions(path_file, log_file, job.tracker, speed_mps=job.speed_mps,
                                                             force=True).resolve(profile), rig,
                                observer=steer_by_true_pose if job.steer_by == "true pose" else None)
        f, stop = pass_figures(log_file, taught.path, s.completed, s.distance_to_end_m), s.stop_reason
    except Exception as exc:  # noqa: BLE001 - any failure of the product is a failed pass to report
        f, stop = PassFigures(False, *[math.nan] * 7), f"raised {type(exc).__name__}: {exc}".replace("\n", "; ")
    return {"tracker": job.tracker, "seed": job.seed, "speed_mps": job.speed_mps, "stop": stop,
            **({} if job.steer_by == "estimate" else {"steer_by": job.steer_by}),
            "overrides": overrides, "wall_s": round(time.monotonic() - t0, 1),
            "cpu_s": round(time.process_time() - c0, 1), **f.__dict__}


def measure(jobs: list[PassJob], work: Path, n_routes: int, teach_seed: int, family_seed: int = FAMILY_SEED,
            workers: int | None = None, progress: bool = True, profile=None) -> list[dict]:
    """Teach each route the jobs name once, then run every job; results sorted by job.

    Parameters
    ----------
    jobs : the passes; their ``route`` names come from ``route_family(family_seed, max(n_routes, 20))``.
    work : scratch folder for routes, scenarios, paths and run logs.
    n_routes : how many routes of the family are in play (route i rides rover i).
    teach_seed : the seed of every teach (the scripted person on the nominal rover).
    workers : processes (default ``bench.common.workers()``: every core); 1 runs everything in this one.
    progress : print a line as each pass finishes.
    profile : the profile of every teach and pass (before a job's overrides), default ``load_profile()``.
    """
    from teachrepeat.profile import load_profile

    # Loaded once and handed to every worker: a profile edited during a long run does not mix in.
    profile = profile or load_profile()
    work.mkdir(parents=True, exist_ok=True)
    routes = route_family(family_seed, max(n_routes, 20))[:n_routes]
    rovers = rover_family(family_seed, len(routes))
    by_name = {r.name: (r, v) for r, v in zip(routes, rovers)}
    needed = sorted({j.route for j in jobs})
    scenario = {name: write_scenario(by_name[name][1], work / f"{by_name[name][1].name}.toml") for name in needed}
    jobs = sorted(set(jobs))
    results: dict[PassJob, dict] = {}
    t0 = time.monotonic()
    from bench.common import pool as bench_pool

    with bench_pool(workers) as pool:
        teaches = {name: pool.submit(_teach_one, profile, write_route_file(by_name[name][0], work / f"{name}.csv"), teach_seed,
                                     str(work / f"{name}_wp.csv"), str(work / f"{name}_path.csv")) for name in needed}
        paths = {name: fut.result() for name, fut in teaches.items()}
        # Longest first, so that neither worker is left with a long pass at the end; the results are keyed.
        order = sorted(jobs, key=lambda j: -by_name[j.route][0].length_m() / j.speed_mps)
        futures = {pool.submit(_pass_one, profile, j, paths[j.route], scenario[j.route], str(work / f"{j.tag()}.csv")): j
                   for j in order}
        for fut in as_completed(futures):
            j = futures[fut]
            route, rover = by_name[j.route]
            results[j] = {"route": route.name, "describe": route.describe(), "rover": rover.name,
                          "rover_sim": rover.sim, **fut.result()}
            if progress:
                print(f"[{len(results)}/{len(jobs)} {time.monotonic() - t0:.0f} s] {format_pass(results[j])}", flush=True)
    return [results[j] for j in jobs]


def run_slice(n_routes: int, seeds: tuple[int, ...], speed_mps: float, trackers=("preview", "paper"),
              work: Path | None = None, family_seed: int = FAMILY_SEED,
              profile_overrides: dict[str, dict[str, float]] | None = None, workers: int = 1,
              progress: bool = False) -> list[dict]:
    """Teach each of the first ``n_routes`` routes, pair it with a rover, and run each tracker once per seed.

    Parameters
    ----------
    n_routes, seeds, speed_mps, trackers : the slice; each route is taught once, with ``seeds[0]``.
    work : scratch folder, default a new temporary one.
    family_seed : which route and rover family.
    profile_overrides : ``{section: {key: value}}`` applied to the loaded profile for the passes
        (validated by :func:`profile_with_overrides`; the teaches stay on the profile as loaded).
    workers : processes to run the passes in (1: this one).
    progress : print a line as each pass finishes.
    """
    from teachrepeat.profile import load_profile

    profile = load_profile()
    profile_with_overrides(profile, profile_overrides)  # a bad key fails here, before any teach
    triples = _as_triples(profile_overrides, profile)
    names = [r.name for r in route_family(family_seed, max(n_routes, 20))[:n_routes]]
    jobs = [PassJob(name, tr, speed_mps, seed, triples) for name in names for tr in trackers for seed in seeds]
    work = Path(work or tempfile.mkdtemp(prefix="tr-family-"))
    return measure(jobs, work, n_routes, seeds[0], family_seed, workers, progress, profile)


def format_pass(r: dict) -> str:
    """One pass on one line: what a person watching the benchmark wants to see."""
    extra = "".join(f" {k}={v:g}" for t in r.get("overrides", {}).values() for k, v in t.items())
    return (f"{r['route']} {r['rover']} {r['tracker']:8s} {r['speed_mps']:.1f} m/s seed {r['seed']}{extra} "
            f"done={r['completed']} end {r['end_true_m']:.3f} rows {r['rows_mae_m']:.3f}/p95 {r['rows_p95_m']:.3f} "
            f"turns {r['turns_mae_m']:.3f} exit5m {r['exit_max_m']:.3f} sw/m {r['switches_per_m_rows']:.2f} "
            f"({r['wall_s']:.0f} s, cpu {r['cpu_s']:.0f} s) | {r['stop']}")


# ------------------------------------------------------------------------ summaries

def _worst(values) -> float:
    """The largest value; NaN if any is NaN (a figure a pass could not give counts as the worst)."""
    v = list(values)
    return math.nan if not v or any(math.isnan(x) for x in v) else max(v)


def per_route(passes: list[dict]) -> list[dict]:
    """Each route's figures: its worst pass's, figure by figure; ``completed`` only if every pass was."""
    out = []
    for name in sorted({p["route"] for p in passes}):
        ps = [p for p in passes if p["route"] == name]
        row = {k: ps[0][k] for k in ("route", "describe", "rover", "rover_sim")}
        row.update({f: _worst(p[f] for p in ps) for f in FIGURES})
        row.update({f: _worst(p.get(f, math.nan) for p in ps) for f in WINDOW_FIGURES})  # older JSON: none
        row["completed"] = all(p["completed"] for p in ps)
        row["passes"] = len(ps)
        row["stops"] = sorted({p["stop"] for p in ps if not p["completed"]})
        row["missed"] = misses(row)
        out.append(row)
    return out


def misses(row: dict) -> list[str]:
    """The targets a route (or a pass) misses; a figure it could not give (NaN) is a miss."""
    out = [label for f, limit, label in TARGETS if not row[f] <= limit]  # NaN compares False
    if not row["completed"]:
        out.append("stopped early")
    return out


def summarise(routes: list[dict], figures: tuple[str, ...] = FIGURES) -> dict:
    """Worst route and median route, figure by figure, and how many routes missed a target."""
    out: dict = {"routes": len(routes), "routes_missing": sum(bool(r["missed"]) for r in routes),
                 "routes_completed": sum(r["completed"] for r in routes)}
    for f in figures:
        vals = [r[f] for r in routes]
        worst = _worst(vals)
        at = next((r["route"] for r in routes if math.isnan(r[f])), None) if math.isnan(worst) else \
            max(routes, key=lambda r: r[f])["route"]
        finite = [v for v in vals if not math.isnan(v)]
        out[f] = {"worst": worst, "worst_route": at, "median": statistics.median(finite) if finite else math.nan}
    return out


def _f(v: float, digits: int = 3) -> str:
    return "—" if v is None or math.isnan(v) else f"{v:.{digits}f}"


def _config_label(tracker: str, speed_mps: float) -> str:
    return f"{tracker} {speed_mps:.1f} m/s"


def tradeoff_plot(points: list[dict], key: str, file: Path) -> None:
    """Rows MAE against relay switches per metre on rows, median and worst route, one point per value."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for stat, style in (("median", "o-"), ("worst", "s--")):
        x = [p["switches_per_m_rows"][stat] for p in points]
        y = [p["rows_mae_m"][stat] for p in points]
        ax.plot(x, y, style, label=f"{stat} route")
        for p, xi, yi in zip(points, x, y):
            ax.annotate(f"{p['value']:g}", (xi, yi), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.axhline(0.02, color="grey", lw=0.8, ls=":")
    ax.axvline(1.0, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("relay switches per metre on rows")
    ax.set_ylabel("rows MAE (m)")
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    ax.set_title(f"default tracker, {key} at each point; targets dotted", fontsize=10)
    ax.legend()
    fig.tight_layout()
    fig.savefig(file, dpi=100)
    plt.close(fig)


def _route_table(routes: list[dict]) -> list[str]:
    # The overlay in rover_family's order, whether the rows come from a run or from the JSON (written sorted).
    order = {k: i for i, k in enumerate(rover_family(FAMILY_SEED, 1)[0].sim)}
    lines = ["| route | description | rover overlay | rows MAE | rows p95 | turns MAE | exit 5 m | sw/m rows | end (m) "
             "| missed |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in routes:
        overlay = ", ".join(f"{k.split('_')[0] if k != 'pump_deadband_shift_deg' else 'pump'} {v:g}"
                            for k, v in sorted(r["rover_sim"].items(), key=lambda kv: order.get(kv[0], len(order))))
        stop = f" ({'; '.join(r['stops'])})" if r["stops"] else ""
        lines.append(f"| {r['route']} | {r['describe']} | {r['rover']}: {overlay} | {_f(r['rows_mae_m'])} | "
                     f"{_f(r['rows_p95_m'])} | {_f(r['turns_mae_m'])} | {_f(r['exit_max_m'])} | "
                     f"{_f(r['switches_per_m_rows'], 2)} | {_f(r['end_true_m'])} | "
                     f"{', '.join(r['missed']) or 'none'}{stop} |")
    return lines


def _switching_table(results: dict, tracker: str) -> list[str]:
    """Where ``tracker``'s rows switch, per speed: each window's worst route and median, then the routes over 1 per metre."""
    names = (f"first {EXIT_WINDOW_M:g} m after a turn", f"last {ENTRY_WINDOW_M:g} m before a turn", "rest of the rows")
    limit, label = SWITCHING_TARGET
    lines = [f"Relay switches per metre on rows (`{tracker}`), split by where on the row: " + ", ".join(names)
             + ". A route's figure is its worst pass's, window by window.", "",
             "| speed | all rows | " + " | ".join(names) + f" | routes over {limit:g} /m: all rows; " + "; ".join(names) + " |",
             "|---|---|---|---|---|---|"]
    for c in results.values():
        if c["tracker"] != tracker:
            continue
        routes = c["routes"]
        figures = ("switches_per_m_rows",) + WINDOW_FIGURES
        sm = summarise(routes, figures)
        cells = [f"{_f(sm[f]['worst'], 2)} ({sm[f]['worst_route'] or '—'}) / {_f(sm[f]['median'], 2)}" for f in figures]
        over = [f"{r['route']}: {_f(r['switches_per_m_rows'], 2)}; "
                + "; ".join(_f(r[f], 2) for f in WINDOW_FIGURES)
                for r in routes if label in r["missed"]]
        lines.append(f"| {c['speed_mps']:g} m/s | " + " | ".join(cells) + f" | {' / '.join(over) or 'none'} |")
    return lines


#: Why the switching target is missed where only it is, and what would meet it: the analysis of
#: issue 13's notes, written under the figures only when this run's misses are of that kind.
SWITCHING_WHY = (
    "Why: the articulation's valves are on/off. At a turn's ends the joint has to follow a need that "
    "changes by the whole turn's articulation over a few metres of row, and timed pulses follow it as a "
    "staircase, two switches a step; fewer, larger steps leave the joint further behind the need, which "
    "the first metres after a turn pay for in cross-track (every variant tried in issue 13 made the exits "
    "worse or the switching no better). On the rest of the rows what is left is the limit cycle of a dead "
    "band in a loop that integrates articulation into heading. A route with short rows has more of its row "
    "metres in the turns' windows, and a tight turn more articulation to unwind there. What it would take: "
    "valves that can hold a slow rate through a turn's unwinding (a few degrees a second: the need changes "
    "by a few degrees a metre there) and a fast one for the turn itself, such as proportional valves or a "
    "flow-control valve with a bypass, and a law that holds the valve open at the need's rate instead of "
    "stepping (a slower valve alone still steps: issue 13's notes); or a target counted on the rows away "
    "from the turns (above: how the routes stand there). Part of it is the sensing: bench/results/sensing.md "
    "drives the missing routes again steered by the simulator's true position and heading, which takes the "
    "law's corrections of a single-antenna RTK receiver's correlated centimetre out of the count."
)


def _misses_why(results: dict, tracker: str) -> list[str]:
    """Which of ``tracker``'s routes miss, and why where the misses are the switching target's alone.

    Returns
    -------
    list of str : markdown lines; the analysis (``SWITCHING_WHY``) only when every miss is the switching
    target (with how the rows away from the turns, ``switches_per_m_steady``, stand against it).
    """
    limit, label = SWITCHING_TARGET
    configs = [c for c in results.values() if c["tracker"] == tracker]
    missing = [(c, r) for c in configs for r in c["routes"] if r["missed"]]
    if not missing:
        return ["Every route meets every target at every speed."]
    where = "; ".join(f"{c['speed_mps']:g} m/s: " + ", ".join(f"{r['route']} ({', '.join(r['missed'])})"
                                                              for r in c["routes"] if r["missed"])
                      for c in configs if any(r["missed"] for r in c["routes"]))
    lines = [f"Routes missing a target: {where}."]
    if any(r["missed"] != [label] for _, r in missing):
        return lines
    steady = [(r["switches_per_m_steady"], r["route"], c["speed_mps"]) for c in configs for r in c["routes"]]
    worst = max(steady, key=lambda t: -math.inf if math.isnan(t[0]) else t[0])
    over = [t for t in steady if not t[0] <= limit]
    windows = [r[f] for _, r in missing for f in ("switches_per_m_exits", "switches_per_m_entries")]
    away = (f"every route is within it at every speed (worst {_f(worst[0])} /m, {worst[1]} at {worst[2]:g} m/s)"
            if not over else ("one route is" if len(over) == 1 else f"{len(over)} routes are") + " over it, "
            + ", ".join(f"{n} at {v:g} m/s ({_f(x)} /m)" for x, n, v in over))
    lines += ["", f"Every miss is `{label}` alone. Away from the turns (the rest of the rows) {away}; the missing "
              f"routes' turn windows switch {_f(min(windows), 2)}-{_f(max(windows), 2)} /m (first "
              f"{EXIT_WINDOW_M:g} m after and last {ENTRY_WINDOW_M:g} m before a turn).", "", SWITCHING_WHY]
    return lines


def plan(quick: bool = False, profile=None) -> dict:
    """What :func:`run` measures, as plain values (kept in the JSON, so a report can be written again from it)."""
    from teachrepeat.profile import load_profile, section_of

    profile = profile or load_profile()
    section, key, values = TRADEOFF
    seeds, other_seeds = ((21,), ()) if quick else (PASS_SEEDS, OTHER_SPEED_SEEDS)
    sweep_values = values[:: len(values) - 1] if quick else values
    return {"quick": quick, "default": profile.control.tracker, "n_routes": 4 if quick else N_ROUTES,
            "seeds": list(seeds), "other_speed_seeds": list(other_seeds),
            "configs": [[profile.control.tracker, SPEED_MPS, list(seeds)], [COMPARED_TRACKER, SPEED_MPS, list(seeds)]]
            + [[profile.control.tracker, v, list(other_seeds)] for v in OTHER_SPEEDS_MPS if other_seeds],
            "sweep": {"section": section, "key": key, "profile_value": getattr(section_of(profile, section), key),
                      "routes": 2 if quick else TRADEOFF_ROUTES, "seeds": list(TRADEOFF_SEEDS),
                      "points": [[v, [list(t) for t in _as_triples({section: {key: v}}, profile)]]
                                 for v in sweep_values]}}


def _jobs(pl: dict) -> list[PassJob]:
    names = [r.name for r in route_family(FAMILY_SEED, N_ROUTES)[:pl["n_routes"]]]
    jobs = [PassJob(n, tr, v, s) for tr, v, ss in pl["configs"] for n in names for s in ss]
    sw = pl["sweep"]
    jobs += [PassJob(n, pl["default"], SPEED_MPS, s, tuple(map(tuple, t))) for _, t in sw["points"]
             for n in names[:sw["routes"]] for s in sw["seeds"]]
    return sorted(set(jobs))


def run(out_dir: Path, quick: bool = False) -> bool:
    """The route x rover family benchmark of ``make bench``; returns whether every target held.

    ``quick``: 4 routes, 1 seed, 1.2 m/s only, a 2-value trade-off on 2 routes, written as ``families_quick.*``.
    """
    from teachrepeat.profile import load_profile

    t0 = time.monotonic()
    profile = load_profile()
    pl = plan(quick, profile)
    jobs = _jobs(pl)
    n = workers()
    print(f"bench families: {len(jobs)} passes on {pl['n_routes']} routes, {n} workers", flush=True)
    with tempfile.TemporaryDirectory(prefix="tr-family-") as tmp:
        passes = measure(jobs, Path(tmp), pl["n_routes"], pl["seeds"][0], FAMILY_SEED, n, profile=profile)
    return report(out_dir, pl, passes, time.monotonic() - t0, n_workers=n)


def _overrides_of(p: dict) -> tuple:
    return tuple(sorted((section, k, v) for section, t in p["overrides"].items() for k, v in t.items()))


def report(out_dir: Path, pl: dict, passes: list[dict], wall_s: float, measured_on: str | None = None,
           n_workers: int = 1) -> bool:
    """Write families.md, .json and the trade-off PNG (``families_quick.*`` for a quick plan); True if all held.

    ``measured_on``: what the passes ran on, when they did not run here and now (``--render``).
    """
    from bench.common import machine, write_results

    default, seeds, other_seeds, n_routes = pl["default"], pl["seeds"], pl["other_speed_seeds"], pl["n_routes"]
    results: dict = {}
    for tr, v, ss in pl["configs"]:
        ps = [p for p in passes if p["tracker"] == tr and p["speed_mps"] == v and not p["overrides"]]
        routes = per_route(ps)
        results[_config_label(tr, v)] = {"tracker": tr, "speed_mps": v, "seeds": list(ss), "routes": routes,
                                         "summary": summarise(routes)}
    d, pp = results[_config_label(default, SPEED_MPS)]["summary"], results[_config_label(COMPARED_TRACKER, SPEED_MPS)]["summary"]
    ratio = {f: d[f]["median"] / pp[f]["median"] if pp[f]["median"] > 0 else math.nan
             for f in ("rows_mae_m", "turns_mae_m")}
    default_ok = all(not r["missed"] for c in results.values() if c["tracker"] == default for r in c["routes"])
    ok = default_ok and all(x <= 0.5 for x in ratio.values())

    sw = pl["sweep"]
    section, key = sw["section"], sw["key"]
    sweep_names = {r.name for r in route_family(FAMILY_SEED, N_ROUTES)[:sw["routes"]]}
    points = []
    for value, triples in sw["points"]:
        want = tuple(map(tuple, triples))
        ps = [p for p in passes if p["tracker"] == default and p["speed_mps"] == SPEED_MPS and p["seed"] in sw["seeds"]
              and p["route"] in sweep_names and _overrides_of(p) == want]
        sm = summarise(per_route(ps))
        points.append({"value": value, "routes": sm["routes"], "routes_missing": sm["routes_missing"],
                       **{f: {"median": sm[f]["median"], "worst": sm[f]["worst"]} for f in FIGURES}})
    stem = "families_quick" if pl["quick"] else "families"
    plot = out_dir / f"{stem}_tradeoff.png"
    tradeoff_plot(points, f"[{section}] {key}", plot)

    def missed_counts(routes):
        counts: dict[str, int] = {}
        for r in routes:
            for m in r["missed"]:
                counts[m] = counts.get(m, 0) + 1
        return ", ".join(f"{m}: {k}" for m, k in counts.items())

    measured_on = measured_on or machine()
    command = "python -m bench.families --quick" if pl["quick"] else "python -m bench families"
    md = ["# Route x rover family benchmark (issue 13)", "",
          f"Measured on: {measured_on}. Written by `{command}`"
          + ("" if pl["quick"] else " (part of `make bench`)")
          + f" (CPU {sum(p.get('cpu_s', 0.0) for p in passes) / 60:.0f} min over {len(passes)} passes).", "",
          f"{n_routes} routes of `route_family({FAMILY_SEED})`, route *i* driven by rover *i* of "
          f"`rover_family({FAMILY_SEED})` (a `[sim]` overlay: the profile the host uses stays nominal). Each route "
          f"taught once (seed {seeds[0]}, nominal rover) and splined by `spline`; passes with seeds "
          f"{', '.join(map(str, seeds))} at {SPEED_MPS} m/s for `{default}` (the default) and `{COMPARED_TRACKER}`"
          + (f", and for `{default}` at {' and '.join(f'{v}' for v in OTHER_SPEEDS_MPS)} m/s with seed(s) "
             f"{', '.join(map(str, other_seeds))}"
             + (" only (CPU time, see the timing line). " if len(other_seeds) < len(seeds) else ". ") if other_seeds
             else " (no other speeds in --quick). ")
          + "True cross-track error at the reference point. A route's figure is its worst pass's; a pass that "
          "stopped early is a miss (and a figure it could not give, shown —, counts as the worst). "
          f"Exit 5 m: largest error in the first {EXIT_WINDOW_M:g} m of a row after a turn. End: the true pose's "
          "distance to the path's end at the last logged row. Switches: growth of the controller's cumulative "
          "`relay_switches` on rows over the arc length driven on rows.", ""]
    verdict = ("all targets met" if ok else "targets NOT met: " + "; ".join(
        [f"{label}: {c['summary']['routes_missing']} of {c['summary']['routes']} routes miss ({missed_counts(c['routes'])})"
         for label, c in results.items() if c["tracker"] == default and c["summary"]["routes_missing"]]
        + [f"{default} / {COMPARED_TRACKER} on {f.split('_')[0]} {_f(ratio[f], 2)} > 0.5" for f in ratio
           if not ratio[f] <= 0.5]))
    md += [f"**Verdict ({default}): {verdict}.**", "", "## Worst route and median route", "",
           "Each cell: worst (route) / median. Targets (issue 13, every route): "
           + "; ".join(label for _, _, label in TARGETS) + "; every pass completed.", "",
           "| tracker, speed | " + " | ".join(label for _, _, label in TARGETS) + " | routes completed | routes missing a target |",
           "|---|" + "---|" * (len(TARGETS) + 2)]
    for label, c in results.items():
        sm = c["summary"]
        cells = [f"**{_f(sm[f]['worst'], 2 if f.startswith('switch') else 3)}** ({sm[f]['worst_route'] or '—'}) / "
                 f"{_f(sm[f]['median'], 2 if f.startswith('switch') else 3)}" for f in FIGURES]
        md.append(f"| {label} | " + " | ".join(cells) + f" | {sm['routes_completed']} of {sm['routes']} | "
                  f"{sm['routes_missing']} of {sm['routes']} |")
    md += ["", f"`{default}` against `{COMPARED_TRACKER}` at {SPEED_MPS} m/s (median route; target <= 0.5): rows "
           f"{_f(d['rows_mae_m']['median'])} / {_f(pp['rows_mae_m']['median'])} = {_f(ratio['rows_mae_m'], 2)}, "
           f"turns {_f(d['turns_mae_m']['median'])} / {_f(pp['turns_mae_m']['median'])} = {_f(ratio['turns_mae_m'], 2)}"
           f" (`{COMPARED_TRACKER}`'s passes that stopped early count with the part they drove).",
           "", "## Where the rows switch", ""] + _switching_table(results, default) + [
           "", "## Why routes miss", ""] + _misses_why(results, default) + [
           "", f"## Trade-off: rows MAE against relay switches, `[{section}] {key}` swept", "",
           f"`{default}` at {SPEED_MPS} m/s, routes 1-{sw['routes']}, seed(s) {', '.join(map(str, sw['seeds']))}; "
           f"the profile's value is {sw['profile_value']:g} (its passes are the ones above).", "",
           f"![rows MAE against switches per metre]({plot.name})", "",
           f"| {key} | rows MAE median / worst (m) | switches per m on rows median / worst | turns MAE median / worst "
           "| exit 5 m median / worst | routes missing a target |", "|---|---|---|---|---|---|"]
    for p in points:
        md.append(f"| {p['value']:g} | {_f(p['rows_mae_m']['median'])} / {_f(p['rows_mae_m']['worst'])} | "
                  f"{_f(p['switches_per_m_rows']['median'], 2)} / {_f(p['switches_per_m_rows']['worst'], 2)} | "
                  f"{_f(p['turns_mae_m']['median'])} / {_f(p['turns_mae_m']['worst'])} | "
                  f"{_f(p['exit_max_m']['median'])} / {_f(p['exit_max_m']['worst'])} | "
                  f"{p['routes_missing']} of {p['routes']} |")
    for label, c in results.items():
        md += ["", f"## Per route: {label} (seeds {', '.join(map(str, c['seeds']))})", ""] + _route_table(c["routes"])
    data = {"measured_on": measured_on, "family_seed": FAMILY_SEED,
            "plan": pl, "targets": {f: limit for f, limit, _ in TARGETS}, "verdict": verdict, "ok": ok,
            "default_over_paper": ratio, "results": results,
            "tradeoff": {"section": section, "key": key, "points": points}, "passes": passes}
    write_results(out_dir, stem, "\n".join(md) + "\n", data, wall_s=wall_s, n_workers=n_workers)
    return ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.families")
    ap.add_argument("--quick", action="store_true",
                    help="the benchmark on 4 routes, 1 seed, 1.2 m/s: bench/results/families_quick.*")
    ap.add_argument("--routes", type=int, default=3)
    ap.add_argument("--seeds", type=int, nargs="+", default=[21])
    ap.add_argument("--speed", type=float, default=1.2)
    add_workers_argument(ap)
    ap.add_argument("--render", type=Path, metavar="JSON",
                    help="write the md and the plot again from a families.json, without running a pass")
    args = ap.parse_args(argv)
    set_workers(args.workers)
    if args.render:
        import json

        data = json.loads(args.render.read_text(encoding="utf-8"))
        # A JSON written before the plan was kept in it: the plan is the constants' (this module's).
        pl = data.get("plan") or plan(quick=args.render.stem.endswith("_quick"))
        report(args.render.parent, pl, data["passes"], data["wall_time_s"], data["measured_on"], data.get("workers", 2))
        return 0
    if args.quick:
        # Not bench/results/: a slice is for a person at the terminal, the results are the full run's.
        out = Path(__file__).resolve().parent / "work"
        out.mkdir(exist_ok=True)
        ok = run(out, quick=True)
        print(f"bench families --quick: {'all targets met' if ok else 'some targets NOT met'}; see {out / 'families_quick.md'}")
        return 0
    passes = run_slice(args.routes, tuple(args.seeds), args.speed, workers=workers(), progress=True)
    for tracker in dict.fromkeys(p["tracker"] for p in passes):
        for r in per_route([p for p in passes if p["tracker"] == tracker]):
            print(f"{tracker:8s} {r['route']}: missed {', '.join(r['missed']) or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
