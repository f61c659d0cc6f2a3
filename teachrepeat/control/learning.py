"""Passes that learn (``repeat --learn``): a lateral offset of the reference (and, optionally, an articulation
feed-forward) along the path, learned pass to pass.

Where a field has a side slope, a wet patch or a sandy headland, and where a given rover leaves a
given turn, the tracker's error repeats from pass to pass in the same place. The feedback law
answers it each time as if for the first time; this module keeps what it should have added.

Two things can be learned per bin of ``bin_m`` along the path: a lateral offset ``o(s)`` of the
reference (the law is shown the rover ``o`` to the right of where it is, so it steers the rover to
the path moved ``o`` left; ``runtime/learner.py``), and an articulation feed-forward ``u(s)``. The
offset is what the profile learns (``offset_bound_m`` > 0); the feed-forward's ILC (``gain``) is 0
by default and kept for what the offset cannot reach. Why the offset, not the feed-forward:

* The preview tracker has integral action on rows (``integral_gain_1pm2``: 0.02 1/m^2, which
  outweighs the row look-ahead's ``2 / L^2`` = 0.29 1/m^2 after some 14 m of a steady error) and
  learns its crab. Both drive the *estimate's* mean cross-track on a row to 0 whatever is added to
  the articulation: a learned feed-forward is integrated away within the row, and what is left of
  it is a transient at each row's start. What the rover measures with its fixes and the estimate
  does not see (the filter has no side-hill creep: across a 7 degree slope its estimate sits on the
  path and the rover 1-3 cm below it) cannot be taken out that way at all. The reference's offset
  is not integrated away (the integral is of the error *from the offset path*), and on a row its
  steady state is exact: the error with the offset is the error without it plus the offset, so the
  offset that cancels a repeated error is minus that error, with no plant gain to know (the
  articulation law's learning signal has to go through the look-ahead's linearised gain, Eq. 7 and
  the valves' dead band, none of which a rover of the family has exactly).
* It is bounded in metres (``offset_bound_m``, 5 cm: twice the largest repeated row bias seen on
  the learning family's 10 degree fields), and what it can make the law do is the law's own
  answer to a 5 cm error, within the law's own clamps; the feed-forward keeps its own bound.

The offset: a Bayesian average of each bin's error over passes
--------------------------------------------------------------
After pass j, with its measured error ``e_j(s)`` low-passed by ``Q`` (below) and the offset it
drove with ``o_j(s)``, the error it would have had with no offset is ``d_j(s) = e_j(s + lead) -
o_j(s)`` (the offset at s shows in the error ``lead_m`` on; on a row the lead does not matter).
Per bin the memory keeps a running mean ``m`` of ``d`` over passes, weighed up to
``window_passes`` passes (an exponentially weighted mean once the window is full: forget slow),
and the passes' spread ``S`` about it. One pass's spread about what repeats is estimated as
``sigma^2 = (noise_sd^2 + w S) / w`` (the prior ``noise_sd_m`` weighed as one pass beside the
passes' own sum of squares, ``w`` passes), the mean's variance is ``sigma^2 / w``, and the offset
is the mean shrunk by how far it stands out of ``k`` standard errors of it (the empirical-Bayes
posterior mean of a zero-mean prior, or positive-part James-Stein)::

    o_{j+1}(s) = clip( Q * ( -m(s) max(0, 1 - k^2 (sigma^2 / w) / m(s)^2) ), +-offset_bound_m )
    k^2 = 1 + (first_pass_se^2 - 1) clip(2 - w, 0, 1)      first_pass_se^2 after one pass, 1 from the second on

* Why an average, not a gain: the plain ILC ``o_{j+1} = o_j - e_j`` with gain 1 removes a steady
  error in one pass but feeds each pass's noise into the next: the error after it is ``n_{j+1} -
  n_j``, twice the noise's variance (bench/results/learning.md: a flat field's rows worse, and 9 of
  12 fields with some pass worse than their first). The mean of w passes leaves ``n_{j+1} -
  mean(n)``: ``1 + 1/w`` of it, and falls with every pass. A gain < 1 or a dead zone buys the same
  robustness by learning less and later; a pass-to-pass sign gate (the feed-forward's ``agree``)
  halves what is learned and waits for pass 3.
* Why the shrink, not a dead zone: what stands out of the passes' own spread is learned whole,
  however small (the last centimetre of a slope's bias, which a 1 cm dead zone never took); what
  does not (a rover's row limit cycle of another phase every pass, the GNSS noise) averages to
  about 0 and is shrunk to nothing. After one pass the spread is the prior's alone, ``noise_sd_m``
  1.5 cm: the flat nominal fields' rows MAE of 0.011-0.015 m is the mean |error| of a spread of
  about 1.4-1.9 cm (a Gaussian's mean |x| is 0.8 sigma; the plain passes' own per-bin spread of the
  low-passed fixes on the rows is 1.3-1.4 cm, flat or sloped).
* ``first_pass_se``, 2: after one pass the mean is one sample and its spread is the prior's alone:
  nothing has shown yet whether what it saw repeats, and a slow-valved rover's row limit cycle
  (3-4 cm peaks, another phase every pass) stands out of one standard error as often as a slope
  does. So one pass must stand out of two: a 3 cm error moves the reference 1.67 cm (5/9 of it),
  a turn end's 6 cm 4.5 cm, a 2 cm one not at all; from the second pass the passes' own spread
  weighs in and one standard error is asked (linearly between for a forgotten bin's fractional
  weight). Asked one from the first pass (learn2), the flat nominal fields' pass 2 was 13 % worse
  than plain (3 seeds, 4 routes; route-03 24 %), which was all of their passes 2-6's excess
  (passes 3-6 within 1 %): the law fed pass 1's limit cycle into pass 2. Asked two, pass 2 is
  1.5 % better than plain, passes 2-6 of the worst route 1.031 x plain; 1.5 gave 1.045 x (bench
  slices of branch learn3). Weighing the prior ``noise_sd_m`` as two passes instead would not
  have changed pass 2 at all: after one pass the passes' own spread is 0 by construction, so
  ``sigma^2`` is the prior's whatever its weight.
* Forgetting: where the offset acted (``|o| >= acted_m``) and the pass's low-passed |error| is worse
  than the pass before's there by more than ``worse_margin_m``, the offset, the mean and its weight
  are multiplied by ``forget_share`` instead of learning (a correction that made things worse is
  taken back, and the evidence for it is doubted as much); ``decay`` shrinks every mean a little
  each pass, and the window lets a disturbance that has gone fade within a few passes.
* Only what the pass drove is updated, as for the feed-forward (below).

The feed-forward (``gain`` > 0): iterative learning control (ILC) in the path's arc length
--------------------------------------------------------------------------------------------
The memory holds one articulation feed-forward ``u(s)`` per bin of ``bin_m`` along the path, added to
whatever the tracking law asks for at the rover's projection ``s`` (``TrackInput.feed_forward_rad``).
After pass j, with its measured cross-track error ``e_j(s)`` (positive left; the rover's own RTK
fixed fixes carried to the reference point, ``runtime/learner.py`` says why not the filter's
estimate; never the simulator's truth) binned along s and low-passed by ``Q``::

    p_j(s)    = e_j(s) + L de_j/ds                   the error L ahead, as the law's feedback sees it
    r_j(s)    = agree(p_j(s), p_{j-1}(s))            the part two passes running agree on
    du_j(s)   = gain * A( -2 shrink(r_j(s + lead), dead_zone) / L^2 )
    u_{j+1}   = clip( Q * ( (1 - decay) u_j + du_j ), +-bound )          where the pass drove
    u_{j+1}   = forget_share * u_j                                          where it acted and got worse

* ``A(kappa)`` is the articulation that turns the front axle on curvature ``kappa`` (Eq. 7 inverted,
  ``pursuit.articulation_for_front_curvature_rad``), and ``-2 p / L^2 = -2 e / L^2 - 2 (de/ds) / L`` is
  the linearised pure pursuit's curvature about the path tangent with look-ahead ``L`` (the preview
  tracker's own row feedback, class docstring 4): the learning signal is "the correction the error
  called for", in the same units and with the same sign as the feed-forward it updates. That is a
  PD-type ILC (Kapania and Gerdes' on a race car used lateral and heading error the same way); the
  slope term is the derivative term, without which a pure P-type ILC on a double integrator
  (articulation to curvature to heading to cross-track) oscillates from pass to pass. The slope is
  the measured track's own, ``de/ds``, not the estimated heading's error: the heading carries each
  compass's bias, learned afresh by every pass's filter, which does not repeat; the track does.
* ``agree``: only what repeats is learned. ``agree(a, b)`` is ``sign(a) min(|a|, |b|)`` where the two
  have the same sign, else 0: the smaller of this pass's error and the last pass's where they point
  the same way. A rover's row limit cycle (the valves' dead band, 3-4 cm peaks on a slow-valved rover
  of the family, 8-10 m long) has another phase every pass; learned, it is only a new disturbance
  fed in (bench/results/learning.md: the plain ILC made such rows worse pass by pass). A slope, a
  patch or a turn's exit points the same way every pass and passes the gate whole. The price: the
  first pass only records its error, and the first correction is driven by the third pass.
* ``shrink``: a dead zone, ``sign(r) max(|r| - dead_zone_m, 0)``: what agrees by chance of a flat
  field's centimetre of GNSS noise and dead band is not learned either.
* ``lead``: the correction at s is learned from the error a little further on, at ``s + lead_m``:
  a feed-forward acts on the cross-track error only after the valves' delay, the joint's swing and
  the distance the heading needs to turn (the rover's response lag, in metres of path), so it must
  be applied where it acts, before the place the error showed.
* ``Q``: a zero-phase Gaussian low-pass along s (1-sigma ``q_filter_m``), normalised over the bins
  the pass drove. The ILC's robustness filter: what repeats from pass to pass is slow in s (a slope,
  a patch metres across, a turn's exit); what is faster is noise, the limit cycle of the valves'
  dead band and the GNSS error, which learned would only be fed back as a new disturbance.
* ``gain`` < 1: the learning gain. Each pass takes a share of the correction; the rest of the error
  is the next pass's to learn (the loop with the feedback law in it is not known exactly, and a
  gain of 1 on a plant that answers with more than the model's gain overshoots).
* ``bound``: ``|u| <= bound_share * [rover] max_articulation_deg`` everywhere and always (the clip is
  the last step), so the memory can never take more than that share of the hinge from the feedback
  law, whatever the passes taught it.
* Forgetting, two ways ("learn fast, forget slow", McKinnon and Schoellig 2018, in spirit):
  ``decay`` shrinks the whole memory a little every pass, so a disturbance that has gone (the patch
  dried) fades; and where the memory acted (``|u| >= acted_deg``) and this pass's low-passed
  |cross-track| is worse than the pass before's there by more than ``worse_margin_m``, that part is
  *not* learned from: it shrinks by ``forget_share`` instead. A correction that made things worse
  is taken back before it is built on.
* Only what the pass drove is updated. A pass stopped early updates the bins it drove up to
  ``lead_m + 2 q_filter_m`` before where it stopped (the error there is the stop's, and its lead
  looks past the end of what was seen); the rest of the memory is kept as it was. A stopped pass
  is still evidence of where it drove, and throwing it away would make a field with one bad
  headland never learn the rest.

``Q``, the bins driven and a stopped pass's end are the offset's too.

Speed is never learned here: a learned pass drives at the speed any pass drives at (``--speed``
and the law's own limits), so learning cannot make the rover faster.

Pure: no I/O, no clock (the memory's file is ``teachrepeat/learnio.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from teachrepeat.control.pursuit import articulation_for_front_curvature_rad_many
from teachrepeat.errors import ValueRefused
from teachrepeat.keys import key


@dataclass(frozen=True)
class LearnParams:
    """``[learn]``: the learning law of ``repeat --learn`` (module docstring)."""

    gain: float = key(0.0, "articulation feed-forward ILC: the share of the correction a pass's error called for that the memory takes each pass, fraction (0: none, the offset learns instead: control/learning.py says why)", 0.0, 1.0)
    q_filter_m: float = key(1.0, "Q-filter: the memory is low-passed along the path by a Gaussian of this 1-sigma, m (what repeats is slow in s; the valves' limit cycle and GNSS noise are not)", 0.05, 20.0)
    lookahead_m: float = key(2.64, "L of the learning law's error-to-curvature map, kappa = -2 e / L^2 - 2 sin(theta) / L, m (the preview tracker's row look-ahead)", 0.5, 20.0)
    dead_zone_m: float = key(0.01, "errors (the cross-track L ahead, low-passed) up to this are not learned from: a flat field's valve dead band and GNSS noise, which do not repeat, m", 0.0, 0.5)
    lead_m: float = key(1.0, "the correction at s is learned from the error at s + lead_m: the rover's response lag (valve delay, the joint's swing, the heading turning) in metres of path, m", 0.0, 10.0)
    bound_share: float = key(0.15, "largest learned articulation either way, share of [rover] max_articulation_deg, fraction", 0.0, 0.5)
    bin_m: float = key(0.25, "the memory's spacing along the path, m", 0.05, 5.0)
    decay: float = key(0.02, "each pass the whole memory is multiplied by 1 - decay before it learns (forget slow: a disturbance gone fades), fraction", 0.0, 0.5)
    forget_share: float = key(0.5, "where the memory acted and the pass got worse there, the memory is multiplied by this instead of learning, fraction", 0.0, 1.0)
    acted_deg: float = key(0.2, "the memory acted where its articulation was at least this, degrees", 0.0, 10.0)
    worse_margin_m: float = key(0.005, "a pass got worse where its low-passed |cross-track| exceeds the pass before's by more than this, m", 0.0, 1.0)
    offset_bound_m: float = key(0.05, "largest learned lateral offset of the reference either way, m (0: no offset learned)", 0.0, 0.5)
    window_passes: float = key(4.0, "the offset's running mean of the error weighs at most this many passes (forget slow: an older pass counts 1 - 1/window less each pass), passes", 1.0, 100.0)
    noise_sd_m: float = key(0.015, "prior 1-sigma of one pass's low-passed error about what repeats, weighed as one pass beside what the passes show of it, m", 0.0005, 0.5)
    acted_m: float = key(0.005, "the offset acted where it was at least this, m", 0.0, 0.5)
    first_pass_se: float = key(2.0, "after one pass (weight 1) the offset learns a bin's mean only as far as it stands out of this many standard errors (the prior's alone: nothing has shown yet whether it repeats); one from the second pass on (weight 2), linearly between, 1-sigma multiples", 1.0, 10.0)
    worse_spread: float = key(2.0, "where the offset acted, a pass got worse only where its low-passed |cross-track| exceeds the pass before's by worse_margin_m and this many times one pass's spread there (what the passes have shown of it, the prior noise_sd_m as one pass), 1-sigma multiples", 0.0, 10.0)

    def text(self) -> str:
        """Every parameter as TOML writes it, ``key = value, ...`` (the memory's and the run log's header)."""
        return ", ".join(f"{f.name} = {getattr(self, f.name)!r}" for f in fields(self))


@dataclass(frozen=True)
class Memory:
    """The learned feed-forward along one path, one bin each ``bin_m``.

    Attributes
    ----------
    s_m : each bin's centre's arc length, m (``(i + 0.5) * bin_m``).
    articulation_rad : the feed-forward learned there, rad, positive left.
    error_m : the last learned pass's low-passed cross-track error there, m, positive left (NaN: no pass drove it yet).
    passes : how many passes it has learned from.
    """

    s_m: np.ndarray
    articulation_rad: np.ndarray
    error_m: np.ndarray
    passes: int = 0
    offset_m: np.ndarray | None = None
    disturbance_m: np.ndarray | None = None
    spread_m2: np.ndarray | None = None
    weight: np.ndarray | None = None

    def __post_init__(self) -> None:
        # The offset's statistics start empty (a memory written before them, or built by hand, has none).
        n = len(self.s_m)
        for name, fill in (("offset_m", 0.0), ("disturbance_m", 0.0), ("spread_m2", 0.0), ("weight", 0.0)):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.full(n, fill))

    @property
    def bin_m(self) -> float:
        return float(self.s_m[1] - self.s_m[0]) if len(self.s_m) > 1 else float(2.0 * self.s_m[0])

    def at(self, s_m: float) -> float:
        """The feed-forward at arc length ``s_m``, rad (interpolated; the ends' outside the path)."""
        if not self.passes:
            return 0.0
        return float(np.interp(s_m, self.s_m, self.articulation_rad))

    def offset_at(self, s_m: float) -> float:
        """The reference's learned lateral offset at arc length ``s_m``, m, positive left (interpolated)."""
        if not self.passes:
            return 0.0
        return float(np.interp(s_m, self.s_m, self.offset_m))


def empty_memory(length_m: float, bin_m: float) -> Memory:
    """A memory that has learned nothing, for a path ``length_m`` long."""
    if not (math.isfinite(length_m) and length_m > 0 and bin_m > 0):
        raise ValueRefused(f"a memory needs a path longer than 0 m and bins wider than 0 m, got {length_m} and {bin_m}")
    n = max(1, int(math.ceil(length_m / bin_m)))
    s = (np.arange(n) + 0.5) * bin_m
    return Memory(s, np.zeros(n), np.full(n, math.nan), 0)


@dataclass(frozen=True)
class PassErrors:
    """What a pass measured of its own error (``runtime/learner.py`` collects it from each ``Tick``'s new fix).

    Attributes
    ----------
    s_m : each sample's projection on the path, m.
    cross_track_m : its cross-track error, m, positive left of the path.
    stopped_at_m : where a pass stopped early was (the last s it drove), m; None: it reached the end.
    """

    s_m: np.ndarray
    cross_track_m: np.ndarray
    stopped_at_m: float | None = None


@dataclass(frozen=True)
class Update:
    """What one pass changed in the memory (for the summary and the tests)."""

    memory: Memory
    learned_bins: int  # bins this pass learned from
    forgotten_bins: int  # bins where the memory acted, the pass got worse, and the memory shrank
    largest_rad: float  # the largest |feed-forward| now, rad
    bound_rad: float  # the bound it is held within, rad
    largest_offset_m: float = 0.0  # the largest |offset| now, m


def bound_rad(params: LearnParams, max_articulation_rad: float) -> float:
    """The largest feed-forward the memory may hold either way, rad."""
    return params.bound_share * max_articulation_rad


def binned(memory: Memory, errors: PassErrors) -> tuple[np.ndarray, np.ndarray]:
    """The pass's cross-track error averaged per bin, m (NaN where not driven), and the driven mask."""
    n, w = len(memory.s_m), memory.bin_m
    idx = np.floor(np.asarray(errors.s_m, dtype=float) / w).astype(int)
    ok = (idx >= 0) & (idx < n) & np.isfinite(errors.cross_track_m)
    idx = idx[ok]
    count = np.bincount(idx, minlength=n).astype(float)
    e = np.bincount(idx, weights=np.asarray(errors.cross_track_m, dtype=float)[ok], minlength=n)
    driven = count > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(driven, e / count, math.nan), driven


def q_filter(values: np.ndarray, valid: np.ndarray, sigma_bins: float) -> np.ndarray:
    """Zero-phase Gaussian low-pass of ``values`` over the ``valid`` bins (normalised convolution).

    Each output is the Gaussian-weighted mean of the valid bins near it, so an edge of what was
    driven is not pulled towards 0 by the bins beyond it; an output with no valid bin within
    3 sigma is NaN.
    """
    x = np.where(valid, values, 0.0)
    wts = valid.astype(float)
    if sigma_bins <= 0.0:
        return np.where(valid, values, math.nan)
    half = int(math.ceil(3.0 * sigma_bins))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma_bins) ** 2)
    num = np.convolve(x, k, mode="full")[half:half + len(x)]
    den = np.convolve(wts, k, mode="full")[half:half + len(x)]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 1e-9, num / np.maximum(den, 1e-300), math.nan)


def shrink(x: np.ndarray, dead_zone: float) -> np.ndarray:
    """``sign(x) max(|x| - dead_zone, 0)``: what is beyond the dead zone."""
    return np.sign(x) * np.maximum(np.abs(x) - dead_zone, 0.0)


def ahead_error_m(e_m: np.ndarray, bin_m: float, lookahead_m: float) -> np.ndarray:
    """The error ``L`` ahead as the law's linear feedback sees it, ``e + L de/ds``, m (NaN where ``e`` is, or a
    neighbour the slope needs is)."""
    if len(e_m) < 2:
        return np.where(np.isfinite(e_m), e_m, math.nan)
    slope = np.gradient(e_m, bin_m)  # NaN beside a NaN: a slope needs what it is taken over
    return e_m + lookahead_m * slope


def agree(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``sign(a) min(|a|, |b|)`` where ``a`` and ``b`` have the same sign, else 0 (and 0 where either is NaN)."""
    same = np.isfinite(a) & np.isfinite(b) & (np.sign(a) == np.sign(b))
    return np.where(same, np.sign(np.nan_to_num(a)) * np.minimum(np.abs(np.nan_to_num(a)), np.abs(np.nan_to_num(b))), 0.0)


def correction_rad(ahead_error_m: np.ndarray, lookahead_m: float, l1_m: float, l2_m: float) -> np.ndarray:
    """The articulation the error ``L`` ahead calls for: the linearised pure pursuit's curvature
    ``-2 p / L^2``, turned into articulation (Eq. 7 inverted), rad."""
    return articulation_for_front_curvature_rad_many(-2.0 * ahead_error_m / (lookahead_m * lookahead_m), l1_m, l2_m)


def learn(memory: Memory, errors: PassErrors, params: LearnParams, l1_m: float, l2_m: float,
          max_articulation_rad: float) -> Update:
    """The memory after one more pass (module docstring): learn where it drove, forget where it got worse.

    Parameters
    ----------
    memory : the memory the pass drove with.
    errors : what the pass knew of its error along s (:class:`PassErrors`).
    params : ``[learn]``.
    l1_m, l2_m : hinge to front and rear axle, m.
    max_articulation_rad : the hinge's stop, rad (the bound is a share of it).
    """
    w = memory.bin_m
    sigma = params.q_filter_m / w
    e, driven = binned(memory, errors)
    if errors.stopped_at_m is not None:
        # Stopped early: the last metres are the stop's (module docstring), not the field's.
        # (The lead is taken off below: a bin learns only if the bin lead_m ahead was driven too.)
        driven &= memory.s_m + 0.5 * w <= errors.stopped_at_m - 2.0 * params.q_filter_m
    # The error the pass saw, smoothed as the memory is: both the learning signal and the forgetting test.
    e_lp = q_filter(e, driven, sigma)
    p = ahead_error_m(e_lp, w, params.lookahead_m)
    before = memory.error_m
    r = agree(p, ahead_error_m(before, w, params.lookahead_m))
    shift = int(round(params.lead_m / w))
    n = len(memory.s_m)
    ahead = np.minimum(np.arange(n) + shift, n - 1)
    r_ahead = r[ahead]
    learnable = driven & driven[ahead] & np.isfinite(p[ahead])
    du = np.where(learnable, params.gain * correction_rad(shrink(np.nan_to_num(r_ahead), params.dead_zone_m),
                                                          params.lookahead_m, l1_m, l2_m), 0.0)
    u = memory.articulation_rad
    acted = np.abs(u) >= math.radians(params.acted_deg)
    worse = learnable & acted & np.isfinite(before) & (np.abs(e_lp) > np.abs(before) + params.worse_margin_m)
    proposed = np.where(worse, params.forget_share * u, (1.0 - params.decay) * u + du)
    smoothed = q_filter(proposed, learnable, sigma)
    # The shrink is not smoothed back up by the learning beside it: a worse place takes the smaller of the two.
    smoothed = np.where(worse, np.sign(u) * np.minimum(np.abs(np.nan_to_num(smoothed)), np.abs(proposed)), smoothed)
    bound = bound_rad(params, max_articulation_rad)
    new_u = np.clip(np.where(learnable & np.isfinite(smoothed), smoothed, u), -bound, bound)
    new_err = np.where(driven & np.isfinite(e_lp), e_lp, before)
    off = learn_offset(memory, e_lp, driven, params)
    out = Memory(memory.s_m, new_u, new_err, memory.passes + 1, *off.arrays)
    return Update(out, int((learnable | off.learned).sum()), int((worse | off.worse).sum()),
                  float(np.max(np.abs(new_u))) if n else 0.0, bound,
                  float(np.max(np.abs(off.arrays[0]))) if n else 0.0)


@dataclass(frozen=True)
class OffsetUpdate:
    """What one pass changed of the offset (:func:`learn_offset`)."""

    arrays: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # offset_m, disturbance_m, spread_m2, weight
    learned: np.ndarray  # the bins it learned
    worse: np.ndarray  # the bins where the offset acted, the pass got worse, and it shrank


def learn_offset(memory: Memory, e_lp: np.ndarray, driven: np.ndarray, params: LearnParams) -> OffsetUpdate:
    """The reference's lateral offset after one more pass (module docstring, "the offset").

    Parameters
    ----------
    memory : the memory the pass drove with.
    e_lp : the pass's error per bin, low-passed by ``Q`` (NaN where not driven), m.
    driven : the bins it may learn from (a stopped pass's last metres already taken off).
    params : ``[learn]``.
    """
    n = len(memory.s_m)
    o = memory.offset_m
    if params.offset_bound_m <= 0.0 or not n:
        none = np.zeros(n, dtype=bool)
        return OffsetUpdate((o, memory.disturbance_m, memory.spread_m2, memory.weight), none, none)
    w = memory.bin_m
    ahead = np.minimum(np.arange(n) + int(round(params.lead_m / w)), n - 1)
    ok = driven & driven[ahead] & np.isfinite(e_lp[ahead])
    # The error the pass would have had with no offset: the offset at s shows in the error lead_m on.
    d = np.where(ok, np.nan_to_num(e_lp[ahead]) - o, 0.0)
    mean0 = (1.0 - params.decay) * memory.disturbance_m
    wt0, var0 = memory.weight, memory.spread_m2
    wt = np.minimum(wt0 + 1.0, params.window_passes)
    alpha = 1.0 / wt
    dev = d - mean0
    mean = mean0 + alpha * dev
    var = (1.0 - alpha) * (var0 + alpha * dev * dev)  # the passes' weighted spread about their mean (biased), m^2
    # One pass's spread about what repeats: the prior's, weighed as one pass, beside the passes' own.
    sigma2 = (params.noise_sd_m ** 2 + wt * var) / wt  # (nu0 s0^2 + sum of squares) / (nu0 + w - 1), nu0 = 1
    var_mean = sigma2 / wt
    # One pass alone is one sample: how far it stands out must be judged on the prior alone, so more is asked of it.
    k2 = 1.0 + (params.first_pass_se ** 2 - 1.0) * np.clip(2.0 - wt, 0.0, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        keep = np.where(mean != 0.0, np.maximum(0.0, 1.0 - k2 * var_mean / (mean * mean)), 0.0)
    target = -mean * keep
    before = memory.error_m
    acted = np.abs(o) >= params.acted_m
    # Worse beyond what a pass spreads by there: a single pass's error is not evidence against the memory
    # unless it stands out of the passes' own spread (the spread known before this pass).
    sigma0 = np.sqrt((params.noise_sd_m ** 2 + wt0 * var0) / np.maximum(wt0, 1.0))
    margin = params.worse_margin_m + params.worse_spread * sigma0
    worse = ok & acted & np.isfinite(before) & (np.abs(e_lp) > np.abs(before) + margin)
    proposed = np.where(worse, params.forget_share * o, target)
    smoothed = q_filter(proposed, ok, params.q_filter_m / w)
    smoothed = np.where(worse, np.sign(o) * np.minimum(np.abs(np.nan_to_num(smoothed)), np.abs(proposed)), smoothed)
    new_o = np.clip(np.where(ok & np.isfinite(smoothed), smoothed, o), -params.offset_bound_m, params.offset_bound_m)
    # Where it got worse the evidence is doubted as much as the offset is taken back.
    new_mean = np.where(ok, np.where(worse, params.forget_share * mean0, mean), memory.disturbance_m)
    new_wt = np.where(ok, np.where(worse, params.forget_share * wt0, wt), wt0)
    new_var = np.where(ok & ~worse, var, var0)
    return OffsetUpdate((new_o, new_mean, new_var, new_wt), ok, worse)
