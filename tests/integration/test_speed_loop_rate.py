"""The speed loop runs at its own rate, not the tracking law's (issue 32 item 4).

At the paper law's 1 Hz the P speed loop on a drive that lags by about a second
surged: the true speed swung 0.84-1.49 m/s against 1.2 on the rows. The loop now
runs at ``max(law rate, [control] speed_loop_rate_hz)`` (default 10 Hz).
"""

from __future__ import annotations

import numpy as np

from teachrepeat.logs import read_table
from teachrepeat.profile import load_profile
from sim_passes import sim_pass, teach_on_sim


def test_paper_tracker_at_1_hz_holds_its_speed_on_the_rows(tmp_path, shared_dir):
    profile = load_profile()
    path_file = teach_on_sim(profile, tmp_path, 1, shared_dir=shared_dir)
    log = str(tmp_path / "paper.csv")
    s = sim_pass(profile, path_file, log, 1, tracker="paper")
    assert s.completed, s.stop_reason
    t = read_table(log)
    v, target, ts = t.floats("true_speed_mps"), t.floats("speed_target_mps"), t.floats("t_s")
    stopping = np.array([bool(x) for x in t.text("stop_reason")])
    # On the rows, once up to speed (5 s) and before the stop: within 0.1 m/s of the target.
    on_rows = np.array([g.startswith("row") for g in t.text("segment")]) & (ts > 5.0) & ~stopping & (target > 0)
    assert on_rows.sum() > 100
    err = np.abs(v[on_rows] - target[on_rows])
    assert np.nanmax(err) <= 0.1, (f"true speed {np.nanmin(v[on_rows]):.2f}..{np.nanmax(v[on_rows]):.2f} m/s "
                                   f"against {np.nanmax(target[on_rows]):.2f}")


def test_the_speed_loop_runs_at_the_faster_of_the_law_and_its_own_rate():
    from teachrepeat.runtime.steering import Steering

    profile = load_profile()
    assert profile.control.speed_loop_rate_hz == 10.0
    for law_hz, speed_period in ((1.0, 0.1), (10.0, 0.1), (20.0, 0.05)):
        s = Steering(profile, None, None, 1.2, law_hz, None)
        assert abs(s.speed_period - speed_period) < 1e-12
        s.start(0.0)
        ran = [s.regulate(k * 0.02, 0.0, None) for k in range(51)]  # 1 s of 50 Hz sensing steps
        assert sum(ran) == round(1.0 / speed_period) + 1
