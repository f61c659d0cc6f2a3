"""A pass on a side hill (issue 30 item 1): the rover creeps downhill on the rows, more than on the flat,
and the pass stays within the safety bounds (or stops saying why). Truth from the run log's true pose."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from teachrepeat.logs import read_table
from teachrepeat.path import project_many
from teachrepeat.pathio import load_path
from teachrepeat.profile import load_profile
from sim_passes import sim_pass, teach_on_sim

SIDE_HILL = Path(__file__).resolve().parents[2] / "profiles" / "scenarios" / "side-hill-6deg.toml"


def _downhill_drift_m(path_file: str, log_file: str) -> tuple[float, float]:
    """The rows' mean true cross-track error towards the low side (east: the slope falls east), and the
    largest true error anywhere, m. The path's left is west on the first row (north) and east on the
    return (south): the downhill side is the one the row's heading puts east."""
    path, _ = load_path(path_file)
    log = read_table(log_file)
    s, ct, seg = project_many(path, log.floats("true_easting_m"), log.floats("true_northing_m"))
    seg = np.array(seg)
    toward_east = []
    for row in ("row-1", "row-2"):
        m = seg == row
        i = np.flatnonzero(np.array(path.segment) == row)
        heading = float(np.median(path.heading_rad[i]))
        left_is_east = -math.sin(heading) > 0  # the path's left (-sin h, cos h) has an east component
        toward_east.append(np.mean(ct[m]) * (1.0 if left_is_east else -1.0))
    return float(np.mean(toward_east)), float(np.max(np.abs(ct)))


@pytest.fixture(scope="module")
def passes(tmp_path_factory):
    work = tmp_path_factory.mktemp("side-hill")
    profile = load_profile()
    path = teach_on_sim(profile, work, 4)
    flat = sim_pass(profile, path, str(work / "flat.csv"), seed=7)
    hill = sim_pass(profile, path, str(work / "hill.csv"), seed=7, scenario_file=str(SIDE_HILL))
    return profile, path, work, flat, hill


def test_a_pass_on_a_6_degree_side_hill_drifts_downhill_more_than_on_the_flat(passes):
    profile, path, work, flat, hill = passes
    flat_drift, _ = _downhill_drift_m(path, str(work / "flat.csv"))
    hill_drift, hill_max = _downhill_drift_m(path, str(work / "hill.csv"))
    # The creep (3.1 cm/s at 1.2 m/s on 6 degrees) is fought by the tracker only once it sees the error:
    # the rows lie on average at least 8 mm further downhill than on the flat.
    assert hill_drift > flat_drift + 0.008, (flat_drift, hill_drift)
    # ... and the pass stays within the safety bound, reaching the end, or stops saying why.
    if hill.stop_reason != "end of path":
        assert hill.stop_reason and hill_max <= profile.safety.max_cross_track_m + 0.2, (hill.stop_reason, hill_max)
    else:
        assert hill_max < profile.safety.max_cross_track_m
    assert flat.stop_reason == "end of path"
