"""Write calibration results into the rover profile: comments and layout kept, atomically, with a backup.

``tomlkit`` changes only the values (each key keeps its line and its comment);
a stamp comment ``# calibrated ...`` (date, method, residual) goes at the head
of each section written, replacing the previous stamp. The new text must load
as a valid profile before anything is written; then the old file is copied to
``NAME.bak-YYYYmmdd-HHMMSS`` and the new one replaces it through a temporary
file in the same directory and ``os.replace`` (a power cut leaves the old
profile or the new one, never half of each). ``dry_run`` only returns the diff.
"""

from __future__ import annotations

import difflib
import os
import re
import shutil
import tempfile
import tomllib
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from teachrepeat.errors import InputFileError
from teachrepeat.profile import profile_from_dict

STAMP_PREFIX = "# calibrated "


@dataclass(frozen=True)
class WriteResult:
    path: str
    diff: str
    written: bool
    backup: str | None


def _plain(v):
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, float):
        return float(f"{v:.10g}")
    return v


def _stamp_sections(text: str, stamps: dict[str, str]) -> str:
    lines = text.splitlines(keepends=True)
    out: list[str] = []
    section = None
    pending = None  # stamp to insert after this section's leading comments
    for line in lines:
        m = re.match(r"^\[([A-Za-z0-9_.]+)\]\s*$", line.strip())
        if m:
            if pending is not None:
                out.append(pending)
                pending = None
            section = m.group(1)
            out.append(line)
            if section in stamps:
                pending = STAMP_PREFIX + stamps[section].strip() + "\n"
            continue
        if section in stamps and line.startswith(STAMP_PREFIX):
            continue  # the previous stamp goes
        if pending is not None and not line.startswith("#"):
            out.append(pending)
            pending = None
        out.append(line)
    if pending is not None:
        out.append(pending)
    return "".join(out)


def updated_text(text: str, updates: dict[str, dict], stamps: dict[str, str]) -> str:
    import tomlkit

    doc = tomlkit.parse(text)
    for section, kv in updates.items():
        if section not in doc:
            doc[section] = tomlkit.table()
        for k, v in kv.items():
            doc[section][k] = _plain(v)
    return _stamp_sections(tomlkit.dumps(doc), stamps)


def write_profile(path: str | Path, updates: dict[str, dict], stamps: dict[str, str], dry_run: bool = False,
                  now: datetime | None = None) -> WriteResult:
    p = Path(path)
    try:
        old = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputFileError(f"cannot read the profile {p}: {exc}") from None
    new = updated_text(old, updates, stamps)
    profile_from_dict(tomllib.loads(new), str(p))  # refuses (ProfileError) before anything is touched
    diff = "".join(difflib.unified_diff(old.splitlines(keepends=True), new.splitlines(keepends=True),
                                        str(p), f"{p} (calibrated)"))
    if dry_run:
        return WriteResult(str(p), diff, False, None)
    now = now or datetime.now()
    backup = p.with_name(f"{p.name}.bak-{now:%Y%m%d-%H%M%S}")
    try:
        shutil.copy2(p, backup)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=str(p.parent))
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(new)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, p)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    except OSError as exc:
        raise InputFileError(f"cannot write the profile {p}: {exc}") from None
    return WriteResult(str(p), diff, True, str(backup))
