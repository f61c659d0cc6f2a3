"""The ``report`` service: how well a pass followed its taught path.

Cross-track errors come from projecting each tick's position onto the path
(:func:`teachrepeat.path.project_many`), for up to three sources:

- ``true``: the simulator's true pose (simulation only);
- ``gnss``: the GNSS fix carried to the reference point, as the paper measured;
- ``estimate``: the EKF estimate the controller acted on.

Metrics are in :mod:`teachrepeat.report.metrics` (pure), the table in
:mod:`teachrepeat.report.render`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from teachrepeat import logs
from teachrepeat.errors import InputFileError
from teachrepeat.report.metrics import Stats, segment_stats

#: Sources in the order they are reported; ``true`` first when present.
SOURCES = (
    ("true", "true_easting_m", "true_northing_m"),
    ("gnss", "gnss_easting_m", "gnss_northing_m"),
    ("estimate", "est_easting_m", "est_northing_m"),
)

#: Run-log columns the report cannot do without.
REQUIRED_COLUMNS = ("t_s", "est_easting_m", "est_northing_m", "gnss_easting_m", "gnss_northing_m",
                    "stop_reason")


@dataclass
class Trace:
    """One source's positions and their projections (for the figure)."""

    easting_m: np.ndarray
    northing_m: np.ndarray
    s_m: np.ndarray
    cross_track_m: np.ndarray
    segment: list[str]


@dataclass
class RunReport:
    """The result of :func:`report_run`.

    Attributes
    ----------
    runlog, path : the files reported on.
    stop_reason : the pass's last non-empty stop reason ("" if none was logged).
    end_distance_m : distance from the last true (else estimated) position to the path's end.
    duration_s : first to last tick.
    ticks : run-log rows read.
    segments : the path's segment labels in path order.
    errors : ``{source: {segment | "rows" | "turns" | "overall": Stats}}``, sources
        in report order (``true`` first when present).
    traces : per-source positions and projections.
    """

    runlog: str
    path: str
    stop_reason: str
    end_distance_m: float
    duration_s: float
    ticks: int
    segments: tuple[str, ...]
    errors: dict[str, dict[str, Stats]]
    traces: dict[str, Trace] = field(default_factory=dict, repr=False)

    def as_dict(self) -> dict:
        """The JSON document written by :func:`report_run`."""
        return {
            "runlog": self.runlog,
            "path": self.path,
            "stop_reason": self.stop_reason,
            "end_distance_m": _json_float(self.end_distance_m),
            "duration_s": _json_float(self.duration_s),
            "errors": {src: {k: st.as_dict() for k, st in groups.items()}
                       for src, groups in self.errors.items()},
        }


def _json_float(v: float):
    return None if v is None or not math.isfinite(v) else float(v)


def report_run(runlog_file: str | Path, path_file: str | Path, json_file: str | Path | None = None,
               figure_file: str | Path | None = None) -> RunReport:
    """Cross-track error per segment of a pass, from its run log and its path.

    Parameters
    ----------
    runlog_file : run log written by ``repeat``.
    path_file : the path the pass followed.
    json_file : write the report as JSON here (optional).
    figure_file : write a PNG figure here (optional): path and traces, and
        absolute error against arc length.

    Raises
    ------
    InputFileError
        unreadable files, a run log without the required columns, or no usable tick.
    """
    from teachrepeat.path import project_many
    from teachrepeat.pathio import load_path

    path, _zone = load_path(path_file)
    table = logs.read_table(runlog_file, kind="runlog", required=REQUIRED_COLUMNS)
    where = table.path
    if len(table) == 0:
        raise InputFileError(f"{where}: the run log has no ticks")

    order = tuple(dict.fromkeys(path.segment))
    errors: dict[str, dict[str, Stats]] = {}
    traces: dict[str, Trace] = {}
    for name, ecol, ncol in SOURCES:
        if not (table.has(ecol) and table.has(ncol)):
            continue
        e, n = table.floats(ecol), table.floats(ncol)
        ok = np.isfinite(e) & np.isfinite(n)
        if not ok.any():
            continue  # e.g. no true pose outside simulation, or no fix at all
        e, n = e[ok], n[ok]
        s, ct, seg = project_many(path, e, n)
        traces[name] = Trace(e, n, s, ct, seg)
        errors[name] = segment_stats(np.abs(ct), seg, order=order)
    if not errors:
        raise InputFileError(f"{where}: no tick has a position to report on")

    reasons = [r for r in table.text("stop_reason") if r]
    stop_reason = reasons[-1] if reasons else ""
    t = table.floats("t_s")
    t = t[np.isfinite(t)]
    duration = float(t[-1] - t[0]) if len(t) else math.nan
    last = traces.get("true") or traces.get("estimate") or traces.get("gnss")
    end_distance = float(math.hypot(last.easting_m[-1] - path.easting_m[-1],
                                    last.northing_m[-1] - path.northing_m[-1]))

    report = RunReport(str(runlog_file), str(path_file), stop_reason, end_distance, duration,
                       len(table), order, errors, traces)
    if json_file is not None:
        out = Path(json_file)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(report.as_dict(), indent=2) + "\n", encoding="utf-8")
        except OSError as exc:
            raise InputFileError(f"cannot write {out}: {exc.strerror}") from None
    if figure_file is not None:
        _figure(report, path, Path(figure_file))
    return report


def _figure(report: RunReport, path, out: Path) -> None:
    """Path and traces in metres from the path's start, and |error| against s."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e0, n0 = float(path.easting_m[0]), float(path.northing_m[0])
    colours = {"true": "tab:green", "gnss": "tab:orange", "estimate": "tab:blue"}
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 10), gridspec_kw={"height_ratios": [3, 1.4]})
    try:
        ax1.plot(path.easting_m - e0, path.northing_m - n0, color="black", lw=1.2, label="taught path")
        for name, tr in report.traces.items():
            ax1.plot(tr.easting_m - e0, tr.northing_m - n0, lw=0.9, color=colours.get(name), label=name)
            ax2.plot(tr.s_m, np.abs(tr.cross_track_m), lw=0.9, color=colours.get(name), label=name)
        ax1.set_aspect("equal", adjustable="datalim")
        ax1.set_xlabel("east of path start (m)")
        ax1.set_ylabel("north of path start (m)")
        ax1.set_title(f"{Path(report.runlog).name}: stop {report.stop_reason or '?'}, "
                      f"end distance {report.end_distance_m:.2f} m")
        ax1.legend(loc="best", fontsize="small")
        ax1.grid(True, lw=0.3)
        # Shade the turns so the error plot reads against the segments.
        for label, a, b in path.segment_spans():
            if label.startswith("turn"):
                ax2.axvspan(path.s_m[a], path.s_m[b], color="0.9", lw=0)
        ax2.set_xlabel("arc length along path (m)")
        ax2.set_ylabel("|cross-track error| (m)")
        ax2.grid(True, lw=0.3)
        ax2.legend(loc="best", fontsize="small")
        fig.tight_layout()
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            fig.savefig(out, dpi=120)
        except OSError as exc:
            raise InputFileError(f"cannot write {out}: {exc.strerror}") from None
    finally:
        plt.close(fig)


__all__ = ["RunReport", "Stats", "Trace", "report_run", "segment_stats"]
