"""The report as rich tables in the style of the paper's Table 1, fitted to the terminal.

Two layouts of each table: the full one (``MAE ± SD``, 95th percentile and
maximum each in its own column) when it fits the console, and a compact one
(the three figures stacked in one cell per pass or source) when it does not,
e.g. in an 80-column terminal. Rich wraps the titles and lines of text; the
tables are chosen so that no cell needs to be cut: passes side by side that
do not fit even compact are stacked, as many to a table as fit
(``passes 1-4 of 10``), so that at any width of 60 columns or more every figure
of every pass is printed whole.
"""

from __future__ import annotations

import math

from typing import Callable

from teachrepeat.control.safety import END_OF_PATH
from teachrepeat.report import RunReport
from teachrepeat.report.metrics import Stats
from teachrepeat.report.passes import GROUPS, PassesReport

_GROUP_TITLES = {"rows": "Rows", "turns": "Turns", "overall": "Overall"}
_TITLES = {"true": "true", "gnss": "GNSS", "estimate": "estimate"}
_SOURCE_WORDS = {"true": "true pose (simulation)", "gnss": "GNSS at the reference point, as the paper measured",
                 "estimate": "estimate the controller acted on"}
_NONE = "–"
#: Width above which the full layout is tried first, columns (the issue: compact under 100).
FULL_LAYOUT_MIN_COLUMNS = 100


def _width(table, console) -> int:
    """Columns the table takes when nothing is wrapped."""
    from rich.measure import Measurement

    return Measurement.get(console, console.options.update_width(100_000), table).maximum


def _fitting(console, build: Callable[[bool], object]):
    """The full table when the console is wide enough for it, else the compact one."""
    if console.width >= FULL_LAYOUT_MIN_COLUMNS:
        full = build(False)
        if _width(full, console) <= console.width:
            return full
    return build(True)


def _mae(st: Stats | None, compact: bool) -> str:
    if st is None:
        return _NONE
    return f"{st.mae_m:.3f}±{st.sd_m:.3f}" if compact else f"{st.mae_m:.3f} ± {st.sd_m:.3f}"


def _stacked(st: Stats | None) -> str:
    """Compact cell: MAE ± SD over 95th percentile and maximum."""
    return _NONE if st is None else f"{_mae(st, True)}\n{st.p95_m:.3f} {st.max_m:.3f}"


def _full(st: Stats | None) -> list[str]:
    if st is None:
        return [_NONE, _NONE, _NONE]
    return [_mae(st, False), f"{st.p95_m:.3f}", f"{st.max_m:.3f}"]


def _label(key: str) -> str:
    return _GROUP_TITLES.get(key, key)


def _table(title: str, compact: bool):
    from rich import box
    from rich.table import Table

    # The compact layout drops the vertical rules: three columns of borders are what an 80-column terminal lacks.
    return Table(title=title, title_justify="left", box=box.SIMPLE_HEAD if compact else box.HEAVY_HEAD,
                 pad_edge=not compact, collapse_padding=compact)


def _add_rows(table, keys: list[str], cells: Callable[[str], list[str]], compact: bool) -> None:
    first_group = next((k for k in keys if k in GROUPS), None)
    for key in keys:
        if key == first_group:
            table.add_section()
        table.add_row(_label(key), *cells(key), end_section=compact and key not in GROUPS)


def render_report(report: RunReport, console) -> None:
    """Print one pass's report: one line per segment, then Rows, Turns and Overall, per source;
    then the stop, the GNSS fixes and outages, and the valves' switching (:attr:`RunReport.notes`).

    Parameters
    ----------
    report : from :func:`teachrepeat.report.report_run`.
    console : a ``rich.console.Console``; the table fits its width.
    """
    sources = list(report.errors)
    keys = [s for s in report.segments if any(s in report.errors[src] for src in sources)]
    keys += [k for groups in report.errors.values() for k in groups if k not in keys and k not in GROUPS]
    keys = list(dict.fromkeys(keys)) + [g for g in GROUPS if any(g in report.errors[s] for s in sources)]

    def build(compact: bool):
        table = _table(f"Cross-track error (m) — {report.runlog}", compact)
        table.add_column("segment", style="bold", no_wrap=True)
        for src in sources:
            t = _TITLES.get(src, src)
            if compact:
                table.add_column(f"{t}\nMAE±SD\np95 max", justify="right")  # folded, not cut, when narrower still
            else:
                for i, head in enumerate(("MAE ± SD (m)", "95th pct", "max", "n")):
                    table.add_column(f"{t if i == 0 else ''}\n{head}", justify="right", no_wrap=True)

        def cells(key: str) -> list[str]:
            out = []
            for src in sources:
                st = report.errors[src].get(key)
                out += [_stacked(st)] if compact else _full(st) + [str(st.n) if st else "0"]
            return out

        _add_rows(table, keys, cells, compact)
        return table

    console.print(_fitting(console, build))
    end = ("distance to path end" if report.stop_reason == str(END_OF_PATH) else "left to drive along the path")
    console.print(f"stop reason: [bold]{report.stop_reason or 'none logged'}[/bold]   "
                  f"{end}: {_distance(report)}   duration: {report.duration_s:.1f} s")
    for line in report.notes:
        console.print(line, markup=False, highlight=False)


def _distance(report: RunReport) -> str:
    d = report.end_distance_m
    return f"{d:.2f} m" if d == d else "unknown"


def _job(p: RunReport) -> str:
    """A pass's tracker, rate and speed, as its run log's header has them ("" when it has none of them)."""
    job = p.job
    parts = [job.get("tracker") or "",
             f"{job['rate_hz']:g} Hz" if job.get("rate_hz") is not None else "",
             f"{job['speed_mps']:.2f} m/s" if job.get("speed_mps") is not None else ""]
    return " ".join(x for x in parts if x)


def _groups(console, columns: list, build: Callable[[list, bool], object]) -> list[list]:
    """The passes' columns in tables that fit: all in one if they fit, else as many to a table as fit, in order.

    ``build(columns, compact)`` makes a table of those columns. A column that does not fit
    alone (a console under 60 columns) gets a table of its own, folded by rich.
    """
    if _width(build(columns, True), console) <= console.width:
        return [columns]
    groups: list[list] = [[]]
    for col in columns:
        trial = groups[-1] + [col]
        if groups[-1] and _width(build(trial, True), console) > console.width:
            groups.append([col])
        else:
            groups[-1] = trial
    return groups


def render_passes(report: PassesReport, console) -> None:
    """Print several passes side by side, one table per position source, as the paper's Table 1.

    Rows are the path's segments, then Rows, Turns and Overall; columns are the
    passes in the order given and all passes pooled. Each cell is MAE ± SD with
    the 95th percentile and the maximum. Passes that do not fit side by side are
    stacked in several tables, never cut; each pass's file, tracker, rate and
    speed follow on a line of its own.

    Parameters
    ----------
    report : from :func:`teachrepeat.report.passes.report_passes`.
    console : a ``rich.console.Console``; the tables fit its width.
    """
    keys = report.keys()
    n = len(report.passes)
    columns: list[tuple[str, int | None]] = [(f"pass {i + 1}", i) for i in range(n)]
    columns.append(("all passes", None))
    for src in report.sources:
        def build(cols: list, compact: bool, src=src, part: str = ""):
            title = f"Cross-track error (m), {_SOURCE_WORDS.get(src, src)}: " + (
                "MAE±SD over 95th pct and max" if compact else "MAE ± SD, 95th percentile, maximum") + part
            table = _table(title, compact)
            table.add_column("segment", style="bold", no_wrap=True)
            for name, _ in cols:
                if compact:
                    # whole or folded, never cut: the tables are sized so that folding is needed only under 60 columns
                    table.add_column(name, justify="right", no_wrap=len(cols) > 1, overflow="fold")
                else:
                    table.add_column(f"{name}\nMAE ± SD", justify="right", no_wrap=True)
                    table.add_column("\n95th", justify="right", no_wrap=True)
                    table.add_column("\nmax", justify="right", no_wrap=True)

            def cells(key: str) -> list[str]:
                out: list[str] = []
                for _, i in cols:
                    st = report.cell(src, key, i)
                    out += [_stacked(st)] if compact else _full(st)
                return out

            _add_rows(table, keys, cells, compact)
            return table

        if console.width >= FULL_LAYOUT_MIN_COLUMNS:
            full = build(columns, False)
            if _width(full, console) <= console.width:
                console.print(full)
                continue
        groups = _groups(console, columns, build)
        for g in groups:
            passes = [i for _, i in g if i is not None]
            part = ""
            if len(groups) > 1:
                span = (f"pass {passes[0] + 1}" if len(passes) == 1 else f"passes {passes[0] + 1}–{passes[-1] + 1}") \
                    if passes else "all passes"
                part = f" ({span} of {n}{', and all passes' if passes and g[-1][1] is None else ''})"
            console.print(build(g, True, part=part))
    for i, p in enumerate(report.passes):
        rows = p.switching.get("rows")
        valves = f", {rows.per_m:.2f} relay switches per metre on rows" if rows and rows.distance_m > 0 else ""
        job = _job(p)
        console.print(f"pass {i + 1}: {p.runlog}  stop [bold]{p.stop_reason or 'none logged'}[/bold], "
                      f"{_distance(p)} from the end, {p.duration_s:.1f} s{valves}{'; ' + job if job else ''}")
        if p.accepted:  # what --accept-damaged-log let through, said of each pass as of one
            console.print(f"pass {i + 1}: {p.notes[-1]}", markup=False, highlight=False)
    _render_progress(report, console)


def _change(now: float, then: float) -> str:
    """``-31%``: the change from ``then`` to ``now``; "" when either is unknown or ``then`` is 0."""
    if not (math.isfinite(now) and math.isfinite(then)) or then == 0:
        return ""
    return f"{100.0 * (now / then - 1.0):+.0f}%"


def _render_progress(report: PassesReport, console) -> None:
    """Each pass against the passes before it: rows MAE and the turn exits' largest error, with the change from
    pass 1 and from the pass before, and the memory each learned pass drove with (``repeat --learn``)."""
    from teachrepeat.report.passes import EXIT_WINDOW_M, pass_progress

    rows = pass_progress(report)
    if len(rows) < 2 or not rows[0].source:
        return
    table = _table(f"Pass by pass, {_SOURCE_WORDS.get(rows[0].source, rows[0].source)}: against pass 1 and the pass "
                   "before", False)
    for name in ("pass", "rows MAE (m)", "vs 1", "vs prev", f"exit {EXIT_WINDOW_M:g} m max (m)", "vs 1", "vs prev",
                 "memory (repeat --learn)"):
        # Folded where the screen is narrow, never cut (as the tables above).
        table.add_column(name, justify="left" if name.startswith(("pass", "memory")) else "right", overflow="fold")
    first = rows[0]
    for i, r in enumerate(rows):
        prev = rows[i - 1] if i else r
        table.add_row(str(r.index + 1), _metres(r.rows_mae_m), _change(r.rows_mae_m, first.rows_mae_m) if i else "",
                      _change(r.rows_mae_m, prev.rows_mae_m) if i else "", _metres(r.exit_max_m),
                      _change(r.exit_max_m, first.exit_max_m) if i else "",
                      _change(r.exit_max_m, prev.exit_max_m) if i else "", _short_sha(r.learned) or "not a learned pass")
    console.print(table)


def _short_sha(text: str | None) -> str | None:
    """A memory state with its SHA-256 cut to 12 digits, as enough to tell two apart on a screen."""
    import re

    return None if text is None else re.sub(r"\b([0-9a-f]{12})[0-9a-f]{52}\b", r"\1", text)


def _metres(v: float) -> str:
    return f"{v:.3f}" if math.isfinite(v) else "-"
