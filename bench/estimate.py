"""Estimation benchmark (issue 3 item 7): how well the rover knows where it is.

For several seeds on the default route (the paper's field: an 18.5 m row, a
U-turn, the row back), one taught path per seed, then one autonomous pass per
scenario:

==============  ==========================================================
rtk-fixed       the default profile
rtk-float       ``profiles/scenarios/rtk-float.toml``: float all the way
outage-10s      ``profiles/scenarios/outage-10s.toml``: no fix for 10 s mid row 1
rolling-5deg    ``profiles/scenarios/rolling-5deg.toml``: field rolling +-5 degrees
float-jumps     ``profiles/scenarios/float-jumps.toml``: fixed / float toggling
==============  ==========================================================

Side by side in the same pass, on the same fixes:

* **raw**: each accepted fix at its own epoch, carried from the antenna to the
  reference point (front axle centre) through the *true* heading, no tilt:
  what the receiver alone gives (generous to it: no heading error, no latency);
* **gnss-only**: the same state filter fed nothing but the receiver
  (positions, speed and course over ground), evaluated at every loop tick;
* **full**: the pass's own dual EKF with tilt compensation, every loop tick.

Errors are true errors at the reference point against the simulator's truth,
evaluated at every 50 Hz loop tick (not only the 5 Hz log rows) while the
rover moves faster than 0.5 m/s. Outage figures use the outage's own window;
a "step" is the largest change of the estimate's error between two ticks
20 ms apart. Targets (issue 3) are checked on the pooled samples (RMSE) or
the worst seed (maxima, recovery times) and printed with the figure reached.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bench.common import (add_workers_argument, jsonable as _jsonable, machine, profile_with, run_jobs, set_workers,
                          workers, write_results)
from teachrepeat.devices.nmea import GnssErrorStats, GnssFix, GnssMotion, NmeaReader, quality_accepted
from teachrepeat.devices.nmea import seconds_of_day
from teachrepeat.estimate.config import config_from_profile
from teachrepeat.estimate.fusion import RoverEstimator
from teachrepeat.geo import heading_from_course_deg, to_utm
from teachrepeat.profile import Profile, load_profile
from teachrepeat.runtime import services
from teachrepeat.runtime.loop import fix_sd_m
from teachrepeat.runtime.options import PassOptions, SimOptions, SplineOptions, TeachOptions
from teachrepeat.sim.gnss import SIM_EPOCH_UTC
from teachrepeat.sim.rig import sim_repeat_rig, sim_teach_rig, start_on_path
from teachrepeat.sim.session import apply_scenario, load_scenario

REPO = Path(__file__).resolve().parent.parent
SCENARIO_DIR = REPO / "profiles" / "scenarios"
SEEDS = (1, 2, 3, 4)
SCENARIOS = {
    "rtk-fixed": None,
    "rtk-float": "rtk-float.toml",
    "outage-10s": "outage-10s.toml",
    "rolling-5deg": "rolling-5deg.toml",
    "float-jumps": "float-jumps.toml",
}
MOVING_MPS = 0.5
SIM_SOD = SIM_EPOCH_UTC.hour * 3600.0 + SIM_EPOCH_UTC.minute * 60.0 + SIM_EPOCH_UTC.second


@dataclass
class PassRecord:
    """One pass, sampled at every loop tick (world time), plus every accepted fix at its epoch."""

    t: list = field(default_factory=list)
    full: list = field(default_factory=list)  # (e, n, heading, sd)
    gnss_only: list = field(default_factory=list)  # (e, n, heading)
    truth: list = field(default_factory=list)  # (e, n, heading, speed, roll, pitch)
    tilt: list = field(default_factory=list)  # (roll, pitch) estimated
    fixes: list = field(default_factory=list)  # (epoch world time, antenna e, n, quality)
    stop_reason: str = ""
    rejected: int = 0
    params: dict = field(default_factory=dict)
    slip: list = field(default_factory=list)
    scale: list = field(default_factory=list)  # (parameter filter's scale, times the fast deviation, est / true speed)
    kin: list = field(default_factory=list)  # (est articulation, rate, true articulation, rate, true yaw rate)
    cov: list = field(default_factory=list)  # the position's covariance (ee, en, nn) m^2, the consider share included
    age: list = field(default_factory=list)  # world time less the state filter's time: how old the estimate is, s

    def arrays(self):
        return (np.array(self.t), np.array(self.full), np.array(self.gnss_only), np.array(self.truth),
                np.array(self.tilt))


class _GnssTee:
    """The receiver's port, its bytes also handed to a sink (the GNSS-only filter, the raw record)."""

    def __init__(self, port, world, sink) -> None:
        self.port, self.world, self.sink = port, world, sink

    def read(self) -> bytes:
        data = self.port.read()
        if data:
            self.sink(self.world.t, data)
        return data

    def close(self) -> None:
        self.port.close()


def run_pass(profile: Profile, path_file: str, seed: int, scenario_file: str | None, log_file: str,
             tracker_name: str | None = None) -> PassRecord:
    """One autonomous pass on the simulator with the three estimators recorded side by side."""
    taught = services.load_pass_path(path_file)
    path, zone = taught.path, taught.zone
    rec = PassRecord()
    baseline = RoverEstimator(config_from_profile(profile), gnss_only=True)
    reader = NmeaReader()
    gst = {"sd": None}

    def sink(t: float, data: bytes) -> None:
        for msg in reader.feed(data, t):
            if isinstance(msg, GnssErrorStats):
                gst["sd"] = math.hypot(msg.lat_sd_m, msg.lon_sd_m) / math.sqrt(2.0)
            elif isinstance(msg, GnssFix):
                if not (msg.has_position and quality_accepted(msg.fix_quality, profile.gnss.min_quality)):
                    continue
                e, n = to_utm(msg.lat_deg, msg.lon_deg, zone)
                sod = seconds_of_day(msg.time_utc)
                rec.fixes.append((sod - SIM_SOD, e, n, msg.fix_quality))
                sd = fix_sd_m(profile, msg.fix_quality, gst["sd"])
                if not baseline.initialised:
                    h = float(path.heading_rad[0])
                    baseline.initialise(t, e, n, msg.fix_quality, sd, h, math.radians(10.0))
                else:
                    baseline.gnss_fix(t, sod, e, n, msg.fix_quality, sd)
            elif isinstance(msg, GnssMotion) and baseline.initialised and not math.isnan(msg.course_deg):
                baseline.gnss_motion(t, seconds_of_day(msg.time_utc), msg.speed_mps, heading_from_course_deg(msg.course_deg))

    def record(sensed, runner) -> None:
        t, est = sensed.t, runner.ekf
        if not est.initialised or not baseline.initialised:
            return
        baseline.state.predict_to(t)
        x, b, tp = est.x, baseline.x, world.truth()
        rec.t.append(world.t)
        rec.full.append((x[0], x[1], x[2], est.position_sd_m()))
        rec.gnss_only.append((b[0], b[1], b[2]))
        rec.truth.append((tp.easting_m, tp.northing_m, tp.heading_rad, tp.speed_mps, tp.roll_rad, tp.pitch_rad))
        rec.tilt.append(tuple(est.tilt_rad))
        rec.slip.append(tp.slip_frac)
        rec.scale.append((est.params.scale, est.params.odometry_scale(x[4]) * (1.0 + x[8]), x[3], tp.speed_mps))
        rec.kin.append((x[4], x[5], tp.articulation_rad, tp.articulation_rate_radps, tp.yaw_rate_radps))
        P = est.state.P[:2, :2] + est.consider_cov()
        rec.cov.append((P[0, 0], P[0, 1], P[1, 1]))
        rec.age.append(world.t - est.state.t)
        loop[0] = runner

    loop = [None]
    options = PassOptions(path_file, log_file, tracker_name)
    with sim_repeat_rig(profile, start_on_path(taught), zone, SimOptions(seed, scenario_file)) as rig:
        world = rig.world
        rig.gnss = _GnssTee(rig.gnss, world, sink)  # the GNSS-only baseline sees the same bytes as the loop
        summary = services.repeat(profile, taught, options.resolve(profile), rig, observer=record)
    runner = loop[0]
    rec.stop_reason = summary.stop_reason
    rec.rejected = summary.gnss_rejected
    est = runner.ekf
    n_imu = profile.imu.count
    rec.params = {
        "odometry_scale": est.params.scale,
        "heading_bias_deg": [est.heading_bias_deg(i + 1) for i in range(n_imu)],
        "heading_bias_true_deg": [float(v) for v in world.imu_heading_bias_deg],
        "gyro_bias_dps": [est.gyro_bias_dps(i + 1) for i in range(n_imu)],
        "gyro_bias_true_dps": [float(v) for v in world.gyro_bias_dps],
        "pot_offset_deg": math.degrees(est.params.pot_offset()),
        "pot_gain": [est.params.pot_gain(1.0), est.params.pot_gain(-1.0)],
        "learned": dict(est.learned),
    }
    # What the parameters should have found: the simulated rover is not the profile (sim/rover.py).
    tc, pot, enc = world.truth_cal, profile.pot, profile.encoders
    dc = tc.pot_centre_count - pot.centre_count
    rec.params.update({
        "encoder_factor": 0.5 * (tc.left_m_per_count / enc.left_m_per_count + tc.right_m_per_count / enc.right_m_per_count),
        "pot_offset_true_deg": -dc * (pot.right_slope_deg_per_count if dc > 0 else pot.left_slope_deg_per_count),
        "pot_gain_true": [pot.left_slope_deg_per_count / tc.pot_left_slope_deg_per_count,
                          pot.right_slope_deg_per_count / tc.pot_right_slope_deg_per_count],
    })
    return rec


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def errors(rec: PassRecord, profile: Profile) -> dict:
    """Per-tick and per-fix errors of the three estimators (see the module docstring)."""
    t, full, base, truth, tilt = rec.arrays()
    moving = truth[:, 3] > MOVING_MPS
    e_full = np.hypot(full[:, 0] - truth[:, 0], full[:, 1] - truth[:, 1])
    e_base = np.hypot(base[:, 0] - truth[:, 0], base[:, 1] - truth[:, 1])
    h_full = np.degrees(np.abs(_wrap(full[:, 2] - truth[:, 2])))
    h_base = np.degrees(np.abs(_wrap(base[:, 2] - truth[:, 2])))
    # Raw fixes at their epochs, against the truth interpolated there.
    a, b = profile.antenna.ahead_of_front_axle_m, profile.antenna.left_of_centre_m
    fx = np.array(rec.fixes) if rec.fixes else np.zeros((0, 4))
    fx = fx[(fx[:, 0] >= t[0]) & (fx[:, 0] <= t[-1])] if len(fx) else fx
    te = np.interp(fx[:, 0], t, truth[:, 0])
    tn = np.interp(fx[:, 0], t, truth[:, 1])
    th = np.interp(fx[:, 0], t, np.unwrap(truth[:, 2]))
    tv = np.interp(fx[:, 0], t, truth[:, 3])
    c, s = np.cos(th), np.sin(th)
    raw_e = fx[:, 1] - c * a + s * b
    raw_n = fx[:, 2] - s * a - c * b
    e_raw = np.hypot(raw_e - te, raw_n - tn)
    dfe = np.diff(full[:, 0] - truth[:, 0])
    dfn = np.diff(full[:, 1] - truth[:, 1])
    steps = np.hypot(dfe, dfn)
    dbe = np.diff(base[:, 0] - truth[:, 0])
    dbn = np.diff(base[:, 1] - truth[:, 1])
    raw_steps = np.hypot(np.diff(raw_e - te), np.diff(raw_n - tn)) if len(fx) > 1 else np.zeros(0)
    tilt_err = np.degrees(np.hypot(tilt[:, 0] - truth[:, 4], tilt[:, 1] - truth[:, 5]))
    return {"t": t, "moving": moving, "full": e_full, "gnss_only": e_base, "h_full": h_full, "h_gnss_only": h_base,
            "sd": full[:, 3], "raw": e_raw[tv > MOVING_MPS], "raw_t": fx[tv > MOVING_MPS, 0] if len(fx) else fx,
            "steps": steps, "steps_gnss_only": np.hypot(dbe, dbn), "steps_raw": raw_steps, "tilt_deg": tilt_err,
            "slip": np.array(rec.slip), "scale": np.array(rec.scale)}


def _rmse(x) -> float:
    x = np.asarray(x)
    return float(np.sqrt(np.mean(x ** 2))) if x.size else math.nan


def _p95(x) -> float:
    x = np.asarray(x)
    return float(np.percentile(x, 95)) if x.size else math.nan


def _stats(x) -> dict:
    x = np.asarray(x)
    return {"rmse_m": _rmse(x), "p95_m": _p95(x), "max_m": float(x.max()) if x.size else math.nan, "n": int(x.size)}


def outage_metrics(err: dict, start_s: float, end_s: float) -> dict:
    t, e, sd = err["t"], err["full"], err["sd"]
    inside = (t >= start_s) & (t <= end_s)
    after = t > end_s
    back = np.nonzero(after & (e < 0.02))[0]
    recovery = float(t[back[0]] - end_s) if back.size else math.inf
    e3 = float(np.interp(end_s + 3.0, t, e)) if t[-1] > end_s + 3.0 else math.nan
    ratio = float(np.max(e[inside] / np.maximum(sd[inside], 1e-6))) if inside.any() else math.nan
    eb = err["gnss_only"]
    return {"max_error_m": float(e[inside].max()) if inside.any() else math.nan,
            "gnss_only_max_error_m": float(eb[inside].max()) if inside.any() else math.nan,
            "recovery_s": recovery, "error_3s_after_m": e3,
            "max_sd_m": float(sd[inside].max()) if inside.any() else math.nan,
            "max_error_over_sd": ratio}


def _teach(profile: Profile, seed: int, work: Path, scenario: str | None, tag: str) -> str:
    work.mkdir(parents=True, exist_ok=True)
    wp, path = work / f"wp{tag}_{seed}.csv", work / f"path{tag}_{seed}.csv"
    sim = SimOptions(seed, str(SCENARIO_DIR / scenario) if scenario else None)
    with sim_teach_rig(profile, sim) as rig:
        services.record(profile, TeachOptions(str(wp)), rig)
    services.spline(profile, SplineOptions(str(wp), str(path), 0.1, 0.02))
    return str(path)


def _teach_job_with(job):
    profile, seed, field_file, work = job
    return (seed, field_file), _teach(profile, seed, Path(work), field_file,
                                      "-" + Path(field_file).stem if field_file else "")


def _pass_job(job):
    profile, name, seed, path, work = job
    file = SCENARIOS[name]
    rec = run_pass(profile, path, seed, str(SCENARIO_DIR / file) if file else None, str(Path(work) / f"run-{name}_{seed}.csv"))
    return name, seed, rec, errors(rec, apply_scenario(profile, load_scenario(SCENARIO_DIR / file)) if file else profile)


def run(out_dir: Path, seeds=SEEDS, scenarios=None) -> bool:
    t0 = time.monotonic()
    base = load_profile()
    # Log at the loop's sensing rate: the figures come from every tick anyway, this only
    # keeps the log files comparable with what the benchmark evaluated.
    profile = profile_with(base, control={"log_rate_hz": 50.0})
    # Paths and 50 Hz run logs are scratch: they go to a temporary directory, not the results.
    tmp = tempfile.TemporaryDirectory(prefix="estimate-bench-")
    work = Path(tmp.name)
    names = list(scenarios or SCENARIOS)
    per = {n: [] for n in names}
    # Every pass is independent of the others: they run in the benches' pool (the figures do not depend on it),
    # their results kept in the jobs' order.
    teach_jobs = [(seed, None, str(work)) for seed in seeds]
    if "rolling-5deg" in names:
        teach_jobs += [(seed, SCENARIOS["rolling-5deg"], str(work)) for seed in seeds]
    paths = dict(run_jobs(_teach_job_with, [(profile, *j) for j in teach_jobs]))
    jobs = [(profile, name, seed, paths[(seed, SCENARIOS["rolling-5deg"] if name == "rolling-5deg" else None)],
             str(work)) for seed in seeds for name in names]
    for name, seed, rec, err in run_jobs(_pass_job, jobs):
        per[name].append((seed, rec, err))
    sim = profile.sim
    results: dict = {"machine": machine(), "tracker": profile.control.tracker, "seeds": list(seeds), "scenarios": {},
                     # what bounds the RTK fixed figure from below (_limits): the simulated receiver, the mast
                     "receiver": {"rtk_fixed_sd_m": sim.rtk_fixed_sd_m, "white_frac": sim.gnss_white_frac,
                                  "error_tau_s": sim.gnss_error_tau_s, "antenna_height_m": profile.antenna.height_m}}
    for name in names:
        runs = per[name]
        pooled = {k: np.concatenate([e[k][e["moving"]] if k in ("full", "gnss_only", "h_full", "h_gnss_only",
                                                                  "tilt_deg") else e[k] for _, _, e in runs])
                  for k in ("full", "gnss_only", "raw", "h_full", "h_gnss_only", "tilt_deg")}
        r = {
            "full": _stats(pooled["full"]), "gnss_only": _stats(pooled["gnss_only"]), "raw": _stats(pooled["raw"]),
            "heading_rmse_deg": {"full": _rmse(pooled["h_full"]), "gnss_only": _rmse(pooled["h_gnss_only"])},
            "tilt_rmse_deg": _rmse(pooled["tilt_deg"]),
            "max_step_m": {"full": max(float(e["steps"].max()) for _, _, e in runs),
                           "gnss_only": max(float(e["steps_gnss_only"].max()) for _, _, e in runs),
                           "raw": max(float(e["steps_raw"].max()) if e["steps_raw"].size else 0.0 for _, _, e in runs)},
            "per_seed": [{"seed": s, "stop_reason": rec.stop_reason, "gnss_rejected": rec.rejected,
                          "full_rmse_m": _rmse(e["full"][e["moving"]]), "raw_rmse_m": _rmse(e["raw"]),
                          "gnss_only_rmse_m": _rmse(e["gnss_only"][e["moving"]]),
                          "heading_rmse_deg": _rmse(e["h_full"][e["moving"]]),
                          "odometry_scale": rec.params["odometry_scale"],
                          # ground distance per counted distance, on the moving samples: the state
                          # filter's s (1 + d) against (1 - slip) times the encoders' true scale.
                          "odometry_scale_mean": float(np.mean(e["scale"][e["moving"], 1])),
                          "odometry_scale_true": float(np.mean((1.0 - e["slip"][e["moving"]])
                                                               * rec.params["encoder_factor"])),
                          "pot_offset_deg": rec.params["pot_offset_deg"],
                          "pot_offset_true_deg": rec.params["pot_offset_true_deg"],
                          "pot_gain": rec.params["pot_gain"], "pot_gain_true": rec.params["pot_gain_true"],
                          "heading_bias_deg": rec.params["heading_bias_deg"],
                          "heading_bias_true_deg": rec.params["heading_bias_true_deg"],
                          "gyro_bias_dps": rec.params["gyro_bias_dps"],
                          "gyro_bias_true_dps": rec.params["gyro_bias_true_dps"]} for s, rec, e in runs],
        }
        if name == "outage-10s":
            ev = load_scenario(SCENARIO_DIR / SCENARIOS[name]).events[0]
            om = [outage_metrics(e, ev.start_s, ev.start_s + ev.duration_s) for _, _, e in runs]
            for d, (s, _, _) in zip(om, runs):
                d["seed"] = s
            r["outage"] = om
        results["scenarios"][name] = r
    tmp.cleanup()
    results["wall_s"] = time.monotonic() - t0
    targets = _targets(results)
    results["targets"] = targets
    results["consistency"] = run_consistency()
    write_results(out_dir, "estimate", _markdown(results) + "\n".join(consistency_markdown(results["consistency"])) + "\n",
                  _jsonable(results), wall_s=time.monotonic() - t0, n_workers=workers())
    for tg in targets:
        print(f"estimate: {tg['target']}: {tg['reached']} -> {'holds' if tg['holds'] else 'NOT MET'}")
    return all(tg["holds"] for tg in targets)


def _targets(res: dict) -> list[dict]:
    sc = res["scenarios"]
    out = []

    def add(target, reached, holds):
        out.append({"target": target, "reached": reached, "holds": bool(holds)})

    if "rtk-fixed" in sc:
        r = sc["rtk-fixed"]
        f, raw = r["full"]["rmse_m"], r["raw"]["rmse_m"]
        add("RTK fixed: position RMSE <= 0.012 m and better than the raw fix",
            f"{f:.4f} m (raw {raw:.4f} m, GNSS-only filter {r['gnss_only']['rmse_m']:.4f} m)", f <= 0.012 and f < raw)
        h = r["heading_rmse_deg"]["full"]
        add("RTK fixed: heading RMSE <= 1 deg", f"{h:.2f} deg", h <= 1.0)
    if "outage-10s" in sc:
        om = sc["outage-10s"]["outage"]
        worst = max(d["max_error_m"] for d in om)
        add("10 s outage: largest error during it <= 0.25 m", f"{worst:.3f} m (worst seed; GNSS-only "
            f"{max(d['gnss_only_max_error_m'] for d in om):.2f} m)", worst <= 0.25)
        rec = max(d["recovery_s"] for d in om)
        add("10 s outage: back under 0.02 m within 3 s of the fix returning", f"{rec:.2f} s (worst seed)", rec <= 3.0)
        stops = [p["stop_reason"] for p in sc["outage-10s"]["per_seed"]]
        add("10 s outage: the pass completes at the default limits", ", ".join(sorted(set(stops))),
            all(s == "end of path" for s in stops))
    if "rolling-5deg" in sc:
        r = sc["rolling-5deg"]
        f, raw = r["full"]["rmse_m"], r["raw"]["rmse_m"]
        add("rolling +-5 deg: position RMSE <= 0.03 m (raw antenna about 0.2 m off)",
            f"{f:.4f} m (raw {raw:.3f} m, GNSS-only filter {r['gnss_only']['rmse_m']:.3f} m)", f <= 0.03)
    if "float-jumps" in sc:
        r = sc["float-jumps"]
        st = r["max_step_m"]["full"]
        add("float jumps: no step in the estimate larger than 0.1 m",
            f"{st:.3f} m (raw fixes jump {r['max_step_m']['raw']:.2f} m)", st <= 0.1)
    return out


def _limits(res: dict) -> list[str]:
    """What bounds the RTK fixed position error from below, from the simulated receiver and the mast.

    The receiver's error per axis is ``rtk_fixed_sd_m``, a share ``white_frac`` of its variance
    white from fix to fix and the rest correlated over ``error_tau_s`` (sim/gnss.py): radially
    sd sqrt(2 (1 - white)) of it moves too slowly for a filter that follows the receiver within
    seconds to average out. The tilt estimate's error moves the antenna by its height times it.
    """
    rx, r = res.get("receiver"), res["scenarios"].get("rtk-fixed")
    if not rx or not r:
        return []
    corr = rx["rtk_fixed_sd_m"] * math.sqrt(2.0 * (1.0 - rx["white_frac"]))
    tilt = rx["antenna_height_m"] * math.radians(r["tilt_rmse_deg"])
    both = math.hypot(corr, tilt)
    return ["", "## What limits the RTK fixed figure", "",
            f"The simulated receiver's fixed error is {rx['rtk_fixed_sd_m']:g} m per axis "
            f"({rx['rtk_fixed_sd_m'] * math.sqrt(2.0):.4f} m radial RMS), {1.0 - rx['white_frac']:.0%} of its variance "
            f"correlated over {rx['error_tau_s']:g} s: that part alone is {corr:.4f} m RMS, and averaging it out would "
            f"take trusting dead reckoning over tens of seconds. The tilt estimate's {r['tilt_rmse_deg']:.2f} deg RMSE "
            f"moves the {rx['antenna_height_m']:g} m antenna by {tilt:.4f} m. These two alone are {both:.4f} m; the "
            f"full filter reaches {r['full']['rmse_m']:.4f} m."]


def _markdown(res: dict) -> str:
    lines = ["# Estimation benchmark", "",
             f"{res['machine']}; tracker {res['tracker']}; seeds {', '.join(map(str, res['seeds']))}; "
             f"{res['wall_s']:.0f} s wall.", "",
             "True error at the reference point (front axle centre), every 50 Hz loop tick while moving faster "
             "than 0.5 m/s; raw = each fix at its epoch through the true heading, no tilt.", "",
             "## Targets", "", "| target | reached | holds |", "| --- | --- | --- |"]
    for tg in res["targets"]:
        lines.append(f"| {tg['target']} | {tg['reached']} | {'yes' if tg['holds'] else '**no**'} |")
    lines += _limits(res)
    lines += ["", "## Position error by scenario (pooled over seeds)", "",
              "| scenario | estimator | RMSE m | p95 m | max m | heading RMSE deg |", "| --- | --- | --- | --- | --- | --- |"]
    for name, r in res["scenarios"].items():
        for est in ("raw", "gnss_only", "full"):
            h = r["heading_rmse_deg"].get(est, math.nan)
            hs = "" if est == "raw" else f"{h:.2f}"
            lines.append(f"| {name} | {est.replace('_', '-')} | {r[est]['rmse_m']:.4f} | {r[est]['p95_m']:.4f} | "
                         f"{r[est]['max_m']:.3f} | {hs} |")
    lines += ["", "## Other figures", "", "| scenario | tilt RMSE deg | largest step full / GNSS-only / raw m | "
              "fixes rejected (per seed) | stop reasons |", "| --- | --- | --- | --- | --- |"]
    for name, r in res["scenarios"].items():
        st = r["max_step_m"]
        lines.append(f"| {name} | {r['tilt_rmse_deg']:.2f} | {st['full']:.3f} / {st['gnss_only']:.3f} / {st['raw']:.3f} | "
                     f"{', '.join(str(p['gnss_rejected']) for p in r['per_seed'])} | "
                     f"{', '.join(sorted(set(p['stop_reason'] for p in r['per_seed'])))} |")
    if "outage-10s" in res["scenarios"]:
        lines += ["", "## 10 s outage, per seed", "",
                  "| seed | max error m | GNSS-only max m | largest 1-sigma m | max error / sigma | recovery s | error 3 s after m |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        for d in res["scenarios"]["outage-10s"]["outage"]:
            lines.append(f"| {d['seed']} | {d['max_error_m']:.3f} | {d['gnss_only_max_error_m']:.3f} | {d['max_sd_m']:.3f} | "
                         f"{d['max_error_over_sd']:.2f} | {d['recovery_s']:.2f} | {d['error_3s_after_m']:.4f} |")
    lines += ["", "## Parameters after the pass (dual EKF's parameter filter against the simulated truth)", "",
              "| scenario | seed | odometry scale est / true (mean while moving) | compass biases est / true deg | "
              "gyro biases est / true deg/s | pot offset est / true deg | pot gains L, R est / true |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, r in res["scenarios"].items():
        for p in r["per_seed"]:
            hb = ", ".join(f"{a:+.2f} / {b:+.2f}" for a, b in zip(p["heading_bias_deg"], p["heading_bias_true_deg"]))
            gb = ", ".join(f"{a:+.3f} / {b:+.3f}" for a, b in zip(p["gyro_bias_dps"], p["gyro_bias_true_dps"]))
            pg = ", ".join(f"{a:.4f} / {b:.4f}" for a, b in zip(p["pot_gain"], p["pot_gain_true"]))
            lines.append(f"| {name} | {p['seed']} | {p['odometry_scale_mean']:.4f} / {p['odometry_scale_true']:.4f} | "
                         f"{hb} | {gb} | {p['pot_offset_deg']:+.3f} / {p['pot_offset_true_deg']:+.3f} | {pg} |")
    return "\n".join(lines) + "\n"


# -- consistency of the 1-sigma in GNSS outages (issue 27 item 9) ------------------------------------

#: The outage scenarios the 1-sigma is judged on: ``make faults``' 10 s and 60 s, a 30 s one through the
#: U-turn, and the 30 s one in mud (15 % extra slip) and on a rolling field (+-5 degrees). Each is
#: (scenario file, the field it is taught on: None for the default profile's).
CONSISTENCY = {
    "outage-10s": ("outage-10s.toml", None),
    "outage-30s": ("outage-30s.toml", None),
    "outage-60s": ("outage-60s.toml", None),
    "outage-30s-mud": ("outage-30s-mud.toml", None),
    "outage-30s-rolling": ("outage-30s-rolling.toml", "rolling-5deg.toml"),
}
CONSISTENCY_SEEDS = (1, 2, 3, 4)
#: The consistency passes drive with ``[safety] gnss_timeout_s`` lifted to this, s: the question is whether
#: the pass stops on its own 1-sigma (``max_position_sd_m``) in time, not on the timeout's backstop.
BLIND_TIMEOUT_S = 3600.0


def _consistency_profile() -> Profile:
    return profile_with(load_profile(), control={"log_rate_hz": 50.0}, safety={"gnss_timeout_s": BLIND_TIMEOUT_S})


def _teach_job(job):
    return _teach_job_with((_consistency_profile(), *job))


def consistency_metrics(t, err, cov, start_s: float, end_s: float, limit_m: float, stop_reason: str,
                        heading_rad=None) -> dict:
    """One pass's outage ticks against its reported uncertainty.

    ``err`` (n, 2) the true error (east, north) of the estimate, m; ``cov`` (n, 3) its covariance
    (ee, en, nn), m^2; ticks with ``start_s <= t <= end_s`` are the outage's (the pass may stop
    before its end). The reported 1-sigma is the larger axis (what the pass stops on); "inside
    2-sigma" is the error's length against twice it. ``stopped_in_time``: the pass stopped on its
    uncertainty and no tick of the pass before that had a true error over ``limit_m``; None when the
    pass did not stop on its uncertainty and its error never passed ``limit_m`` (no stop was owed).
    With ``heading_rad`` (the truth's) the error's along- and across-track parts are given against
    their own 1-sigma of the covariance too (what tells which process noise is short).
    """
    t, err, cov = np.asarray(t), np.asarray(err), np.asarray(cov)
    e = np.hypot(err[:, 0], err[:, 1])
    tr, det = cov[:, 0] + cov[:, 2], cov[:, 0] * cov[:, 2] - cov[:, 1] ** 2
    sd = np.sqrt(np.maximum(0.5 * tr + np.sqrt(np.maximum(0.25 * tr * tr - det, 0.0)), 1e-12))
    inside = (t >= start_s) & (t <= end_s)
    over = np.nonzero(e > limit_m)[0]
    on_sd = stop_reason.startswith("position uncertainty")
    stopped_in_time = (not over.size) if on_sd else (False if over.size else None)
    out = {"ticks": int(inside.sum()), "inside_2sd": int(np.sum(e[inside] <= 2.0 * sd[inside])),
           "max_error_over_sd": float(np.max(e[inside] / sd[inside])) if inside.any() else math.nan,
           "max_error_m": float(e[inside].max()) if inside.any() else math.nan,
           "max_sd_m": float(sd[inside].max()) if inside.any() else math.nan,
           "stop_reason": stop_reason, "stop_s": float(t[-1] - start_s), "stopped_in_time": stopped_in_time,
           "error_at_stop_m": float(e[-1]), "sd_at_stop_m": float(sd[-1]),
           "error_over_limit_s": float(t[over[0]] - start_s) if over.size else None,
           "sd_when_error_over_limit_m": float(sd[over[0]]) if over.size else None}
    if heading_rad is not None and inside.any():
        h = np.asarray(heading_rad)[inside]
        c, s = np.cos(h), np.sin(h)
        ee, en, nn = cov[inside, 0], cov[inside, 1], cov[inside, 2]
        a = err[inside, 0] * c + err[inside, 1] * s
        x = -err[inside, 0] * s + err[inside, 1] * c
        va = c * c * ee + 2 * c * s * en + s * s * nn
        vx = s * s * ee - 2 * c * s * en + c * c * nn
        out["along_rms_z"] = float(np.sqrt(np.mean(a * a / np.maximum(va, 1e-12))))
        out["across_rms_z"] = float(np.sqrt(np.mean(x * x / np.maximum(vx, 1e-12))))
    return out


def _consistency_job(job):
    name, seed, path, work = job
    file = CONSISTENCY[name][0]
    profile = _consistency_profile()
    sc = load_scenario(SCENARIO_DIR / file)
    rec = run_pass(profile, path, seed, str(SCENARIO_DIR / file), str(Path(work) / f"run-{name}_{seed}.csv"))
    ev = next(e for e in sc.events if e.kind == "gnss_outage")
    full, truth = np.array(rec.full), np.array(rec.truth)
    d = consistency_metrics(rec.t, full[:, :2] - truth[:, :2], rec.cov, ev.start_s, ev.start_s + ev.duration_s,
                            profile.safety.max_position_sd_m, rec.stop_reason, heading_rad=truth[:, 2])
    d.update({"seed": seed, "outage_s": ev.duration_s})
    return name, d


def run_consistency(seeds=CONSISTENCY_SEEDS, scenarios=None, processes: int | None = None) -> dict:
    """Every (scenario, seed) outage pass of :data:`CONSISTENCY`, in the benches' pool; the figures by scenario."""
    t0 = time.monotonic()
    names = list(scenarios or CONSISTENCY)
    procs = processes or workers()
    with tempfile.TemporaryDirectory(prefix="estimate-consistency-") as tmp:
        fields_ = sorted({CONSISTENCY[n][1] or "" for n in names})
        paths = dict(run_jobs(_teach_job, [(s, f or None, tmp) for s in seeds for f in fields_], procs))
        jobs = [(n, s, paths[(s, CONSISTENCY[n][1])], tmp) for n in names for s in seeds]
        done = run_jobs(_consistency_job, jobs, procs)
    out: dict = {"seeds": list(seeds), "gnss_timeout_s": BLIND_TIMEOUT_S,
                 "max_position_sd_m": _consistency_profile().safety.max_position_sd_m, "processes": procs,
                 "scenarios": {}}
    for n in names:
        per = sorted((d for k, d in done if k == n), key=lambda d: d["seed"])
        ticks, inside = sum(d["ticks"] for d in per), sum(d["inside_2sd"] for d in per)
        verdicts = [d["stopped_in_time"] for d in per]
        out["scenarios"][n] = {
            "file": CONSISTENCY[n][0], "ticks": ticks, "inside_2sd_frac": inside / ticks if ticks else math.nan,
            "max_error_over_sd": max(d["max_error_over_sd"] for d in per),
            "max_error_m": max(d["max_error_m"] for d in per), "max_sd_m": max(d["max_sd_m"] for d in per),
            "stops_owed": sum(v is not None for v in verdicts), "stopped_in_time": sum(v is True for v in verdicts),
            "per_seed": per}
    out["wall_s"] = time.monotonic() - t0
    return out


def consistency_markdown(c: dict) -> list[str]:
    lim = c["max_position_sd_m"]
    lines = ["", "## Consistency of the 1-sigma in GNSS outages", "",
             f"`python -m bench.estimate consistency` (also part of `python -m bench estimate`): seeds "
             f"{', '.join(map(str, c['seeds']))}, one pass per scenario and seed on the default route, "
             f"[safety] gnss_timeout_s lifted to {c['gnss_timeout_s']:g} s so that only the 1-sigma "
             f"(max_position_sd_m = {lim:g} m) can stop the pass; {c['processes']} processes, "
             f"{c['wall_s']:.0f} s wall. Outage ticks: every 50 Hz loop tick from the fix going to it coming back "
             f"or the pass stopping. 1-sigma = the larger axis of the position covariance (consider share "
             f"included), what the pass stops on; inside 2-sigma = the true error's length within twice it. "
             f"Stopped in time = the pass stopped on its uncertainty before its true error passed {lim:g} m "
             f"(counted over the passes whose error passed it or that stopped on it; the others owed no stop).", "",
             "| scenario | outage ticks | inside 2-sigma | max error / 1-sigma | stopped in time | largest error m "
             "| largest 1-sigma m | along / across RMS z |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for n, r in c["scenarios"].items():
        za = max(d.get("along_rms_z", math.nan) for d in r["per_seed"])
        zx = max(d.get("across_rms_z", math.nan) for d in r["per_seed"])
        owed = f"{r['stopped_in_time']} of {r['stops_owed']}" if r["stops_owed"] else "none owed"
        lines.append(f"| {n} | {r['ticks']} | {r['inside_2sd_frac']:.1%} | {r['max_error_over_sd']:.2f} | {owed} | "
                     f"{r['max_error_m']:.3f} | {r['max_sd_m']:.3f} | {za:.2f} / {zx:.2f} |")
    lines += ["", "Per pass (times from the fix going):", "",
              "| scenario | seed | inside 2-sigma | max error / 1-sigma | stop reason | stopped at s | error / 1-sigma "
              f"at the stop m | error over {lim:g} m at s (1-sigma then m) |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for n, r in c["scenarios"].items():
        for d in r["per_seed"]:
            ov = (f"{d['error_over_limit_s']:.1f} ({d['sd_when_error_over_limit_m']:.3f})"
                  if d["error_over_limit_s"] is not None else "never")
            lines.append(f"| {n} | {d['seed']} | {d['inside_2sd'] / max(d['ticks'], 1):.1%} | "
                         f"{d['max_error_over_sd']:.2f} | {d['stop_reason']} | {d['stop_s']:.1f} | "
                         f"{d['error_at_stop_m']:.3f} / {d['sd_at_stop_m']:.3f} | {ov} |")
    lines.append("")
    lines.append("Along / across RMS z: the error along and across the rover's heading over its own 1-sigma of "
                 "the covariance in that direction, RMS over the outage ticks (worst seed); 1 is honest.")
    return lines


CONSISTENCY_HEADER = "## Consistency of the 1-sigma in GNSS outages"


def write_consistency(out_dir: Path, c: dict) -> None:
    """Put the consistency section into estimate.md and .json, the rest of them as they were."""
    import json

    md, js = out_dir / "estimate.md", out_dir / "estimate.json"
    text = md.read_text(encoding="utf-8") if md.exists() else "# Estimation benchmark\n"
    head = text.split("\n" + CONSISTENCY_HEADER)[0].rstrip("\n") + "\n"
    md.write_text(head + "\n".join(consistency_markdown(c)) + "\n", encoding="utf-8")
    data = json.loads(js.read_text(encoding="utf-8")) if js.exists() else {}
    data["consistency"] = _jsonable(c)
    js.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n", encoding="utf-8")


def _main(argv: list[str]) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m bench.estimate", description=__doc__.splitlines()[0])
    ap.add_argument("what", nargs="?", choices=("all", "consistency"), default="all")
    ap.add_argument("--seeds", type=int, nargs="+", default=None)
    ap.add_argument("--scenarios", nargs="+", default=None)
    add_workers_argument(ap)
    a = ap.parse_args(argv)
    set_workers(a.workers)
    out = Path(__file__).resolve().parent / "results"
    if a.what == "consistency":
        c = run_consistency(tuple(a.seeds or CONSISTENCY_SEEDS), a.scenarios)
        write_consistency(out, c)
        print("\n".join(consistency_markdown(c)))
        return 0
    run(out, tuple(a.seeds or SEEDS))
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(_main(sys.argv[1:]))
