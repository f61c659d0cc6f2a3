"""The field memory of ``repeat --learn`` on disk: ``PATH.learned.csv`` beside the path, self-describing.

The file is a CSV like every file of the project (``logs.py``), one row per bin of the memory
(``control/learning.py`` :class:`~teachrepeat.control.learning.Memory`)::

    # teachrepeat learned v1
    # path_file: field.csv
    # path_sha256: 3f...            the path it was learned on: another path's memory is refused
    # direction: forward            forward or reverse (repeat --reverse keeps its own, PATH.reverse.learned.csv)
    # profile: mpr
    # rover_sha256: 9a...           the rover's profile but [sim] and [learn]: another rover's is refused
    # tracker: preview              the law it was learned on top of: another law's is refused
    # passes: 2
    # pass_1: run1.csv sha256 ab...  each pass it learned from, its run log and that log's SHA-256
    # pass_2: run2.csv sha256 cd...
    # parameters: [learn] gain = 0.5, ...
    # bound_deg: 6.75
    # written_utc, software, units
    s_m,articulation_deg,error_m,offset_m,disturbance_m,spread_m2,weight

A memory that is not of this path, this direction, this rover and this law is refused in one
line (exit 2) before any device opens: learned on another, its corrections are another field's.
``--forget`` starts a new one. A file at the memory's name that is not a memory is never
written over without ``--force``.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teachrepeat import logs
from teachrepeat.control.learning import LearnParams, Memory, empty_memory
from teachrepeat.errors import InputFileError, OutputRefused

LEARNED_KIND = "learned"
LEARNED_COLUMNS = ("s_m", "articulation_deg", "error_m", "offset_m", "disturbance_m", "spread_m2", "weight")
LEARNED_UNITS = ("s_m arc length of the bin's centre along the path as driven (from its end with --reverse); "
                 "articulation_deg the learned feed-forward added to the tracking law's articulation there, degrees "
                 "positive left; error_m the last learned pass's low-passed |cross-track| there (estimated), m, "
                 "empty where no pass drove; offset_m the learned lateral offset of the reference there, m positive "
                 "left; disturbance_m the passes' running mean of the error there with no offset, m; spread_m2 their "
                 "spread about it, m^2; weight the passes that mean weighs, passes")


def memory_file(path_file: str | Path, reverse: bool = False) -> Path:
    """Where the memory of ``path_file`` lives: ``PATH.learned.csv`` (``PATH.reverse.learned.csv`` driven in reverse)."""
    p = Path(path_file)
    stem = p.name[:-4] if p.name.endswith(".csv") else p.name
    return p.with_name(f"{stem}{'.reverse' if reverse else ''}.learned.csv")


def rover_sha256(profile) -> str:
    """The rover's identity for a memory: the SHA-256 of its profile but ``[sim]`` (not the host's) and ``[learn]``
    (how it learns, not what it learned on)."""
    from teachrepeat.profile import profile_to_dict

    data = {k: v for k, v in profile_to_dict(profile).items() if k not in ("sim", "learn")}
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class Owner:
    """Whose memory it is: the path (file and SHA-256), the direction, the rover and the law."""

    path_file: str
    path_sha256: str
    direction: str  # "forward" or "reverse"
    profile_name: str
    rover_sha256: str
    tracker: str

    def header(self) -> dict[str, str]:
        return {"path_file": Path(self.path_file).name, "path_sha256": self.path_sha256, "direction": self.direction,
                "profile": self.profile_name, "rover_sha256": self.rover_sha256, "tracker": self.tracker}


@dataclass(frozen=True)
class StoredMemory:
    """A memory as read: the memory, whose it is, and the passes it learned from ((log name, SHA-256), ...)."""

    memory: Memory
    learned_from: tuple[tuple[str, str], ...]
    file: str
    sha256: str


def check_memory_output(file: str | Path, force: bool) -> None:
    """Refuse to write the memory over a file that is not one (without ``force``), in one line."""
    p = Path(file)
    if not p.exists():
        return
    odd = logs.not_regular(p)
    if odd:
        raise OutputRefused(f"{p}: {odd}; not a memory, never written over")
    if _kind(p) != LEARNED_KIND and not force:
        raise OutputRefused(f"{p} exists and is not a field memory; not written over (move it, or --force)")


def _kind(p: Path) -> str:
    try:
        with open(p, encoding="utf-8", errors="replace") as f:
            first = f.readline()
    except OSError:
        return ""
    parts = first.lstrip("#").split()
    return parts[1] if len(parts) >= 2 and parts[0] == "teachrepeat" else ""


def read_memory(file: str | Path, owner: Owner, length_m: float) -> StoredMemory:
    """The memory in ``file``, refused in one line unless it is ``owner``'s and fits the path.

    Raises
    ------
    InputFileError
        not a memory, damaged, or another path's, direction's, rover's or law's.
    """
    table = logs.read_table(file, kind=LEARNED_KIND, required=LEARNED_COLUMNS)
    where, meta = table.path, table.meta
    if table.declared_kind != LEARNED_KIND:
        raise InputFileError(f"{where}: not a field memory (no '# teachrepeat learned v1' line)")
    fresh = " (give --forget to start a new memory)"
    for k, what in (("path_sha256", "another path"), ("direction", "the path driven the other way"),
                    ("rover_sha256", "another rover (its profile differs)"), ("tracker", "another tracking law")):
        mine, theirs = owner.header()[k], meta.get(k, "")
        if theirs != mine:
            raise InputFileError(f"{where}: a memory of {what} ({k} {theirs[:12] or 'missing'}, this pass's "
                                 f"{mine[:12]}); refused{fresh}")
    s, u, e = table.floats("s_m"), table.floats("articulation_deg"), table.floats("error_m")
    stats = [table.floats(c) for c in ("offset_m", "disturbance_m", "spread_m2", "weight")]
    if len(s) < 1 or not all(np.all(np.isfinite(x)) for x in (s, u, *stats)):
        raise InputFileError(f"{where}: damaged memory (empty or not finite cells){fresh}")
    d = np.diff(s)
    if len(s) > 1 and (np.any(d <= 0) or np.ptp(d) > 1e-4):
        raise InputFileError(f"{where}: damaged memory (bins not evenly spaced){fresh}")
    bin_m = float(d[0]) if len(s) > 1 else 2.0 * float(s[0])
    if abs(len(s) - math.ceil(length_m / bin_m)) > 1:
        raise InputFileError(f"{where}: a memory of a path {len(s) * bin_m:.1f} m long, this one is "
                             f"{length_m:.1f} m; refused{fresh}")
    try:
        passes = int(meta.get("passes", ""))
    except ValueError:
        raise InputFileError(f"{where}: damaged memory (no passes line){fresh}") from None
    learned_from = []
    for i in range(1, passes + 1):
        name, _, sha = meta.get(f"pass_{i}", "").partition(" sha256 ")
        learned_from.append((name, sha))
    return StoredMemory(Memory(s, np.radians(u), e, passes, *stats), tuple(learned_from), where,
                        logs.sha256_file(file))


def start_memory(file: str | Path, owner: Owner, length_m: float, params: LearnParams, forget: bool) -> StoredMemory:
    """The memory a learned pass drives with: the file's (refused unless ``owner``'s), or a new one if there is
    none or ``forget`` (``--forget``)."""
    p = Path(file)
    if forget or not p.exists():
        return StoredMemory(empty_memory(length_m, params.bin_m), (), str(p), "")
    return read_memory(p, owner, length_m)


def write_memory(file: str | Path, memory: Memory, owner: Owner, learned_from, params: LearnParams,
                 bound_rad: float) -> Path:
    """Write the memory whole or not at all (``logs.whole_file``), its header saying whose it is and from what."""
    meta = {**owner.header(), "passes": str(memory.passes)}
    for i, (name, sha) in enumerate(learned_from, 1):
        meta[f"pass_{i}"] = f"{name} sha256 {sha}"
    meta.update({"parameters": f"[learn] {params.text()}", "bound_deg": f"{math.degrees(bound_rad):.4g}",
                 **logs.provenance(), "units": LEARNED_UNITS})
    with logs.whole_file(file) as tmp, logs.CsvWriter(tmp, LEARNED_KIND, LEARNED_COLUMNS, meta) as w:
        for s, u, e, o, d, v, k in zip(memory.s_m, memory.articulation_rad, memory.error_m, memory.offset_m,
                                       memory.disturbance_m, memory.spread_m2, memory.weight):
            w.write({"s_m": round(float(s), 6), "articulation_deg": round(math.degrees(float(u)), 6),
                     "error_m": "" if not math.isfinite(e) else round(float(e), 6), "offset_m": round(float(o), 6),
                     "disturbance_m": round(float(d), 6), "spread_m2": float(f"{float(v):.6g}"),
                     "weight": round(float(k), 6)})
    return Path(file)
