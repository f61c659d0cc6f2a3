"""Tracking benchmark (issue 4): every tracker, one process, the same seeded scenarios.

(a) the paper's preliminary conditions with its own law: 10 Hz against 1 Hz,
    L = 1 m against 3 m, K = 0 against 1.5 (the rover started 0.3 m off the path);
(b) the paper's field test: three passes of row, turn, row per tracker, in the
    form of its Table 1, with the paper's own figures beside the `paper` tracker;
(c) the same on a second route with turns both ways and a curved row.

Writes bench/results/tracking.md and tracking.json. True cross-track error at
the reference point, RTK fixed.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.common import machine, teach, write_results
from teachrepeat.control.trackers import make_tracker, tracker_rate_hz
from teachrepeat.geo import UtmZone, from_utm, to_utm
from teachrepeat.pathio import load_path
from teachrepeat.profile import Profile, load_profile
from teachrepeat.report import report_run
from teachrepeat.runtime.loop import PassRunner
from teachrepeat.sim.session import repeat_session

TRACKERS = ("preview", "paper", "pure-pursuit", "stanley")
PASS_SEEDS = (11, 12, 13)  # three passes, as the paper's Table 1
TEACH_SEED = 7
PAPER_TABLE1 = {  # Fue et al. 2020, Table 1: MAE (m) per pass
    "row-1": (0.048, 0.048, 0.066), "turns": (0.233, 0.227, 0.244), "row-2": (0.036, 0.081, 0.115),
    "rows": (0.042, 0.062, 0.091),
}


@dataclass
class PassResult:
    stop_reason: str
    end_distance_m: float
    duration_s: float
    errors: dict  # segment -> stats dict (true error)
    late_row_mae_m: float = math.nan


def run_pass(profile: Profile, path_file: str, seed: int, tracker: str, work: Path, tag: str,
             rate_hz: float | None = None, lookahead_m: float | None = None, k: float | None = None,
             speed_mps: float | None = None, lateral_offset_m: float = 0.0) -> PassResult:
    """One pass on the simulator; the rover may start ``lateral_offset_m`` left of the path's start."""
    path, zone = load_path(path_file)
    h = float(path.heading_rad[0])
    start = (float(path.easting_m[0]) - lateral_offset_m * math.sin(h),
             float(path.northing_m[0]) + lateral_offset_m * math.cos(h), h)
    world, clock, gnss, ctrl = repeat_session(profile, seed, zone, start)
    log = work / f"run_{tag}.csv"
    tr = make_tracker(tracker, profile, lookahead_m, k)
    rate = tracker_rate_hz(tracker, profile) if rate_hz is None else rate_hz
    speed = profile.control.target_speed_mps if speed_mps is None else speed_mps
    s = PassRunner(profile, path, zone, gnss, ctrl, clock, str(log), tr, rate, speed, truth=world.truth).run()
    rep = report_run(str(log), path_file).as_dict()
    res = PassResult(s.stop_reason, s.distance_to_end_m, s.duration_s, rep["errors"].get("true", {}))
    # The second half of row 1: has the rover removed its starting offset?
    from teachrepeat.logs import read_table
    from teachrepeat.path import project_many

    t = read_table(str(log))
    _, ct, seg = project_many(path, t.floats("true_easting_m"), t.floats("true_northing_m"))
    s_true, _, _ = project_many(path, t.floats("true_easting_m"), t.floats("true_northing_m"))
    row1 = [name for name, _ in path.segment_lengths() if name.startswith("row")][0]
    row1_len = dict(path.segment_lengths())[row1]
    m = np.array([g == row1 for g in seg]) & (s_true > 0.5 * row1_len)
    res.late_row_mae_m = float(np.nanmean(np.abs(ct[m]))) if m.any() else math.nan
    return res


def second_route(work: Path) -> str:
    """A serpentine of our own: straight row north, right bulb turn, a curved row (R 40 m), left bulb turn, row north.

    Near Mildura, Australia (-34.2, 142.1): southern hemisphere, another UTM zone.
    """
    from teachrepeat.sim.routes import _arc, bulb_turn

    zone = UtmZone(54, "S")
    e0, n0 = to_utm(-34.2, 142.1, zone)
    step = 0.1
    pts = [(0.0, y) for y in np.arange(0.0, 20.0, step)]
    turn, _ = bulb_turn(3.66, 3.0, 5.0, step, right=True)
    top = pts[-1]
    pts += [(top[0] + x, top[1] + y) for x, y in turn]
    # Curved row southwards, bending gently left (radius 40 m) for 20 m.
    psi = -math.pi / 2
    arc, psi = _arc(*pts[-1], psi, 40.0, 20.0 / 40.0, step)
    pts += arc
    # Left bulb turn from heading psi: rotate a north-heading turn into this frame.
    turn, _ = bulb_turn(3.66, 3.0, 5.0, step, right=False)
    c, s_ = math.cos(psi - math.pi / 2), math.sin(psi - math.pi / 2)
    bx, by = pts[-1]
    pts += [(bx + c * x - s_ * y, by + s_ * x + c * y) for x, y in turn]
    psi_end = psi + math.pi
    bx, by = pts[-1]
    pts += [(bx + d * math.cos(psi_end), by + d * math.sin(psi_end)) for d in np.arange(step, 18.0, step)]
    xy = np.array(pts)
    lat, lon = from_utm(e0 + xy[:, 0], n0 + xy[:, 1], zone)
    f = work / "serpentine_route.csv"
    f.write_text("lat_deg,lon_deg\n" + "".join(f"{a:.9f},{b:.9f}\n" for a, b in zip(lat, lon)))
    return str(f)
