"""The live view of ``record`` and ``repeat``: a rich ``Live`` panel on a terminal, plain lines elsewhere.

:func:`live_view` is what the CLI opens around a job: it yields the
``status_sink`` the loop or the recorder calls with each snapshot
(:mod:`teachrepeat.live.status`), or None with ``--quiet``. On a terminal the
panel is redrawn four times a second of the wall clock from the latest
snapshot, whatever rate the snapshots come at: a simulated pass running far
faster than real time draws no more frames than a real one, so it stays
fast. A stop is drawn the moment it is decided, in large type. When standard
output is not a terminal (``| tee``, CI, a dumb terminal) a plain line goes to
stderr every :data:`PLAIN_PERIOD_S` of the wall clock instead; stdout keeps
only the job's one-line summary, which scripts read.

Every frame fits :data:`MAX_WIDTH` columns.
"""

from __future__ import annotations

import math
import os
import sys
import time
from contextlib import contextmanager
from typing import Callable, Iterator, TextIO

from rich import box
from rich.cells import cell_len
from rich.console import Console, Group, RenderableType
from rich.panel import Panel
from rich.text import Text

from teachrepeat.control.speedlimits import CORRECTIONS_AGE, lowest_by_cause
from teachrepeat.devices.link import STATE_ACTIVE, STATE_SAFE, STATE_UNCONFIGURED
from teachrepeat.live.status import RADIO_SOURCE, PassStatus, TeachStatus

#: Widest frame, columns: the operator's terminal on a field laptop or over ssh may be no wider.
MAX_WIDTH = 80
#: Frames per second of the wall clock on a terminal (the issue asks for at least 2).
REFRESH_PER_S = 4.0
#: Seconds of the wall clock between plain lines when stdout is not a terminal.
PLAIN_PERIOD_S = 5.0
#: Lightbar: cells each side of the centre, and the cross-track error at its ends, m (2 cm a cell).
LIGHTBAR_HALF_CELLS = 15
LIGHTBAR_HALF_SCALE_M = 0.30

_STATE_NAMES = {STATE_UNCONFIGURED: "unconfigured", STATE_SAFE: "safe", STATE_ACTIVE: "active"}

#: A 5-row block font for the words shown in large type (only the letters needed).
_FONT = {
    "S": (" ████", "█    ", " ███ ", "    █", "████ "),
    "T": ("█████", "  █  ", "  █  ", "  █  ", "  █  "),
    "O": (" ███ ", "█   █", "█   █", "█   █", " ███ "),
    "P": ("████ ", "█   █", "████ ", "█    ", "█    "),
    "D": ("████ ", "█   █", "█   █", "█   █", "████ "),
    "N": ("█   █", "██  █", "█ █ █", "█  ██", "█   █"),
    "E": ("█████", "█    ", "████ ", "█    ", "█████"),
}


def big_text(word: str) -> list[str]:
    """``word`` in the 5-row block font, one string per row (letters a column apart)."""
    return [" ".join(_FONT[c][row] for c in word.upper()) for row in range(5)]


def lightbar_cell(cross_track_m: float, half_cells: int = LIGHTBAR_HALF_CELLS,
                  half_scale_m: float = LIGHTBAR_HALF_SCALE_M) -> int:
    """Cell of the rover's marker on the lightbar, 0 .. 2*half_cells, ``half_cells`` the path.

    The bar is seen from behind the rover, so a rover left of the path
    (cross-track positive) sits left of the centre; beyond the scale it stays
    on the end cell. E.g. +0.049 m at 2 cm a cell: 2.45 cells -> cell 15 - 2 = 13.
    """
    if math.isnan(cross_track_m):
        return half_cells
    offset = round(cross_track_m / half_scale_m * half_cells)
    return half_cells - max(-half_cells, min(half_cells, offset))


def _lightbar(cross_track_m: float, half_cells: int = LIGHTBAR_HALF_CELLS) -> Text:
    # 2 cm a cell at any width: a narrower terminal gets a shorter bar, not a coarser one.
    cell = lightbar_cell(cross_track_m, half_cells, half_cells * LIGHTBAR_HALF_SCALE_M / LIGHTBAR_HALF_CELLS)
    err = abs(cross_track_m)
    colour = "green" if err < 0.10 else "yellow" if err < 0.25 else "red"
    bar = Text("L ", style="dim")
    for i in range(2 * half_cells + 1):
        if i == cell:
            bar.append("█", style=f"bold {colour}")
        elif i == half_cells:
            bar.append("┃", style="bold")
        else:
            bar.append("─", style="dim")
    bar.append(" R", style="dim")
    return bar


def _num(v: float | None, fmt: str, none: str = "--") -> str:
    return none if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def _relay(on: bool | None) -> str:
    return "?" if on is None else "ON " if on else "off"


def _fix_text(quality, age_s: float | None) -> str:
    if quality is None:
        return "none yet"
    return f"{quality.label}, {_num(age_s, '.1f')} s old"


#: What a line gives up first when the terminal is narrow, lowest rank first (never wrapped: each
#: line of the panel is one line of the terminal). The rest of the line is never dropped. The speed
#: limits are never dropped: their rules go first, then they continue on lines of their own
#: (:func:`_limits_lines`); so do the controller's faults and the stop's reason.
DROP_BYTES_PER_S = 1  # corrections: the caster's bytes per second
DROP_SOURCE_KIND = 1.2  # corrections: "ntrip " before the caster, "(from the receiver's port)" after "radio"
DROP_CASTER = 1.5  # corrections: the caster's HOST:PORT (its mountpoint stays)
DROP_RELAYS = 3  # articulation: the relays' states
DROP_SWITCH_RATE = 4  # valves: switches per metre driven
DROP_SIGMA = 5  # fix: the position 1-sigma (the dead-reckoning banner keeps it)
DROP_LAST_FIX = 6  # fix: "(last: rtk-fixed)" while dead reckoning
DROP_TEACH_DETAIL = 8  # record: HDOP, satellites, speed, bad sentences


class Line:
    """One line of a panel, made of pieces some of which may be dropped to fit (never wrapped).

    ``add(text, style, drop)``: ``drop`` 0 keeps the piece whatever the width, otherwise its
    rank in the order pieces go (lowest first; ties go from the end of the line).
    """

    def __init__(self) -> None:
        self.pieces: list[tuple[str, str, int]] = []

    def add(self, text: str, style: str = "", drop: int = 0) -> "Line":
        self.pieces.append((text, style, drop))
        return self

    def fit(self, width: int) -> Text:
        """The line in at most ``width`` cells: pieces dropped in rank order, then cut with an ellipsis."""
        pieces = list(self.pieces)
        while sum(cell_len(t) for t, _, _ in pieces) > width:
            ranks = [(d, -i) for i, (_, _, d) in enumerate(pieces) if d > 0]
            if not ranks:
                break
            pieces.pop(-min(ranks)[1])
        out = Text(no_wrap=True, overflow="ellipsis")
        for text, style, _ in pieces:
            out.append(text, style=style)
        out.truncate(width, overflow="ellipsis")
        return out


def _corrections_line(link, age_s: float | None, slowed: bool) -> Line | None:
    """``corrections  ntrip HOST:PORT/MOUNT  connected  age 0.8 s  1.2 kB/s``; None with nothing to say.

    The age in colour while it slows the pass (``slowed``); a link not connected in red.
    """
    if link is None and age_s is None:
        return None
    line = Line().add("corrections  ")
    source = "unknown" if link is None else link.source
    if source.startswith("ntrip ") and "/" in source:
        # ntrip HOST:PORT/MOUNT: the mountpoint stays; the kind, then the caster, go when narrow.
        caster, _, mount = source[len("ntrip "):].rpartition("/")
        line.add("ntrip ", "bold", DROP_SOURCE_KIND).add(caster + "/", "bold", DROP_CASTER).add(mount, "bold")
    elif source.startswith(RADIO_SOURCE.split(" ")[0] + " "):
        kind, _, rest = source.partition(" ")
        line.add(kind, "bold").add(" " + rest, "", DROP_SOURCE_KIND)
    else:
        line.add(source, "bold")
    if link is not None and link.state:
        line.add("  ")
        line.add(link.state, "green" if link.state == "connected" else "bold red")
    age = "--" if age_s is None else f"{age_s:.1f} s" if age_s < 99.95 else f"{min(age_s, 9999):.0f} s"
    line.add("  age ").add(age, "bold yellow" if slowed else "")
    if link is not None and link.bytes_per_s is not None:
        rate = link.bytes_per_s
        line.add(f"  {rate / 1000:.1f} kB/s" if rate >= 1000 else f"  {rate:.0f} B/s", "dim", DROP_BYTES_PER_S)
    return line


def _limits_lines(limits, width: int) -> list[Text]:
    """``slowed by    corrections age 0.50 m/s (older than 5 s), turn exit 0.74 m/s``: every cause in force
    with its value, lowest first (a cause once, its lowest), safety slowdowns in colour; [] when none.

    Every cause is named at any width: first the rules go (the others', then the lowest's), then the
    causes go on to lines of their own below the first, broken between causes, never wrapped.
    """
    limits = lowest_by_cause(limits)
    if not limits:
        return []
    head = "slowed by    "
    items = [(f"{lim.cause} {lim.value_mps:.2f} m/s", f" ({lim.detail})" if lim.detail else "",
              "bold yellow" if lim.is_safety else "bold") for lim in limits]
    for keep in (len(items), 1, 0):  # how many of the rules are kept: all, the lowest's, none
        if cell_len(head) + sum(cell_len(b) + (cell_len(d) if i < keep else 0) for i, (b, d, _) in enumerate(items)) \
                + 2 * (len(items) - 1) <= width:
            break
    lines = [Text(head, no_wrap=True, overflow="ellipsis")]
    for i, (bare, detail, style) in enumerate(items):
        detail = detail if i < keep else ""
        sep = ", " if i else ""
        if i and cell_len(lines[-1].plain) + len(sep) + cell_len(bare + detail) > width:
            lines[-1].append(",")
            lines.append(Text(" " * len(head), no_wrap=True, overflow="ellipsis"))
            sep = ""
        lines[-1].append(sep)
        lines[-1].append(bare, style=style)
        lines[-1].append(detail, style="dim")
    for t in lines:
        t.truncate(width, overflow="ellipsis")
    return lines


def _fault_lines(fault_text: str, first: str, width: int) -> list[Text]:
    """The controller line, its faults continued on lines of their own at the commas (never wrapped)."""
    lines, cur = [], Text(first, no_wrap=True)
    indent = " " * 13
    for i, name in enumerate(fault_text.split(", ")):
        word = name + ("," if i < len(fault_text.split(", ")) - 1 else "")
        if cell_len(cur.plain) + 1 + len(word) > width and cur.plain.strip():
            lines.append(cur)
            cur = Text(indent, no_wrap=True)
        cur.append(("" if cur.plain.endswith(" ") else " ") + word, style="bold red")
    lines.append(cur)
    for t in lines:
        t.truncate(width, overflow="ellipsis")
    return lines


def split_words(text: str, width: int) -> list[str]:
    """``text`` in lines of at most ``width`` cells, broken between words (a word longer than a line is
    cut later, with an ellipsis): the panel's own lines, so the terminal never wraps one."""
    lines: list[str] = []
    for word in text.split(" "):
        if lines and cell_len(lines[-1]) + 1 + cell_len(word) <= width:
            lines[-1] += " " + word
        else:
            lines.append(word)
    return lines or [""]


def _stop_panel(stop, width: int) -> Panel:
    colour = "green" if stop.normal else "red"
    word = "DONE" if stop.normal else "STOP"
    rows = big_text(word)
    indent = " " * max((width - 4 - len(rows[0])) // 2, 0)  # centred by hand: rich would strip the letters' spaces
    body = Text("\n".join(indent + r for r in rows), style=f"bold {colour}", no_wrap=True)
    said = [Text(line, style=f"bold {colour}", justify="center", no_wrap=True, overflow="ellipsis")
            for line in split_words("end of path" if stop.normal else str(stop), width - 4)]
    return Panel(Group(body, Text(""), *said), title=f"[bold]{stop.code.value}[/]", box=box.HEAVY,
                 border_style=colour, width=width)


def _inner(width: int) -> int:
    """Cells inside a panel ``width`` wide (its border and padding take two each side)."""
    return max(width - 4, 10)


def _fix_line(st: PassStatus) -> Line:
    """``fix  rtk-fixed, 0.1 s old ...``; while dead reckoning ``no fix for 6.7 s (last: rtk-fixed)``, not the
    last fix's quality as if it were current."""
    line = Line().add("fix          ")
    if st.dead_reckoning and st.fix_quality is not None:
        line.add(f"no fix for {_num(st.fix_age_s, '.1f')} s", "bold yellow")
        line.add(f" (last: {st.fix_quality.label})", "", DROP_LAST_FIX)
    elif st.dead_reckoning:
        line.add("no fix yet", "bold yellow")
    else:
        line.add(f"{_fix_text(st.fix_quality, st.fix_age_s):<24}")
    line.add(f"  position 1-sigma {st.position_sd_m:.3f} m", "", DROP_SIGMA)
    return line


def pass_frame(st: PassStatus | None, width: int = MAX_WIDTH) -> RenderableType:
    """The repeat view of one snapshot (None: the pass is still starting), ``width`` columns at most.

    Each line is one line of the terminal at any width: a narrow one drops detail in the order of
    the ``DROP_*`` ranks, never wraps.
    """
    width = min(width, MAX_WIDTH)
    if st is None:
        return Panel(Text("starting: controller handshake, first fix, filter settling ...", no_wrap=True,
                          overflow="ellipsis"), title="repeat", width=width)
    inner = _inner(width)
    rows: list[Line | Text] = []
    rows.append(Line().add(f"{st.segment:<8}", "bold")
                .add(f" {st.s_m:6.1f} m of {st.length_m:.1f} m").add(f"   {st.remaining_m:6.1f} m to go"))
    bar = Text(f"cross-track {st.cross_track_m:+7.3f} m  ", no_wrap=True)
    half = max(3, min(LIGHTBAR_HALF_CELLS, (inner - cell_len(bar.plain) - 5) // 2))
    bar.append_text(_lightbar(st.cross_track_m, half))
    rows.append(bar)
    slowed = any(lim.cause == CORRECTIONS_AGE for lim in st.speed_limits)
    rows.append(Line().add(f"speed        {st.speed_target_mps:5.2f} target  {st.speed_mps:5.2f} actual m/s"))
    rows.extend(_limits_lines(st.speed_limits, inner))
    rows.append(Line().add(f"articulation {st.articulation_target_deg:+5.1f} target  "
                           f"{_num(st.articulation_deg, '+5.1f'):>5} actual deg")
                .add(f"   relays L {_relay(st.relay_left)} R {_relay(st.relay_right)}", "", DROP_RELAYS))
    if st.relay_switches is not None:
        # How hard the pass works the valves: each switch is a hydraulic shock on the cylinders.
        rate = "" if math.isnan(st.switches_per_m) else f", {st.switches_per_m:.2f} per metre driven"
        rows.append(Line().add(f"valves       {st.relay_switches} relay switches this pass")
                    .add(rate, "", DROP_SWITCH_RATE))
    rows.append(_fix_line(st))
    corr = _corrections_line(st.corrections, st.corrections_age_s, slowed)
    if corr is not None:
        rows.append(corr)
    state = "--" if st.fw_state is None else _STATE_NAMES.get(st.fw_state, f"state {st.fw_state}")
    head = f"controller   {state:<12}  faults"
    if st.fw_faults:
        rows.extend(_fault_lines(st.fault_text, head, inner))
    else:
        rows.append(Line().add(head + " ").add(st.fault_text or "none"))
    parts: list[RenderableType] = [r.fit(inner) if isinstance(r, Line) else r for r in rows]
    if st.dead_reckoning:
        age = "ever" if st.fix_age_s is None else f"{st.fix_age_s:.1f} s"
        parts.append(Line().add(f" DEAD RECKONING: no fix for {age}", "bold black on yellow")
                     .add(f", 1-sigma {st.position_sd_m:.2f} m of {st.position_sd_limit_m:g} m ", "bold black on yellow",
                          DROP_SIGMA).fit(inner))
    frame = Panel(Group(*parts), title=f"repeat  {st.t_s:.1f} s", title_align="left", width=width,
                  border_style="red" if st.stop is not None and not st.stop.normal else "blue")
    if st.stop is None:
        return frame
    return Group(frame, _stop_panel(st.stop, width))


def teach_frame(st: TeachStatus | None, width: int = MAX_WIDTH) -> RenderableType:
    """The record view of one snapshot (None: no data yet), ``width`` columns at most, never wrapped."""
    width = min(width, MAX_WIDTH)
    if st is None:
        return Panel(Text("waiting for the receiver ...", no_wrap=True), title="record", width=width)
    inner = _inner(width)
    rows = [Line().add(f"fix          {_fix_text(st.fix_quality, st.fix_age_s):<24}")
            .add(f"  satellites {st.num_sats if st.fix_quality is not None else '--'}", "", DROP_TEACH_DETAIL)
            .add(f"  HDOP {_num(st.hdop, '.1f')}", "", DROP_TEACH_DETAIL),
            Line().add(f"rows kept    {st.rows_kept:<6}  distance taught {st.distance_m:7.1f} m")
            .add(f"  speed {_num(st.speed_mps, '.2f')} m/s", "", DROP_TEACH_DETAIL),
            Line().add(f"rejected     quality {st.rejected_quality}  spacing {st.skipped_spacing}  "
                       f"jumps {st.rejected_jump}").add(f"  bad sentences {st.bad_sentences}", "", DROP_TEACH_DETAIL)]
    if st.bad_detail:
        rows.append(Line().add(f"             ({st.bad_detail})", "dim"))
    corr = _corrections_line(st.corrections, st.corrections_age_s, False)
    if corr is not None:
        rows.append(corr)
    parts: list[RenderableType] = [r.fit(inner) for r in rows]
    if st.warning and not st.ended_by:
        parts.append(Line().add(f" {st.warning} ", "bold black on yellow").fit(inner))
    if st.gap_warning:
        parts.append(Line().add(f" {st.gap_warning} ", "bold white on red").fit(inner))
    if st.hint:
        parts.append(Line().add(st.hint, "bold red").fit(inner))
    if st.ended_by:
        parts.append(Line().add(f"ended by {st.ended_by}", "bold").fit(inner))
    return Panel(Group(*parts), title=f"record  {st.t_s:.1f} s  (min quality {st.min_quality})",
                 title_align="left", width=width)


def _pass_fix_plain(st: PassStatus) -> str:
    """The fix in a plain line: as on the panel, "no fix for N s (last: rtk-fixed)" while dead reckoning."""
    if st.dead_reckoning and st.fix_quality is not None:
        return f"no fix for {_num(st.fix_age_s, '.1f')} s (last: {st.fix_quality.label})"
    return _fix_text(st.fix_quality, st.fix_age_s)


def pass_line(st: PassStatus) -> str:
    """The plain line of a pass snapshot (stdout not a terminal)."""
    line = (f"  {st.t_s:6.1f} s  {st.segment} {st.s_m:.1f} of {st.length_m:.1f} m  xt {st.cross_track_m:+.3f} m  "
            f"v {st.speed_mps:.2f}/{st.speed_target_mps:.2f} m/s  art {_num(st.articulation_deg, '+.1f')}/"
            f"{st.articulation_target_deg:+.1f} deg  fix {_pass_fix_plain(st)}  "
            f"sd {st.position_sd_m:.3f} m")
    if st.speed_limits:
        line += "  slowed by " + ", ".join(f"{lim.cause} {lim.value_mps:.2f}" for lim in lowest_by_cause(st.speed_limits))
    if st.corrections is not None or st.corrections_age_s is not None:
        line += "  " + corrections_plain(st.corrections, st.corrections_age_s)
    if st.relay_switches is not None:
        line += f"  valves {st.relay_switches} switches"
    if st.dead_reckoning:
        line += "  DEAD RECKONING"
    if st.fw_faults:
        line += f"  faults: {st.fault_text}"
    if st.stop is not None:
        line += f"  STOP: {st.stop}"
    return line


def corrections_plain(link, age_s: float | None) -> str:
    """The corrections in a plain line: ``corrections ntrip HOST:PORT/MOUNT connected, age 0.8 s``."""
    source = "unknown" if link is None else link.source + (f" {link.state}" if link.state else "")
    return f"corrections {source}, age {_num(age_s, '.1f')} s"


def teach_line(st: TeachStatus) -> str:
    """The plain line of a teach snapshot."""
    line = (f"  {st.t_s:6.1f} s  {st.rows_kept} rows  {st.distance_m:.1f} m  fix "
            f"{_fix_text(st.fix_quality, st.fix_age_s)}  sats {st.num_sats}  rejected: quality "
            f"{st.rejected_quality}, spacing {st.skipped_spacing}, jumps {st.rejected_jump}, bad {st.bad_sentences}")
    if st.corrections is not None or st.corrections_age_s is not None:
        line += "  " + corrections_plain(st.corrections, st.corrections_age_s)
    for extra in (st.warning, st.gap_warning, st.hint):
        if extra:
            line += f"  {extra}"
    return line


class LiveSink:
    """A ``status_sink`` drawing into a rich ``Live``: keeps the latest snapshot, redraws on the wall clock.

    The drawing runs on rich's refresh thread at :data:`REFRESH_PER_S`; a
    snapshot with a stop (or an end) is drawn at once.
    """

    def __init__(self, console: Console, frame: Callable) -> None:
        from rich.live import Live

        self.console = console
        self.frame = frame
        self.latest = None
        self.live = Live(console=console, get_renderable=self.render, auto_refresh=True,
                         refresh_per_second=REFRESH_PER_S, transient=False)

    def render(self) -> RenderableType:
        return self.frame(self.latest, self.console.width)

    def __call__(self, status) -> None:
        self.latest = status
        if getattr(status, "stop", None) is not None or getattr(status, "ended_by", ""):
            self.live.refresh()


class PlainSink:
    """A ``status_sink`` writing a line every ``period_s`` of the wall clock, the first after one period.

    Short jobs (a simulated pass in seconds) print nothing but their summary;
    once a line has been printed, a stop is printed the moment it is decided. A teach's new
    GNSS gap is printed the moment it closes, always: the operator can still drive back over it.
    """

    def __init__(self, write: Callable[[str], None], line: Callable, period_s: float = PLAIN_PERIOD_S,
                 wall: Callable[[], float] = time.monotonic) -> None:
        self.write = write
        self.line = line
        self.period_s = period_s
        self.wall = wall
        self.next_s = wall() + period_s
        self.printed = False
        self.stopped = False
        self.gaps = 0  # a teach's gaps seen: each new one is printed at once, however short the job

    def __call__(self, status) -> None:
        stop = getattr(status, "stop", None) is not None
        gaps = len(getattr(status, "gaps", ()))
        new_gap, self.gaps = gaps > self.gaps, gaps
        now = self.wall()
        if (stop and self.printed and not self.stopped) or new_gap or now >= self.next_s:
            self.write(self.line(status))
            self.printed = True
            self.stopped = self.stopped or stop
            self.next_s = now + self.period_s


def _is_terminal(stream: TextIO) -> bool:
    try:
        return stream.isatty() and os.environ.get("TERM", "") != "dumb"
    except (AttributeError, ValueError):  # a closed or replaced stream
        return False


@contextmanager
def live_view(kind: str, quiet: bool = False, stdout: TextIO | None = None,
              stderr: TextIO | None = None, started: str = "") -> Iterator[Callable | None]:
    """The ``status_sink`` for a ``record`` (``kind="record"``) or ``repeat`` job, open for the block.

    None with ``quiet``; the rich panel when ``stdout`` is a terminal; plain
    lines on ``stderr`` otherwise. The panel's last frame stays on screen when
    the block ends, however it ends. ``started``: a line the plain lines begin
    with at once (the panel is on screen at once, and says its source itself):
    the first progress line comes only after :data:`PLAIN_PERIOD_S`.
    """
    if quiet:
        yield None
        return
    stdout = sys.stdout if stdout is None else stdout
    stderr = sys.stderr if stderr is None else stderr
    frame, line = (teach_frame, teach_line) if kind == "record" else (pass_frame, pass_line)
    if not _is_terminal(stdout):
        if started:
            print(started, file=stderr, flush=True)
        yield PlainSink(lambda text: print(text, file=stderr, flush=True), line)
        return
    sink = LiveSink(Console(file=stdout), frame)
    with sink.live:
        yield sink
