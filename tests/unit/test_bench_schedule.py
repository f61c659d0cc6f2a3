"""``python -m bench`` as one schedule (bench/__main__.py): the benches of passes side by side in one pool, a
bench that reads another's results after it, the benches of times alone at the end, and bench.md's summary."""

from __future__ import annotations

import json
import sys
import types

import bench.__main__ as schedule
from bench import common
from tests.unit.test_bench_common import _burn


def _fake(name: str, jobs: list[float], calls: list, alone: bool = False):
    def run(out_dir, **kw):
        shared = common.shared_pool()
        calls.append((name, dict(kw), shared is not None))
        pids = common.run_jobs(_burn, jobs) if jobs else []
        common.write_results(out_dir, name, f"# {name}\n", {"pids": pids}, wall_s=1.0, n_workers=common.workers())
        return name != "b"  # b misses a target: a finding, not a crash

    return types.SimpleNamespace(run=run)


def _main(monkeypatch, tmp_path, benches: tuple, alone: tuple) -> int:
    """``python -m bench`` on 2 workers over the fake ``benches`` (after_a reads a's results), into tmp_path."""
    monkeypatch.setattr(schedule, "BENCHES", benches)
    monkeypatch.setattr(schedule, "ALONE", alone)
    monkeypatch.setattr(schedule, "AFTER", {"after_a": ("a", "a_of_this_run")})
    monkeypatch.setattr(schedule, "RESULTS", tmp_path)
    common.set_workers(2)
    try:
        return schedule.main([])
    finally:
        common.set_workers(None)


def test_the_benches_of_passes_share_one_pool_and_those_of_times_run_alone_after(tmp_path, monkeypatch):
    calls: list = []
    for name, jobs in (("a", [0.2, 0.2]), ("b", [0.2]), ("after_a", [0.1]), ("timed", [])):
        monkeypatch.setitem(sys.modules, f"bench.{name}", _fake(name, jobs, calls))
    assert _main(monkeypatch, tmp_path, ("a", "timed", "b", "after_a"), ("timed",)) == 0
    order = [c[0] for c in calls]
    assert order.index("after_a") > order.index("a") and order[-1] == "timed"  # after what it reads; times last
    assert dict((c[0], c[1]) for c in calls)["after_a"] == {"a_of_this_run": True}
    assert {c[0]: c[2] for c in calls} == {"a": True, "b": True, "after_a": True, "timed": False}  # alone: no pool
    pids = {n: json.loads((tmp_path / f"{n}.json").read_text(encoding="utf-8"))["pids"] for n in ("a", "b", "after_a")}
    assert len({p for v in pids.values() for p in v}) <= 2  # one pool of two workers for every bench
    data = json.loads((tmp_path / "bench.json").read_text(encoding="utf-8"))
    assert data["workers"] == 2 and data["wall_time_s"] > 0 and set(data["benches"]) == {"a", "b", "after_a", "timed"}
    assert 0.35 <= data["benches"]["a"]["cpu_s"] < 2.0 and data["benches"]["b"]["ok"] is False
    assert data["benches"]["timed"]["phase"] == "alone" and data["benches"]["timed"]["start_s"] >= data["side_by_side_s"]
    md = (tmp_path / "bench.md").read_text(encoding="utf-8")
    assert "| b | side by side |" in md and "**some not met** |" in md and "**All in: " in md
    assert common.SHARED_NOTE in (tmp_path / "a.md").read_text(encoding="utf-8")
    assert common.SHARED_NOTE not in (tmp_path / "timed.md").read_text(encoding="utf-8")


def test_a_crashed_bench_is_said_and_the_ones_after_it_not_run(tmp_path, monkeypatch, capsys):
    calls: list = []

    def crash(out_dir, **kw):
        raise RuntimeError("broken bench")

    monkeypatch.setitem(sys.modules, "bench.a", types.SimpleNamespace(run=crash))
    for name in ("b", "after_a"):
        monkeypatch.setitem(sys.modules, f"bench.{name}", _fake(name, [0.05], calls))
    assert _main(monkeypatch, tmp_path, ("a", "b", "after_a"), ()) == 1
    assert [c[0] for c in calls] == ["b"]
    err = capsys.readouterr().err
    assert "RuntimeError: broken bench" in err and "bench after_a: not run, a crashed" in err
    assert "a, after_a crashed" in err


def _memory_job(quick: bool, beside: bool) -> dict:
    """A stand-in for compute's memory pass: a pool job whose result compute is handed."""
    return {"peak_rss_mib": 80.0, "quick": quick, "beside_other_benches": beside, "pid": _burn(0.3)}


def test_compute_gets_its_memory_pass_from_the_pool_and_quotes_the_total_the_run_writes(tmp_path, monkeypatch):
    calls: list = []
    seen: dict = {}

    def compute_run(out_dir, memory=None, all_in=None):
        assert common.shared_pool() is None  # alone: the pool is shut before the timed benches
        seen["memory"] = memory
        seen["all_in"] = all_in()  # bench.json is written now, compute's row so far
        seen["bench"] = json.loads((tmp_path / "bench.json").read_text(encoding="utf-8"))
        return True

    monkeypatch.setitem(sys.modules, "bench.compute",
                        types.SimpleNamespace(run=compute_run, memory_job=_memory_job))
    monkeypatch.setitem(sys.modules, "bench.a", _fake("a", [0.1], calls))
    assert _main(monkeypatch, tmp_path, ("a", "compute"), ("compute",)) == 0
    assert seen["memory"]["peak_rss_mib"] == 80.0 and seen["memory"]["beside_other_benches"] is True
    assert seen["memory"]["quick"] is False
    minutes, on = seen["all_in"]
    assert 0.0 < minutes and abs(minutes - seen["bench"]["total_min"]) < 0.01  # the total bench.json says
    assert on.startswith("2 workers on ") and seen["bench"]["benches"]["compute"]["ok"] == "pending"
    assert seen["bench"]["benches"]["compute"]["cpu_s"] >= 0.2  # its memory pass, in the pool (json: 0.1 s steps)


def _broken_memory_job(quick: bool, beside: bool) -> dict:
    raise RuntimeError("the memory pass broke")


def test_a_broken_memory_pass_leaves_compute_out_and_the_summary_written(tmp_path, monkeypatch, capsys):
    calls: list = []
    monkeypatch.setitem(sys.modules, "bench.compute", types.SimpleNamespace(run=None, memory_job=_broken_memory_job))
    monkeypatch.setitem(sys.modules, "bench.a", _fake("a", [0.05], calls))
    assert _main(monkeypatch, tmp_path, ("a", "compute"), ("compute",)) == 1
    assert "RuntimeError: the memory pass broke" in capsys.readouterr().err
    data = json.loads((tmp_path / "bench.json").read_text(encoding="utf-8"))
    assert set(data["benches"]) == {"a"} and calls == [("a", {}, True)]
