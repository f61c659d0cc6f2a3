"""Several passes of one path side by side: the paper's Table 1 (segments x passes, and overall).

Each pass is reported alone by :func:`teachrepeat.report.report_run`; the
"overall" column pools every pass's samples (the paper's Table 1 quotes the
overall MAE ± SD of all passes' samples together, not the mean of the passes'
means). Pure except :func:`report_passes`, which reads the files and writes the
JSON and the figure.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teachrepeat import logs
from teachrepeat.errors import InputFileError
from teachrepeat.report import RunReport, report_run
from teachrepeat.report.checks import figure_suffix_problem
from teachrepeat.report.metrics import GROUPS, Stats, segment_stats


@dataclass
class PassesReport:
    """Several passes of one path.

    Attributes
    ----------
    path : the path file the passes followed.
    passes : each pass's report, in the order given.
    segments : the path's segment labels in path order.
    sources : position sources reported by at least one pass, in report order (``true`` first).
    pooled : ``{source: {segment | "rows" | "turns" | "overall": Stats}}`` over every pass's samples.
    """

    path: str
    passes: tuple[RunReport, ...]
    segments: tuple[str, ...]
    sources: tuple[str, ...]
    pooled: dict[str, dict[str, Stats]]

    def keys(self) -> list[str]:
        """Table rows: the segments any pass reached, in path order, then Rows, Turns, Overall."""
        present = {k for groups in self.pooled.values() for k in groups}
        return [s for s in self.segments if s in present] + [g for g in GROUPS if g in present]

    def cell(self, source: str, key: str, pass_index: int | None) -> Stats | None:
        """A pass's statistics (``pass_index``), or the pooled ones (None); None where there are no samples."""
        groups = self.pooled if pass_index is None else self.passes[pass_index].errors
        return groups.get(source, {}).get(key)

    def as_dict(self) -> dict:
        """The JSON document: every pass's own report, the pooled figures, and each pass against those before."""
        return {
            "path": self.path,
            "passes": [p.as_dict() for p in self.passes],
            "overall": {src: {k: st.as_dict() for k, st in groups.items()} for src, groups in self.pooled.items()},
            "progress": [r.as_dict() for r in pass_progress(self)],
        }


#: The window after each turn in which a pass's largest error is taken (issue 30's "first 5 m after a turn"), m.
EXIT_WINDOW_M = 5.0


@dataclass(frozen=True)
class PassProgress:
    """One pass's figures against the passes before it (``report A B C ...``: passes that learn, issue 30).

    Attributes
    ----------
    index : the pass's place in the order given, from 0.
    source : the position source the figures are of (``true`` when the logs have it, else the estimate's).
    rows_mae_m : the rows' mean |cross-track|, m (NaN: no row sample).
    exit_max_m : the largest |cross-track| in the first :data:`EXIT_WINDOW_M` of a row after a turn, m.
    learned : the memory state the pass drove with (its run log's ``learned`` line), None if it did not learn.
    """

    index: int
    source: str
    rows_mae_m: float
    exit_max_m: float
    learned: str | None

    def as_dict(self) -> dict:
        return {"pass": self.index + 1, "source": self.source, "rows_mae_m": _num(self.rows_mae_m),
                "exit_max_m": _num(self.exit_max_m), "learned": self.learned}


def _num(v: float):
    return None if not np.isfinite(v) else round(float(v), 6)


def exit_max_m(s_m: np.ndarray, cross_track_m: np.ndarray, segment: list[str], window_m: float = EXIT_WINDOW_M) -> float:
    """The largest |cross-track| on rows within ``window_m`` after the end of each turn (the farthest s of its
    samples), m; NaN where no row follows a turn. Pure."""
    seg = np.asarray(segment, dtype=object)
    s, e = np.asarray(s_m, dtype=float), np.abs(np.asarray(cross_track_m, dtype=float))
    rows = np.array([str(g).startswith("row") for g in seg], dtype=bool)
    window = np.zeros(len(s), dtype=bool)
    for turn in {str(g) for g in seg if str(g).startswith("turn")}:
        end = float(np.nanmax(s[seg == turn]))
        window |= rows & (s > end) & (s <= end + window_m)
    ok = window & np.isfinite(e)
    return float(np.max(e[ok])) if np.any(ok) else float("nan")


def pass_progress(report: PassesReport) -> list[PassProgress]:
    """Each pass's rows MAE and turn-exit maximum, of the first source every pass has. Pure."""
    src = next((s for s in report.sources if all(s in p.traces for p in report.passes)), None)
    out = []
    for i, p in enumerate(report.passes):
        rows = p.errors.get(src, {}).get("rows") if src else None
        t = p.traces.get(src) if src else None
        out.append(PassProgress(i, src or "", rows.mae_m if rows is not None else float("nan"),
                                exit_max_m(t.s_m, t.cross_track_m, t.segment) if t is not None else float("nan"),
                                p.job.get("learned")))
    return out


def pool_passes(path_file: str, passes: list[RunReport]) -> PassesReport:
    """Pool the samples of several passes of one path into Table 1's overall column. Pure."""
    if not passes:
        raise ValueError("no pass to pool")
    segments = tuple(dict.fromkeys(s for p in passes for s in p.segments))
    sources = tuple(dict.fromkeys(src for p in passes for src in p.errors))
    pooled: dict[str, dict[str, Stats]] = {}
    for src in sources:
        traces = [p.traces[src] for p in passes if src in p.traces]
        err = np.concatenate([np.abs(t.cross_track_m) for t in traces])
        seg = [label for t in traces for label in t.segment]
        pooled[src] = segment_stats(err, seg, order=segments)
    return PassesReport(path_file, tuple(passes), segments, sources, pooled)


def report_passes(runlog_files, path_file: str | Path, json_file: str | Path | None = None,
                  figure_file: str | Path | None = None, force: bool = False,
                  accept_damaged: bool = False) -> PassesReport:
    """Table 1 of several passes of one path: each run log reported, then pooled.

    Parameters
    ----------
    runlog_files : two or more run logs written by ``repeat`` along ``path_file``.
    path_file : the path they followed.
    json_file : write :meth:`PassesReport.as_dict` here (optional).
    figure_file : write the passes over the path, their signed error against distance and the box plots
        of rows and turns per pass here (optional; the paper's Figs 16-17); the JSON lists its parts.
    force : write over an existing ``json_file`` or ``figure_file``, and report on run logs that
        followed another path (as :func:`report_run`).
    accept_damaged : report on run logs that are not as repeat wrote them (as :func:`report_run`).

    Raises
    ------
    OutputRefused
        an output exists without ``force``, or is one of the inputs.
    InputFileError
        a run log cannot be reported on (see :func:`report_run`), or one is given twice.
    """
    bad_suffix = figure_suffix_problem("--figure", figure_file)
    if bad_suffix:
        raise InputFileError(bad_suffix)
    # Each pass one run log, or the logs of one pass in driving order (report.parts.pass_chains).
    entries = [str(f) if isinstance(f, (str, Path)) else [str(x) for x in f] for f in runlog_files]
    files = [x for e in entries for x in ([e] if isinstance(e, str) else e)]
    if not files:
        raise InputFileError("give at least one run log")
    seen: dict[Path, str] = {}
    for f in files:
        key = Path(f).resolve()
        if key in seen:
            raise InputFileError(f"{f} is given twice (also as {seen[key]}); each pass once")
        seen[key] = f
    inputs = [("path", path_file)] + [(f"run log {i + 1}", f) for i, f in enumerate(files)]
    logs.check_outputs([("--json", json_file), ("--figure", figure_file)], inputs, force=force, stdout_ok=("--json",))
    report = pool_passes(str(path_file), [report_run(e if isinstance(e, str) or len(e) > 1 else e[0], path_file, force=force,
                                                                accept_damaged=accept_damaged) for e in entries])
    figure = {}
    if figure_file is not None:
        from teachrepeat.pathio import load_path
        from teachrepeat.report.figures import passes_figure

        figure = {"figure": {"file": Path(figure_file).name,
                             "parts": passes_figure(report, load_path(path_file)[0], Path(figure_file))}}
    if json_file is not None:  # where it came from first: every file says so
        sources = {"path": path_file, **{f"runlog {i + 1}": f for i, f in enumerate(files)}}
        logs.write_text(json_file, json.dumps({"provenance": logs.provenance_of(sources), **report.as_dict(),
                                               **figure}, indent=2) + "\n")
    return report
