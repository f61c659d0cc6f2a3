"""What the loop costs: CPU time per 50 Hz sensing tick, split by part, and how fast a simulated pass runs.

``python -m bench.loop_cost`` teaches the demo route (seed 1, ``bench.common.teach``) into a
temporary folder, drives one simulated pass along it with the default tracker, and prints the
figures of :func:`measure`. Nothing is written but the temporary folder (removed after).

Two passes are driven (one with ``quick``):

* the whole pass, with only the simulator's entry points timed (``time.process_time`` around
  each): the loop's own cost per tick is the pass's CPU time less the simulator's, over the
  sensing ticks; the speed is simulated seconds per CPU second;
* the same pass again with each part's entry points timed (exclusive time: a part called from
  another part is charged to itself, not to its caller), for the split. Timing every call costs
  about a microsecond a call; that cost is measured and reported (``timing_overhead_ms_per_tick``)
  and taken off the split's "other".

Keys of the returned dict (all floats; ``_ms_per_tick``: CPU milliseconds per sensing tick, the
hub's ``sense`` call, 50 Hz):

``loop_ms_per_tick``
    the product's own loop (everything but the simulator), from the first pass.
``sim_ms_per_tick``
    the simulator (world step, firmware model, its link / NMEA encoding, its ports), first pass.
``sim_speed_x_realtime``
    simulated seconds per CPU second of the whole pass (loop and simulator, one core), first pass.
``estimator_ms_per_tick``, ``projection_ms_per_tick``, ``tracker_ms_per_tick``, ``codec_ms_per_tick``,
``runlog_ms_per_tick``, ``sim_split_ms_per_tick``, ``other_ms_per_tick``
    the split, second pass: the estimator (``estimate.fusion.RoverEstimator``), the path projection
    (``runtime.progress.PathProgress``), the tracker and speed loop (``runtime.steering.Steering``),
    the host's link and NMEA codec (readers and the command writer), the run log (the row's record
    and its writing), the simulator, and the rest of the loop (the supervisor, the tick's own code).
``timing_overhead_ms_per_tick``
    what timing the split's calls cost (measured, taken off ``other``).
``ticks``, ``sim_s``, ``pass_cpu_s``
    sensing ticks, simulated seconds, CPU seconds of the first pass.
"""

from __future__ import annotations

import argparse
import contextlib
import tempfile
import time
from pathlib import Path

from bench.common import machine, teach

SEED = 1

#: (part, module, class or None, attribute names) timed in the split.
_PARTS = [
    ("estimator", "teachrepeat.estimate.fusion", "RoverEstimator",
     ("gnss_fix", "gnss_motion", "odometry", "articulation", "imu", "estimate", "position_sd_m", "odometry_scale",
      "heading_bias_deg", "initial_heading", "initialise")),
    ("projection", "teachrepeat.runtime.progress", "PathProgress", ("project", "peek", "valves")),
    ("tracker", "teachrepeat.runtime.steering", "Steering",
     ("pursue", "regulate", "hold", "control_due", "release_due", "start", "stop")),
    ("codec", "teachrepeat.devices.link", "LinkReader", ("feed",)),
    ("codec", "teachrepeat.devices.nmea", "NmeaReader", ("feed",)),
    ("codec", "teachrepeat.runtime.session", "LinkSession", ("send", "heartbeat", "heartbeat_due")),
    ("runlog", "teachrepeat.runtime.loop", "PassLoop", ("record",)),
    ("runlog", "teachrepeat.runtime.runlog", "RunLog", ("write", "log_due", "new_fix")),
]
_SIM = [
    ("sim", "teachrepeat.sim.world", "SimWorld", ("advance_to",)),
    ("sim", "teachrepeat.sim.world", "_QueuePort", ("read", "write")),
    ("sim", "teachrepeat.sim.world", "SimControllerPort", ("write",)),
]
_TICK = ("tick", "teachrepeat.runtime.sensing", "SensorHub", ("sense",))


class _Timer:
    """Exclusive CPU time per part of the wrapped calls (a part's callees that are parts are theirs)."""

    def __init__(self) -> None:
        self.cpu_s: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[float] = []  # child time of each open call

    def wrap(self, part: str, fn):
        clock, stack, cpu, calls = time.process_time, self._stack, self.cpu_s, self.calls
        cpu.setdefault(part, 0.0)
        calls.setdefault(part, 0)

        def timed(*args, **kwargs):
            t0 = clock()
            stack.append(0.0)
            try:
                return fn(*args, **kwargs)
            finally:
                dt = clock() - t0
                cpu[part] += dt - stack.pop()
                calls[part] += 1
                if stack:
                    stack[-1] += dt

        return timed


@contextlib.contextmanager
def _timed(timer: _Timer, parts):
    """Replace each listed method by its timed wrapper for the block; restore them after."""
    import importlib

    saved = []
    try:
        for part, module, cls, names in parts:
            owner = getattr(importlib.import_module(module), cls)
            for name in names:
                if name not in vars(owner):
                    continue  # inherited: timed where it is defined
                fn = vars(owner)[name]
                saved.append((owner, name, fn))
                setattr(owner, name, timer.wrap(part, fn))
        yield timer
    finally:
        for owner, name, fn in reversed(saved):
            setattr(owner, name, fn)


def _one_pass(profile, path_file: str, work: Path, parts) -> tuple[_Timer, float, float]:
    """Drive one simulated pass with ``parts`` timed; (timer, CPU s of the pass, simulated s)."""
    from teachrepeat.runtime import services
    from teachrepeat.runtime.options import PassOptions, SimOptions
    from teachrepeat.sim.rig import sim_repeat_rig, start_on_path

    taught = services.load_pass_path(path_file)
    log = work / f"run{len(list(work.glob('run*.csv')))}.csv"
    timer = _Timer()
    with _timed(timer, parts + [_TICK]):
        with sim_repeat_rig(profile, start_on_path(taught), taught.zone, SimOptions(SEED)) as rig:
            c0, t0 = time.process_time(), rig.world.t
            services.repeat(profile, taught, PassOptions(path_file, str(log)).resolve(profile), rig)
            cpu_s, sim_s = time.process_time() - c0, rig.world.t - t0
    return timer, cpu_s, sim_s


def _call_cost_s() -> float:
    """CPU seconds one timed call costs over an untimed one (the wrapper's two clock reads and its books)."""
    timer = _Timer()
    plain = (lambda: None)
    timed = timer.wrap("x", plain)
    n = 20000
    c0 = time.process_time()
    for _ in range(n):
        plain()
    c1 = time.process_time()
    for _ in range(n):
        timed()
    c2 = time.process_time()
    return max((c2 - c1) - (c1 - c0), 0.0) / n


def measure(quick: bool = False) -> dict:
    """The loop's CPU cost per sensing tick by part and the simulated pass's speed (module docstring for the keys).

    ``quick``: one pass only (the split's), the headline figures taken from it with the timing
    overhead taken off; for tests. Writes nothing outside a temporary folder.
    """
    from teachrepeat.profile import load_profile

    profile = load_profile()
    with tempfile.TemporaryDirectory(prefix="loop_cost_") as tmp:
        work = Path(tmp)
        path_file = teach(profile, SEED, work)
        split, cpu2, sim2 = _one_pass(profile, path_file, work, _PARTS + _SIM)
        per_call = _call_cost_s()
        if quick:
            head, cpu1, sim1 = split, cpu2, sim2
        else:
            head, cpu1, sim1 = _one_pass(profile, path_file, work, _SIM)
    ticks = float(head.calls["tick"])
    ms = 1000.0 / ticks
    head_overhead = per_call * sum(head.calls.values())
    sim_s_cpu = head.cpu_s["sim"]
    loop_s = cpu1 - sim_s_cpu - head_overhead
    out = {"loop_ms_per_tick": loop_s * ms, "sim_ms_per_tick": sim_s_cpu * ms,
           "sim_speed_x_realtime": sim1 / max(cpu1 - head_overhead, 1e-9),
           "ticks": ticks, "sim_s": sim1, "pass_cpu_s": cpu1 - head_overhead}
    ms2 = 1000.0 / split.calls["tick"]
    overhead2 = per_call * sum(split.calls.values())
    named = 0.0
    for part in ("estimator", "projection", "tracker", "codec", "runlog"):
        out[f"{part}_ms_per_tick"] = split.cpu_s[part] * ms2
        named += split.cpu_s[part]
    out["sim_split_ms_per_tick"] = split.cpu_s["sim"] * ms2
    # "tick" holds what sense() does itself plus everything not in a part (the tick's own code is outside
    # sense, so it is the pass's CPU less every part).
    out["other_ms_per_tick"] = (cpu2 - named - split.cpu_s["sim"] - overhead2) * ms2
    out["timing_overhead_ms_per_tick"] = overhead2 * ms2
    return out


def render(fig: dict) -> str:
    lines = [f"loop cost per 50 Hz sensing tick ({machine()}; demo route, seed {SEED}, default tracker)",
             f"  loop (the product's own):   {fig['loop_ms_per_tick']:.3f} ms",
             f"  simulator:                  {fig['sim_ms_per_tick']:.3f} ms",
             f"  simulated pass:             {fig['sim_speed_x_realtime']:.1f}x real time per core "
             f"({fig['sim_s']:.1f} s simulated in {fig['pass_cpu_s']:.2f} CPU s, {fig['ticks']:.0f} ticks)",
             "  split (second pass, each part's calls timed):"]
    for part in ("estimator", "projection", "tracker", "codec", "runlog", "sim_split", "other"):
        lines.append(f"    {part:<12} {fig[f'{part}_ms_per_tick']:.3f} ms")
    lines.append(f"    (timing the calls cost {fig['timing_overhead_ms_per_tick']:.3f} ms a tick, taken off 'other')")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.loop_cost", description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one pass (the split's) instead of two")
    args = ap.parse_args(argv)
    print(render(measure(args.quick)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
