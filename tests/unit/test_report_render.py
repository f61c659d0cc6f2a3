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


# -- issue 32 item 2: ten passes fit at every width from 60, every figure whole -------------------------------------

def _ten():
    rng = np.random.default_rng(7)
    runs = []
    for k in range(10):
        scale = 0.01 * (k + 1)  # pass 10's figures are ten times pass 1's: columns of different widths
        runs.append(_run(f"field-b-pass-{k + 1:02d}.csv",
                         {s: list(rng.normal(0.0, scale, 6)) for s in SEGMENTS}))
    return pool_passes("path.csv", runs)


@pytest.mark.parametrize("width", [60, 61, 72, 80, 99, 100, 120, 160])
def test_ten_passes_print_every_figure_whole(width):
    ten = _ten()
    lines = _lines(render_passes, ten, width)
    assert max(len(x) for x in lines) <= width
    assert not any("…" in x for x in lines)
    text = "\n".join(lines)
    cells = text.replace(" ± ", "±")  # the full layout spells MAE ± SD with spaces
    for i in range(10):
        assert f"pass {i + 1}" in text and f"pass {i + 1}: field-b-pass-{i + 1:02d}.csv" in text
        for key in ("row-1", "turn-1", "row-2", "rows", "turns", "overall"):
            st = ten.cell("gnss", key, i)
            for figure in (f"{st.mae_m:.3f}±{st.sd_m:.3f}", f"{st.p95_m:.3f}", f"{st.max_m:.3f}"):
                assert figure in cells, (width, i, key, figure)
    assert f"{ten.pooled['gnss']['overall'].mae_m:.3f}±{ten.pooled['gnss']['overall'].sd_m:.3f}" in cells
    if width < 100:
        assert "of 10" in text  # stacked: "passes 1–3 of 10"


def test_each_pass_says_its_tracker_rate_and_speed():
    ten = _ten()
    ten.passes[0].job.update(tracker="PaperPursuit", rate_hz=1.0, speed_mps=0.8)
    text = "\n".join(_lines(render_passes, ten, 160))
    assert "pass 1: field-b-pass-01.csv  stop end of path, 0.05 m from the end, 60.0 s; PaperPursuit 1 Hz 0.80 m/s" in text


def test_the_job_is_read_from_the_run_logs_header():
    from teachrepeat.report import pass_job

    job = pass_job({"tracker": "preview", "rate_hz": "10", "profile": "mpr-tifton",
                    "overrides": "--tracker paper, --speed 0.8"}, np.array([0.5, 1.2, np.nan]))
    assert job == {"tracker": "preview", "rate_hz": 10.0, "speed_mps": 0.8, "speed_from": "--speed",
                   "profile": "mpr-tifton", "profile_file": None, "overrides": "--tracker paper, --speed 0.8",
                   "learned": None}
    assert pass_job({"learned": "path.learned.csv: new memory (nothing learned yet)"})["learned"].endswith("yet)")
    job = pass_job({"overrides": "none"}, np.array([0.5, 1.2, np.nan]))
    assert (job["speed_mps"], job["speed_from"], job["tracker"], job["rate_hz"]) == (
        1.2, "highest speed_target_mps logged", None, None)
    assert pass_job({})["speed_mps"] is None


def test_the_exaggeration_keeps_the_error_within_the_field():
    from teachrepeat.path import fit_path
    from teachrepeat.report.figures import EXAGGERATED_MAX_FRACTION, exaggeration_for

    n = np.arange(0.0, 18.0, 0.2)
    path = fit_path(np.full(n.size, 300000.0) + 0.001 * n, 3500000.0 + n)  # an 18 m row
    assert exaggeration_for(path, 0.03) == 50.0  # centimetres: the paper's ×50
    assert exaggeration_for(path, 0.1) == 10.0
    assert exaggeration_for(path, 1.2) == 1.0  # a failed pass's metre: drawn as it is
    for err in (0.001, 0.01, 0.05, 0.2, 0.5):
        f = exaggeration_for(path, err)
        assert f == 1.0 or f * err <= EXAGGERATED_MAX_FRACTION * 18.0


def test_a_long_title_is_wrapped_until_it_fits():
    from teachrepeat.report.figures import _pyplot, fit_title

    plt = _pyplot()
    fig = plt.figure(figsize=(6, 4))
    reason = "cross-track error 1.20 m beyond max_cross_track_m 1.0 m: the rover left its path and was stopped"
    lines = fit_title(fig, f"pass-with-a-long-name.csv: stop {reason}, 26.09 m left to drive")
    fig.canvas.draw()
    box = fig._suptitle.get_window_extent(fig.canvas.get_renderer())
    assert len(lines) > 1 and box.x0 >= 0 and box.x1 <= fig.bbox.width
    assert " ".join(lines) == f"pass-with-a-long-name.csv: stop {reason}, 26.09 m left to drive"
    plt.close(fig)
