"""``make bench``: run every benchmark (or those named) and write bench/results/.

    python -m bench               # all, side by side in one pool; bench/results/bench.md says how long
    python -m bench tracking      # one
    python -m bench cli_timing    # teachrepeat --help start-up time
    python -m bench families      # the route x rover family (issue 13): the longest, ~9 min on 2 cores
    python -m bench sensing       # families' routes over the switching target, steered by the true pose too
    python -m bench fields        # how much of the demo field's error repeats, flat and on a side hill (issue 30)
    python -m bench compute       # start-up, memory over a 2-hour pass, spline at 1e3-1e5 waypoints (issue 31)
    python -m bench --workers 1 tracking   # every bench's passes in N processes (default: every core)
    python -m bench field_day     # reverse, offsets, resume and join against forward on family routes (issue 29)
    python -m bench learning      # repeat --learn over a family of fields with repeatable disturbances (issue 30)

Two or more benches on more than one worker run as one schedule (issue 31: ``make bench`` on 2 cores
<= 20 min all in). The benches whose figures are passes (seeded: the same figures however loaded the
machine) run side by side, each in a thread of this process, their passes in one pool of worker
processes (``bench.common.share_pool``), so that no core idles while one bench waits on its teaches or
its last pass; compute's memory pass (a resident set, which load does not change) is that pool's first
job. Then the benches whose figures are times (cli_timing, compute's start-up, ``--help``, spline and
loop cost) run alone, one after another, on the machine left idle. A whole run writes
bench/results/bench.md and .json: each bench's wall time and CPU, the total, the workers.
"""

from __future__ import annotations

import importlib
import os
import sys
import threading
import time
import traceback
from pathlib import Path

BENCHES = ("estimate", "tracking", "cli_timing", "families", "sensing", "fields", "field_day", "learning", "compute")  # sensing reads families.json
RESULTS = Path(__file__).resolve().parent / "results"
#: Benches whose figures are wall or CPU times: run alone, after the others, on an idle machine.
ALONE = ("cli_timing", "compute")
#: A bench that reads what another writes, and runs after it in the same thread: (the other, the keyword the
#: later bench's ``run`` is told True with when the other ran in this same run). sensing reads families.json,
#: and takes the passes both drive from it.
AFTER = {"sensing": ("families", "families_of_this_run")}
#: The order the side-by-side benches start in, those of the longest jobs first: the pool takes the jobs in
#: the order they come, and each bench's teaches come first, so learning's series of 6-10 passes (30-50 s
#: each) are queued before families' and field_day's single passes (3-4 s), and the short jobs (estimate,
#: tracking, fields; sensing's, which wait for families) end the run: a long job last would idle a core.
LONGEST_FIRST = ("learning", "families", "field_day", "estimate", "tracking", "fields")


def main(argv: list[str]) -> int:
    from bench.common import take_workers, workers

    names = take_workers(argv) or list(BENCHES)
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        print(f"bench: unknown benchmark(s) {', '.join(unknown)}; choose from {', '.join(BENCHES)}", file=sys.stderr)
        return 2
    RESULTS.mkdir(parents=True, exist_ok=True)
    together = [n for n in names if n not in ALONE]
    if workers() > 1 and (len(together) > 1 or (together and "compute" in names)):
        return Schedule(names, workers()).run()
    for name in names:
        t0 = time.monotonic()
        ok = importlib.import_module(f"bench.{name}").run(RESULTS)
        print(f"bench {name}: {'all targets met' if ok else 'some targets NOT met'} ({time.monotonic() - t0:.0f} s)")
    # A target not met is a finding to report, not a crash: exit 0 so the results are kept.
    return 0


class Schedule:
    """One run of several benches: those of passes side by side in one pool, then those of times alone."""

    def __init__(self, names: list[str], n_workers: int):
        self.names = [n for n in BENCHES if n in names]  # BENCHES' order, whatever order they were named in
        self.n = n_workers
        self.rows: dict[str, dict] = {}  # bench: {"phase", "start_s", "end_s", "cpu_s", "ok"}
        self.crashed: list[str] = []
        self.t0 = 0.0
        self.memory_cpu_s = 0.0  # compute's memory pass, in the pool
        self.finished = False  # bench.md written (:meth:`finish`)
        self.current: tuple[str, float, tuple] | None = None  # the bench running alone: name, start, os.times()
        self.load_start = os.getloadavg()

    def run(self) -> int:
        from bench.common import share_pool

        self.t0 = time.monotonic()
        together = [n for n in self.names if n not in ALONE]
        chains = [[n] + [m for m, (first, _) in AFTER.items() if first == n and m in together] for n in together
                  if not (n in AFTER and AFTER[n][0] in together)]
        chains.sort(key=lambda c: LONGEST_FIRST.index(c[0]) if c[0] in LONGEST_FIRST else len(LONGEST_FIRST))
        print(f"bench: {', '.join(together)} side by side in one pool of {self.n} workers"
              + (f", then {', '.join(n for n in self.names if n in ALONE)} alone" if set(ALONE) & set(self.names) else ""),
              flush=True)
        memory = None
        with share_pool(self.n) as shared:
            if "compute" in self.names:
                from bench.compute import memory_job

                with shared.bench("compute"):
                    memory = shared.submit(memory_job, False, True)  # the longest job: first in the queue
            # Daemons: a Ctrl-C in the main thread ends the run (the workers get it too) instead of waiting on them.
            threads = [threading.Thread(target=self._chain, args=(shared, chain), name=chain[0], daemon=True)
                       for chain in chains]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            try:
                memory = memory.result() if memory is not None else None
            except Exception:  # noqa: BLE001 - compute's memory pass broke: compute is not run, the rest is written
                traceback.print_exc()
                self.crashed.append("compute")
            self.memory_cpu_s = shared.cpu_s("compute")
        self.pooled_s = time.monotonic() - self.t0
        for name in (n for n in self.names if n in ALONE and n not in self.crashed):
            kw = {"memory": memory, "all_in": self.finish} if name == "compute" else {}
            self._one(name, "alone", None, **kw)
        if not self.finished:  # compute writes it once its figures are measured; else (or if it broke) here
            self.finish()
        if self.crashed:
            print(f"bench: {', '.join(self.crashed)} crashed (above); the others' results are written", file=sys.stderr)
            return 1
        return 0

    def _chain(self, shared, chain: list[str]) -> None:
        for name in chain:
            first, keyword = AFTER.get(name, (None, None))
            if first in self.crashed:
                print(f"bench {name}: not run, {first} crashed", file=sys.stderr)
                self.crashed.append(name)
                continue
            self._one(name, "side by side", shared, **({keyword: True} if first in self.rows else {}))

    def _one(self, name: str, phase: str, shared, **kw) -> None:
        start = time.monotonic()
        c0 = os.times()
        if shared is None:
            self.current = (name, start, c0)
        try:
            module = importlib.import_module(f"bench.{name}")
            if shared is not None:
                with shared.bench(name):
                    ok = module.run(RESULTS, **kw)
            else:
                ok = module.run(RESULTS, **kw)
        except Exception:  # noqa: BLE001 - one bench's crash is said and the others go on
            traceback.print_exc()
            self.crashed.append(name)
            ok = None
        end = time.monotonic()
        self.current = None
        self.rows[name] = self._row(name, phase, start, end, c0, shared, ok)
        verdict = "crashed" if ok is None else ("all targets met" if ok else "some targets NOT met")
        print(f"bench {name}: {verdict} ({end - start:.0f} s, at {end - self.t0:.0f} s of the run)", flush=True)

    def _row(self, name: str, phase: str, start: float, end: float, c0, shared, ok) -> dict:
        """A bench's line of bench.json. CPU alone: this process's and its children's (the timed subprocesses);
        side by side, the pool's count of the bench's jobs (its workers' CPU; this process's own share, the
        reports and plots, is left out); compute's counts its memory pass, run in the pool."""
        c1 = os.times()
        cpu = shared.cpu_s(name) if shared is not None else sum(b - a for a, b in zip(c0[:4], c1[:4]))
        cpu += self.memory_cpu_s if name == "compute" else 0.0
        return {"phase": phase, "start_s": start - self.t0, "end_s": end - self.t0, "cpu_s": cpu, "ok": ok}

    def finish(self) -> tuple[float, str]:
        """Write bench.md and .json (a whole run's only) and return (the wall time so far, min, what it ran on).

        compute calls it once its figures are measured, to quote the total (the rest of its run is its files).
        """
        from bench.common import machine, write_results

        self.finished = True
        total = time.monotonic() - self.t0
        on = f"{self.n} workers on {os.cpu_count()} cores, {machine()}"
        if self.current is not None:  # compute, which asks: its figures are measured, its files not yet written
            name, start, c0 = self.current
            self.rows[name] = self._row(name, "alone", start, time.monotonic(), c0, None, "pending")
        if set(self.names) != set(BENCHES):
            print(f"bench: {', '.join(self.names)} in {total:.0f} s (a part: bench/results/bench.md is a whole run's)")
            return total / 60.0, on + f" ({', '.join(self.names)} only)"
        write_results(RESULTS, "bench", markdown(self.rows, total, self.pooled_s, self.n, self.load_start, machine()),
                      {"measured_on": machine(), "cores": os.cpu_count(), "total_min": round(total / 60.0, 2),
                       "side_by_side_s": round(self.pooled_s, 1), "load_average_start": list(self.load_start),
                       "load_average_end": list(os.getloadavg()),
                       "benches": {n: {k: (round(v, 1) if isinstance(v, float) else v) for k, v in r.items()}
                                   for n, r in self.rows.items()}},
                      wall_s=total, n_workers=self.n)
        print(f"bench: every bench in {total / 60.0:.1f} min (bench/results/bench.md)", flush=True)
        return total / 60.0, on


def markdown(rows: dict[str, dict], total_s: float, pooled_s: float, n: int, load_start, measured_on: str) -> str:
    """bench.md: the run all in, then each bench's span, wall and CPU."""
    load = os.getloadavg()
    cpu = sum(r["cpu_s"] for r in rows.values())
    md = ["# make bench: every benchmark in one run", "",
          f"Measured on: {measured_on}, {os.cpu_count()} cores, load average {load_start[0]:.2f} at the start and "
          f"{load[0]:.2f} at the end. Written by `python -m bench` (`make bench`).", "",
          f"**All in: {total_s / 60.0:.1f} min of wall time** (issue 31: <= 20 min on 2 cores). The benches of "
          f"passes side by side in one pool of {n} worker processes ({pooled_s:.0f} s, compute's memory pass "
          "among them), then those of times alone on the idle machine (cli_timing, compute).", "",
          "| bench | ran | from (s) | to (s) | wall (s) | CPU (s) | targets |", "|---|---|---|---|---|---|---|"]
    for name in BENCHES:
        r = rows.get(name)
        if r is None:
            continue
        verdict = {None: "crashed", "pending": f"bench/results/{name}.md", True: "met"}.get(r["ok"], "**some not met**")
        md.append(f"| {name} | {r['phase']} | {r['start_s']:.0f} | {r['end_s']:.0f} | {r['end_s'] - r['start_s']:.0f} "
                  f"| {r['cpu_s']:.0f} | {verdict} |")
    md += ["", f"CPU: side by side, the CPU the bench's jobs used in the pool's workers (the reports and plots "
           f"this process writes are left out); alone, this process's and its subprocesses'. In all "
           f"{cpu / 60.0:.1f} min of CPU over {total_s / 60.0:.1f} min on {n} workers. compute's CPU counts its "
           "memory pass, run in the pool at the start, and its row ends where it quoted the total (its files "
           "written after). A bench's wall time side by side is its span in the run, not what it takes alone "
           "(its CPU over the workers is about that).", ""]
    return "\n".join(md)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
