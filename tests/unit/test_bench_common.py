"""The benches' one pool (bench/common.py): sized by the cores or --workers, results in job order."""

from __future__ import annotations

import json
import os

import pytest

from bench import common


def _work(n: int) -> tuple[int, int]:
    """A job that takes longer the larger n is (so the small ones finish first), and says which process ran it."""
    total = 0
    for i in range(n):
        total += i * i
    return total, os.getpid()


@pytest.fixture(autouse=True)
def _default_workers():
    yield
    common.set_workers(None)


def test_workers_default_to_every_core_and_obey_the_flag(capsys):
    assert common.workers() == (os.cpu_count() or 1)
    assert common.take_workers(["tracking", "--workers", "3", "compute"]) == ["tracking", "compute"]
    assert common.workers() == 3
    assert common.take_workers(["--workers=1", "--quick"]) == ["--quick"]
    assert common.workers() == 1
    for bad in (["--workers", "0"], ["--workers"], ["--workers=two"]):
        with pytest.raises(SystemExit) as stop:
            common.take_workers(bad)
        assert stop.value.code == 2
        assert capsys.readouterr().err.startswith("bench: --workers needs a whole number of processes >= 1, got ")


def test_results_come_in_job_order_whatever_order_they_finish_in():
    """The longest job first: it finishes last in a pool of 2, and still comes back first."""
    sizes = [400_000, 10, 20, 30, 40, 50]
    finished = []
    got = common.run_jobs(_work, sizes, 2, done=lambda job, r: finished.append(job))
    assert [g[0] for g in got] == [sum(i * i for i in range(n)) for n in sizes]
    assert sorted(finished) == sorted(sizes)
    assert len({pid for _, pid in got}) >= 1 and all(pid != os.getpid() for _, pid in got)  # in worker processes
    one = common.run_jobs(_work, sizes, 1)
    assert [g[0] for g in one] == [g[0] for g in got] and {pid for _, pid in one} == {os.getpid()}  # in this one


def test_results_files_say_their_workers_and_wall_time(tmp_path):
    common.write_results(tmp_path, "x", "# Title\n\nMeasured on: here.\n", {"a": 1}, wall_s=12.34, n_workers=2)
    md = (tmp_path / "x.md").read_text(encoding="utf-8").splitlines()
    assert md[:4] == ["# Title", "", f"Run with 2 worker processes on {os.cpu_count()} cores in 12 s of wall time.", ""]
    assert json.loads((tmp_path / "x.json").read_text(encoding="utf-8")) == {"a": 1, "workers": 2, "wall_time_s": 12.3}
    # Written again over its own text (a rerun in place): one such line, the new one
    common.write_results(tmp_path, "x", (tmp_path / "x.md").read_text(encoding="utf-8"), {}, wall_s=3, n_workers=1)
    md = (tmp_path / "x.md").read_text(encoding="utf-8").splitlines()
    assert [x for x in md if x.startswith("Run with")] == [f"Run with 1 worker process on {os.cpu_count()} cores in 3 s of wall time."]


def _burn(seconds: float) -> int:
    """A job that uses ``seconds`` of CPU in its worker, and says which process ran it."""
    import time

    end = time.process_time() + seconds
    while time.process_time() < end:
        pass
    return os.getpid()


def _fails(_x) -> None:
    raise ValueError("a broken job")


def test_one_pool_shared_by_benches_in_threads_counts_each_ones_cpu(tmp_path):
    import threading

    got: dict = {}
    with common.share_pool(2) as shared:
        assert common.pool(1) is shared and common.shared_pool() is shared  # whatever size a bench asks for

        def bench(name, jobs):
            with shared.bench(name):
                got[name] = common.run_jobs(_burn, jobs)

        threads = [threading.Thread(target=bench, args=("a", [0.3, 0.3])), threading.Thread(target=bench, args=("b", [0.1]))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert set(got["a"] + got["b"]) <= set(shared.pids) and len(shared.pids) == 2  # forked before the threads
        assert 0.55 <= shared.cpu_s("a") < 2.0 and 0.08 <= shared.cpu_s("b") < 1.0  # each job counted to its bench
        with pytest.raises(ValueError, match="a broken job"):  # a job's error reaches the bench that sent it
            common.run_jobs(_fails, [1])
        common.write_results(tmp_path, "x", "# Title\n", {}, wall_s=5, n_workers=2)
    md = (tmp_path / "x.md").read_text(encoding="utf-8").splitlines()
    assert md[2] == f"Run with 2 worker processes on {os.cpu_count()} cores in 5 s of wall time{common.SHARED_NOTE}."
    assert json.loads((tmp_path / "x.json").read_text(encoding="utf-8"))["pool_shared"] is True
    assert common.shared_pool() is None and isinstance(common.pool(1), common._InProcess)  # the pool is gone
    common.write_results(tmp_path, "x", (tmp_path / "x.md").read_text(encoding="utf-8"), {}, wall_s=3, n_workers=1)
    md = (tmp_path / "x.md").read_text(encoding="utf-8").splitlines()
    assert [x for x in md if x.startswith("Run with")] == [f"Run with 1 worker process on {os.cpu_count()} cores in 3 s of wall time."]


@pytest.mark.parametrize("module", ["bench.faults", "bench.gnss_faults"])
def test_a_fault_bench_asked_for_help_or_a_bad_argument_drives_no_pass(module, capsys):
    import importlib

    main = importlib.import_module(module).main
    with pytest.raises(SystemExit) as stop:
        main(["--help"])
    assert stop.value.code == 0 and "--workers N" in capsys.readouterr().out
    with pytest.raises(SystemExit) as stop:
        main(["--workers", "0"])
    assert stop.value.code == 2 and "must be at least 1, got 0" in capsys.readouterr().err
