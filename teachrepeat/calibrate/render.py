"""What a calibration shows: the rich tables on the console, the pot figure, the one-line summaries.

Rendering only: every number here comes from a fit (:mod:`.pot`,
:mod:`.encoders`, :mod:`.compass`); nothing is computed that a file or the
profile keeps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def console():
    """The console every calibration talks on: stderr, so stdout keeps the one result line.

    As wide as the terminal (80 columns when it is not one); the tables fold to fit.
    """
    from rich.console import Console

    return Console(stderr=True)


def _say(con, text: str) -> None:
    con.print(text, highlight=False, markup=False)


def _table(title: str, columns):
    from rich.table import Table

    t = Table(title=title)
    for c in columns:
        t.add_column(c, justify="right")
    return t


# -- pot ---------------------------------------------------------------------------
def show_pot(con, fit, old_pot) -> None:
    """Each step with its residual and 1-sigma, then the fit against what the profile had."""
    t = _table("pot calibration: each step (articulation positive LEFT)",
               ("#", "side", "ADC", "Z m", "measured deg", "fitted deg", "residual deg", "1σ deg"))
    for p in fit.points:
        t.add_row(str(p.index), p.side, f"{p.adc:.1f}", "" if p.z_m is None else f"{p.z_m:.4f}", f"{p.measured_deg:+.2f}",
                  f"{p.fitted_deg:+.2f}", f"{p.residual_deg:+.2f}", f"{p.sigma_deg:.2f}")
    con.print(t)
    _say(con, f"fit ({fit.method}): centre {fit.centre_count:.2f} ± {fit.centre_sd_count:.2f} counts (was "
              f"{old_pot.centre_count:g}); left {fit.left_slope_deg_per_count:.6f} ± {fit.left_slope_sd:.6f} (was "
              f"{old_pot.left_slope_deg_per_count:g}); right {fit.right_slope_deg_per_count:.6f} ± {fit.right_slope_sd:.6f} "
              f"(was {old_pot.right_slope_deg_per_count:g}) deg/count; weighted RMS {fit.rms_deg:.2f} deg, "
              f"max |residual| {fit.max_abs_residual_deg:.2f} deg")


def pot_line(fit) -> str:
    return (f"centre {fit.centre_count:.1f} ± {fit.centre_sd_count:.1f} counts, left {fit.left_slope_deg_per_count:.6f} "
            f"± {100 * fit.left_slope_sd / fit.left_slope_deg_per_count:.2f} %, right {fit.right_slope_deg_per_count:.6f} ± "
            f"{100 * fit.right_slope_sd / fit.right_slope_deg_per_count:.2f} % deg/count; weighted RMS {fit.rms_deg:.2f} deg "
            f"over {len(fit.points)} points")


def pot_figure(fit, path: str) -> None:
    """Both sides as the paper's Fig. 5: unsigned articulation against the ADC, measured with 1-sigma and fitted."""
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


# -- encoders ------------------------------------------------------------------------
def show_encoders(con, fit, method: str) -> None:
    """Each run's distance and counts and what it alone gives, then the fit's notes."""
    t = _table(f"encoder calibration ({method})",
               ("run", "distance m", "left counts", "right counts", "left mm/count", "right mm/count"))
    for i, (run, lm, rm) in enumerate(zip(fit.runs, fit.per_run_left, fit.per_run_right)):
        t.add_row(str(i + 1), f"{run.distance_m:.3f}", str(run.left_counts), str(run.right_counts), f"{1000 * lm:.5f}",
                  f"{1000 * rm:.5f}")
    con.print(t)
    for n in fit.notes:
        _say(con, f"note: {n}")


def encoders_line(fit, method: str) -> str:
    return (f"left {1000 * fit.left_m_per_count:.5f} ± {100 * fit.left_sd_frac:.2f} %, right "
            f"{1000 * fit.right_m_per_count:.5f} ± {100 * fit.right_sd_frac:.2f} % mm/count ({method}, {len(fit.runs)} runs)")


# -- compass ---------------------------------------------------------------------------
def show_place(con, geo, lat_deg, lon_deg, when: str, field_gauss: float) -> None:
    """The World Magnetic Model's field at the place, or why the declination is left alone."""
    if geo is None:
        _say(con, "no place given (--lat/--lon): the declination is left as the profile has it")
        return
    _say(con, f"{geo.model} at {lat_deg:.5f}, {lon_deg:.5f} on {when}: declination {geo.declination_deg:+.2f} deg, dip "
              f"{geo.dip_deg:.2f} deg, field {geo.field_gauss:.5f} gauss (fit scaled to {field_gauss:.5f})")


def show_compass(con, fits, checks: dict) -> None:
    """One row per IMU (with the heading check when there is one), then why each mode was chosen."""
    t = _table("compass calibration: corrected = soft_iron . (raw - hard_iron)",
               ("IMU", "mode", "samples", "headings", "hard iron", "spread before", "spread after",
                "heading RMS before/after"))
    for f in fits:
        hc = checks.get(f.imu_id)
        t.add_row(str(f.imu_id), f.mode, str(f.n_samples), f"{f.coverage_deg:.0f}°",
                  ", ".join(f"{v:+.3f}" for v in f.hard_iron), f"{100 * f.spread_before:.1f} %",
                  f"{100 * f.spread_after:.2f} %", "" if hc is None else f"{hc.rms_before_deg:.1f}° / {hc.rms_after_deg:.2f}°")
    con.print(t)
    for f in fits:
        _say(con, f"IMU {f.imu_id}: {f.reason}")
        for n in f.notes:
            _say(con, f"  note: {n}")


def compass_lines(fits, geo, checks: dict) -> list[str]:
    lines = [", ".join(f"IMU {f.imu_id} {f.mode}: spread {100 * f.spread_before:.1f} % -> {100 * f.spread_after:.2f} %"
                       for f in fits)]
    if geo is not None:
        lines.append(f"declination {geo.declination_deg:+.2f} deg ({geo.model})")
    if checks:
        lines.append("heading RMS vs the simulated truth " + ", ".join(
            f"IMU {k} {v.rms_before_deg:.1f} -> {v.rms_after_deg:.2f} deg" for k, v in checks.items()))
    return lines


# -- the outcome ------------------------------------------------------------------------
def outcome_line(kind: str, lines, profile_file: str, dry_run: bool, written: bool, backup: str | None) -> str:
    """The one line on stdout: the result, and what happened to the profile."""
    if dry_run:
        what = f"dry run: {profile_file} not changed (the diff above is what would be written)"
    elif written:
        what = f"written to {profile_file} (backup {backup})"
    else:
        what = "not accepted: profile not changed"
    return f"calibrate {kind}: {'; '.join(lines)}; {what}"
