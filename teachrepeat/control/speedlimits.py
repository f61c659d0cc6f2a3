"""Named speed limits: what holds the pass's speed target below the speed asked for, and why. Pure.

Each part of the loop that can lower the speed target (the tracking law's rules, the
corrections-age cap) reports its limit as a :class:`SpeedLimit` beside the value it
computes, so the live view, the run log and the tests read one story rather than each
recomputing a law's arithmetic.
"""

from __future__ import annotations

from typing import Iterable, NamedTuple

#: The causes, in words the operator reads on the screen.
CORRECTIONS_AGE = "corrections age"
UNCERTAINTY = "uncertainty"
TURN = "turn"
TURN_EXIT = "turn exit"
LAG = "lag"
END_APPROACH = "end approach"


class SpeedLimit(NamedTuple):
    """One limit on the speed target.

    Attributes
    ----------
    cause : what limits it (:data:`TURN`, :data:`CORRECTIONS_AGE`...).
    value_mps : the speed it allows, m/s.
    is_safety : a slowdown for a doubt (old corrections, uncertainty), shown in colour; False for
        what the path asks of the rover (turns, the end).
    detail : the rule within the cause ("valve rate", "lateral accel", "older than 5 s"), "" when none.
    """

    cause: str
    value_mps: float
    is_safety: bool = False
    detail: str = ""


def in_force(limits: Iterable[SpeedLimit], asked_mps: float) -> tuple[SpeedLimit, ...]:
    """The limits below ``asked_mps`` (the pass's speed), lowest first (ties in the order given).

    A limit at or above the speed asked changes nothing and is not "in force".
    """
    below = [lim for lim in limits if lim.value_mps < asked_mps - 1e-9]
    return tuple(sorted(below, key=lambda lim: lim.value_mps))


def lowest_by_cause(limits: Iterable[SpeedLimit]) -> tuple[SpeedLimit, ...]:
    """The lowest limit of each cause, lowest first: a turn's lateral-acceleration rule above its valve-rate
    rule tells the operator nothing more (``limits`` lowest first, as :func:`in_force` gives them)."""
    lowest: dict[str, SpeedLimit] = {}
    for lim in sorted(limits, key=lambda lim: lim.value_mps):
        lowest.setdefault(lim.cause, lim)
    return tuple(lowest.values())
