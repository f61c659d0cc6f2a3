"""The report as a rich table, in the style of the paper's Table 1."""

from __future__ import annotations

from teachrepeat.report import RunReport

_GROUPS = (("rows", "Rows"), ("turns", "Turns"), ("overall", "Overall"))
_TITLES = {"true": "true", "gnss": "GNSS", "estimate": "estimate"}


def render_report(report: RunReport, console) -> None:
    """Print the report: one line per segment, then Rows, Turns and Overall.

    Parameters
    ----------
    report : from :func:`teachrepeat.report.report_run`.
    console : a ``rich.console.Console``.
    """
    from rich.table import Table

    sources = list(report.errors)
    table = Table(title=f"Cross-track error — {report.runlog}", title_justify="left")
    table.add_column("segment", style="bold", no_wrap=True)
    for src in sources:
        t = _TITLES.get(src, src)
        table.add_column(f"{t}\nMAE ± SD (m)", justify="right", no_wrap=True)
        table.add_column(f"{t}\n95th pct (m)", justify="right")
        table.add_column(f"{t}\nmax (m)", justify="right")
        table.add_column(f"{t}\nn", justify="right")

    def cells(key: str) -> list[str]:
        out = []
        for src in sources:
            st = report.errors[src].get(key)
            if st is None:
                out += ["–", "–", "–", "0"]
            else:
                out += [f"{st.mae_m:.3f} ± {st.sd_m:.3f}", f"{st.p95_m:.3f}", f"{st.max_m:.3f}", str(st.n)]
        return out

    seen = list(report.segments)
    for groups in report.errors.values():
        for k in groups:
            if k not in seen and k not in dict(_GROUPS):
                seen.append(k)
    for seg in seen:
        if any(seg in report.errors[s] for s in sources):
            table.add_row(seg, *cells(seg))
    table.add_section()
    for key, title in _GROUPS:
        if any(key in report.errors[s] for s in sources):
            table.add_row(title, *cells(key))
    console.print(table)
    end = f"{report.end_distance_m:.2f} m" if report.end_distance_m == report.end_distance_m else "unknown"
    console.print(f"stop reason: [bold]{report.stop_reason or 'none logged'}[/bold]   "
                  f"distance to path end: {end}   duration: {report.duration_s:.1f} s")
