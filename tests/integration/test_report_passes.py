"""``teachrepeat report`` of three passes on the simulator: the paper's Table 1 in 80 and 160 columns.

The run logs are made by the product (a teach and three passes with different
seeds); the CLI runs as a user runs it, in a subprocess whose terminal width
is set by COLUMNS.
"""

import json

import numpy as np
import pytest
from helpers import tr
from sim_passes import sim_pass, teach_on_sim

from teachrepeat.profile import load_profile
from teachrepeat.report import report_run

SEEDS = (11, 12, 13)


@pytest.fixture(scope="module")
def passes(tmp_path_factory):
    work = tmp_path_factory.mktemp("passes")
    profile = load_profile()
    path = teach_on_sim(profile, work, 5)
    logs = []
    for seed in SEEDS:
        log = work / f"pass{seed}.csv"
        s = sim_pass(profile, path, str(log), seed=seed)
        assert s.completed, s.line
        logs.append(log.name)
    return work, "path5.csv", logs


@pytest.mark.parametrize("columns", [80, 160])
def test_table1_fits_the_terminal(passes, columns):
    work, path, logs = passes
    res = tr(["report", *logs, "--path", path], work, columns=columns)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert max(len(x) for x in lines) <= columns
    assert not any("…" in x for x in lines)
    text = res.stdout
    for word in ("row-1", "turn-1", "row-2", "Rows", "Turns", "Overall", "pass 1", "pass 2", "pass 3", "all passes"):
        assert word in text
    for i, log in enumerate(logs):
        assert f"pass {i + 1}: {log}  stop end of path" in text
    # one table per source, true pose first
    titles = [x for x in lines if x.startswith("Cross-track error (m), ")]
    assert [t.split(", ")[1].split(" ")[0] for t in titles] == ["true", "GNSS", "estimate"]
    if columns == 160:
        assert "MAE ± SD" in text and "95th" in text  # the full layout
        # each pass's valves, on its own line (wrapped at 80 columns)
        assert sum(" relay switches per metre on rows" in x for x in lines) == len(logs)
    else:
        assert "±" in text and "MAE ± SD" not in text  # the compact one


def test_json_pools_every_pass(passes):
    work, path, logs = passes
    res = tr(["report", *logs, "--path", path, "--json", "r.json", "--figure", "r.png"], work)
    assert res.returncode == 0, res.stderr
    doc = json.loads((work / "r.json").read_text())
    assert [p["runlog"] for p in doc["passes"]] == logs
    singles = [report_run(work / log, work / path) for log in logs]
    for src in ("true", "gnss", "estimate"):
        for key in ("row-1", "turn-1", "row-2", "rows", "turns", "overall"):
            ns = [r.errors[src][key].n for r in singles]
            maes = [r.errors[src][key].mae_m for r in singles]
            pooled = doc["overall"][src][key]
            # pooled, not averaged: the samples of all passes together
            assert pooled["n"] == sum(ns)
            assert pooled["mae_m"] == pytest.approx(np.dot(ns, maes) / sum(ns), rel=1e-12)
            assert pooled["max_m"] == pytest.approx(max(r.errors[src][key].max_m for r in singles))
            for i, r in enumerate(singles):
                assert doc["passes"][i]["errors"][src][key]["mae_m"] == pytest.approx(r.errors[src][key].mae_m)
    assert (work / "r.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = tr(["report", *logs, "--path", path, "--json", "r.json"], work)
    assert again.returncode == 2
    assert again.stderr.strip() == "teachrepeat: --json r.json exists; choose another name, or give --force to write over it"
    assert tr(["report", *logs, "--path", path, "--json", "r.json", "--force"], work).returncode == 0


def test_one_pass_with_figure_in_80_columns(passes):
    work, path, logs = passes
    res = tr(["report", logs[0], "--path", path, "--figure", "one.png"], work, columns=80)
    assert res.returncode == 0, res.stderr
    assert max(len(x) for x in res.stdout.splitlines()) <= 80
    assert "stop reason: end of path" in res.stdout
    assert (work / "one.png").stat().st_size > 50_000  # four panels


def test_a_pass_given_twice_or_missing(passes):
    work, path, logs = passes
    twice = tr(["report", logs[0], logs[1], logs[0], "--path", path], work)
    assert twice.returncode == 2 and "given twice" in twice.stderr and len(twice.stderr.strip().splitlines()) == 1
    missing = tr(["report", logs[0], "nope.csv", "--path", path], work)
    assert missing.returncode == 2 and missing.stderr.strip() == "teachrepeat: nope.csv: no such file"
