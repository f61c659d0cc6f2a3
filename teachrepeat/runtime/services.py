"""The jobs behind the CLI: each takes (profile, what was asked, the rig) and nothing else.

The CLI, the tests and the benchmarks all build their rigs with the same
factories (``teachrepeat.runtime.rig.serial_rig``, ``teachrepeat.sim.rig``)
and call these; nothing here knows which kind of rig it got.
"""

from __future__ import annotations

import math
from functools import partial
from pathlib import Path
from typing import Callable

from teachrepeat.profile import Profile
from teachrepeat.runtime.options import PassOptions, PassPlan, SplineOptions, TeachOptions
from teachrepeat.runtime.rig import Rig, corrections_link


def load_pass_path(path_file: str, profile: Profile | None = None, accept_base_shift: bool = False):
    """The taught path a pass follows, with its zone (:class:`~teachrepeat.runtime.loop.PathFile`).

    With ``profile``, also refused unless fit to drive (:func:`check_pass_path`), so that ``repeat``
    refuses before a device is opened; :func:`repeat` checks again.
    """
    from teachrepeat.logs import sha256_file
    from teachrepeat.pathio import base_from_meta, read_sealed_path
    from teachrepeat.runtime.loop import PathFile

    path, zone, meta, seal = read_sealed_path(path_file)
    taught = PathFile(path, zone, path_file, sha256_file(path_file), base_from_meta(meta, Path(path_file)), seal)
    if profile is not None:
        check_pass_path(profile, taught, accept_base_shift)
    return taught


def check_pass_path(profile: Profile, taught, accept_base_shift: bool = False, checks=None) -> str | None:
    """Refuse a path a pass must not drive; with ``accept_base_shift``, what was set aside about its base.

    The file is the one spline wrote and this rover can drive it (``pathio.check_for_driving``:
    its digest, its longest waypoint gap against ``[safety] max_path_gap_m``, its columns, radius
    and reversals, each place accepted with ``spline --accept-undrivable`` excepted but gaps),
    and its teach recorded a base station (``pathio.check_base_known``) or ``accept_base_shift``.
    ``checks`` (``runtime/checklist.py``) is told both (``path``, ``path base``); None: one that refuses.

    Raises
    ------
    InputFileError
        one line.
    """
    from teachrepeat.errors import InputFileError
    from teachrepeat.pathio import check_base_known, check_for_driving, min_turn_radius_m
    from teachrepeat.runtime.checklist import Checklist

    checks = checks if checks is not None else Checklist()
    radius, gap = min_turn_radius_m(profile.rover), profile.safety.max_path_gap_m
    limit = f"sealed by spline, turns of radius >= {radius:.2f} m, gaps <= {gap:g} m"
    try:
        check_for_driving(taught.path, taught.file, radius, taught.seal, gap)
    except InputFileError as exc:
        checks.report("path", False, str(exc), limit, exc)
    else:
        checks.report("path", True, f"{taught.file}: {taught.path.length_m:.1f} m, intact and drivable", limit)
    try:
        no_base = check_base_known(taught.base, taught.file, accept_base_shift)
    except InputFileError as exc:
        checks.report("path base", False, str(exc), "the teach's base station recorded", exc)
        return None
    checks.report("path base", True, "recorded" if no_base is None else "none (--accept-base-shift)",
                  "the teach's base station recorded")
    return no_base


def driven_path(taught, options: PassOptions):
    """The path as the pass drives it: ``taught`` itself, or with ``options.reverse`` its reversal
    (``path.reverse_path``: from the end to the start, labels kept). Same file, SHA-256, base and seal:
    applied after :func:`check_pass_path`, which holds the file as spline wrote it."""
    if not options.reverse:
        return taught
    from dataclasses import replace

    from teachrepeat.path import reverse_path

    return replace(taught, path=reverse_path(taught.path))


def run_header(options: PassOptions) -> dict[str, str]:
    """What the run log's header says about the job: the profile's file and SHA-256, every override given."""
    from teachrepeat.logs import sha256_file

    head = {}
    if options.profile_file is not None:
        head["profile_file"] = options.profile_file
        head["profile_sha256"] = sha256_file(options.profile_file)
    head["overrides"] = ", ".join(f"{k} {v}" for k, v in options.overrides.items()) or "none"
    return head


def repeat(profile: Profile, taught, plan: PassPlan, rig: Rig,
           observer: Callable | None = None, status_sink: Callable | None = None,
           warn: Callable[[str], None] | None = None, memory=None):
    """One autonomous pass along ``taught`` on ``rig``; returns the :class:`PassSummary`.

    ``status_sink`` (the live view) gets a :class:`~teachrepeat.live.status.PassStatus` a few times a
    second of the run's clock and once with the stop. ``taught`` is checked again (:func:`check_pass_path`).
    A base station other than the teach's, or none recorded, refuses the pass before the drive is
    enabled; ``options.accept_base_shift`` (``--accept-base-shift``) drives anyway, with ``warn``
    told at once and the acceptance in the log header and the summary.
    ``plan`` is the pass's options resolved once (:meth:`~teachrepeat.runtime.options.PassOptions.resolve`).
    With ``plan.learn`` the pass drives with the path's field memory (``memory``, a
    ``learnio.StoredMemory`` from :func:`learned_memory`; read here when None) and writes it back
    updated at its end (:func:`_learn_after`); the run log's header says which memory state it used.
    """
    from teachrepeat.runtime.loop import PassLoop

    options = plan.options
    # An edited or damaged path, one this rover cannot turn, or one with no base to check is not
    # driven (fail stopped).
    no_base = check_pass_path(profile, taught, options.accept_base_shift)
    header = run_header(options)
    if options.reverse:
        header["direction"] = "reverse"
    driven = driven_path(taught, options)
    # A path written by `spline --accept-undrivable`: the run log names each place accepted too.
    for i, text in enumerate(taught.path.warnings):
        header["path_warning" if i == 0 else f"path_warning_{i + 1}"] = text
    if no_base is not None:
        header["base_check"] = f"accepted with --accept-base-shift: {no_base}"
    join = join_request(profile, taught, options)
    learner = None
    if plan.learn is not None:
        from dataclasses import replace

        from teachrepeat.runtime.learner import LearningTracker, PassLearner

        memory = memory if memory is not None else learned_memory(profile, taught, plan)
        header["learned"] = memory_state(memory)
        header["learn_parameters"] = f"[learn] {profile.learn.text()}"
        r = profile.rover
        learner = PassLearner(memory.memory, profile.learn, r.front_hinge_to_axle_m, r.rear_hinge_to_axle_m,
                              math.radians(r.max_articulation_deg), driven.path)
        # The law with the memory's feed-forward: the loop and steering are those of any pass.
        plan = replace(plan, tracker=LearningTracker(plan.tracker, learner))
    summary = PassLoop(profile, driven, plan, rig,
                       options.log_file, observer=observer, header=header, status_sink=status_sink,
                       accept_base_shift=options.accept_base_shift, warn=warn, join=join).run()
    if learner is not None:
        _learn_after(profile, taught, plan, memory, learner, summary)
    return summary


def memory_owner(profile: Profile, taught, plan: PassPlan):
    """Whose memory a pass of ``plan`` on ``taught`` drives with (``learnio.Owner``)."""
    from teachrepeat.learnio import Owner, rover_sha256

    return Owner(taught.file, taught.sha256, "reverse" if plan.options.reverse else "forward", profile.name,
                 rover_sha256(profile), plan.tracker_name)


def learned_memory(profile: Profile, taught, plan: PassPlan):
    """The memory a ``--learn`` pass drives with (``learnio.StoredMemory``), before any device opens: the one
    beside the path, refused in one line unless of this path, direction, rover and law; a new one with
    ``--forget`` or when there is none. A file at its name that is not a memory is refused (but ``--force``)."""
    from teachrepeat.learnio import check_memory_output, memory_file, start_memory

    options = plan.options
    file = memory_file(taught.file, options.reverse)
    check_memory_output(file, options.force)
    return start_memory(file, memory_owner(profile, taught, plan), taught.path.length_m, profile.learn,
                        plan.learn.forget)


def memory_state(stored) -> str:
    """The run log's ``learned`` line: which memory, in which state, the pass drove with."""
    from pathlib import Path as _Path

    name = _Path(stored.file).name
    if not stored.memory.passes:
        return f"{name}: new memory (nothing learned yet)"
    return f"{name} sha256 {stored.sha256}: learned from {stored.memory.passes} pass{'es' if stored.memory.passes > 1 else ''}"


def _learn_after(profile: Profile, taught, plan: PassPlan, stored, learner, summary) -> None:
    """The memory updated from the pass just driven and written back (``learnio.write_memory``); the summary says
    what changed. A pass that drove nothing leaves the memory as it was; a memory that cannot be written is a
    warning (the pass has already ended, the rover stopped), not the loss of its summary."""
    from teachrepeat.errors import TeachRepeatError
    from teachrepeat.learnio import write_memory
    from teachrepeat.logs import sha256_file

    up = learner.learned(summary.completed)
    if up is None:
        summary.learning = f"memory {stored.file} left as it was (the pass drove nothing to learn from)"
        return
    try:
        log = plan.options.log_file
        learned_from = (*stored.learned_from, (Path(log).name, sha256_file(log)))
        write_memory(stored.file, up.memory, memory_owner(profile, taught, plan), learned_from, profile.learn,
                     up.bound_rad)
    except TeachRepeatError as exc:
        summary.warnings.append(f"the memory was not updated: {exc}")
        return
    summary.learning = (f"memory {stored.file} learned from {up.memory.passes} pass{'es' if up.memory.passes > 1 else ''}"
                        f" ({up.learned_bins} bins from this one, {up.forgotten_bins} shrunk where it got worse), "
                        f"largest offset {100.0 * up.largest_offset_m:.1f} of {100.0 * profile.learn.offset_bound_m:.1f} cm, "
                        f"feed-forward {math.degrees(up.largest_rad):.2f} of {math.degrees(up.bound_rad):.2f} degrees")


def check(profile: Profile, taught, plan: PassPlan, rig: Rig, checks):
    """``repeat --check`` on ``rig``: every check :func:`repeat` makes before it would enable the drive, told
    to ``checks`` (a collecting :class:`~teachrepeat.runtime.checklist.Checklist`, which the caller has told
    the profile's, the path's and the devices' answers); never enables the drive and writes nothing."""
    from teachrepeat.runtime.loop import PassLoop

    options = plan.options
    return PassLoop(profile, driven_path(taught, options), plan, rig, None, accept_base_shift=options.accept_base_shift,
                    join=join_request(profile, taught, options), checks=checks).check()


def join_request(profile: Profile, taught, options: PassOptions):
    """Where a pass may join the path (``runtime/join.py`` JoinRequest): ``--resume``'s, ``--join``'s, or None."""
    if options.resume_log is not None:
        return resumed(profile, taught, options).request()
    if options.join is not None:
        from teachrepeat.runtime.join import JoinRequest

        return JoinRequest()
    return None


def resumed(profile: Profile, taught, options: PassOptions):
    """The stopped pass ``--resume`` continues (:class:`~teachrepeat.runtime.join.Resumed`), refused in one line
    unless it is a pass of ``taught`` that did not reach its end (:func:`~teachrepeat.runtime.join.read_resume`)."""
    from teachrepeat.runtime.join import read_resume

    return read_resume(options.resume_log, taught.sha256, taught.path.length_m, profile.control.end_tolerance_m,
                       options.reverse)


def record(profile: Profile, options: TeachOptions, rig: Rig,
           status_sink: Callable | None = None):
    """A teach: fixes from the rig's receiver to waypoint rows until the rig is done, the duration, or Ctrl-C.

    ``status_sink`` (the live view) gets a :class:`~teachrepeat.live.status.TeachStatus` a few times a
    second of the run's clock and once at the end.
    """
    from teachrepeat.pathio import spline_gap_limit_m
    from teachrepeat.runtime.recorder import record as run

    limit = options.duration_s if options.duration_s is not None else rig.time_limit_s
    summary = run(rig.gnss, rig.clock, options.record_file, options.min_quality, options.min_spacing_m, limit, rig.zone,
                  stop_when=rig.done, gnss_rate_hz=profile.gnss.rate_hz,
                  status_sink=status_sink, base=rig.base,
                  done_text="end of the receiver log" if rig.kind == "file" else "end of route",
                  # A receiver log is read as fast as the disk gives it: no host clock to judge its times by.
                  host_clock=rig.kind != "file", gap_limit_m=spline_gap_limit_m(profile.safety.max_path_gap_m),
                  corrections=partial(corrections_link, rig), corrections_age_s=rig.corrections_age_s)
    if options.duration_s is None and summary.ended_by.startswith("--duration") and rig.done is not None:
        summary.ended_by = f"time limit {limit:g} s (the simulated person did not reach the route's end)"
    return summary


def mend(options: TeachOptions):
    """``record --patch``: the teach ``options.patch_file`` with the stretch just recorded to
    ``options.record_file`` spliced in, written to ``options.out_file`` (:func:`teachrepeat.patch.patch_waypoints`).

    Raises
    ------
    PatchRefused
        one line naming what is wrong and that the stretch is kept (nothing recorded is lost),
        with nothing written to ``options.out_file``.
    """
    from teachrepeat.errors import PatchRefused
    from teachrepeat.patch import patch_waypoints

    try:
        return patch_waypoints(options.patch_file, options.record_file, options.out_file)
    except PatchRefused as exc:
        raise PatchRefused(f"patch refused: {exc}; nothing written to {options.out_file}, the stretch recorded "
                           f"is kept in {options.record_file}") from None


def spline(profile: Profile, options: SplineOptions):
    """Waypoints to a path at the reference point (the antenna's lever arm taken off).

    ``options.out_file`` is checked before anything is read: never the waypoints or one of
    ``options.reads``, an existing file only with ``options.force``. A path this rover cannot
    drive is written only with ``options.accept_undrivable``, each place named in its header
    (``pathio.spline_waypoints``).
    """
    from teachrepeat.pathio import bulb_rate_1pm2, min_turn_radius_m, spline_waypoints

    a, o = profile.antenna, options
    return spline_waypoints(o.waypoints_file, o.out_file, o.spacing_m, o.smoothing_m, a.ahead_of_front_axle_m,
                            a.left_of_centre_m, force=o.force, reads=o.reads,
                            min_turn_radius_m=min_turn_radius_m(profile.rover),
                            accept_undrivable=o.accept_undrivable, max_gap_m=profile.safety.max_path_gap_m,
                            offset_m=o.offset_m, bulb_rate_1pm2=bulb_rate_1pm2(profile.rover, profile.control))
