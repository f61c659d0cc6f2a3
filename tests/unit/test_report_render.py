"""The report tables at fixed console widths: Table 1's layout, hand-worked pooled figures, nothing wider than the terminal."""

import numpy as np
import pytest
from rich.console import Console

from teachrepeat.report import RunReport, Trace
from teachrepeat.report.metrics import segment_stats
from teachrepeat.report.passes import pool_passes
from teachrepeat.report.render import render_passes, render_report

SEGMENTS = ("row-1", "turn-1", "row-2")


def _run(name: str, errors_by_segment: dict[str, list[float]], stop="end of path") -> RunReport:
    """A pass whose signed cross-track errors per segment are given (one source, ``gnss``)."""
    seg = [s for s in SEGMENTS for _ in errors_by_segment.get(s, [])]
    ct = np.array([e for s in SEGMENTS for e in errors_by_segment.get(s, [])])
    z = np.zeros(ct.size)
    tr = Trace(z, z, np.arange(ct.size, dtype=float), ct, seg)
    return RunReport(name, "path.csv", stop, 0.05, 60.0, ct.size, SEGMENTS,
                     {"gnss": segment_stats(np.abs(ct), seg, order=SEGMENTS)}, {"gnss": tr})


@pytest.fixture
def three():
    return pool_passes("path.csv", [
        _run("pass1.csv", {"row-1": [0.01, -0.03], "turn-1": [0.2, -0.4], "row-2": [0.02]}),
        _run("pass2.csv", {"row-1": [0.05], "turn-1": [0.1], "row-2": [-0.04, 0.06]}),
        _run("pass3.csv", {"row-1": [0.02], "turn-1": [-0.3]}, stop="cross-track error 0.5 m"),  # stopped in the turn
    ])


def test_pooled_figures_by_hand(three):
    g = three.pooled["gnss"]
    # row-1 of every pass: |0.01|, |-0.03|, 0.05, 0.02 -> mean 0.0275
    assert g["row-1"].n == 4 and g["row-1"].mae_m == pytest.approx(0.0275)
    assert g["row-1"].sd_m == pytest.approx(np.std([0.01, 0.03, 0.05, 0.02], ddof=1))
    assert g["row-1"].max_m == pytest.approx(0.05)
    # turns: 0.2 0.4 0.1 0.3 -> mean 0.25; 95th percentile by linear interpolation: 0.3 + 0.85 * 0.1
    assert g["turns"].mae_m == pytest.approx(0.25)
    assert g["turns"].p95_m == pytest.approx(0.385)
    # rows pools row-1 and row-2: 0.01 0.03 0.05 0.02 0.02 0.04 0.06 -> 0.23 / 7
    assert g["rows"].n == 7 and g["rows"].mae_m == pytest.approx(0.23 / 7)
    assert g["overall"].n == 11
    assert three.keys() == ["row-1", "turn-1", "row-2", "rows", "turns", "overall"]
    assert three.cell("gnss", "row-2", 2) is None  # pass 3 never reached row 2
    assert three.cell("gnss", "row-2", 1).mae_m == pytest.approx(0.05)


def _lines(render, report, width):
    console = Console(width=width, record=True, color_system=None)
    render(report, console)
    return console.export_text(styles=False).splitlines()


@pytest.mark.parametrize("width", [40, 60])
def test_narrower_than_80_still_fits(three, width):
    assert max(len(x) for x in _lines(render_passes, three, width)) <= width


@pytest.mark.parametrize("width", [80, 99, 100, 120, 160, 200])
def test_table1_fits_every_width(three, width):
    lines = _lines(render_passes, three, width)
    assert max(len(x) for x in lines) <= width
    assert not any("…" in x for x in lines)  # nothing cut
    text = "\n".join(lines)
    for word in ("row-1", "turn-1", "row-2", "Rows", "Turns", "Overall", "pass 1", "pass 2", "pass 3", "all passes",
                 "pass3.csv", "cross-track error 0.5 m"):
        assert word in text
    # pooled row-1 MAE ± SD, as worked above, in either layout's spelling
    sd = np.std([0.01, 0.03, 0.05, 0.02], ddof=1)
    assert f"0.028 ± {sd:.3f}" in text or f"0.028±{sd:.3f}" in text


def test_compact_under_100_full_above(three):
    narrow = "\n".join(_lines(render_passes, three, 80))
    wide = "\n".join(_lines(render_passes, three, 160))
    # compact: MAE±SD over "95th max" in one cell; full: its own columns with their headings
    assert "0.250±0.129" in narrow and "0.385 0.400" in narrow and "95th" not in narrow.split("\n", 3)[3]
    assert "0.250 ± 0.129" in wide and "95th" in wide
    row = next(x for x in wide.splitlines() if x.strip().strip("│┃ ").startswith("Turns"))
    cells = [c.strip() for c in row.strip().strip("│").split("│")]
    # Turns: pass 1 (0.2, 0.4), pass 2 (0.1), pass 3 (0.3), all
    assert cells == ["Turns", "0.300 ± 0.141", "0.390", "0.400", "0.100 ± 0.000", "0.100", "0.100",
                     "0.300 ± 0.000", "0.300", "0.300", "0.250 ± 0.129", "0.385", "0.400"]
    assert len([x for x in wide.splitlines() if "–" in x]) == 1  # only row-2 of pass 3 is empty


@pytest.mark.parametrize("width", [80, 100, 160])
def test_one_pass_fits(width):
    rep = _run("pass1.csv", {"row-1": [0.01, -0.03], "turn-1": [0.2, -0.4], "row-2": [0.02]})
    lines = _lines(render_report, rep, width)
    assert max(len(x) for x in lines) <= width
    text = "\n".join(lines)
    assert "0.300" in text and "end of path" in text and "Overall" in text
