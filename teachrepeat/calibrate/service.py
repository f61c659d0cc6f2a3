"""The calibration template: collect -> fit -> show -> accept -> write, the same for every kind.

:func:`calibrate` is what the CLI calls, with the kind's options (which kind
it is), the options every calibration shares, and where the samples come
from: a rig factory (the simulated or the real rover, chosen by the CLI) or a
samples file. In order:

1. **collect**: the kind's flow on the rig (closed as soon as it is done), or
   the rows of the samples file;
2. the raw samples are saved to CSV before anything is fitted, so a refused
   fit loses nothing;
3. **fit** (a refused fit stops here: exit 4, the profile untouched), and,
   when the rig knows the truth, how far the fit is from it;
4. **show** the kind's tables;
5. **accept**: the person (or ``--yes``) says whether to write;
6. **write** the profile (or with ``--dry-run`` show the diff and write
   nothing), then the JSON.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np

from teachrepeat.calibrate import render
from teachrepeat.calibrate.flows import CalIO, ConsoleOperator
from teachrepeat.calibrate.kinds import KINDS, CalibrationKind
from teachrepeat.calibrate.options import CalibrationOptions
from teachrepeat.calibrate.profile_write import write_profile
from teachrepeat.calibrate.rig import RigFactory
from teachrepeat.errors import InputFileError, TeachRepeatError
from teachrepeat.logs import CsvWriter, read_table
from teachrepeat.profile import load_profile


@dataclass
class Outcome:
    """What a calibration did: the JSON summary, and what happened to the samples and the profile."""

    kind: str
    summary: dict
    samples_file: str | None
    profile_file: str
    written: bool
    dry_run: bool
    diff: str = ""
    backup: str | None = None
    accepted: bool = True
    lines: list[str] = field(default_factory=list)

    @property
    def line(self) -> str:
        return render.outcome_line(self.kind, self.lines, self.profile_file, self.dry_run, self.written, self.backup)


def calibrate(kind_options, options: CalibrationOptions, rig_factory: RigFactory | None = None,
              from_file: str | None = None) -> Outcome:
    """Run one calibration through the template.

    Parameters
    ----------
    kind_options : ``PotOptions``, ``EncoderOptions`` or ``CompassOptions`` (:mod:`.options`): which kind, and how.
    options : the profile to write, the samples / JSON files, ``dry_run`` and ``yes``.
    rig_factory : ``factory(profile, surface=, need_gnss=)`` -> context manager of a
        :class:`~teachrepeat.calibrate.rig.CalibrationRig` (live), or None with ``from_file``.
    from_file : a samples CSV saved earlier: redo the fit without driving.
    """
    if (rig_factory is None) == (from_file is None):
        raise TeachRepeatError("give exactly one of --sim, --controller PORT or --from-file SAMPLES.csv")
    profile = load_profile(options.profile_path)
    kind: CalibrationKind = KINDS[type(kind_options)](profile, kind_options)
    con = render.console()
    truth = None
    if from_file is not None:
        rows, meta = _read_samples(from_file, kind.required)
        kind = kind.resolve(meta, None)
        op = ConsoleOperator(con, yes=options.yes)
        samples_file = _save_samples(options.samples_out, kind, rows) if options.samples_out else from_file
    else:
        with rig_factory(profile, surface=kind.surface, need_gnss=kind.need_gnss) as rig:
            kind = kind.resolve({}, rig)
            io = CalIO(rig.ctrl, rig.clock, rig.gnss, rig.reference_heading_rad)
            op = rig.person(io, lambda text: con.print(text, markup=False, highlight=False, soft_wrap=True)) \
                if rig.person is not None else ConsoleOperator(con, yes=options.yes)
            rows = kind.collect(io, op)
            truth = rig.truth
        samples_file = _save_samples(options.samples_out, kind, rows)
    fitted = kind.fit(rows)
    summary, lines = fitted.summary, list(fitted.lines)
    judged = truth.judge(kind.name, fitted.fit) if truth is not None else None
    if judged is not None:
        summary["sim_truth"], summary["sim_error"] = judged.truth, judged.error
        lines.append(judged.line)
    kind.show(con, fitted)
    accepted = op.accept(kind.accept_text)
    out = Outcome(kind.name, summary, samples_file, options.profile_path, False, options.dry_run, accepted=accepted,
                  lines=lines)
    if accepted:
        res = write_profile(options.profile_path, fitted.updates, fitted.stamps, dry_run=options.dry_run)
        out.diff, out.written, out.backup = res.diff, res.written, res.backup
        if options.dry_run:
            op.tell(res.diff or "(no change)")
    summary.update({"profile": options.profile_path, "written": out.written, "backup": out.backup,
                    "dry_run": options.dry_run, "accepted": accepted, "samples_file": samples_file,
                    "profile_updates": fitted.updates})
    if options.json_out:
        _write_json(options.json_out, summary)
    return out


def _read_samples(path: str, required) -> tuple[list[dict], dict]:
    t = read_table(path, required=required)
    rows = [dict(zip(t.columns, r)) for r in t.rows]
    if not rows:
        raise InputFileError(f"{path}: no samples")
    return rows, t.meta


def _save_samples(path: str | None, kind: CalibrationKind, rows) -> str:
    out = path or f"calibrate-{kind.name}-{datetime.now():%Y%m%d-%H%M%S}.csv"
    with CsvWriter(out, f"calibration-{kind.name}", kind.columns, kind.samples_meta()) as w:
        for r in rows:
            w.write(r)
    return out


def _write_json(path: str, summary: dict) -> None:
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(summary, indent=2, default=_jsonable) + "\n", encoding="utf-8")
    except OSError as exc:
        raise InputFileError(f"cannot write {path}: {exc.strerror}") from None


def _jsonable(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple):
        return list(v)
    raise TypeError(type(v))
