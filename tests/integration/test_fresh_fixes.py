"""A run log never repeats a fix; outages are counted and listed (a simulated 10 s outage; since issue 11 item 3)."""

from __future__ import annotations

import numpy as np
import pytest

from cli_files import made
from teachrepeat.logs import read_table
from teachrepeat.report import report_run
from teachrepeat.report.metrics import Outage, find_outages


@pytest.fixture(scope="module")
def outage(tmp_path_factory, shared_dir):
    return made(tmp_path_factory.mktemp("outage"), scenario="outage-10s.toml", shared_dir=shared_dir)


def test_gnss_cells_are_empty_while_no_new_fix_arrives(outage):
    t = read_table(outage["run"])
    ts, age, ge = t.floats("t_s"), t.floats("fix_age_s"), t.floats("gnss_easting_m")
    quality = t.text("fix_quality")
    out = (ts > 3.0) & (ts < 12.0)  # inside the outage (about 2.5 s to 12.7 s of the pass)
    assert out.sum() == 89  # rows 3.1 ... 11.9 s
    assert np.all(np.isnan(ge[out])) and all(q == "" for q, o in zip(quality, out) if o)
    # the age grows through the outage, one log period a row
    assert np.allclose(np.diff(age[out]), 0.1, atol=1e-6) and age[out].max() > 9.0
    # outside it the fix is never older than the 5 Hz receiver's period plus a sensing step
    assert np.nanmax(age[ts > 13.0]) <= 0.2 + 1e-9


def test_report_counts_fixes_and_is_not_fooled_by_the_outage(outage):
    rep = report_run(outage["run"], outage["path"])
    t = read_table(outage["run"])
    fixes = int(np.count_nonzero(np.isfinite(t.floats("gnss_easting_m"))))
    assert rep.gnss_fixes == fixes == rep.errors["gnss"]["overall"].n
    # about 5 fixes a second over the pass, less the outage; the log has 10 rows a second
    assert rep.gnss_fixes < 0.5 * rep.ticks
    # the frozen fix used to give row-1 a 6.8 m "error": every GNSS error is now centimetres
    assert rep.errors["gnss"]["row-1"].max_m < 0.1
    assert len(rep.outages) == 1
    o = rep.outages[0]
    assert o.start_s == pytest.approx(2.5, abs=0.15) and o.length_s == pytest.approx(10.2, abs=0.15)
    assert 11.0 < o.dead_reckoned_m < 13.0  # about 1.2 m/s for 10 s
    assert rep.as_dict()["outages"][0]["length_s"] == pytest.approx(o.length_s)
    assert any(line.startswith("  outage 1: at 2.5 s for 10.2 s") for line in rep.notes)


def test_repeat_summary_lists_the_outage(outage):
    line = outage["repeat_out"].strip()
    assert "1 GNSS outage: at 2.5 s for 10.2 s, " in line and "m dead-reckoned, 1-sigma up to " in line


def test_find_outages_by_hand():
    # rows at 1 Hz; fixes at t = 0, 1, 2 then none until t = 6 (a 4 s gap), then each second
    t = np.arange(9.0)
    age = np.array([0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0])
    e = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0])
    n = np.zeros(9)
    sd = np.array([0.01, 0.01, 0.01, 0.05, 0.09, 0.2, 0.02, 0.02, 0.02])
    # the age passes 1.5 s at t = 4: the outage runs from the fix at t = 2 to the one at t = 6,
    # the estimate moving 4 m meanwhile, its 1-sigma reaching 0.2 m at t = 5
    assert find_outages(t, age, e, n, sd) == [Outage(2.0, 4.0, 4.0, 0.2, True)]
    # still out when the log ends: from the fix at t = 2 to the last row at t = 5
    assert find_outages(t[:6], age[:6], e[:6], n[:6], sd[:6]) == [Outage(2.0, 3.0, 3.0, 0.2, False)]
    assert find_outages(t, np.zeros(9), e, n, sd) == []
