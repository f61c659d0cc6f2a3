"""Host side of the actuators: articulation target and swashplate command. Pure.

The relay loop itself (Algorithm 1) runs in the firmware; the host sends a
target, rate-limited. Speed is the paper's proportional control (gain 22,
§2.7) on top of a feed-forward that jumps the swashplate deadband (80-108
degrees, no motion inside it), so a small speed error still moves the rover.
"""

from __future__ import annotations

from typing import Protocol


class SwashplateGeometry(Protocol):
    """The profile's ``[swashplate]`` section, as far as the feed-forward needs it (degrees, m/s)."""

    deg_at_0_pct: float
    deg_at_100_pct: float
    neutral_deg: float
    forward_deadband_deg: float
    reverse_deadband_deg: float
    max_forward_speed_mps: float


def rate_limit(previous: float, wanted: float, max_rate_per_s: float, dt_s: float) -> float:
    """Move from ``previous`` towards ``wanted`` by at most ``max_rate_per_s * dt_s``."""
    step = max_rate_per_s * dt_s
    return previous + max(-step, min(step, wanted - previous))


def swash_pct_for_speed(speed_mps: float, deg_at_0_pct: float, deg_at_100_pct: float, neutral_deg: float,
                        forward_deadband_deg: float, reverse_deadband_deg: float, max_forward_speed_mps: float) -> float:
    """Feed-forward: the servo position that holds ``speed_mps``, the deadband jumped."""
    span = deg_at_100_pct - deg_at_0_pct
    if speed_mps > 0:
        deg = forward_deadband_deg + (deg_at_100_pct - forward_deadband_deg) * speed_mps / max_forward_speed_mps
    elif speed_mps < 0:
        deg = reverse_deadband_deg - (reverse_deadband_deg - deg_at_0_pct) * (-speed_mps) / (0.5 * max_forward_speed_mps)
    else:
        deg = neutral_deg
    return (deg - deg_at_0_pct) / span * 100.0


def swash_pct_for_speed_profile(speed_mps: float, swashplate: SwashplateGeometry) -> float:
    """:func:`swash_pct_for_speed` with its geometry from the profile's ``[swashplate]`` section.

    Parameters
    ----------
    speed_mps : wanted ground speed, m/s (negative: reverse).
    swashplate : ``profile.swashplate`` (any object with the six fields of :class:`SwashplateGeometry`).

    Returns
    -------
    float : servo command, % of travel (0 % full reverse, 100 % full forward).
    """
    s = swashplate
    return swash_pct_for_speed(speed_mps, s.deg_at_0_pct, s.deg_at_100_pct, s.neutral_deg,
                               s.forward_deadband_deg, s.reverse_deadband_deg, s.max_forward_speed_mps)


def speed_command_pct(target_mps: float, estimate_mps: float, gain_pct_per_mps: float, feed_forward_pct: float,
                      neutral_pct: float, min_pct: float, max_pct: float) -> float:
    """Paper §2.7: P control of speed, u = ff + Kp (v_target - v_est), clamped; neutral when stopping."""
    if target_mps <= 0.0:
        return neutral_pct
    u = feed_forward_pct + gain_pct_per_mps * (target_mps - estimate_mps)
    return max(min_pct, min(max_pct, u))
