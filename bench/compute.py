"""What the product costs to run (issue 31): each figure against its target, beside the one issue 31 measured.

``python -m bench compute`` (part of ``make bench``) writes bench/results/compute.md and .json:

* start-up: wall time from starting ``teachrepeat repeat --sim`` to its first log row (the first
  control tick; the row is written unbuffered as the tick ends), and ``teachrepeat repeat --help``;
* memory: the resident set of one ``teachrepeat repeat --sim`` process over a 2-hour simulated pass
  (30 rows of the 10 km field of bench/faults.py, 7.5 km: ~2.1 h at 1.2 m/s), sampled every few
  minutes of simulated time: its peak and its growth per hour after the first minutes. A resident
  set is not changed by load, so ``python -m bench`` runs it in its pool beside the other benches
  (:func:`memory_job`); the timing figures need an idle machine and run alone at the end;
* ``teachrepeat spline`` at 1e3, 1e4 and 1e5 waypoints (a synthetic serpentine, 0.24 m apart);
* the loop's CPU per tick and the simulator's speed, from ``bench.loop_cost.measure()`` when that
  module is there (branch ``speedcore``), else a row that says it is missing;
* ``python -m bench``'s wall time all in (bench/results/bench.json, which that run writes; the figure
  of this run when ``python -m bench`` runs this bench), the families bench's and ``make test``'s
  wall times, from the files and commands that measure them.

``python -m bench.compute --quick`` runs a slice (3 start-ups, a 1 km field, spline at 1e3 and 1e4)
into bench/work/compute_quick.*, not bench/results/.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.common import jsonable, machine, teach, write_results

EXE = Path(sys.executable).parent / "teachrepeat"
RESULTS = Path(__file__).resolve().parent / "results"
#: Issue 31's figures on this machine kind (2 cores, idle) before the work: (key, figure, unit).
BEFORE = {
    "loop_ms_per_tick": (1.70, "ms"), "sim_ms_per_tick": (0.53, "ms"), "sim_speed_x_realtime": (9.5, "x"),
    "startup_to_first_tick_s": (1.69, "s"), "startup_cpu_s": (math.nan, "s"), "repeat_help_s": (0.28, "s"),
    "peak_rss_mib": (138.0, "MiB"),
    "rss_growth_mib_per_h": (26.0, "MiB/h"), "spline_1e5_s": (21.5, "s"), "bench_min": (math.nan, "min"),
    "families_min": (45.0, "min"), "make_test_min": (5.5, "min"),
}
#: Issue 31's targets: (key, largest allowed, or smallest for a speed), the words of the target.
TARGETS = {
    "loop_ms_per_tick": (0.35, "<= 0.35 ms"), "sim_speed_x_realtime": (40.0, ">= 40x"),
    "startup_to_first_tick_s": (0.8, "<= 0.8 s"), "peak_rss_mib": (90.0, "<= 90 MiB"),
    "rss_growth_mib_per_h": (2.0, "flat (<= 2 MiB/h)"), "spline_1e5_s": (4.0, "<= 4 s"),
    "bench_min": (20.0, "<= 20 min on 2 cores"),
}
#: The long pass: rows, row length (m), spacing (m) of bench/faults.py's long_field: 30 of its 40 rows, ~2.1 h
#: at 1.2 m/s, the 2-hour pass issue 31 asks RSS to be flat over (all 40, 2.7 h, took 50 s more of a core).
LONG_FIELD = (30, 250.0, 6.0)
QUICK_FIELD = (4, 250.0, 6.0)


def serpentine_waypoints(file: Path, n: int, step_m: float = 0.24, row_m: float = 100.0, spacing_m: float = 6.0,
                         seed: int = 1) -> Path:
    """A waypoint file of ``n`` rows: rows ``row_m`` long joined by semicircles, a fix every ``step_m``, 1 cm of noise."""
    from teachrepeat.geo import UtmZone
    from teachrepeat.logs import WAYPOINT_COLUMNS, WAYPOINT_UNITS
    from teachrepeat.sim.routes import route_to_latlon

    rng = np.random.default_rng(seed)
    r = spacing_m / 2.0
    xs: list[float] = []
    ys: list[float] = []
    i = 0
    while len(xs) < n:
        up = i % 2 == 0
        y = np.arange(0.0, row_m, step_m) if up else np.arange(row_m, 0.0, -step_m)
        xs += [i * spacing_m] * len(y)
        ys += list(y)
        a = np.arange(step_m / r, math.pi, step_m / r)
        cy = row_m if up else 0.0
        xs += list(i * spacing_m + r - r * np.cos(a))
        ys += list(cy + r * np.sin(a) if up else cy - r * np.sin(a))
        i += 1
    e = 259500.0 + np.array(xs[:n]) + rng.normal(0.0, 0.01, n)
    north = 3484800.0 + np.array(ys[:n]) + rng.normal(0.0, 0.01, n)
    lat, lon = route_to_latlon(UtmZone(17, "N"), e, north)
    with open(file, "w", encoding="utf-8") as f:
        f.write(f"# teachrepeat waypoints v1\n# utm_zone: 17N\n# source: bench/compute.py serpentine_waypoints({n})\n"
                f"# units: {WAYPOINT_UNITS}\n" + ",".join(WAYPOINT_COLUMNS) + "\n")
        for k in range(n):
            t = 0.2 * k
            hhmmss = f"{14 + int(t // 3600):02d}{int(t % 3600 // 60):02d}{t % 60:05.2f}"
            f.write(f"{hhmmss},{lat[k]:.9f},{lon[k]:.9f},110.0,4,16,0.6,{e[k]:.4f},{north[k]:.4f},1.2,0.0\n")
    return file


def _data_rows(file: Path) -> int:
    try:
        text = file.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return 0
    lines = [x for x in text.splitlines() if x and not x.startswith("#")]
    return max(0, len(lines) - 1)  # the column row


def _cpu_s(pid: int) -> float:
    """The process's user + system CPU so far, s (/proc/PID/stat)."""
    with open(f"/proc/{pid}/stat", encoding="ascii") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime: fields 14, 15 of stat


def startup_s(path_file: str, work: Path, runs: int, cpu: list | None = None) -> list[float]:
    """Wall seconds from starting ``repeat --sim`` to its first log row, ``runs`` times (after a warm-up run).

    ``cpu``, if given, gets the process's CPU seconds at that row: on a loaded machine the wall time
    counts the other processes too, the CPU time does not.
    """
    out = []
    for i in range(runs + 1):
        log = work / f"startup_{i}.csv"
        log.unlink(missing_ok=True)
        t0 = time.perf_counter()
        proc = subprocess.Popen([str(EXE), "repeat", "--sim", "--seed", "1", "--path", path_file, "--log", str(log)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            while _data_rows(log) < 1:
                if proc.poll() is not None:
                    raise RuntimeError(f"repeat --sim ended (exit {proc.returncode}) before its first row")
                time.sleep(0.002)  # polling the file for the row: the event itself, 2 ms resolution
            dt = time.perf_counter() - t0
            used = _cpu_s(proc.pid)
        finally:
            proc.terminate()  # the pass stops on SIGTERM as on the rover; only its start is timed
            proc.wait(timeout=60)
        if i:
            out.append(dt)
            if cpu is not None:
                cpu.append(used)
    return out


def _rss_mib(pid: int) -> float:
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return math.nan


def _last_t_s(log: Path) -> float:
    """The pass time of the log's last whole row, s (NaN before the first)."""
    try:
        with open(log, "rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - 4096))
            lines = f.read().decode("utf-8", errors="replace").splitlines()
    except OSError:
        return math.nan
    for line in reversed(lines[:-1] if lines else []):  # the last line may be half written
        cell = line.split(",", 1)[0]
        try:
            return float(cell)
        except ValueError:
            continue
    return math.nan


def memory_over_pass(work: Path, field: tuple, every_s: float) -> dict:
    """RSS of one ``repeat --sim`` over the long field, sampled every ``every_s`` of simulated time."""
    from bench.faults import long_field

    path_file = long_field(work, *field)
    log = work / "long_pass.csv"
    log.unlink(missing_ok=True)
    t0 = time.monotonic()
    proc = subprocess.Popen([str(EXE), "repeat", "--sim", "--seed", "1", "--path", path_file, "--log", str(log)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    samples: list[tuple[float, float]] = []  # (pass time s, RSS MiB)
    peak = 0.0
    try:
        while proc.poll() is None:
            try:
                rss = _rss_mib(proc.pid)
            except OSError:
                break
            peak = max(peak, rss)
            t = _last_t_s(log)
            if math.isfinite(t) and (not samples or t >= samples[-1][0] + every_s):
                samples.append((t, rss))
            time.sleep(0.5)  # a sample every half second of wall time: minutes of simulated time apart
    finally:
        if proc.poll() is None:
            proc.terminate()
        proc.wait(timeout=60)
    # Growth after the first tenth of the pass (imports and the first allocations are done by then)
    later = [(t, m) for t, m in samples if t >= 0.1 * samples[-1][0]] if samples else []
    slope = float(np.polyfit([t / 3600.0 for t, _ in later], [m for _, m in later], 1)[0]) if len(later) >= 3 else math.nan
    return {"field": list(field), "exit": proc.returncode, "pass_s": samples[-1][0] if samples else math.nan,
            "wall_s": time.monotonic() - t0, "peak_rss_mib": peak, "rss_growth_mib_per_h": slope,
            "samples": [{"t_s": round(t, 1), "rss_mib": round(m, 1)} for t, m in samples]}


def spline_s(work: Path, n: int) -> dict:
    """Wall and CPU seconds of ``teachrepeat spline`` on ``n`` synthetic waypoints."""
    wp = serpentine_waypoints(work / f"wp_{n}.csv", n)
    out = work / f"path_{n}.csv"
    out.unlink(missing_ok=True)
    before = os.times()
    t0 = time.perf_counter()
    r = subprocess.run([str(EXE), "spline", str(wp), "--out", str(out)], capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - t0
    after = os.times()
    if r.returncode != 0:
        raise RuntimeError(f"spline of {n} waypoints failed (exit {r.returncode}): {r.stderr.strip()[-300:]}")
    cpu = (after.children_user - before.children_user) + (after.children_system - before.children_system)
    return {"waypoints": n, "wall_s": wall, "cpu_s": cpu, "path_rows": _data_rows(out)}


def loop_cost(quick: bool) -> dict | None:
    """``bench.loop_cost.measure(quick)`` (branch speedcore) when the module is there, else None."""
    if importlib.util.find_spec("bench.loop_cost") is None:
        return None
    return dict(importlib.import_module("bench.loop_cost").measure(quick=quick))


def families_min() -> tuple[float, str]:
    """The last whole families run's wall time, min, and what it says it ran on (bench/results/families.json)."""
    try:
        d = json.loads((RESULTS / "families.json").read_text(encoding="utf-8"))
        shared = (" (run side by side with the other benches in python -m bench's one pool: the figure is its span "
                  "in that run, not what it takes alone; bench/results/bench.md gives its CPU)") if d.get("pool_shared") else ""
        return float(d["wall_time_s"]) / 60.0, f"{d.get('workers', '?')} workers, {d.get('measured_on', '?')}{shared}"
    except (OSError, KeyError, ValueError):
        return math.nan, "bench/results/families.json missing"


def bench_min() -> tuple[float, str]:
    """The last whole ``python -m bench`` run's wall time all in, min, and what it ran on (bench/results/bench.json)."""
    try:
        d = json.loads((RESULTS / "bench.json").read_text(encoding="utf-8"))
        return float(d["wall_time_s"]) / 60.0, f"{d['workers']} workers on {d['cores']} cores, {d['measured_on']}"
    except (OSError, KeyError, ValueError, TypeError):
        return math.nan, "bench/results/bench.json missing (written by a whole `python -m bench`)"


def memory_job(quick: bool = False, beside: bool = False) -> dict:
    """:func:`memory_over_pass` on :data:`LONG_FIELD` (:data:`QUICK_FIELD` with ``quick``) in a folder of its own:
    a job for the benches' pool (``python -m bench`` runs it beside the other benches, ``beside``: RSS is not
    changed by load)."""
    with tempfile.TemporaryDirectory(prefix="tr-compute-memory-") as tmp:
        mem = memory_over_pass(Path(tmp), QUICK_FIELD if quick else LONG_FIELD, 60.0 if quick else 300.0)
    return {**mem, "beside_other_benches": beside}


def measure(quick: bool = False, memory: dict | None = None) -> dict:
    """Every figure of :data:`BEFORE` this machine can give now, by key (NaN where not measured).

    ``memory``: :func:`memory_job`'s result when it ran already (beside other benches); None: run here.
    The rest is timed and wants the machine to itself.
    """
    from teachrepeat.profile import load_profile

    from bench.cli_timing import time_help

    mem = memory if memory is not None else memory_job(quick)
    with tempfile.TemporaryDirectory(prefix="tr-compute-") as tmp:
        work = Path(tmp)
        path_file = teach(load_profile(), 1, work)
        start_cpu: list[float] = []
        starts = startup_s(path_file, work, 3 if quick else 7, start_cpu)
        help_s = time_help(runs=3 if quick else 9, args=("repeat", "--help"))
        splines = [spline_s(work, n) for n in ((1000, 10000) if quick else (1000, 10000, 100000))]
    lc = loop_cost(quick)
    fam, fam_on = families_min()
    figures = {"startup_to_first_tick_s": statistics.median(starts), "repeat_help_s": statistics.median(help_s),
               "peak_rss_mib": mem["peak_rss_mib"], "rss_growth_mib_per_h": mem["rss_growth_mib_per_h"],
               "spline_1e5_s": next((s["wall_s"] for s in splines if s["waypoints"] == 100000), math.nan),
               "families_min": fam, "make_test_min": math.nan, "bench_min": math.nan}
    for key in ("loop_ms_per_tick", "sim_ms_per_tick", "sim_speed_x_realtime"):
        figures[key] = float(lc[key]) if lc and key in lc else math.nan
    figures["startup_cpu_s"] = statistics.median(start_cpu)
    return {"figures": figures, "startups_s": starts, "startups_cpu_s": start_cpu, "repeat_help_runs_s": help_s, "memory": mem,
            "splines": splines, "loop_cost": lc, "families_on": fam_on, "bench_on": ""}


COMMANDS = {
    "loop_ms_per_tick": "`python -m bench.loop_cost`", "sim_ms_per_tick": "`python -m bench.loop_cost`",
    "sim_speed_x_realtime": "`python -m bench.loop_cost`",
    "startup_to_first_tick_s": "`python -m bench compute` (`repeat --sim` to its first log row, median)",
    "startup_cpu_s": "`python -m bench compute` (the process's CPU at its first log row, /proc)",
    "repeat_help_s": "`python -m bench compute` (median of fresh runs)",
    "peak_rss_mib": "`python -m bench compute` (VmRSS of one `repeat --sim` on 30 rows of the 10 km field)",
    "rss_growth_mib_per_h": "`python -m bench compute` (slope of VmRSS against pass time)",
    "spline_1e5_s": "`python -m bench compute` (`teachrepeat spline` wall time)",
    "bench_min": "`python -m bench` (`make bench`; bench/results/bench.md)",
    "families_min": "`python -m bench families` (its json's wall time)", "make_test_min": "`time make test`",
}
NAMES = {
    "loop_ms_per_tick": "the loop's CPU per 50 Hz tick", "sim_ms_per_tick": "the simulator's CPU per tick",
    "sim_speed_x_realtime": "simulated pass speed (per core)", "startup_to_first_tick_s": "start-up to the first control tick",
    "startup_cpu_s": "its CPU time (what load does not change)", "repeat_help_s": "`repeat --help`",
    "peak_rss_mib": "peak RSS over a 2-hour pass",
    "rss_growth_mib_per_h": "RSS growth over a 2-hour pass", "spline_1e5_s": "spline of 1e5 waypoints",
    "bench_min": "`make bench`, all in", "families_min": "`python -m bench families`",
    "make_test_min": "`make test` (idle)",
}


def _cell(key: str, value: float, lc_missing: bool) -> str:
    if key in ("loop_ms_per_tick", "sim_ms_per_tick", "sim_speed_x_realtime") and lc_missing:
        return "not measured: bench/loop_cost.py missing"
    if key == "make_test_min":
        return "not measured by this bench: `time make test` on an idle machine"
    if not math.isfinite(value):
        return "not measured"
    return f"{value:.2f} {BEFORE[key][1]}" if key != "sim_speed_x_realtime" else f"{value:.1f}x"


def holds(key: str, value: float) -> bool | None:
    """Whether the figure meets its target (None: no target, or not measured)."""
    if key not in TARGETS or not math.isfinite(value):
        return None
    limit = TARGETS[key][0]
    return value >= limit if key == "sim_speed_x_realtime" else value <= limit


def report(out_dir: Path, name: str, res: dict, wall_s: float, quick: bool) -> bool:
    f = res["figures"]
    lc_missing = res["loop_cost"] is None
    verdicts = {k: holds(k, v) for k, v in f.items()}
    command = "python -m bench.compute --quick" if quick else "python -m bench compute"
    md = ["# Compute: what a pass, a start-up and a spline cost (issue 31)", "",
          f"Measured on: {machine()}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at the end. "
          f"Written by `{command}`" + ("" if quick else " (part of `make bench`)") + ". Before: issue 31's figures "
          "on this machine kind (2 cores, idle), before the work.", "",
          "| figure | now | target | holds | before (issue 31) | measured by |", "|---|---|---|---|---|---|"]
    for key in BEFORE:
        v = f.get(key, math.nan)
        ok = verdicts[key]
        before, unit = BEFORE[key]
        md.append(f"| {NAMES[key]} | {_cell(key, v, lc_missing)} | {TARGETS[key][1] if key in TARGETS else '—'} | "
                  f"{'—' if ok is None else ('yes' if ok else '**no**')} | "
                  f"{'9-10x' if key == 'sim_speed_x_realtime' else ('—' if math.isnan(before) else f'{before:g} {unit}')} | "
                  f"{COMMANDS[key]} |")
    mem = res["memory"]
    md += ["", f"## Memory over a {mem['pass_s'] / 3600.0:.1f}-hour pass", "",
           f"One `teachrepeat repeat --sim --seed 1` on the field of `bench.faults.long_field` ({mem['field'][0]} rows of "
           f"{mem['field'][1]:g} m, {mem['field'][2]:g} m apart"
           + (": 30 of the 10 km field's 40, ~2 h of driving, the 2-hour pass issue 31 asks for; the path "
              "held is a quarter shorter than the 10 km one" if tuple(mem["field"]) == LONG_FIELD else "")
           + f"), exit {mem['exit']}, {mem['wall_s']:.0f} s of wall time; "
           "VmRSS from /proc against the pass time of the log's last row. Growth: the slope of a line through the "
           "samples after the first tenth of the pass."
           + (" Run beside the other benches of `python -m bench`, in its pool: a resident set is not changed "
              "by load, its wall time is." if mem.get("beside_other_benches") else ""), "",
           "| pass time (min) | RSS (MiB) |", "|---|---|"]
    md += [f"| {s['t_s'] / 60.0:.0f} | {s['rss_mib']:.1f} |" for s in mem["samples"]]
    md += ["", "## spline", "", "`teachrepeat spline` on `serpentine_waypoints(n)` (rows of 100 m, 0.24 m between fixes, "
           "1 cm of noise), wall and CPU time of the process.", "",
           "| waypoints | path rows | wall (s) | CPU (s) | CPU per 1000 waypoints (s) |", "|---|---|---|---|---|"]
    md += [f"| {s['waypoints']} | {s['path_rows']} | {s['wall_s']:.2f} | {s['cpu_s']:.2f} | "
           f"{1000.0 * s['cpu_s'] / s['waypoints']:.3f} |" for s in res["splines"]]
    md += ["", "## Start-up", "", f"`repeat --sim` to its first log row, {len(res['startups_s'])} runs after a warm-up: "
           + ", ".join(f"{x:.3f}" for x in res["startups_s"]) + " s (CPU "
           + ", ".join(f"{x:.2f}" for x in res.get("startups_cpu_s", [])) + " s); `repeat --help`: "
           + ", ".join(f"{x:.3f}" for x in res["repeat_help_runs_s"]) + " s.", ""]
    if res["loop_cost"] is not None:
        md += ["## The loop per part (`bench.loop_cost.measure()`)", "", "| key | value |", "|---|---|"]
        md += [f"| {k} | {v:.4g} |" for k, v in sorted(res["loop_cost"].items())]
        md.append("")
    md.append(f"The families figure is its json's: {res['families_on']}. The `make bench` figure: "
              f"{res.get('bench_on') or 'not measured'}.")
    ok = all(v is not False for v in verdicts.values())
    data = {"measured_on": machine(), "quick": quick, "before": {k: v[0] for k, v in BEFORE.items()},
            "targets": {k: v[0] for k, v in TARGETS.items()}, "holds": verdicts, "ok": ok,
            **{k: v for k, v in res.items()}}
    write_results(out_dir, name, "\n".join(md) + "\n", jsonable(data), wall_s=wall_s, n_workers=1)
    return ok


def run(out_dir: Path, quick: bool = False, memory: dict | None = None, all_in=None) -> bool:
    """The compute benchmark of ``make bench``; True when every figure measured meets its target.

    ``memory``: :func:`memory_job`'s result, run already beside the other benches (None: run here first).
    ``all_in``: called once the figures are measured, returns (``python -m bench``'s wall time all in, min,
    what it ran on): the run that runs this bench last (bench/__main__.py); None: bench/results/bench.json's.
    """
    t0 = time.monotonic()
    res = measure(quick, memory)
    if not quick:
        res["figures"]["bench_min"], res["bench_on"] = all_in() if all_in is not None else bench_min()
    return report(out_dir, "compute_quick" if quick else "compute", res, time.monotonic() - t0, quick)


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m bench.compute", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a slice, into bench/work/compute_quick.*")
    args = ap.parse_args(argv)
    out = Path(__file__).resolve().parent / "work" if args.quick else RESULTS
    out.mkdir(parents=True, exist_ok=True)
    ok = run(out, args.quick)
    print(f"bench compute: {'every target met' if ok else 'some targets NOT met'}; see {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
