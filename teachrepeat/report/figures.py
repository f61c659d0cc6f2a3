"""The report's figures (matplotlib, Agg): one pass as the paper draws it, several as its Figs 16-17.

One pass (:func:`run_figure`):

- the map in metres from the path's start, start and end marked, rows and turns labelled;
- the same map with the cross-track error exaggerated along the path's normal,
  so that centimetres are visible at field scale;
- signed cross-track error against distance along the path, segments shaded and labelled;
- articulation target and actual, and speed target and actual, against time.

Several passes (:func:`passes_figure`): a box plot of the absolute error per
pass, for the rows and for the turns, per source; boxes from the first to the
third quartile, whiskers to the minimum and maximum, the mean marked ``x``, as
the paper's Figs 16 and 17.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Colours of the sources, the same in every panel.
COLOURS = {"true": "tab:green", "gnss": "tab:orange", "estimate": "tab:blue"}
#: Times the cross-track error is drawn larger on the exaggerated map.
EXAGGERATION = 50.0


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out: Path, plt, sources: dict) -> None:
    """Write the figure whole (a full disk left a 0-byte PNG); a PNG says where it came from in its text."""
    from teachrepeat.logs import provenance_of, provenance_text, whole_file

    fmt = out.suffix.lstrip(".").lower() or "png"
    meta = provenance_of(sources)
    text = {"Software": meta["software"], "Source": provenance_text(meta)} if fmt == "png" else None
    try:
        fig.tight_layout()
        with whole_file(out) as tmp:
            fig.savefig(tmp, dpi=100, format=fmt, metadata=text)
    finally:
        plt.close(fig)


def exaggerated(path, s_m: np.ndarray, cross_track_m: np.ndarray, factor: float) -> tuple[np.ndarray, np.ndarray]:
    """Points ``factor`` times farther from the path than measured, along its left normal at ``s_m``. Pure.

    The path point at ``s_m`` is interpolated linearly, its heading from the
    unwrapped headings, so that a point with zero error lies on the path.
    """
    e = np.interp(s_m, path.s_m, path.easting_m)
    n = np.interp(s_m, path.s_m, path.northing_m)
    h = np.interp(s_m, path.s_m, np.unwrap(path.heading_rad))
    d = factor * np.asarray(cross_track_m, dtype=float)
    return e - d * np.sin(h), n + d * np.cos(h)


def _map(ax, path, report, e0: float, n0: float, factor: float | None) -> None:
    ax.plot(path.easting_m - e0, path.northing_m - n0, color="black", lw=1.2, label="taught path")
    for name, tr in report.traces.items():
        if factor is None:
            e, n = tr.easting_m, tr.northing_m
        else:
            e, n = exaggerated(path, tr.s_m, tr.cross_track_m, factor)
        ax.plot(e - e0, n - n0, lw=0.8, color=COLOURS.get(name), label=name)
    ax.plot([0.0], [0.0], marker="^", ms=10, color="tab:green", ls="none", label="start")
    ax.plot([path.easting_m[-1] - e0], [path.northing_m[-1] - n0], marker="s", ms=8, color="tab:red", ls="none",
            label="end")
    for label, a, b in path.segment_spans():
        m = (a + b) // 2
        ax.annotate(label, (path.easting_m[m] - e0, path.northing_m[m] - n0), fontsize="small",
                    xytext=(6, 6), textcoords="offset points",
                    bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.6", "alpha": 0.8})
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east of path start (m)")
    ax.set_ylabel("north of path start (m)")
    ax.grid(True, lw=0.3)


def _shade_segments(ax, path) -> None:
    """Turns shaded grey; every segment's label at the top of the panel."""
    for label, a, b in path.segment_spans():
        if label.startswith("turn"):
            ax.axvspan(path.s_m[a], path.s_m[b], color="0.9", lw=0)
        ax.text((path.s_m[a] + path.s_m[b]) / 2.0, 0.97, label, transform=ax.get_xaxis_transform(),
                ha="center", va="top", fontsize="small")


def _column(table, name: str):
    return table.floats(name) if table.has(name) else None


def run_figure(report, path, out: Path, table) -> None:
    """One pass: map, exaggerated map, signed error against distance, articulation and speed against time.

    Parameters
    ----------
    report : the pass's :class:`~teachrepeat.report.RunReport` (its traces).
    path : the :class:`~teachrepeat.path.TaughtPath` it followed.
    out : the PNG to write.
    table : the pass's run log as :func:`~teachrepeat.logs.read_table` read it (not read again).
    """
    plt = _pyplot()
    fig = plt.figure(figsize=(13, 13))
    grid = fig.add_gridspec(3, 2, height_ratios=[2.2, 1.1, 1.0])
    ax_map, ax_big = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])
    ax_err = fig.add_subplot(grid[1, :])
    ax_art, ax_spd = fig.add_subplot(grid[2, 0]), fig.add_subplot(grid[2, 1])
    e0, n0 = float(path.easting_m[0]), float(path.northing_m[0])
    _map(ax_map, path, report, e0, n0, None)
    ax_map.set_title(f"{Path(report.runlog).name}: stop {report.stop_reason or '?'}, "
                     f"{report.end_distance_m:.2f} m from the end")
    ax_map.legend(loc="best", fontsize="small")
    _map(ax_big, path, report, e0, n0, EXAGGERATION)
    ax_big.set_title(f"cross-track error drawn x{EXAGGERATION:g}")

    for name, tr in report.traces.items():
        ax_err.plot(tr.s_m, tr.cross_track_m, lw=0.8, color=COLOURS.get(name), label=name)
    ax_err.axhline(0.0, color="black", lw=0.6)
    _shade_segments(ax_err, path)
    ax_err.set_xlabel("distance along path (m)")
    ax_err.set_ylabel("cross-track error (m, + left)")
    ax_err.grid(True, lw=0.3)
    ax_err.legend(loc="lower right", fontsize="small")

    t = table.floats("t_s")
    for ax, series, ylabel in (
        (ax_art, (("articulation_target_deg", "target", "black", "--"), ("articulation_deg", "measured", "tab:blue", "-"),
                  ("true_articulation_deg", "true", "tab:green", ":")), "articulation (deg, + left)"),
        (ax_spd, (("speed_target_mps", "target", "black", "--"), ("est_speed_mps", "estimate", "tab:blue", "-"),
                  ("true_speed_mps", "true", "tab:green", ":")), "speed (m/s)"),
    ):
        for col, label, colour, style in series:
            y = _column(table, col)
            if y is not None and np.isfinite(y).any():
                ax.plot(t, y, lw=0.9, color=colour, ls=style, label=label)
        ax.set_xlabel("time since pass start (s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, lw=0.3)
        if ax.get_lines():  # a log without these columns leaves the panel empty
            ax.legend(loc="best", fontsize="small")
    _save(fig, out, plt, {"runlog": report.runlog, "path": report.path})


def passes_figure(report, out: Path) -> None:
    """Several passes: box plots of the absolute error per pass, rows and turns, one row of panels per source.

    Parameters
    ----------
    report : a :class:`~teachrepeat.report.passes.PassesReport`.
    out : the PNG to write.
    """
    plt = _pyplot()
    sources = report.sources
    fig, axes = plt.subplots(len(sources), 2, figsize=(11, 3.6 * len(sources)), squeeze=False)
    names = [f"pass {i + 1}" for i in range(len(report.passes))]
    for row, src in enumerate(sources):
        for col, (prefix, title) in enumerate((("row", "rows"), ("turn", "turns"))):
            ax = axes[row][col]
            data, labels = [], []
            for name, p in zip(names, report.passes):
                tr = p.traces.get(src)
                if tr is None:
                    continue
                keep = np.array([s.startswith(prefix) for s in tr.segment], dtype=bool)
                if keep.any():
                    data.append(np.abs(tr.cross_track_m[keep]))
                    labels.append(name)
            if data:
                # whis=(0, 100): whiskers to the minimum and maximum, as the paper's figures
                ax.boxplot(data, whis=(0, 100), showmeans=True, tick_labels=labels,
                           meanprops={"marker": "x", "markeredgecolor": "black"}, medianprops={"color": COLOURS.get(src)})
            ax.set_title(f"{src}: absolute error along the {title}")
            ax.set_ylabel("|cross-track error| (m)")
            ax.grid(True, axis="y", lw=0.3)
    _save(fig, out, plt, {"path": report.path, **{f"runlog {k + 1}": p.runlog for k, p in enumerate(report.passes)}})
