"""How long ``teachrepeat --help`` takes, as a user typing it waits for it (issue 9 item 7).

A wall-clock limit does not belong in the test suite (it fails on a loaded
2-core machine); it is measured here instead and written with the machine, the
commit and the load it was measured under. The console script is run as a
fresh process each time: what is measured is Python's start, the imports the
CLI does before it can print its help, and typer's rendering.

Writes bench/results/cli.md and cli.json.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from bench.common import machine, write_results

EXE = Path(sys.executable).parent / "teachrepeat"
RUNS = 9  # after one warm-up run (it compiles the .pyc files)
TARGET_MEDIAN_S = 1.0  # the limit test_cli.py used to assert


def time_help(exe: Path = EXE, runs: int = RUNS, args: tuple[str, ...] = ("--help",)) -> list[float]:
    """Wall-clock seconds of ``runs`` fresh runs of ``exe *args`` (one warm-up run first, not counted)."""
    env = dict(os.environ, COLUMNS="120")
    times = []
    for i in range(runs + 1):
        t0 = time.perf_counter()
        res = subprocess.run([str(exe), *args], capture_output=True, text=True, env=env, timeout=60)
        dt = time.perf_counter() - t0
        if res.returncode != 0 or "Usage" not in res.stdout:
            raise RuntimeError(f"{exe} {' '.join(args)} failed (exit {res.returncode}): {res.stderr.strip()[-300:]}")
        if i:
            times.append(dt)
    return times


def run(out_dir: Path) -> bool:
    """Time ``teachrepeat --help``; returns whether its median is under the target."""
    t0 = time.monotonic()
    load = os.getloadavg()
    where = f"{machine()}, {os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the start"
    cases = {"teachrepeat --help": ("--help",), "teachrepeat repeat --help": ("repeat", "--help")}
    figures = {}
    for name, args in cases.items():
        try:
            t = time_help(args=args)
        except (OSError, RuntimeError, subprocess.TimeoutExpired) as exc:
            # A CLI that cannot print its help is a finding to write down, not a crash.
            write_results(out_dir, "cli", f"# CLI start-up\n\nMeasured on: {where}.\n\n**{name} failed**: {exc}\n",
                          {"measured_on": where, "error": str(exc)}, wall_s=time.monotonic() - t0, n_workers=1)
            print(f"  MISS {name}: {exc}")
            return False
        figures[name] = {"runs": len(t), "median_s": statistics.median(t), "min_s": min(t), "max_s": max(t)}
    top = figures["teachrepeat --help"]
    ok = top["median_s"] < TARGET_MEDIAN_S
    md = ["# CLI start-up", "",
          f"Measured on: {where}. Written by `make bench` (`python -m bench cli_timing`): each figure is "
          f"{RUNS} fresh runs of the console script after one warm-up run, wall clock.", "",
          "| command | median (s) | min (s) | max (s) |", "|---|---|---|---|"]
    md += [f"| `{n}` | {f['median_s']:.3f} | {f['min_s']:.3f} | {f['max_s']:.3f} |" for n, f in figures.items()]
    md += ["", "## Targets", "", "| target | figure | holds |", "|---|---|---|",
           f"| `teachrepeat --help` median < {TARGET_MEDIAN_S:g} s | {top['median_s']:.3f} s | {'yes' if ok else '**no**'} |",
           ""]
    data = {"measured_on": where, "commands": figures,
            "targets": [{"target": f"teachrepeat --help median < {TARGET_MEDIAN_S:g} s",
                         "figure": f"{top['median_s']:.3f} s", "holds": ok}]}
    write_results(out_dir, "cli", "\n".join(md), data, wall_s=time.monotonic() - t0, n_workers=1)
    print(f"  {'OK  ' if ok else 'MISS'} teachrepeat --help median {top['median_s']:.3f} s "
          f"(min {top['min_s']:.3f}, max {top['max_s']:.3f}; target < {TARGET_MEDIAN_S:g} s)")
    return ok
