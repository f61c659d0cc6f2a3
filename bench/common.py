"""Shared pieces of the benchmarks: teach a route once, run passes in one pool of processes, describe the machine."""

from __future__ import annotations

import dataclasses
import json
import math
import multiprocessing
import os
import platform
import re
import subprocess
import sys
import threading
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np

from teachrepeat.profile import Profile, load_profile
from teachrepeat.runtime import services
from teachrepeat.runtime.options import SimOptions, SplineOptions, TeachOptions
from teachrepeat.sim.rig import sim_teach_rig


def machine() -> str:
    """What the figures were measured on."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "teachrepeat", "profiles", "bench/*.py"],
                               capture_output=True, text=True, cwd=Path(__file__).parent.parent, timeout=5).stdout.strip()
        if dirty:
            rev += " with uncommitted changes"
    except (OSError, subprocess.SubprocessError):
        rev = "unknown"
    return (f"simulator of teachrepeat {rev} (profiles/mpr.toml), Python {platform.python_version()} "
            f"on {platform.machine()} {platform.system()}")


def profile_with(profile: Profile | None = None, **sections) -> Profile:
    """The profile with some keys replaced: ``profile_with(sim={"fix_quality": "rtk-float"})``."""
    p = profile or load_profile()
    for name, changes in sections.items():
        p = dataclasses.replace(p, **{name: dataclasses.replace(getattr(p, name), **changes)})
    return p


def teach(profile: Profile, seed: int, work: Path, route_file: str | None = None, tag: str = "") -> str:
    """Record the route with the scripted person and spline it; returns the path file."""
    work.mkdir(parents=True, exist_ok=True)
    wp = work / f"wp{tag}_{seed}.csv"
    path = work / f"path{tag}_{seed}.csv"
    with sim_teach_rig(profile, SimOptions(seed, route_file=route_file)) as rig:
        services.record(profile, TeachOptions(str(wp)), rig)
    services.spline(profile, SplineOptions(str(wp), str(path), 0.1, 0.02))
    return str(path)


#: ``--workers N`` of ``python -m bench`` or a bench module's CLI (None: every core).
_workers: int | None = None


def set_workers(n: int | None) -> None:
    """The processes every bench of this run uses (``--workers N``); None: :func:`workers`' default."""
    global _workers
    if n is not None and n < 1:
        raise ValueError(f"--workers must be at least 1, got {n}")
    _workers = n


def workers() -> int:
    """How many processes the benches run their passes in: ``--workers N``, else every core (``os.cpu_count()``).

    A pass is single-threaded and seeded, so more processes change the wall time and nothing else.
    """
    return _workers or os.cpu_count() or 1


class _InProcess:
    """The executor interface, run in this process: one worker needs no pool (and a profiler sees the passes)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def submit(self, fn, *args):
        fut: Future = Future()
        fut.set_result(fn(*args))
        return fut


def _timed(fn: Callable, args: tuple):
    """``fn(*args)`` in a worker, and the CPU seconds it took there: the process's and its children's (a
    subprocess the job ran and waited for)."""
    t0 = os.times()
    result = fn(*args)
    t1 = os.times()
    return result, sum(b - a for a, b in zip(t0[:4], t1[:4]))  # user, system, children's user, children's system


#: The rendezvous the workers of a SharedPool meet at once each (set in each worker by :func:`_worker_init`).
_barrier = None


def _worker_init(barrier) -> None:
    global _barrier
    _barrier = barrier


def _started() -> int:
    """Wait until every worker of the pool runs this, then this worker's pid: n of these take n workers."""
    _barrier.wait(timeout=60)
    return os.getpid()


class SharedPool:
    """One pool of worker processes for a whole ``python -m bench`` run, lent to every bench at once.

    Each bench runs in a thread of its own (bench/__main__.py) and submits to this through :func:`pool` and
    :func:`run_jobs` as to a pool of its own; leaving its ``with pool()`` does not shut this one. The pool
    takes the jobs in the order they come, whichever bench sent them, so a bench waiting on its teaches or
    on its last long pass leaves the cores to the others' passes instead of idle. Each job's CPU in its
    worker (its own and its subprocesses') is counted to the bench that sent it (:meth:`cpu_s`), named by
    :meth:`bench` in that bench's thread.
    """

    def __init__(self, n: int):
        self.n = n
        for stream in (sys.stdout, sys.stderr):
            stream.flush()  # a line still in a buffer would be forked with it, and written again by each worker
        ctx = multiprocessing.get_context()
        self._ex = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_worker_init,
                                       initargs=(ctx.Barrier(n),))
        # Every worker forked now, before the benches' threads start: a process forked while another
        # thread holds a lock (stdout's, the import system's) can hang on it. n jobs that each wait at a
        # barrier of n can only end once n distinct workers run them: their pids are the pool's.
        self.pids = sorted({f.result() for f in [self._ex.submit(_started) for _ in range(n)]})
        self._cpu: dict[str, float] = {}
        self._lock = threading.Lock()
        self._local = threading.local()

    @contextmanager
    def bench(self, name: str) -> Iterator[None]:
        """The jobs this thread submits inside are ``name``'s."""
        self._local.name = name
        try:
            yield
        finally:
            self._local.name = None

    def cpu_s(self, name: str) -> float:
        """The CPU seconds ``name``'s jobs have used in the workers so far."""
        with self._lock:
            return self._cpu.get(name, 0.0)

    def submit(self, fn, *args) -> Future:
        name = getattr(self._local, "name", None) or "?"
        inner = self._ex.submit(_timed, fn, args)
        outer: Future = Future()

        def done(f: Future) -> None:
            try:
                result, cpu = f.result()
            except BaseException as exc:  # noqa: BLE001 - handed on to whoever waits on it, as a pool does
                outer.set_exception(exc)
                return
            with self._lock:
                self._cpu[name] = self._cpu.get(name, 0.0) + cpu
            outer.set_result(result)

        inner.add_done_callback(done)
        return outer

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False  # a bench's `with pool()` ends; the run's pool goes on (:meth:`shutdown`)

    def shutdown(self) -> None:
        self._ex.shutdown()


#: The run's one pool while ``python -m bench`` runs its benches side by side (:func:`share_pool`); None: each
#: bench makes its own.
_shared: SharedPool | None = None


@contextmanager
def share_pool(n: int) -> Iterator[SharedPool]:
    """Every :func:`pool` inside is one :class:`SharedPool` of ``n`` processes, shut at the end."""
    global _shared
    _shared = SharedPool(n)
    try:
        yield _shared
    finally:
        shared, _shared = _shared, None
        shared.shutdown()


def shared_pool() -> SharedPool | None:
    """The run's one pool (:func:`share_pool`), or None when each bench makes its own."""
    return _shared


def pool(n: int | None = None):
    """The benches' one pool: ``n`` (default :func:`workers`) processes, or this process when that is 1; the
    run's shared one whatever ``n`` while :func:`share_pool` holds one."""
    if _shared is not None:
        return _shared
    n = n or workers()
    return ProcessPoolExecutor(max_workers=n) if n > 1 else _InProcess()


def run_jobs(fn: Callable, jobs: Sequence, n: int | None = None, done: Callable | None = None) -> list:
    """``fn(job)`` for every job in :func:`pool`; the results in the order of ``jobs``, however they finish.

    ``done(job, result)`` is called as each finishes (progress lines), in the order they finish.
    Give the longest jobs first: the pool takes them in order, and a long one left for last idles the rest.
    """
    results: list = [None] * len(jobs)
    with pool(min(n or workers(), max(1, len(jobs)))) as ex:
        futures = {ex.submit(fn, job): i for i, job in enumerate(jobs)}
        for fut in as_completed(futures):
            i = futures[fut]
            results[i] = fut.result()
            if done is not None:
                done(jobs[i], results[i])
    return results


def _at_least_one(text: str) -> int:
    import argparse

    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {n}")
    return n


def add_workers_argument(ap) -> None:
    """``--workers N`` on a bench module's argparse CLI (read it back with :func:`set_workers`)."""
    ap.add_argument("--workers", type=_at_least_one, default=None, metavar="N",
                    help=f"processes to run the passes in (default: every core, {os.cpu_count()} here)")


def take_workers(argv: list[str]) -> list[str]:
    """``--workers N`` (or ``--workers=N``) taken out of a bench's argument list and set (:func:`set_workers`);
    the rest returned. A bad N is one line and exit 2, as argparse does it."""
    rest, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a == "--workers" or a.startswith("--workers="):
            value = a.partition("=")[2] if "=" in a else (argv[i + 1] if i + 1 < len(argv) else "")
            i += 1 if "=" in a else 2
            if not value.isdigit() or int(value) < 1:
                print(f"bench: --workers needs a whole number of processes >= 1, got {value!r}", file=sys.stderr)
                raise SystemExit(2)
            set_workers(int(value))
            continue
        rest.append(a)
        i += 1
    return rest


def jsonable(o):
    """``o`` for JSON: numpy numbers as Python's, floats to 6 decimals, NaN and infinity as null (JSON has none)."""
    if isinstance(o, dict):
        return {k: jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [jsonable(v) for v in o]
    if isinstance(o, (np.floating, float)):
        v = float(o)
        return None if math.isnan(v) or math.isinf(v) else round(v, 6)
    if isinstance(o, np.integer):
        return int(o)
    return o


#: What a results file's run line adds when its bench ran beside the others in the run's one pool.
SHARED_NOTE = (", its passes in one pool shared with the other benches of `python -m bench`, which ran beside it "
               "(bench/results/bench.md)")


def write_results(out_dir: Path, name: str, markdown: str, data: dict, *, wall_s: float, n_workers: int) -> None:
    """``name.md`` and ``name.json``; each says how many worker processes ran it and its wall time.

    The md's line goes after its title (its first line); the json gets ``workers`` and ``wall_time_s``. A bench
    run beside others in the run's one pool (:func:`share_pool`) says so in that line (:data:`SHARED_NOTE`) and
    its json gets ``pool_shared``: its wall time is then its span in the run, not what it takes alone.
    """
    run = (f"Run with {n_workers} worker process{'es' if n_workers != 1 else ''} on {os.cpu_count()} cores "
           f"in {wall_s:.0f} s of wall time" + (f"{SHARED_NOTE}." if _shared is not None else "."))
    title, _, rest = markdown.partition("\n")
    rest = re.sub(r"\A\n*Run with \d+ worker process(es)? on \d+ cores in \d+ s of wall time[^\n]*\n", "", rest)  # a rerun's
    (out_dir / f"{name}.md").write_text(f"{title}\n\n{run}\n{rest}", encoding="utf-8")
    data = {**data, "workers": n_workers, "wall_time_s": round(wall_s, 1), **({"pool_shared": True} if _shared else {})}
    (out_dir / f"{name}.json").write_text(json.dumps(data, indent=2, sort_keys=True) + "\n", encoding="utf-8")

