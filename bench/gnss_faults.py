"""``make faults``, the teach side: one GNSS sentence that lies with a valid checksum, and what ``record`` keeps.

Each row is a simulated teach of the paper's field (the scripted person, a seed
a teach) whose GNSS stream is altered on its way to the recorder, one sentence
at a time, spaced so that each corrupted sentence is alone among good ones:

* **double flip**: one bit flipped in two characters of a sentence's body, the
  same bit in both, so NMEA's XOR checksum still matches (the fault of issue
  27: it turned 14 h into 16 h and 83°31′ into 83°11′ in one GGA);
* **an hour ahead**: the GGA's time one hour later, checksum recomputed;
* the same in RMC sentences, which the recorder checks each GGA against.

The truth is the simulator's own: the antenna's position at every epoch, taken
where the simulated receiver computes its sentences (instrumentation of the
benchmark, not of the product). Bounds (issue 27, Done when): no waypoint more
than 0.5 m from the truth at its own time, and no good fix lost beyond the
corrupted one (the waypoints of the same teach with nothing corrupted, less the
epochs whose sentence was corrupted).

    python -m bench.gnss_faults            # every row (part of make faults)
    python -m bench.gnss_faults --quick    # one teach a row
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from bench.common import add_workers_argument, machine, run_jobs, set_workers, workers, write_results
from teachrepeat.logs import read_table
from teachrepeat.profile import load_profile
from teachrepeat.runtime import services
from teachrepeat.runtime.options import SimOptions, TeachOptions
from teachrepeat.sim.gnss import nmea_sentence
from teachrepeat.sim.rig import sim_teach_rig

REPO = Path(__file__).resolve().parent.parent
#: A corrupted sentence every this many epochs (2 s at 5 Hz): each alone among good ones.
EVERY_N = 10
#: Epochs left alone at the start, so the first fixes anchor the teach (a bad first fix has its own test).
WARM_UP = 20
#: Corrupted sentences per fuzz row, as the issue measured them.
FUZZ_COUNT = 300
#: Bound of the waypoints: none farther than this from the simulated truth at its own time, m.
MAX_WRONG_M = 0.5


@dataclass(frozen=True)
class Case:
    name: str
    kind: str  # the sentence corrupted: "GGA" or "RMC"
    mode: str  # "double-flip" or "hour-ahead"
    count: int  # corrupted sentences in all (over as many teaches as it takes)


CASES = (
    Case("same-bit double flip in one GGA mid-teach", "GGA", "double-flip", 1),
    Case("GGA an hour ahead mid-teach", "GGA", "hour-ahead", 1),
    Case(f"fuzz: {FUZZ_COUNT} double-flipped GGAs, one at a time", "GGA", "double-flip", FUZZ_COUNT),
    Case(f"fuzz: {FUZZ_COUNT} double-flipped RMCs, one at a time", "RMC", "double-flip", FUZZ_COUNT),
)


def double_flip(line: bytes, rng: np.random.Generator) -> bytes:
    """The same bit flipped in two characters of the body (between ``$`` and ``*``): the checksum still matches.

    Only flips that leave printable ASCII other than the framing ``$*\\r\\n`` are drawn: others
    a receiver's UART would not send as one line.
    """
    star = line.index(b"*")
    body = bytearray(line[1:star])
    while True:
        i, j = rng.choice(len(body), size=2, replace=False)
        bit = 1 << int(rng.integers(0, 7))
        a, b = body[i] ^ bit, body[j] ^ bit
        if all(0x20 <= c < 0x7F and c not in b"$*" for c in (a, b)):
            body[i], body[j] = a, b
            return b"$" + bytes(body) + line[star:]


def hour_ahead(line: bytes) -> bytes:
    """The sentence's time (its first field, hhmmss.ss) one hour later; the checksum recomputed."""
    fields = line[1:line.index(b"*")].decode().split(",")
    hh = (int(fields[1][:2]) + 1) % 24
    fields[1] = f"{hh:02d}{fields[1][2:]}"
    return nmea_sentence(",".join(fields)).rstrip(b"\r\n")  # as the line it replaces: no line end


class _Corrupting:
    """The simulated receiver's port with one sentence of a kind altered every EVERY_N epochs, up to ``count``."""

    def __init__(self, port, kind: str, mode: str, count: int, rng: np.random.Generator) -> None:
        self.port, self.kind, self.mode, self.count, self.rng = port, kind.encode(), mode, count, rng
        self.pending = b""
        self.seen = 0
        self.corrupted: list[tuple[str, bytes, bytes]] = []  # (its epoch's true time, the line sent, the true line)

    def read(self) -> bytes:
        data = self.pending + self.port.read()
        cut = data.rfind(b"\n") + 1
        whole, self.pending = data[:cut], data[cut:]
        out = []
        for line in whole.splitlines(keepends=True):
            if line[3:6] == self.kind and len(self.corrupted) < self.count:
                self.seen += 1
                if self.seen > WARM_UP and self.seen % EVERY_N == 0:
                    true = line.rstrip(b"\r\n")
                    bad = double_flip(true, self.rng) if self.mode == "double-flip" else hour_ahead(true)
                    self.corrupted.append((true.split(b",")[1].decode(), bad, true))
                    line = bad + b"\r\n"
            out.append(line)
        return b"".join(out)

    def close(self) -> None:
        self.port.close()


def _teach(seed: int, work: Path, case: Case | None, count: int, tag: str) -> dict:
    """One simulated teach; with ``case`` its stream corrupted. Returns rows, truth and what was corrupted."""
    profile = load_profile()
    out = work / f"wp-{seed}-{tag}.csv"
    out.unlink(missing_ok=True)  # the bench's own scratch file of its last run
    truth: dict[str, tuple[float, float]] = {}
    with sim_teach_rig(profile, SimOptions(seed)) as rig:
        receiver = rig.world.gnss
        epoch = receiver.epoch

        def truth_epoch(t_s, antenna_e, antenna_n, vel_e, vel_n):
            when, data = epoch(t_s, antenna_e, antenna_n, vel_e, vel_n)
            truth[data.split(b",")[1].decode()] = (antenna_e, antenna_n)
            return when, data

        receiver.epoch = truth_epoch  # instrumentation of the benchmark, not of the product
        corrupter = None
        if case is not None:
            corrupter = rig.gnss = _Corrupting(rig.gnss, case.kind, case.mode, count,
                                               np.random.default_rng([seed, len(case.name)]))
        # --min-spacing 0: every fix accepted is a row, so a fix lost is a row missing (with the default
        # 0.03 m a dropped row moves the spacing's anchor, and the next row kept is another epoch's).
        summary = services.record(profile, TeachOptions(str(out), min_spacing_m=0.0), rig)
    table = read_table(str(out), kind="waypoints")
    rows = list(zip(table.text("time_utc"), table.floats("easting_m"), table.floats("northing_m")))
    return {"rows": rows, "truth": truth, "line": summary.line,
            "corrupted": [] if corrupter is None else [(t, bad.decode(errors="replace"), true.decode())
                                                         for t, bad, true in corrupter.corrupted]}


@dataclass
class Row:
    fault: str
    teaches: int = 0
    corrupted: int = 0
    waypoints: int = 0
    wrong: int = 0  # waypoints more than MAX_WRONG_M from the truth at their own time
    worst_m: float = 0.0
    no_true_epoch: int = 0  # waypoints whose time is no epoch of the simulated receiver's
    lost_good: int = 0  # waypoints of the clean teach missing, less the corrupted epochs
    lost_corrupted: int = 0  # corrupted epochs whose waypoint is missing (the cost allowed)
    examples: list = field(default_factory=list)  # the corrupted lines that left a wrong waypoint
    wall_s: float = 0.0

    @property
    def met(self) -> bool:
        return self.wrong == 0 and self.no_true_epoch == 0 and self.lost_good == 0


def _judge(row: Row, clean: dict, bad: dict) -> None:
    truth = bad["truth"]
    row.teaches += 1
    row.corrupted += len(bad["corrupted"])
    row.waypoints += len(bad["rows"])
    sent = {t: line for t, line, _ in bad["corrupted"]}
    for t, e, n in bad["rows"]:
        if t not in truth:
            row.no_true_epoch += 1
            continue
        d = math.hypot(e - truth[t][0], n - truth[t][1])
        row.worst_m = max(row.worst_m, d)
        if d > MAX_WRONG_M:
            row.wrong += 1
            if len(row.examples) < 5:
                row.examples.append(f"{d:.2f} m: {sent.get(t, '(not the corrupted epoch)')}")
    kept = {t for t, _, _ in bad["rows"]}
    missing = {t for t, _, _ in clean["rows"]} - kept
    row.lost_corrupted += len(missing & set(sent))
    row.lost_good += len(missing - set(sent))


def _job(args) -> tuple[int | None, int, dict]:
    """A clean teach (``index`` None) or a corrupted one of CASES[index]."""
    index, seed, count, work = args
    case = None if index is None else CASES[index]
    return index, seed, _teach(seed, work, case, count, "clean" if index is None else f"case{index}")


def run(out_dir: Path, quick: bool = False) -> bool:
    t0 = time.monotonic()
    work = REPO / "bench" / "work" / "gnss-faults"
    work.mkdir(parents=True, exist_ok=True)
    # A teach of the paper's field (619 epochs) gives 60 corrupted sentences at EVERY_N: the fuzz rows take
    # as many seeds as they need. Seeds from 1, as every bench.
    per_teach = 60
    jobs = []
    for index, case in enumerate(CASES):
        teaches = 1 if quick or case.count == 1 else math.ceil(case.count / per_teach)
        for k in range(teaches):
            jobs.append((index, 1 + k, min(per_teach, case.count - k * per_teach), work))
    jobs += [(None, seed, 0, work) for seed in sorted({j[1] for j in jobs})]
    rows = [Row(c.name) for c in CASES]
    clean, bad = {}, []
    for index, seed, result in run_jobs(_job, jobs):
        if index is None:
            clean[seed] = result
        else:
            bad.append((index, seed, result))
    for index, seed, result in sorted(bad, key=lambda b: (b[0], b[1])):
        _judge(rows[index], clean[seed], result)
    for r in rows:
        r.wall_s = time.monotonic() - t0
        print(f"  teach: {r.fault}: {r.corrupted} corrupted, {r.wrong} wrong waypoints, {r.lost_good} good lost "
              f"({'ok' if r.met else 'MISSED'})", flush=True)
    ok = all(r.met for r in rows)
    md = ["# Faults on the teach: one GNSS sentence that lies", "",
          f"Measured with `python -m bench.gnss_faults` (part of `make faults`) on {machine()}; "
          f"{len(bad)} corrupted teaches and {len(clean)} clean ones.",
          f"Each teach: the paper's field driven by the simulated person (seed 1, 2, ...), one sentence of the kind "
          f"altered every {EVERY_N} epochs ({EVERY_N / 5:g} s) after the first {WARM_UP}, the checksum valid; "
          "`--min-spacing 0`, so that every fix accepted is a row. "
          f"Wrong = a waypoint more than {MAX_WRONG_M} m from the simulated antenna at its own time; "
          "lost = a waypoint of the same teach uncorrupted that is missing, the corrupted epochs' own not counted.",
          "", "| fault | teaches | corrupted | waypoints | wrong (> 0.5 m) | worst (m) | time no true epoch | "
          "good fixes lost | corrupted epochs lost | verdict |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r.fault} | {r.teaches} | {r.corrupted} | {r.waypoints} | {r.wrong} | {r.worst_m:.3f} | "
                  f"{r.no_true_epoch} | {r.lost_good} | {r.lost_corrupted} | {'ok' if r.met else 'MISSED'} |")
    md += ["", f"Every teach row met its bound: {'yes' if ok else 'NO'}.", ""]
    for r in rows:
        if r.examples:
            md += [f"Wrong waypoints of “{r.fault}”:", ""] + [f"- `{x}`" for x in r.examples] + [""]
    write_results(out_dir, "gnss_faults", "\n".join(md), {"machine": machine(), "rows": [asdict(r) for r in rows]},
                  wall_s=time.monotonic() - t0, n_workers=workers())
    return ok


def main(argv: list[str]) -> int:
    """A target missed is a finding written to the results, not a crash: exit 0 either way.

    An unknown argument (``--help`` among them) is argparse's: it exits before any pass is driven.
    """
    import argparse

    ap = argparse.ArgumentParser(prog="python -m bench.gnss_faults", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a short slice of the matrix")
    add_workers_argument(ap)
    a = ap.parse_args(argv)
    set_workers(a.workers)
    run(Path(__file__).resolve().parent / "results", quick=a.quick)
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
