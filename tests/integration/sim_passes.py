"""Teach and repeat on the simulator through the product's own factories, for the integration tests.

The same wiring as ``teachrepeat record --sim`` and ``repeat --sim``: a rig from
``teachrepeat.sim.rig`` and a service from ``teachrepeat.runtime.services``.
"""

from __future__ import annotations

from pathlib import Path

from teachrepeat.runtime import services

from teachrepeat.runtime.options import PassOptions, SimOptions, SplineOptions, TeachOptions
from teachrepeat.sim.rig import field_origin, sim_repeat_rig, sim_teach_rig, start_on_path


def teach_on_sim(profile, work: Path, seed: int, route_file: str | None = None, shared_dir: Path | None = None) -> str:
    """The scripted person drives the route (the paper's field by default); returns the spline's path file.

    With ``shared_dir`` (the fixture's; the paper's field only) wp{seed}.csv and path{seed}.csv are
    copies of the session's one teach with this profile and seed: the same bytes but for the
    ``written_utc`` header line, for a fraction of the teach's CPU.
    """
    if shared_dir is None or route_file is not None:
        _teach(profile, work, seed, route_file)
    else:
        import hashlib

        from helpers import copy_in, made_once

        key = f"sim-teach-{seed}-{hashlib.sha256(repr(profile).encode()).hexdigest()[:16]}"
        once = made_once(shared_dir, key, lambda folder: _teach(profile, folder, seed, None))
        copy_in(once, (f"wp{seed}.csv", f"path{seed}.csv"), work)
    return str(work / f"path{seed}.csv")


def _teach(profile, work: Path, seed: int, route_file: str | None) -> None:
    wp, path = work / f"wp{seed}.csv", work / f"path{seed}.csv"
    with sim_teach_rig(profile, SimOptions(seed, route_file=route_file)) as rig:
        services.record(profile, TeachOptions(str(wp)), rig)
    services.spline(profile, SplineOptions(str(wp), str(path), 0.1, 0.02))


def sim_pass(profile, path_file: str, log_file: str, seed: int = 11, offset_m: float = 0.0,
             scenario_file: str | None = None, observer=None, hil: bool = False, learn=None, **options):
    """One pass on the simulated rover placed ``offset_m`` left of the path's start; returns its summary.
    ``learn``: a ``LearnOptions`` for a pass that learns (``repeat --learn``)."""
    taught = services.load_pass_path(path_file)
    with sim_repeat_rig(profile, start_on_path(taught, offset_m), taught.zone,
                        SimOptions(seed, scenario_file, hil=hil), field_origin=field_origin(taught)) as rig:
        return services.repeat(profile, taught, PassOptions(path_file, log_file, **options).resolve(profile, learn), rig,
                                observer=observer)
