"""The learner's part of a pass (``repeat --learn``): the offset and feed-forward looked up, the pass's errors collected.

The service wraps the plan's tracking law in a :class:`LearningTracker`, so the loop and steering
are the same for a learned pass as for any other: the law is shown the rover moved right by the
memory's offset at its projection on the path (:meth:`PassLearner.offset_m`; the law, steering
that to the path, steers the rover to the path moved left by it: whatever the law, with no change
to it) and gets the memory's feed-forward there (:meth:`PassLearner.feed_forward_rad`). The
supervisor, the cross-track stop and the run log see the rover where it is. Steering shows it each
step's record (:class:`~teachrepeat.runtime.tick.Tick`, never the loop's attributes), from which
each new RTK fixed fix, carried to the reference point, gives what the rover itself measured of its
error there (:class:`PassLearner`: why the fixes and not the filter's estimate). At the
pass's end :meth:`PassLearner.learned` is the memory updated by the law of
``control/learning.py``; the service writes it (``learnio.py``).

Only steps while the drive is enabled and before any reason to stop count: the coast after a
stop is not the law's doing.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from teachrepeat.control.learning import LearnParams, Memory, PassErrors, Update, learn
from teachrepeat.devices.nmea import FixQuality
from teachrepeat.path import project


class PassLearner:
    """The memory a pass drives with, and what the pass teaches it.

    What it learns from is the rover's own RTK fixed fixes, each carried to the reference point through
    the estimated heading, roll and pitch (``Tick.fix_at_ref``, as the run log's ``gnss_easting_m``) and
    projected on the path: not the filter's estimate. Across a slope the rover creeps downhill a few
    cm/s, which the filter's kinematics do not have; its estimate lags the fixes by the creep times its
    time constant and sits on the path while the rover does not (a 7 degree field of the learning
    family: the estimate 2-3 cm off the truth on the rows, the fixes carried to the reference point
    0.5-1.8 cm), and the tracker, steering the estimate, cannot see it. The fixes can. A fix that is
    not RTK fixed is not learned from: centimetres are not learned from decimetres.

    What the fixes cannot see either: the antenna is ``ahead_of_front_axle_m`` (0.24 m) ahead of the
    reference point, and carrying it there through an estimated heading 1-2.3 degrees off the truth
    (the crab downhill of a side slope, which the filter takes for heading: field-01 of the learning
    family, 7.3 degrees) puts the carried fix about 1 cm off on each row, the side changing with the
    row's direction. No learner of these fixes can take that centimetre away; it is the estimator's.

    Parameters
    ----------
    memory : the memory at the pass's start (``learnio.start_memory``).
    params : ``[learn]``.
    l1_m, l2_m : hinge to front and rear axle, m.
    max_articulation_rad : the hinge's stop, rad.
    path : the path as the pass drives it (reversed with ``--reverse``), to project the fixes on.
    """

    def __init__(self, memory: Memory, params: LearnParams, l1_m: float, l2_m: float,
                 max_articulation_rad: float, path) -> None:
        self.memory = memory
        self.params = params
        self.l1_m, self.l2_m = l1_m, l2_m
        self.max_articulation_rad = max_articulation_rad
        self.path = path
        self._fixes = -1  # the hub's count of fixes at the last one learned from
        self._s: list[float] = []
        self._e: list[float] = []

    def feed_forward_rad(self, s_m: float) -> float:
        """The learned articulation to add at arc length ``s_m``, rad (0 for a memory that has learned nothing)."""
        return self.memory.at(s_m)

    def offset_m(self, s_m: float) -> float:
        """The reference's learned lateral offset at arc length ``s_m``, m, positive left (0 for a new memory)."""
        return self.memory.offset_at(s_m)

    def see(self, tick) -> None:
        """One step's record: a new RTK fixed fix, the drive enabled, adds a sample of the rover's error there."""
        sen = tick.sensed
        if (tick.fix_at_ref is None or not tick.command.enable or sen.fix is None or sen.fixes == self._fixes
                or sen.fix.fix_quality != FixQuality.RTK_FIXED):
            return
        self._fixes = sen.fixes
        e, n = tick.fix_at_ref
        at = project(self.path, e, n, hint_index=tick.proj.index)
        self._s.append(at.s_m)
        self._e.append(at.cross_track_m)

    @property
    def samples(self) -> int:
        return len(self._s)

    def errors(self, completed: bool) -> PassErrors:
        """What the pass saw, for :func:`~teachrepeat.control.learning.learn`; a pass that did not complete is
        cut where it stopped (the farthest it drove)."""
        s = np.asarray(self._s, dtype=float)
        stopped = None if completed or not len(s) else float(np.max(s))
        return PassErrors(s, np.asarray(self._e, dtype=float), stopped)

    def learned(self, completed: bool) -> Update | None:
        """The memory after this pass, or None when the pass drove nothing to learn from."""
        if not self._s:
            return None
        up = learn(self.memory, self.errors(completed), self.params, self.l1_m, self.l2_m, self.max_articulation_rad)
        return up if up.learned_bins else None


class LearningTracker:
    """A tracking law (``control/trackers.py``) with the memory's feed-forward added and the pass's errors collected.

    Parameters
    ----------
    law : the plan's tracker (anything with ``track(TrackInput, path, memory)``).
    learner : the memory and what the pass teaches it (:class:`PassLearner`).
    """

    def __init__(self, law, learner: PassLearner) -> None:
        self.law = law
        self.learner = learner

    def track(self, inp, path, memory):
        """The law's ``track`` with ``feed_forward_rad`` the memory's at the rover's projection, and the rover shown
        to it moved right by the memory's offset there, so that the law, steering that to the path, steers the
        rover to the path moved left by it (none where both are 0: then the very pass the law alone drives)."""
        pr = inp.projection
        ff = self.learner.feed_forward_rad(pr.s_m)
        off = self.learner.offset_m(pr.s_m)
        if off:
            # The path's left normal at the projection is (-sin h, cos h) (heading from east, anticlockwise).
            inp = replace(inp, easting_m=inp.easting_m + off * math.sin(pr.heading_rad),
                          northing_m=inp.northing_m - off * math.cos(pr.heading_rad),
                          projection=replace(pr, cross_track_m=pr.cross_track_m - off))
        return self.law.track(replace(inp, feed_forward_rad=ff) if ff else inp, path, memory)

    def see(self, tick) -> None:
        """A step's record (steering shows it each one): the learner takes a control tick's error."""
        self.learner.see(tick)


def largest_deg(memory: Memory) -> float:
    """The memory's largest |feed-forward|, degrees."""
    return math.degrees(float(np.max(np.abs(memory.articulation_rad)))) if len(memory.s_m) else 0.0
