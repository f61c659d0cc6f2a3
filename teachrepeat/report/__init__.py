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
from teachrepeat.control.safety import END_OF_PATH
from teachrepeat.errors import InputFileError
from teachrepeat.geo import utm_plausible
from teachrepeat.report.checks import ACCEPT_FLAG, figure_suffix_problem, one_line, runlog_problems
from teachrepeat.report.metrics import (GROUPS, Outage, Stats, Switching, find_outages, relay_switch_increments,
                                        segment_stats, segment_switching)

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
    s_m_rows: np.ndarray | None = field(default=None, repr=False)  # every log row's s (NaN: no position there)


@dataclass
class RunReport:
    """The result of :func:`report_run`.

    Attributes
    ----------
    runlog, path : the files reported on.
    stop_reason : the pass's last non-empty stop reason ("" if none was logged).
    end_distance_m : from the last true (else estimated) position to the path's end (its start for a
        ``repeat --reverse`` pass): straight, for a pass that reached it (stop reason "end of path"); along
        the path, for one that stopped early.
    duration_s : first to last tick.
    ticks : run-log rows read.
    segments : the path's segment labels in path order.
    errors : ``{source: {segment | "rows" | "turns" | "overall": Stats}}``, sources
        in report order (``true`` first when present). The GNSS figures count
        fixes: a run log carries each fix on one row only.
    traces : per-source positions and projections.
    gnss_fixes : distinct fixes in the log (rows with GNSS cells).
    outages : each GNSS outage of the pass (from ``fix_age_s``; none for a log without it).
    switching : relay switches per segment, rows, turns and overall, over the distance the
        estimate drove there (from ``relay_switches``; empty for a log without it).
    accepted : what is wrong with the run log, reported on all the same (``--accept-damaged-log``),
        one line (:func:`teachrepeat.report.checks.one_line`); "" for a log as repeat wrote it.
    job : what the pass was asked to do, from its run log's header (:func:`pass_job`): ``tracker``,
        ``rate_hz``, ``speed_mps`` and where that came from (``speed_from``), ``profile``, ``overrides``.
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
    gnss_fixes: int = 0
    outages: list[Outage] = field(default_factory=list)
    switching: dict[str, Switching] = field(default_factory=dict)
    accepted: str = ""
    job: dict = field(default_factory=dict)
    parts: list = field(default_factory=list)  # report.parts.Part of each run log of the pass, in driving order
    joins: list = field(default_factory=list)  # each join's approach ({"segment": "join-N", ...}), for --join/--resume

    @property
    def seams_s_m(self) -> list[float]:
        """Arc length where each log after the first takes over (a resumed pass's seams), m."""
        return [p.get("from_s_m") for p in self.parts_dicts[1:] if p.get("from_s_m") is not None]

    @property
    def parts_dicts(self) -> list[dict]:
        s = self.traces["estimate"].s_m_rows if "estimate" in self.traces else None
        return [p.as_dict(s) for p in self.parts] if s is not None else []

    @property
    def notes(self) -> list[str]:
        """Lines to print under the table: the fixes counted, every outage, and the valves' switching."""
        lines = [f"GNSS: {self.gnss_fixes} fixes over {self.ticks} log rows; "
                 + (f"{len(self.outages)} outage{'s' if len(self.outages) > 1 else ''}" if self.outages else "no outage")]
        lines += [f"  outage {i + 1}: {o.text}" for i, o in enumerate(self.outages)]
        if self.switching:
            def per_m(sw: Switching) -> str:
                return "–" if math.isnan(sw.per_m) else f"{sw.per_m:.2f}"
            segments = ", ".join(f"{k} {per_m(sw)}" for k, sw in self.switching.items() if k not in GROUPS)
            groups = "".join(f"; {k} {per_m(sw)} ({sw.switches} in {sw.distance_m:.1f} m)"
                             for k, sw in self.switching.items() if k in ("rows", "turns"))
            lines.append(f"relay switches per metre: {segments}{groups}")
        if len(self.parts) > 1:
            def span(d):
                return "" if d["from_s_m"] is None else f" (s = {d['from_s_m']:.1f}–{d['to_s_m']:.1f} m)"
            lines.append(f"one pass in {len(self.parts)} logs: " + ", ".join(
                f"{Path(d['runlog']).name}{span(d)}" for d in self.parts_dicts))
        for j in self.joins:
            lines.append(f"{j['segment']}: the approach after joining the path at s = {j['from_s_m']:.1f} m, to "
                         f"s = {j['to_s_m']:.1f} m ({j['rows']} rows), in neither rows nor turns")
        if self.accepted:
            lines.append(f"reported with {ACCEPT_FLAG} although {self.accepted}")
        return lines

    def as_dict(self) -> dict:
        """The JSON document written by :func:`report_run`."""
        return {
            "runlog": self.runlog,
            "path": self.path,
            "job": dict(self.job),
            "stop_reason": self.stop_reason,
            "end_distance_m": _json_float(self.end_distance_m),
            "duration_s": _json_float(self.duration_s),
            "gnss_fixes": self.gnss_fixes,
            "outages": [{k: _json_float(v) if isinstance(v, float) else v for k, v in o.as_dict().items()}
                        for o in self.outages],
            "errors": {src: {k: st.as_dict() for k, st in groups.items()}
                       for src, groups in self.errors.items()},
            "relay_switches": {k: sw.as_dict() for k, sw in self.switching.items()},
            **({"accepted_log_problems": self.accepted} if self.accepted else {}),
            **({"parts": self.parts_dicts} if len(self.parts) > 1 else {}),
            **({"joins": list(self.joins)} if self.joins else {}),
        }


def _json_float(v: float):
    return None if v is None or not math.isfinite(v) else float(v)


def _header_number(text: str | None) -> float | None:
    try:
        v = float(text) if text is not None else math.nan
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def pass_job(meta: dict[str, str], speed_target_mps: np.ndarray | None = None) -> dict:
    """What a pass was asked to do, from its run log's header lines. Pure.

    Parameters
    ----------
    meta : the header's ``key: value`` lines (``tracker``, ``rate_hz``, ``profile``, ``overrides``...).
    speed_target_mps : the log's target speed per row, for a header that does not say the speed.

    Returns
    -------
    ``{"tracker", "rate_hz", "speed_mps", "speed_from", "profile", "profile_file", "overrides", "learned"}``
    (``learned``: the memory state a ``repeat --learn`` pass drove with); None
    where the log does not say. The speed is ``--speed`` when the overrides name it, else the
    highest target speed logged (every slowdown lowers the target, none raises it).
    """
    overrides = meta.get("overrides")
    speed, speed_from = _header_number(meta.get("speed_mps")), "header speed_mps"
    if speed is None and overrides:
        given = dict(part.strip().split(" ", 1) for part in overrides.split(",") if " " in part.strip())
        speed, speed_from = _header_number(given.get("--speed")), "--speed"
    if speed is None and speed_target_mps is not None and np.isfinite(speed_target_mps).any():
        speed, speed_from = float(np.nanmax(speed_target_mps)), "highest speed_target_mps logged"
    return {"tracker": meta.get("tracker") or None, "rate_hz": _header_number(meta.get("rate_hz")),
            "speed_mps": speed, "speed_from": speed_from if speed is not None else None,
            "profile": meta.get("profile") or None, "profile_file": meta.get("profile_file") or None,
            "overrides": overrides or None, "learned": meta.get("learned") or None}


def _read_runlog(runlog_file, path_file, force: bool, accept_damaged: bool):
    """One run log read and judged (:func:`report_run`'s checks): the table, its cells checked, and what was
    accepted of it with ``accept_damaged`` ("" for a log as repeat wrote it)."""
    table = logs.read_table(runlog_file, kind="runlog", required=REQUIRED_COLUMNS)
    where = table.path
    followed = table.meta.get("source_sha256")
    if followed and not force:
        given = logs.sha256_file(path_file)
        if given != followed:
            raise InputFileError(f"{where} followed the path {table.meta.get('source', '?')} (SHA-256 {followed[:12]}…), "
                                 f"not {path_file} (SHA-256 {given[:12]}…): give the path it followed, or --force")
    if len(table) == 0:
        raise InputFileError(f"{where}: the run log has no ticks")
    problems, checked = runlog_problems(table)
    if problems and not accept_damaged:
        raise InputFileError(f"{one_line(where, problems)}; give the log as repeat wrote it, or {ACCEPT_FLAG}")
    accepted = ""
    if problems:
        accepted = one_line(where, problems) + ("; damaged cells read as empty" if any(p.column for p in problems) else "")
    table._cache.update(checked)
    return table, accepted  # the columns read from here on: each cell checked, a damaged one empty


def report_run(runlog_file, path_file: str | Path, json_file: str | Path | None = None,
               figure_file: str | Path | None = None, force: bool = False, accept_damaged: bool = False) -> RunReport:
    """Cross-track error per segment of a pass, from its run log (or logs) and its path.

    Parameters
    ----------
    runlog_file : run log written by ``repeat``; or a list of the logs of one pass in driving order (a log
        and those that continue it, ``repeat --resume``: ``report.parts.pass_chains``), reported as one
        pass over the union, each log a part (:attr:`RunReport.parts`, the seams in the figure). The
        approach after a join (``repeat --join``/``--resume``) is a segment of its own, ``join-N``
        (``report.parts.approach_labels``), in neither rows nor turns.
    path_file : the path the pass followed.
    json_file : write the report as JSON here (optional).
    figure_file : write a PNG figure here (optional; :func:`teachrepeat.report.figures.run_figure`).
    force : write over an existing JSON or figure file, and report on a run log that
        followed another path (its header's path SHA-256 is not ``path_file``'s).
    accept_damaged : report on a run log that is not one as repeat wrote it (``--accept-damaged-log``):
        no header, rows out of time order, damaged cells (read as empty); said in :attr:`RunReport.notes`.
        Not ``force``'s: replacing an old report must not also take a shuffled log.

    Raises
    ------
    OutputRefused
        the JSON or figure would overwrite an input, each other, or (without ``force``)
        an existing file; checked before anything is read.
    InputFileError
        a figure of a suffix the report cannot draw (before anything is read), unreadable files,
        a run log without the required columns, no usable tick, (without ``force``) a run log that
        followed another path, or (without ``accept_damaged``) one that is not as repeat wrote it
        (:func:`teachrepeat.report.checks.runlog_problems`), in one line naming the file's line.
    """
    from teachrepeat.path import project_many
    from teachrepeat.pathio import load_path

    bad_suffix = figure_suffix_problem("--figure", figure_file)
    if bad_suffix:
        raise InputFileError(bad_suffix)
    files = [runlog_file] if isinstance(runlog_file, (str, Path)) else list(runlog_file)
    logs.check_outputs([("--json", json_file), ("--figure", figure_file)],
                       [*((f"run log {i + 1}" if len(files) > 1 else "run log", f) for i, f in enumerate(files)),
                        ("path file", path_file)], force, stdout_ok=("--json",))
    path, _zone = load_path(path_file)
    checked_parts = [_read_runlog(f, path_file, force, accept_damaged) for f in files]
    accepted = "; ".join(a for _, a in checked_parts if a)
    if len(files) == 1:
        table = checked_parts[0][0]
        parts = []
    else:
        from teachrepeat.report.parts import joined_table

        table, parts = joined_table([t for t, _ in checked_parts], [str(f) for f in files])
        runlog_file = str(files[0])
    where = table.path
    approach = None
    if any(t.meta.get("join") for t, _ in checked_parts):
        from teachrepeat.report.parts import Part, approach_labels

        if not parts:
            parts = [Part(str(files[0]), logs.sha256_file(str(files[0])), 0, len(table), 0.0,
                          table.meta.get("join", ""), table.meta.get("continues", ""))]
        e0, n0 = table.floats("est_easting_m"), table.floats("est_northing_m")
        s0, ct0, _ = project_many(path, e0, n0)
        approach, joins = approach_labels(parts, s0, ct0)
    else:
        joins = []

    order = tuple(dict.fromkeys(path.segment))
    errors: dict[str, dict[str, Stats]] = {}
    traces: dict[str, Trace] = {}
    est_e, est_n = table.floats("est_easting_m"), table.floats("est_northing_m")
    for name, ecol, ncol in SOURCES:
        if not (table.has(ecol) and table.has(ncol)):
            continue
        e, n = table.floats(ecol), table.floats(ncol)
        ok = utm_plausible(e, n)  # NaN and a damaged cell (1e300) alike are no position
        if not ok.any():
            continue  # e.g. no true pose outside simulation, or no fix at all
        if not ok.all():
            # Rows without a fix (a GNSS log carries each fix once; an outage has none) are
            # bridged with the estimate, so the projection's hint follows the pass across the
            # gap instead of jumping to another row when the fix returns metres further on.
            e, n = np.where(ok, e, est_e), np.where(ok, n, est_n)
        s, ct, seg = project_many(path, e, n)
        if approach is not None:
            seg = [a or x for a, x in zip(approach, seg)]
        if name == "estimate":
            # Where the controller thought it was, row by row: what a real rover's switching is counted by.
            est_s, est_seg = np.where(ok, s, np.nan), [x if k else "" for x, k in zip(seg, ok)]
        s_rows = s
        e, n, s, ct, seg = e[ok], n[ok], s[ok], ct[ok], [x for x, k in zip(seg, ok) if k]
        traces[name] = Trace(e, n, s, ct, seg, s_rows)
        errors[name] = segment_stats(np.abs(ct), seg, order=order)
    if not errors:
        raise InputFileError(f"{where}: no tick has a position to report on")

    reasons = [r for r in table.text("stop_reason") if r]
    stop_reason = reasons[-1] if reasons else ""
    t = table.floats("t_s")
    t = t[np.isfinite(t)]
    duration = float(t[-1] - t[0]) if len(t) else math.nan
    last = traces.get("true") or traces.get("estimate") or traces.get("gnss")
    # A `repeat --reverse` pass (its header's direction) ends at the path's first point.
    end = 0 if table.meta.get("direction") == "reverse" else -1
    if stop_reason == str(END_OF_PATH):
        end_distance = float(math.hypot(last.easting_m[-1] - path.easting_m[end],
                                        last.northing_m[-1] - path.northing_m[end]))
    else:
        # Stopped early: what was left to drive, along the path, as repeat's summary says (a
        # U-turn field's end can be metres away as the crow flies and 50 m along the path).
        end_distance = max(float(last.s_m[-1]) if end == 0 else path.length_m - float(last.s_m[-1]), 0.0)

    ge, gn = table.floats("gnss_easting_m"), table.floats("gnss_northing_m")
    gnss_fixes = int(np.count_nonzero(np.isfinite(ge) & np.isfinite(gn)))
    outages = []
    if table.has("fix_age_s") and table.has("est_position_sd_m"):
        outages = find_outages(table.floats("t_s"), table.floats("fix_age_s"), table.floats("est_easting_m"),
                               table.floats("est_northing_m"), table.floats("est_position_sd_m"))
    switching = {}
    if table.has("relay_switches") and "estimate" in traces:
        switching = segment_switching(relay_switch_increments(table.floats("relay_switches")), est_s, est_seg, order)
    job = pass_job(table.meta, table.floats("speed_target_mps") if table.has("speed_target_mps") else None)
    report = RunReport(str(runlog_file), str(path_file), stop_reason, end_distance, duration,
                       len(table), order, errors, traces, gnss_fixes, outages, switching, accepted, job,
                       parts, joins)
    figure = {}
    if figure_file is not None:
        from teachrepeat.report.figures import run_figure

        figure = {"figure": {"file": Path(figure_file).name,
                             "parts": run_figure(report, path, Path(figure_file), table)}}
    if json_file is not None:  # where it came from first: every file says so
        sources = ({"runlog": runlog_file} if len(files) == 1
                   else {f"runlog {i + 1}": f for i, f in enumerate(files)})
        doc = {"provenance": logs.provenance_of({**sources, "path": path_file}), **report.as_dict(),
               **figure}
        logs.write_text(json_file, json.dumps(doc, indent=2) + "\n")
    return report


__all__ = ["RunReport", "Stats", "Trace", "report_run", "segment_stats"]
