"""The run log: one row per control tick and between them at the log rate, from the tick record.

A part of the pass (:class:`~teachrepeat.runtime.loop.PassLoop` composes it). The columns and
their units are the schema in ``logs.py`` (``RUNLOG_COLUMNS``, ``RUNLOG_UNITS``; docs/design.md
§3.4); a row is a pure function of a :class:`~teachrepeat.runtime.tick.Tick` and the stop
(:func:`runlog_row`), plus the simulator's truth when the rig has one. A write that fails
(disk full, card pulled) keeps the rows before and becomes a reason to stop: a pass that can
no longer be reviewed does not go on.
"""

from __future__ import annotations

import math
import os
from typing import Callable

from teachrepeat.control.safety import StopCode, StopReason
from teachrepeat.logs import RUNLOG_COLUMNS, RUNLOG_UNITS, CsvWriter
from teachrepeat.report.metrics import OutageFinder
from teachrepeat.runtime.sensing import Sensed
from teachrepeat.runtime.tick import Commanded, Tick

#: The telemetry frame's field behind each of the run log's telemetry columns.
_TELEMETRY_CELLS = {"articulation_deg": "articulation_deg", "relay_left": "relay_left", "relay_right": "relay_right",
                    "relay_switches": "relay_switches", "enc_left_count": "enc_left_count",
                    "enc_right_count": "enc_right_count", "fw_state": "state", "fw_faults": "faults",
                    # A 10 ms e-stop is gone from fw_faults by the next frame, latched until the re-arm.
                    "fw_latched_faults": "latched_faults"}
#: Those a row written before the drive moved has (the controller's state as the stop found it).
_BEFORE_MOVING_CELLS = ("articulation_deg", "fw_state", "fw_faults", "fw_latched_faults")


def _telemetry_cells(telemetry, columns=tuple(_TELEMETRY_CELLS)) -> dict:
    """The telemetry columns of a row; empty cells when there is no frame."""
    return {c: getattr(telemetry, _TELEMETRY_CELLS[c]) if telemetry else None for c in columns}


def _command_cells(cmd: Commanded) -> dict:
    return {"articulation_target_deg": round(cmd.target_deg, 3), "speed_target_mps": round(cmd.speed_target_mps, 3),
            "speed_command": round(cmd.swash_pct, 2)}


def runlog_row(tick: Tick, stop: StopReason | None = None) -> dict:
    """The run log's row for a step (``logs.RUNLOG_COLUMNS`` but the simulator's ``true_*``), rounded as written."""
    sen, est, proj, learned = tick.sensed, tick.est, tick.proj, tick.learned
    age = tick.fix_age_s
    ref, bias = tick.fix_at_ref, learned.heading_bias_deg
    # GNSS cells only on the first row after a new fix: a repeated fix would read as a measurement.
    return {
        "t_s": round(tick.t - tick.t0, 3), "control_tick": int(tick.control_tick),
        "est_easting_m": round(est.easting_m, 4), "est_northing_m": round(est.northing_m, 4),
        "est_heading_rad": round(est.heading_rad, 5), "est_speed_mps": round(est.speed_mps, 4),
        "est_articulation_deg": round(math.degrees(est.articulation_rad), 3),
        "est_roll_deg": round(math.degrees(est.roll_rad), 3), "est_pitch_deg": round(math.degrees(est.pitch_rad), 3),
        "est_position_sd_m": round(est.position_sd_m, 4),
        "est_odometry_scale": round(learned.odometry_scale, 4),
        "est_imu1_heading_bias_deg": round(bias[0], 3) if len(bias) >= 1 else None,
        "est_imu2_heading_bias_deg": round(bias[1], 3) if len(bias) >= 2 else None,
        "gnss_easting_m": round(ref[0], 4) if ref else None, "gnss_northing_m": round(ref[1], 4) if ref else None,
        "fix_quality": sen.fix.fix_quality if ref else None, "num_sats": sen.fix.num_sats if ref else None,
        "fix_age_s": None if age is None else round(age, 3),
        "corrections_age_s": None if tick.corrections_age_s is None else round(tick.corrections_age_s, 3),
        "gnss_rejected": learned.gnss_rejected,
        "path_s_m": round(proj.s_m, 3), "cross_track_m": round(proj.cross_track_m, 4), "segment": proj.segment,
        "goal_easting_m": round(tick.command.goal[0], 4), "goal_northing_m": round(tick.command.goal[1], 4),
        **_command_cells(tick.command), **_telemetry_cells(sen.telemetry),
        "imu_heading_deg": None if math.isnan(sen.imu_heading_deg) else sen.imu_heading_deg,
        "stop_reason": str(stop) if stop else "",
    }


def before_moving_row(sensed: Sensed, cmd: Commanded, stop: StopReason) -> dict:
    """The one row of a pass stopped before it moved: the command, the controller's state, the stop.

    The estimate's cells stay empty: the filter may not have started yet.
    """
    return {"t_s": 0.0, "control_tick": 0, **_command_cells(cmd),
            **_telemetry_cells(sensed.telemetry, _BEFORE_MOVING_CELLS), "stop_reason": str(stop)}


class RunLog:
    """The pass's run log file, written row by row.

    Parameters
    ----------
    file : the run log to write.
    log_rate_hz : rows per second between control ticks (``[control] log_rate_hz``), Hz.
    truth_row : the simulator's ``true_*`` columns now (``Rig.truth_row``); None on a real rig.
    header : header lines about the job (profile, overrides...); the pass adds to them before :meth:`open`.

    Attributes
    ----------
    header : the header lines about the job (``key: value``), for the pass's :meth:`open`.
    failed : a write failed: no more rows are written.
    next_log : loop time the next row between control ticks is due, s.
    """

    def __init__(self, file: str, log_rate_hz: float, truth_row: Callable[[], dict] | None = None,
                 header: dict | None = None) -> None:
        self.file = file
        self.period = 1.0 / log_rate_hz
        self.truth_row = truth_row
        self.header = dict(header or {})
        self.writer: CsvWriter | None = None  # open from the pass's start
        self.failed = False
        self.next_log = 0.0
        self.logged_fixes = 0  # the count of fixes (Sensed.fixes) at the last row that showed a new one
        # the outages in the summary, from the rows as they are written (the rows themselves are on disk only)
        self.trail = OutageFinder()

    def open(self, meta: dict) -> None:
        """Create the file and write its header: ``meta``'s lines in order, then ``units``."""
        self.writer = CsvWriter(self.file, "runlog", RUNLOG_COLUMNS, {**meta, "units": RUNLOG_UNITS})

    def fileno(self) -> int:
        """The open file's descriptor (benchmarks put ``/dev/full`` under it: a card that fills mid-pass)."""
        return self.writer.fileno()

    @property
    def rows_written(self) -> int:
        """The rows in the file (none counted that a full disk refused)."""
        return self.writer.rows_written if self.writer is not None else 0

    def log_due(self, t: float) -> bool:
        """A row between control ticks is due at ``t``."""
        return t + 1e-9 >= self.next_log

    def new_fix(self, sensed: Sensed) -> bool:
        """A fix has come since the last row that showed one (its GNSS cells are to be filled)."""
        return sensed.fix is not None and sensed.fixes != self.logged_fixes

    def write(self, tick: Tick, stop: StopReason | None = None) -> StopReason | None:
        """The step's row (and the truth's columns), the next row due one period on.

        Returns
        -------
        StopReason or None
            ``LOG_UNWRITABLE`` when the write failed (the rows before are kept), else None.
        """
        self.next_log = tick.t + self.period
        row = runlog_row(tick, stop)
        if self.truth_row is not None:
            row.update(self.truth_row())
        age = row["fix_age_s"]
        self.trail.add(tick.t - tick.t0, math.nan if age is None else age, tick.est.easting_m,
                       tick.est.northing_m, tick.est.position_sd_m)
        if self.failed:
            return None
        try:
            self.writer.write(row)
        except OSError as exc:  # disk full, card pulled: stop, since the pass can no longer be reviewed
            self.failed = True
            # The writer's own message names the file again: the operating system's words alone here.
            why = os.strerror(exc.errno) if exc.errno else (exc.strerror or str(exc))
            return StopReason(StopCode.LOG_UNWRITABLE, f"cannot write the run log {self.file} ({why}; the "
                                                       f"{self.writer.rows_written} rows before are kept)")
        if tick.fix_at_ref is not None:
            self.logged_fixes = tick.sensed.fixes
        return None

    def write_row(self, row: dict) -> None:
        """One row as it is (with the truth's columns) and the file closed: a pass that ended before it moved."""
        if self.truth_row is not None:
            row.update(self.truth_row())
        try:
            self.writer.write(row)
        except OSError:
            self.failed = True
        self.close()

    def close(self) -> None:
        try:
            self.writer.close()
        except OSError:
            self.failed = True

    def outages(self) -> list:
        """The GNSS outages of the pass (``report.metrics.Outage``), from the rows logged."""
        return self.trail.outages()
