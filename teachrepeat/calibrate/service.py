"""The one function per ``calibrate`` subcommand that the CLI calls.

Each: gathers samples (the simulated rover with a scripted person, a real
controller with the person at the terminal, or a samples file), saves the raw
samples to CSV before fitting (a refused fit loses nothing), fits, shows the
result, asks (unless ``--yes``), and writes the profile (or, with
``--dry-run``, shows the change), and the JSON.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from datetime import date, datetime, timezone
from pathlib import Path

import numpy as np

from teachrepeat.calibrate import FitRefused
from teachrepeat.errors import InputFileError, TeachRepeatError
from teachrepeat.logs import CsvWriter, read_table
from teachrepeat.profile import load_profile

POT_COLUMNS = ("side", "adc", "z_m", "angle_deg")
ENC_COLUMNS = ("run", "left_counts", "right_counts", "distance_m", "revolutions")
COMPASS_COLUMNS = ("phase", "imu", "t_s", "mx", "my", "mz", "ax", "ay", "az", "gz_dps", "true_heading_rad")


@dataclass
class Source:
    """Where the samples come from (exactly one of sim / controller / from_file)."""

    sim: bool = False
    seed: int = 1
    controller: str | None = None
    gnss: str | None = None
    from_file: str | None = None


@dataclass
class Outcome:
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
        if self.dry_run:
            what = f"dry run: {self.profile_file} not changed (the diff above is what would be written)"
        elif self.written:
            what = f"written to {self.profile_file} (backup {self.backup})"
        else:
            what = "not accepted: profile not changed"
        return f"calibrate {self.kind}: {'; '.join(self.lines)}; {what}"


def _console():
    from rich.console import Console

    return Console(stderr=True, width=120)


def _check_source(src: Source) -> None:
    given = sum([bool(src.sim), src.controller is not None, src.from_file is not None])
    if given != 1:
        raise TeachRepeatError("give exactly one of --sim, --controller PORT or --from-file SAMPLES.csv")


def _save_samples(path: str | None, kind: str, columns, rows, meta: dict) -> str:
    out = path or f"calibrate-{kind}-{datetime.now():%Y%m%d-%H%M%S}.csv"
    with CsvWriter(out, f"calibration-{kind}", columns, meta) as w:
        for r in rows:
            w.write(r)
    return out


def _rows_from_file(path: str, required) -> tuple[list[dict], dict]:
    t = read_table(path, required=required)
    rows = [dict(zip(t.columns, r)) for r in t.rows]
    if not rows:
        raise InputFileError(f"{path}: no samples")
    return rows, t.meta


def _num(v) -> float | None:
    if v is None or v == "":
        return None
    try:
        return float(v)
    except (TypeError, ValueError):
        raise InputFileError(f"not a number: {v!r}") from None


def _stamp(method: str, quality: str) -> str:
    return f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC by teachrepeat calibrate: {method}; {quality}"


def _finish(kind: str, profile_path: str, updates: dict, stamps: dict, summary: dict, samples_file: str | None,
            json_out: str | None, dry_run: bool, accept_text: str, operator, lines: list[str]) -> Outcome:
    from teachrepeat.calibrate.profile_write import write_profile

    accepted = operator.accept(accept_text)
    out = Outcome(kind, summary, samples_file, profile_path, False, dry_run, accepted=accepted, lines=lines)
    if accepted:
        res = write_profile(profile_path, updates, stamps, dry_run=dry_run)
        out.diff, out.written, out.backup = res.diff, res.written, res.backup
        if dry_run:
            operator.tell(res.diff or "(no change)")
    summary.update({"profile": profile_path, "written": out.written, "backup": out.backup, "dry_run": dry_run,
                    "accepted": accepted, "samples_file": samples_file, "profile_updates": updates})
    if json_out:
        Path(json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(json_out).write_text(json.dumps(summary, indent=2, default=_jsonable) + "\n", encoding="utf-8")
    return out


def _jsonable(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple):
        return list(v)
    raise TypeError(type(v))


def _live(src: Source, profile, need_gnss: bool = False, surface: str = "yard"):
    """(io, operator-factory, session or None) for --sim or --controller."""
    from teachrepeat.calibrate.flows import CalIO

    if src.sim:
        from teachrepeat.sim.calibration import CalibrationSession

        s = CalibrationSession(profile, src.seed, surface)
        return CalIO(s.ctrl, s.clock, s.gnss, truth=s.truth), s, []
    from teachrepeat.devices.serial import SerialPort
    from teachrepeat.runtime.ports import MonotonicClock

    ports = [SerialPort(src.controller, profile.controller.baud, "navigation controller")]
    gnss = None
    if need_gnss:
        if not src.gnss:
            ports[0].close()
            raise TeachRepeatError("--method rtk needs --gnss PORT (the RTK receiver)")
        gnss = SerialPort(src.gnss, profile.gnss.baud, "GNSS receiver")
        ports.append(gnss)
    return CalIO(ports[0], MonotonicClock(), gnss), None, ports


def _operator(io, session, yes: bool, console):
    from teachrepeat.calibrate.flows import ConsoleOperator

    if session is not None:
        from teachrepeat.sim.calibration import ScriptedOperator

        return ScriptedOperator(session, io, say=lambda text: console.print(text, markup=False, highlight=False,
                                                                             soft_wrap=True))
    return ConsoleOperator(console, yes=yes)


class _Quiet:
    """The operator for --from-file: nothing to do but accept (or, without --yes, ask)."""

    def __init__(self, console, yes: bool) -> None:
        from teachrepeat.calibrate.flows import ConsoleOperator

        self.c = ConsoleOperator(console, yes=yes)

    def tell(self, text: str) -> None:
        self.c.tell(text)

    def accept(self, text: str) -> bool:
        return self.c.accept(text)


# -- pot ------------------------------------------------------------------------------
def calibrate_pot(profile_path: str, src: Source, angle: bool = False, samples_out: str | None = None,
                  json_out: str | None = None, dry_run: bool = False, yes: bool = False, tape_sd_mm: float = 2.5,
                  tape_reads: int = 2, figure: str | None = None) -> Outcome:
    from teachrepeat.calibrate.flows import pot_flow
    from teachrepeat.calibrate.pot import PotPoint, fit_pot

    _check_source(src)
    profile = load_profile(profile_path)
    console = _console()
    r = profile.rover
    session, ports = None, []
    if src.from_file:
        rows, _ = _rows_from_file(src.from_file, ("side", "adc"))
        samples_file = samples_out and _save_samples(samples_out, "pot", POT_COLUMNS, rows, {})
        samples_file = samples_file or src.from_file
        op = _Quiet(console, yes)
    else:
        io, session, ports = _live(src, profile)
        op = _operator(io, session, yes, console)
        try:
            rows = pot_flow(io, op, angle)
        finally:
            for p in ports:
                p.close()
        samples_file = _save_samples(samples_out, "pot", POT_COLUMNS, rows, {
            "units": "side left|right|straight; adc averaged 10-bit counts; z_m axle-centre distance, m; angle_deg unsigned degrees",
            "l1_m": r.front_hinge_to_axle_m, "l2_m": r.rear_hinge_to_axle_m})
    try:
        pts = [PotPoint(str(x["side"]).strip(), float(x["adc"]), _num(x.get("z_m")), _num(x.get("angle_deg")))
               for x in rows]
    except ValueError as exc:
        raise InputFileError(f"pot samples: {exc}") from None
    # A Z that is the mean of several tape readings is better than one.
    sd_m = tape_sd_mm / 1000.0 / math.sqrt(max(tape_reads, 1))
    fit = fit_pot(pts, r.front_hinge_to_axle_m, r.rear_hinge_to_axle_m, tape_sd_m=sd_m)
    _render_pot(console, fit, profile)
    if figure:
        _pot_figure(fit, figure)
    summary = {"kind": "pot", **fit.as_dict()}
    lines = [f"centre {fit.centre_count:.1f} ± {fit.centre_sd_count:.1f} counts, left {fit.left_slope_deg_per_count:.6f} "
             f"± {100 * fit.left_slope_sd / fit.left_slope_deg_per_count:.2f} %, right {fit.right_slope_deg_per_count:.6f} ± "
             f"{100 * fit.right_slope_sd / fit.right_slope_deg_per_count:.2f} % deg/count; weighted RMS {fit.rms_deg:.2f} deg "
             f"over {len(fit.points)} points"]
    if session is not None:
        tc = session.world.truth_cal
        truth = {"centre_count": tc.pot_centre_count, "left_slope_deg_per_count": tc.pot_left_slope_deg_per_count,
                 "right_slope_deg_per_count": tc.pot_right_slope_deg_per_count}
        err = {"centre_count": fit.centre_count - tc.pot_centre_count,
               "left_slope_frac": fit.left_slope_deg_per_count / tc.pot_left_slope_deg_per_count - 1.0,
               "right_slope_frac": fit.right_slope_deg_per_count / tc.pot_right_slope_deg_per_count - 1.0}
        summary["sim_truth"], summary["sim_error"] = truth, err
        lines.append(f"sim truth: centre off by {err['centre_count']:+.2f} counts, slopes by "
                     f"{100 * err['left_slope_frac']:+.2f} % / {100 * err['right_slope_frac']:+.2f} %")
    updates = {"pot": {"centre_count": round(fit.centre_count, 1),
                       "left_slope_deg_per_count": round(fit.left_slope_deg_per_count, 7),
                       "right_slope_deg_per_count": round(fit.right_slope_deg_per_count, 7)}}
    stamps = {"pot": _stamp(f"pot by {fit.method}, {fit.n_left} left + {fit.n_right} right steps",
                            f"weighted RMS {fit.rms_deg:.2f} deg, max {fit.max_abs_residual_deg:.2f} deg")}
    return _finish("pot", profile_path, updates, stamps, summary, samples_file, json_out, dry_run,
                   "Pot fit shown above.", op, lines)


def _render_pot(console, fit, profile) -> None:
    from rich.table import Table

    t = Table(title="pot calibration: each step (articulation positive LEFT)")
    for c in ("#", "side", "ADC", "Z m", "measured deg", "fitted deg", "residual deg", "1σ deg"):
        t.add_column(c, justify="right")
    for p in fit.points:
        t.add_row(str(p.index), p.side, f"{p.adc:.1f}", "" if p.z_m is None else f"{p.z_m:.4f}", f"{p.measured_deg:+.2f}",
                  f"{p.fitted_deg:+.2f}", f"{p.residual_deg:+.2f}", f"{p.sigma_deg:.2f}")
    console.print(t)
    old = profile.pot
    console.print(f"fit ({fit.method}): centre {fit.centre_count:.2f} ± {fit.centre_sd_count:.2f} counts (was "
                  f"{old.centre_count:g}); left {fit.left_slope_deg_per_count:.6f} ± {fit.left_slope_sd:.6f} (was "
                  f"{old.left_slope_deg_per_count:g}); right {fit.right_slope_deg_per_count:.6f} ± {fit.right_slope_sd:.6f} "
                  f"(was {old.right_slope_deg_per_count:g}) deg/count; weighted RMS {fit.rms_deg:.2f} deg, "
                  f"max |residual| {fit.max_abs_residual_deg:.2f} deg", highlight=False, markup=False)


def _pot_figure(fit, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, side in zip(axes, ("left", "right")):
        pts = [p for p in fit.points if p.side in (side, "straight")]
        adc = np.array([p.adc for p in pts])
        ax.errorbar(adc, [abs(p.measured_deg) for p in pts], yerr=[min(p.sigma_deg, 5) for p in pts], fmt="o", ms=4,
                    label="measured")
        xs = np.linspace(min(adc.min(), fit.centre_count), max(adc.max(), fit.centre_count), 50)
        ax.plot(xs, np.abs(fit.articulation_deg(xs)), "-", label="fit")
        slope = fit.left_slope_deg_per_count if side == "left" else fit.right_slope_deg_per_count
        ax.set_title(f"{side}: y = {slope:.6f} x  (centre {fit.centre_count:.1f})")
        ax.set_xlabel("pot ADC, counts")
        ax.set_ylabel("articulation, degrees")
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


# -- encoders ---------------------------------------------------------------------------
def calibrate_encoders(profile_path: str, src: Source, method: str = "distance", runs: int = 3, distance_m: float = 20.0,
                       samples_out: str | None = None, json_out: str | None = None, dry_run: bool = False,
                       yes: bool = False, distance_sd_m: float | None = None) -> Outcome:
    from teachrepeat.calibrate.encoders import EncoderRun, fit_distance, fit_revolution
    from teachrepeat.calibrate.flows import encoder_flow

    _check_source(src)
    if method not in ("revolution", "distance", "rtk"):
        raise TeachRepeatError(f"--method must be revolution, distance or rtk, not {method!r}")
    profile = load_profile(profile_path)
    console = _console()
    circumference = 2.0 * math.pi * profile.rover.wheel_radius_m
    session, ports = None, []
    if src.from_file:
        rows, meta = _rows_from_file(src.from_file, ("left_counts", "right_counts"))
        method = meta.get("method", method)
        samples_file = (samples_out and _save_samples(samples_out, "encoders", ENC_COLUMNS, rows, {"method": method})) or src.from_file
        op = _Quiet(console, yes)
    else:
        io, session, ports = _live(src, profile, need_gnss=(method == "rtk"))
        op = _operator(io, session, yes, console)
        try:
            rows = encoder_flow(io, op, method, runs, distance_m, circumference)
        finally:
            for p in ports:
                p.close()
        samples_file = _save_samples(samples_out, "encoders", ENC_COLUMNS, rows, {
            "method": method, "units": "counts per wheel over the run; distance_m rolled (revolution: the circumference); revolutions turned"})
    try:
        er = [EncoderRun(_num(x.get("distance_m")) or circumference, int(float(x["left_counts"])),
                         int(float(x["right_counts"])), _num(x.get("revolutions")) or 0.0) for x in rows]
    except (ValueError, TypeError) as exc:
        raise InputFileError(f"encoder samples: {exc}") from None
    if method == "revolution":
        fit = fit_revolution(er, circumference)
    else:
        sd = distance_sd_m if distance_sd_m is not None else (0.01 if method == "distance" else 0.015)
        fit = fit_distance(er, sd, method)
    from rich.table import Table

    t = Table(title=f"encoder calibration ({method})")
    for c in ("run", "distance m", "left counts", "right counts", "left mm/count", "right mm/count"):
        t.add_column(c, justify="right")
    for i, (run, lm, rm) in enumerate(zip(fit.runs, fit.per_run_left, fit.per_run_right)):
        t.add_row(str(i + 1), f"{run.distance_m:.3f}", str(run.left_counts), str(run.right_counts), f"{1000 * lm:.5f}",
                  f"{1000 * rm:.5f}")
    console.print(t)
    for n in fit.notes:
        console.print(f"note: {n}", highlight=False, markup=False)
    summary = {"kind": "encoders", **fit.as_dict()}
    lines = [f"left {1000 * fit.left_m_per_count:.5f} ± {100 * fit.left_sd_frac:.2f} %, right "
             f"{1000 * fit.right_m_per_count:.5f} ± {100 * fit.right_sd_frac:.2f} % mm/count ({method}, {len(fit.runs)} runs)"]
    if session is not None:
        tc = session.world.truth_cal
        err = {"left_frac": fit.left_m_per_count / tc.left_m_per_count - 1.0,
               "right_frac": fit.right_m_per_count / tc.right_m_per_count - 1.0}
        summary["sim_truth"] = {"left_m_per_count": tc.left_m_per_count, "right_m_per_count": tc.right_m_per_count}
        summary["sim_error"] = err
        lines.append(f"sim truth: off by {100 * err['left_frac']:+.2f} % / {100 * err['right_frac']:+.2f} %")
    updates = {"encoders": {"left_m_per_count": float(f"{fit.left_m_per_count:.9g}"),
                            "right_m_per_count": float(f"{fit.right_m_per_count:.9g}")}}
    stamps = {"encoders": _stamp(f"encoders by {method}, {len(fit.runs)} runs",
                                 f"uncertainty {100 * fit.left_sd_frac:.2f} % left, {100 * fit.right_sd_frac:.2f} % right")}
    return _finish("encoders", profile_path, updates, stamps, summary, samples_file, json_out, dry_run,
                   "Encoder fit shown above.", op, lines)


# -- compass ---------------------------------------------------------------------------------
def calibrate_compass(profile_path: str, src: Source, field_gauss: float | None = None, lat_deg: float | None = None,
                      lon_deg: float | None = None, on_date: str | None = None, mode: str = "auto", turns: float = 2.0,
                      samples_out: str | None = None, json_out: str | None = None, dry_run: bool = False,
                      yes: bool = False) -> Outcome:
    from teachrepeat.calibrate.compass import decimal_year, fit_compass, wmm_field
    from teachrepeat.calibrate.flows import compass_flow

    _check_source(src)
    if mode not in ("auto", "2d", "3d"):
        raise TeachRepeatError(f"--mode must be auto, 2d or 3d, not {mode!r}")
    profile = load_profile(profile_path)
    console = _console()
    session, ports = None, []
    meta: dict = {}
    if src.from_file:
        rows, meta = _rows_from_file(src.from_file, ("mx", "my", "mz"))
        op = _Quiet(console, yes)
    else:
        if src.sim and lat_deg is None and lon_deg is None:
            from teachrepeat.sim.routes import PAPER_FIELD_LAT_DEG, PAPER_FIELD_LON_DEG

            lat_deg, lon_deg = PAPER_FIELD_LAT_DEG, PAPER_FIELD_LON_DEG
        io, session, ports = _live(src, profile, surface="field")
        op = _operator(io, session, yes, console)
        try:
            rows = compass_flow(io, op, turns, check=session is not None)
        finally:
            for p in ports:
                p.close()
    lat = lat_deg if lat_deg is not None else _num(meta.get("lat_deg"))
    lon = lon_deg if lon_deg is not None else _num(meta.get("lon_deg"))
    when = on_date or meta.get("date") or date.today().isoformat()
    try:
        year = decimal_year(date.fromisoformat(when))
    except ValueError:
        raise TeachRepeatError(f"--date must be YYYY-MM-DD, not {when!r}") from None
    if not src.from_file or samples_out:
        out_meta = {"units": "mx/my/mz raw magnetometer (gauss); ax/ay/az specific force m/s^2; body x forward, y left, z up",
                    "date": when}
        if lat is not None and lon is not None:
            out_meta.update({"lat_deg": lat, "lon_deg": lon})
        if session is not None:
            out_meta["sim_declination_deg"] = session.profile.imu.declination_deg
        samples_file = _save_samples(samples_out, "compass", COMPASS_COLUMNS, rows, out_meta)
    else:
        samples_file = src.from_file
    geo = wmm_field(lat, lon, 0.0, year) if lat is not None and lon is not None else None
    field_g = field_gauss if field_gauss is not None else profile.imu.field_gauss
    if geo is not None:
        console.print(f"{geo.model} at {lat:.5f}, {lon:.5f} on {when}: declination {geo.declination_deg:+.2f} deg, dip "
                      f"{geo.dip_deg:.2f} deg, field {geo.field_gauss:.5f} gauss (fit scaled to {field_g:.5f})",
                      highlight=False, markup=False)
    else:
        console.print("no place given (--lat/--lon): the declination is left as the profile has it", highlight=False, markup=False)
    fits, checks = [], {}
    imus = sorted({int(float(r.get("imu") or 1)) for r in rows})
    for imu_id in imus:
        mine = [r for r in rows if int(float(r.get("imu") or 1)) == imu_id and (r.get("phase") or "fit") == "fit"]
        raw = np.array([[float(r["mx"]), float(r["my"]), float(r["mz"])] for r in mine])
        acc = None
        if mine and all(r.get("ax") not in (None, "") for r in mine):
            acc = _smooth(np.array([[float(r["ax"]), float(r["ay"]), float(r["az"])] for r in mine]))
        fit = fit_compass(raw, acc, field_g, geo.dip_deg if geo else None, mode, imu_id)
        fits.append(fit)
        check = [r for r in rows if int(float(r.get("imu") or 1)) == imu_id and r.get("true_heading_rad") not in (None, "")
                 and (r.get("phase") == "check")]
        if check:
            # Judged against the declination the simulated world used for its field (see sim/world._mag_body).
            dec = _num(meta.get("sim_declination_deg"))
            dec = session.profile.imu.declination_deg if session is not None else dec
            checks[imu_id] = _heading_check(check, fit, profile.imu.declination_deg if dec is None else dec)
    from rich.table import Table

    t = Table(title="compass calibration: corrected = soft_iron . (raw - hard_iron)")
    for c in ("IMU", "mode", "samples", "headings", "hard iron", "spread before", "spread after", "heading RMS before/after"):
        t.add_column(c, justify="right")
    for f in fits:
        hc = checks.get(f.imu_id)
        t.add_row(str(f.imu_id), f.mode, str(f.n_samples), f"{f.coverage_deg:.0f}°",
                  ", ".join(f"{v:+.3f}" for v in f.hard_iron), f"{100 * f.spread_before:.1f} %",
                  f"{100 * f.spread_after:.2f} %", "" if hc is None else f"{hc[0]:.1f}° / {hc[1]:.2f}°")
    console.print(t)
    for f in fits:
        console.print(f"IMU {f.imu_id}: {f.reason}", highlight=False, markup=False)
        for n in f.notes:
            console.print(f"  note: {n}", highlight=False, markup=False)
    summary = {"kind": "compass", "imus": [f.as_dict() for f in fits],
               "declination_deg": None if geo is None else geo.declination_deg,
               "dip_deg": None if geo is None else geo.dip_deg, "wmm_model": None if geo is None else geo.model,
               "wmm_field_gauss": None if geo is None else geo.field_gauss, "field_gauss": field_g,
               "lat_deg": lat, "lon_deg": lon, "date": when}
    first = fits[0]
    summary.update({"hard_iron": list(first.hard_iron), "soft_iron": [list(r) for r in first.soft_iron],
                    "mode": first.mode, "spread_before": first.spread_before, "spread_after": first.spread_after})
    if checks:
        summary["heading_check"] = {str(k): {"rms_before_deg": v[0], "rms_after_deg": v[1], "samples": v[2]}
                                    for k, v in checks.items()}
    updates: dict = {"compass": {"heading_from": "magnetometer"}}
    for f in fits:
        if f.imu_id in (1, 2):
            updates["compass"][f"imu{f.imu_id}_hard_iron"] = [round(v, 6) for v in f.hard_iron]
            updates["compass"][f"imu{f.imu_id}_soft_iron"] = [[round(v, 6) for v in r] for r in f.soft_iron]
    stamps = {"compass": _stamp(f"compass {'/'.join(f.mode for f in fits)} fit, {sum(f.n_samples for f in fits)} samples",
                                "field spread " + ", ".join(f"IMU {f.imu_id} {100 * f.spread_before:.1f} % -> "
                                                            f"{100 * f.spread_after:.2f} %" for f in fits))}
    if geo is not None:
        updates["imu"] = {"declination_deg": round(geo.declination_deg, 2)}
        stamps["imu"] = _stamp(f"declination from {geo.model} at {lat:.5f}, {lon:.5f} on {when}",
                               f"{geo.declination_deg:+.2f} deg")
    lines = [", ".join(f"IMU {f.imu_id} {f.mode}: spread {100 * f.spread_before:.1f} % -> {100 * f.spread_after:.2f} %"
                       for f in fits)]
    if geo is not None:
        lines.append(f"declination {geo.declination_deg:+.2f} deg ({geo.model})")
    if checks:
        lines.append("heading RMS vs the simulated truth " + ", ".join(
            f"IMU {k} {v[0]:.1f} -> {v[1]:.2f} deg" for k, v in checks.items()))
    return _finish("compass", profile_path, updates, stamps, summary, samples_file, json_out, dry_run,
                   "Compass fit shown above.", op, lines)


def _smooth(acc: np.ndarray, n: int = 25) -> np.ndarray:
    """Accelerometers averaged over about a second (25 samples): the tilt, not the engine's shake."""
    if len(acc) < n:
        return acc
    k = np.ones(n) / n
    pad = np.pad(acc, ((n // 2, n - 1 - n // 2), (0, 0)), mode="edge")
    return np.column_stack([np.convolve(pad[:, i], k, mode="valid") for i in range(3)])


def _heading_check(rows, fit, declination_deg: float) -> tuple[float, float, int]:
    """RMS heading error over the check circle against the simulated truth: uncalibrated and calibrated."""
    from teachrepeat.calibrate.compass import heading_from_mag

    raw = np.array([[float(r["mx"]), float(r["my"]), float(r["mz"])] for r in rows])
    acc = _smooth(np.array([[float(r["ax"]), float(r["ay"]), float(r["az"])] for r in rows]))
    truth = np.array([float(r["true_heading_rad"]) for r in rows])
    eye = np.eye(3)
    before = np.array([heading_from_mag(m, a, (0, 0, 0), eye, declination_deg) for m, a in zip(raw, acc)])
    after = np.array([heading_from_mag(m, a, fit.hard_iron, fit.soft_iron, declination_deg) for m, a in zip(raw, acc)])

    def rms(est):
        d = np.angle(np.exp(1j * (est - truth)))
        return float(np.degrees(np.sqrt(np.mean(d ** 2))))

    return rms(before), rms(after), len(rows)
