"""Route and rover families for the tracking benchmark (issue 13, item 1), and a runner for a slice of them.

A *route family*: seeded fields of three rows joined by two U-turns, varied in
row length (10-80 m), row spacing (2.5-10 m), turn radius (the rover's minimum
to 8 m), turn shape (semicircle, light bulb, omega), turn direction, straight,
contour (radius >= 15 m) and S-shaped rows, any heading, either hemisphere.
Each is taught by the scripted person and splined by the product's `spline`.

A *rover family*: the simulated rover's ``[sim]`` articulation rate (15-35
deg/s), valve delay (0.1-0.4 s) and slip, as a ``--sim-scenario`` overlay, while
the profile the tracker and the estimator use stays nominal: every real rover
differs from its profile. (The swashplate deadband is one table shared by the
profile and the simulated pump, so it cannot differ yet: see the report.)

    python -m bench.families --routes 3 --seeds 21 --speed 1.2    # a short slice
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: The rover's tightest front-axle radius (Eq. 7 at 45 degrees, l1 = l2 = 0.91 m) is 2.20 m;
#: the scripted person turns at a little more, as a driver at full lock does.
MIN_TURN_RADIUS_M = 2.3
MAX_TURN_RADIUS_M = 8.0


@dataclass(frozen=True)
class RouteSpec:
    """One field of the family: where, which way, and its parts (see :func:`teachrepeat.sim.routes.field_route_latlon`)."""

    name: str
    lat_deg: float
    lon_deg: float
    heading_rad: float
    parts: tuple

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
    out = []
    for i in range(n):
        out.append(RoverSpec(f"rover-{i + 1:02d}", {
            "articulation_rate_dps": round(float(rng.uniform(15.0, 35.0)), 1),
            "valve_delay_s": round(float(rng.uniform(0.1, 0.4)), 3),
            "slip_base_frac": round(float(rng.uniform(0.01, 0.06)), 3),
            "turn_understeer_frac_per_rad": round(float(rng.uniform(0.15, 0.45)), 3),
            "side_slip_deg_per_rad": round(float(rng.uniform(1.5, 4.5)), 2),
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


def pass_figures(log_file: str, path, completed: bool, end_distance_m: float, exit_m: float = 5.0) -> PassFigures:
    """The issue's figures for one pass, from the true pose in the run log."""
    from teachrepeat.logs import read_table
    from teachrepeat.path import project_many

    t = read_table(log_file)
    s, ct, seg = project_many(path, t.floats("true_easting_m"), t.floats("true_northing_m"))
    err = np.abs(ct)
    rows = np.array([g.startswith("row") for g in seg])
    turns = np.array([g.startswith("turn") for g in seg])
    exits = np.zeros(len(s), dtype=bool)
    for label, a, b in path.segment_spans():
        if label.startswith("turn"):
            end = path.s_m[b]
            exits |= rows & (s >= end) & (s <= end + exit_m)
    sw = t.floats("relay_switches")
    dsw = np.r_[0.0, np.diff(sw)]
    ds = np.r_[0.0, np.abs(np.diff(s))]
    ok = ~np.isnan(dsw) & ~np.isnan(ds)
    row_dist = float(np.sum(ds[rows & ok]))
    row_sw = float(np.sum(dsw[rows & ok]))

    def stat(mask, f):
        e = err[mask & ~np.isnan(err)]
        return float(f(e)) if e.size else math.nan

    return PassFigures(completed, end_distance_m, stat(rows, np.mean), stat(rows, lambda e: np.percentile(e, 95)),
                       stat(turns, np.mean), stat(exits, np.max), row_sw / row_dist if row_dist > 0 else math.nan)


def run_slice(n_routes: int, seeds: tuple[int, ...], speed_mps: float, trackers=("preview", "paper"),
              work: Path | None = None, family_seed: int = 2024) -> list[dict]:
    """Teach each of the first ``n_routes`` routes, pair it with a rover, and run each tracker once per seed."""
    import tempfile

    from teachrepeat.profile import load_profile
    from teachrepeat.runtime import services
    from teachrepeat.runtime.options import PassOptions, SimOptions, TeachOptions
    from teachrepeat.sim.rig import sim_repeat_rig, sim_teach_rig, start_on_path

    profile = load_profile()
    work = Path(work or tempfile.mkdtemp(prefix="tr-family-"))
    routes = route_family(family_seed, max(n_routes, 20))[:n_routes]
    rovers = rover_family(family_seed, len(routes))
    out = []
    for route, rover in zip(routes, rovers):
        rf = write_route_file(route, work / f"{route.name}.csv")
        wp, pf = work / f"{route.name}_wp.csv", work / f"{route.name}_path.csv"
        with sim_teach_rig(profile, SimOptions(seeds[0], route_file=rf)) as rig:
            services.record(profile, TeachOptions(str(wp), force=True), rig)
        services.spline(profile, str(wp), str(pf), 0.1, 0.02, force=True)
        scen = write_scenario(rover, work / f"{rover.name}.toml")
        taught = services.load_pass_path(str(pf))
        for tracker in trackers:
            for seed in seeds:
                log = work / f"{route.name}_{tracker}_{seed}.csv"
                with sim_repeat_rig(profile, start_on_path(taught), taught.zone, SimOptions(seed, scen)) as rig:
                    s = services.repeat(profile, taught, PassOptions(str(pf), str(log), tracker, speed_mps=speed_mps,
                                                                     force=True), rig)
                f = pass_figures(str(log), taught.path, s.completed, s.distance_to_end_m)
                out.append({"route": route.name, "describe": route.describe(), "rover": rover.name, "rover_sim": rover.sim,
                            "tracker": tracker, "seed": seed, "speed_mps": speed_mps, "stop": s.stop_reason,
                            **f.__dict__})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.families")
    ap.add_argument("--routes", type=int, default=3)
    ap.add_argument("--seeds", type=int, nargs="+", default=[21])
    ap.add_argument("--speed", type=float, default=1.2)
    args = ap.parse_args(argv)
    for r in run_slice(args.routes, tuple(args.seeds), args.speed):
        print(f"{r['route']} {r['rover']} {r['tracker']:8s} seed {r['seed']} done={r['completed']} "
              f"end {r['end_distance_m']:.3f} rows {r['rows_mae_m']:.3f}/p95 {r['rows_p95_m']:.3f} "
              f"turns {r['turns_mae_m']:.3f} exit5m {r['exit_max_m']:.3f} sw/m {r['switches_per_m_rows']:.2f} "
              f"| {r['describe']} | {r['rover_sim']} | {r['stop']}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
