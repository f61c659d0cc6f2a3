"""bench/sensing.py on hand-made results: which routes it drives again, and how it compares them."""

from __future__ import annotations

import math

from bench import sensing
from bench.families import FIGURES, PassJob


def _route(name, sw, **kw):
    return {"route": name, "switches_per_m_rows": sw, **kw}


def test_the_routes_over_the_switching_target_of_the_default_tracker_only():
    families = {"plan": {"default": "preview"}, "results": {
        "preview 1.2 m/s": {"tracker": "preview", "speed_mps": 1.2, "routes": [_route("route-01", 1.18), _route("route-02", 0.71)]},
        "paper 1.2 m/s": {"tracker": "paper", "speed_mps": 1.2, "routes": [_route("route-16", 2.62)]},
        "preview 0.6 m/s": {"tracker": "preview", "speed_mps": 0.6, "routes": [_route("route-01", 1.09), _route("route-14", 1.0),
                                                                               _route("route-20", math.nan)]},
        "preview 1.8 m/s": {"tracker": "preview", "speed_mps": 1.8, "routes": [_route("route-04", 0.99)]}}}
    # 1.0 is at the target (<= 1 per metre); a NaN figure is a miss; paper is not the default
    assert sensing.missing_configs(families) == [("preview", 0.6, ["route-01", "route-20"]),
                                                ("preview", 1.2, ["route-01"])]
    jobs = sensing.jobs_for([("preview", 1.2, ["route-01"])], seeds=(21, 22))
    assert jobs == sorted([PassJob("route-01", "preview", 1.2, s, (), steer) for s in (21, 22)
                           for steer in ("estimate", "true pose")])
    assert PassJob("route-01", "preview", 1.2, 21, (), "true pose").tag() == "route-01_preview_1.2_21_true-pose"
    assert PassJob("route-01", "preview", 1.2, 21).tag() == "route-01_preview_1.2_21"  # the families' tags unchanged


def _pass(seed, steer, sw, mae=0.012):
    p = {"route": "route-01", "describe": "d", "rover": "rover-01", "rover_sim": {}, "speed_mps": 1.2, "seed": seed,
         "completed": True, "stop": "end of path", **{f: 0.01 for f in FIGURES}, "switches_per_m_rows": sw,
         "rows_mae_m": mae}
    if steer != "estimate":
        p["steer_by"] = steer
    return p


def test_compare_takes_each_steerings_worst_seed():
    passes = [_pass(21, "estimate", 1.08), _pass(22, "estimate", 1.18), _pass(23, "estimate", 1.15),
              _pass(21, "true pose", 0.96, 0.021), _pass(22, "true pose", 0.91), _pass(23, "true pose", 0.92)]
    (row,) = sensing.compare(passes, [("preview", 1.2, ["route-01"])])
    assert row["estimate"]["switches_per_m_rows"] == 1.18 and row["estimate"]["per_seed_switches"] == [1.08, 1.18, 1.15]
    assert row["true pose"]["switches_per_m_rows"] == 0.96 and row["true pose"]["seeds"] == 3
    assert row["estimate"]["missed"] == ["switches <= 1 /m"]
    assert row["true pose"]["missed"] == ["rows MAE <= 0.02 m"]  # under the switching target, over on rows


def test_reproduced_compares_figure_by_figure_with_the_familys_own_passes():
    ours = [_pass(21, "estimate", 1.08), _pass(22, "estimate", 1.18), _pass(21, "true pose", 0.96)]
    theirs = [{**_pass(21, "estimate", 1.08), "tracker": "preview", "overrides": {}},
              {**_pass(22, "estimate", 1.17), "tracker": "preview", "overrides": {}},
              {**_pass(21, "estimate", 0.5), "tracker": "preview", "overrides": {"control": {"x": 1}}}]
    for p in ours:
        p["tracker"] = "preview"
    assert sensing.reproduced(ours, {"passes": theirs}) == (1, 2)  # seed 22 differs; the sweep pass is not the job
    ours[1]["switches_per_m_rows"] = 1.17
    ours[1]["exit_max_m"] = theirs[1]["exit_max_m"] = math.nan  # a figure neither could give is the same
    assert sensing.reproduced(ours, {"passes": theirs}) == (2, 2)


def test_in_a_whole_run_the_estimate_steered_passes_are_the_familys_own_and_only_the_true_pose_is_driven(
        tmp_path, monkeypatch):
    """families.json of this same run: its passes of the jobs taken (in job order), the true-pose ones driven."""
    import json

    fam = [{**_pass(s, "estimate", sw), "tracker": "preview", "overrides": {}} for s, sw in ((23, 1.1), (21, 1.08), (22, 1.18))]
    fam.append({**_pass(21, "estimate", 0.5), "tracker": "preview", "overrides": {"control": {"x": 1}}})  # a sweep pass
    families = {"plan": {"default": "preview"}, "measured_on": "here", "passes": fam, "results": {
        "preview 1.2 m/s": {"tracker": "preview", "speed_mps": 1.2, "routes": [_route("route-01", 1.18)]}}}
    jobs = sensing.jobs_for([("preview", 1.2, ["route-01"])])
    assert sensing.families_passes(families, jobs) == [fam[1], fam[2], fam[0]]  # seeds 21, 22, 23; no sweep pass
    file = tmp_path / "families.json"
    file.write_text(json.dumps(families), encoding="utf-8")
    driven: list = []

    def measure(jobs, work, *args, **kw):
        driven.extend(jobs)
        return [{**_pass(j.seed, j.steer_by, 0.9), "tracker": j.tracker, "overrides": {}} for j in jobs]

    monkeypatch.setattr(sensing, "FAMILIES_JSON", file)
    monkeypatch.setattr(sensing, "measure", measure)
    assert sensing.run(tmp_path, families_of_this_run=True) is True
    assert {j.steer_by for j in driven} == {"true pose"} and len(driven) == 3
    data = json.loads((tmp_path / "sensing.json").read_text(encoding="utf-8"))
    assert [(p["seed"], p.get("steer_by", "estimate")) for p in data["passes"]] == [
        (s, steer) for s in (21, 22, 23) for steer in ("estimate", "true pose")]
    assert data["families_reproduced"] == {"same": 3, "compared": 3, "taken_from_this_run": True}
    assert data["rows"][0]["estimate"]["per_seed_switches"] == [1.08, 1.18, 1.1]
    assert "families.json's own 3 passes of the same jobs, driven once" in (tmp_path / "sensing.md").read_text(encoding="utf-8")
