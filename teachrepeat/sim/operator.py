"""The scripted person who teaches the route by driving the simulated rover by hand.

A person at the levers of this rover sees where they want to go a couple of
metres ahead, reacts a fraction of a second late, works the articulation
valve lever on and off (it has no proportional position), and slows down for
the headland turn because the articulation is slow (paper §3.2). They also
weave a few centimetres about the line they intend. None of that is perfect,
which is why the taught path is splined and the error is measured against it.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from teachrepeat.profile import Profile


class ScriptedOperator:
    """Drives along a dense route polyline; ``act`` returns (relay_left, relay_right, swash_pct)."""

    decision_period_s = 0.05

    def __init__(self, profile: Profile, route_e: np.ndarray, route_n: np.ndarray, rng: np.random.Generator) -> None:
        self.p = profile
        self.e, self.n = np.asarray(route_e), np.asarray(route_n)
        seg = np.hypot(np.diff(self.e), np.diff(self.n))
        self.s = np.r_[0.0, np.cumsum(seg)]
        self.length_m = float(self.s[-1])
        hd = np.unwrap(np.arctan2(np.diff(self.n), np.diff(self.e)))
        signed = np.gradient(hd, self.s[1:])
        # Smooth over ~1 m: a person reads the bend, not the polyline's corners.
        w = max(1, int(1.0 / max(seg.mean(), 1e-3)))
        signed = np.convolve(signed, np.ones(w) / w, mode="same")
        self.curv_signed = np.r_[signed, signed[-1]]
        kappa = np.abs(signed)
        # What the person sees ahead: the tightest bend within 4 m.
        self.curv_ahead = np.array([kappa[i: i + max(1, int(4.0 / max(seg.mean(), 1e-3)))].max()
                                    for i in range(len(kappa))])
        self.rng = rng
        self.wobble_phase = rng.uniform(0, 2 * math.pi)
        self.wobble_wavelength_m = rng.uniform(6.0, 10.0)
        self.idx = 0
        self.history: deque = deque()
        self.next_decision = 0.0
        self.out = (0, 0, profile.controller.swash_neutral_pct)
        self.done = False
        self.finished_at_s: float | None = None
        self.swash = profile.controller.swash_neutral_pct

    def _nearest(self, x: float, y: float) -> int:
        lo, hi = max(0, self.idx - 20), min(len(self.e), self.idx + 60)
        d = (self.e[lo:hi] - x) ** 2 + (self.n[lo:hi] - y) ** 2
        self.idx = lo + int(np.argmin(d))
        return self.idx

    def act(self, t: float, pose) -> tuple[int, int, float]:
        self.history.append((t, pose))
        if t < self.next_decision:
            return self.out
        self.next_decision = t + self.decision_period_s
        sim = self.p.sim
        # React to what was seen reaction_s ago.
        while len(self.history) > 1 and self.history[1][0] <= t - sim.operator_reaction_s:
            self.history.popleft()
        seen = self.history[0][1]
        i = self._nearest(seen.easting_m, seen.northing_m)
        s_here = self.s[i]
        remaining = self.length_m - s_here
        if remaining < 0.15 or (i == len(self.e) - 1):
            self.done = True
        if self.done:
            if self.finished_at_s is None:
                self.finished_at_s = t
            self.out = (0, 0, self.p.controller.swash_neutral_pct)
            return self.out
        # Steering: the person knows the bend that is coming (feed-forward from
        # the route's curvature a little ahead, far enough to swing the slow
        # articulation in time) and corrects for how far off the line they are
        # and how skewed to it, plus their weave.
        a, b = max(i - 1, 0), min(i + 1, len(self.e) - 1)
        route_hd = math.atan2(self.n[b] - self.n[a], self.e[b] - self.e[a])
        wobble = sim.operator_wobble_m * math.sin(2 * math.pi * s_here / self.wobble_wavelength_m + self.wobble_phase)
        dx, dy = seen.easting_m - self.e[i], seen.northing_m - self.n[i]
        off_line = -math.sin(route_hd) * dx + math.cos(route_hd) * dy - wobble  # positive: left of the line
        skew = math.atan2(math.sin(seen.heading_rad - route_hd), math.cos(seen.heading_rad - route_hd))
        lf = self.p.rover.front_hinge_to_axle_m
        preview = max(0.3, seen.speed_mps * (sim.operator_reaction_s + self.p.sim.valve_delay_s + 1.5))
        k_ff = self.curv_signed[min(int(np.searchsorted(self.s, s_here + preview)), len(self.curv_signed) - 1)]
        correction = max(-0.26, min(0.26, -0.25 * off_line - 0.9 * skew))
        want_deg = math.degrees(2.0 * math.atan(lf * k_ff) + correction)
        want_deg = max(-self.p.rover.max_articulation_deg, min(self.p.rover.max_articulation_deg, want_deg))
        # They let go of the lever a little early: the articulation keeps going
        # for the valve's delay after they do.
        lead = sim.operator_reaction_s + self.p.sim.valve_delay_s
        predicted = math.degrees(seen.articulation_rad + seen.articulation_rate_radps * lead)
        err = want_deg - predicted
        left, right = (1, 0) if err > 2.5 else (0, 1) if err < -2.5 else (0, 0)
        # Speed: row speed, slow for a tight bend ahead, ease off towards the end.
        k = self.curv_ahead[min(i, len(self.curv_ahead) - 1)]
        v_des = sim.operator_row_speed_mps if k < 0.12 else sim.operator_turn_speed_mps
        v_des = min(v_des, max(0.25, 0.8 * remaining))
        # When the articulation lags far behind where they want it, they slow
        # right down (or stop) and let the slow hydraulics catch up.
        v_des *= max(0.15, 1.0 - abs(err) / 25.0)
        self.swash = self._lever_for_speed(v_des, seen.speed_mps)
        self.out = (left, right, self.swash)
        return self.out

    def _lever_for_speed(self, v_des: float, v_now: float) -> float:
        """The person holds the lever where that speed usually is, and nudges it."""
        s = self.p.swashplate
        span = s.deg_at_100_pct - s.deg_at_0_pct
        deg = s.forward_deadband_deg + (s.deg_at_100_pct - s.forward_deadband_deg) * v_des / s.max_forward_speed_mps
        pct = (deg - s.deg_at_0_pct) / span * 100.0 + 10.0 * (v_des - v_now)
        return float(min(max(pct, 0.0), 100.0))
