"""Early decisions: a run ends as soon as the outcome of its full length is decided (``early_stop``).

The outcome of a run is its rule's tail test (cosim/classify.py, cosim/tracking.py): over the last
20 % of a run of N samples, the largest value of the envelope over the last 10 % (a2) against that
over the 10 % before (a1), the sign changes of the switching signal, and fixed floors.  This module
applies the same test, while the run goes, to the *virtual tail*: the latest 0.2 N samples (in whole
windows), and decides when that verdict can only stay what it is until sample N:

* the envelope of a loop that is steady or grows or decays geometrically gives the same a2 / a1 over
  any two adjacent spans of the same length, and a steady switching gives the same sign changes per
  sample, so the virtual tail shows what the tail will show (no extrapolation of a rate over time,
  which would multiply its error);
* every figure must clear its threshold by a margin: a ratio must lie half-way (in log) between its
  threshold and the steady ratio 1 or beyond, a count or an amplitude a factor ``MARGIN`` past its
  threshold.  What lies between is not decided: the run goes on, and its tail decides as always.

Per window of ``W`` samples the judge hands over (``Decider.window``) the growth envelope (|s| of
our controller, |e| of any other), the switching signals' envelopes and sign changes (s1, s2; the
torque increments of any other) and the switching floor.  The decisions, in order:

* ``growth`` (diverged): a2 / a1 of the growth envelope >= GROWTH^(3/2), growing in every window of
  the last half, above the growth floor (phi; E_FLOOR) and, for our controller, outside the layer;
* ``switching`` (chattering): the sign changes, at the virtual tail's rate over the tail's length, at
  least MARGIN x the count the tail test asks for; a2 / a1 of the switching envelope within
  [DECAY_RATIO^(1/2), GROWTH^(1/2)] (steady), and a2 at least MARGIN x the floor, also at the end of
  the run if it keeps that ratio; the growth envelope steady as well;
* converged, the tail test's chattering and divergence both excluded, inside the layer (our
  controller: |s| < phi, where the slow-oscillation test cannot apply), not growing:
  ``floor``: a2 <= floor / MARGIN; ``decay``: a2 / a1 <= DECAY_RATIO^(3/2), in the whole virtual tail
  and in its latest window; ``smooth``: sign changes at most the tail's count / MARGIN.

Where nothing decides, the run reaches its stop time and the tail test decides (``tail``).  The
thresholds and their basis are in docs/benchmarks.md ("Early decisions").
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence

from scara_cosim.cosim import classify

# the shortest window: the fewest samples in which a switching at the slowest rate the tail test calls
# chattering (MIN_SIGN_RATE) shows MIN_SIGN_CHANGES sign changes: 100
W = math.ceil(classify.MIN_SIGN_CHANGES / classify.MIN_SIGN_RATE)
HALF_WINDOWS = 4            # a longer run's windows are longer: about this many in each half of its tail
MARGIN = 2.0                                                 # counts and amplitudes against their thresholds
DECAY_DECIDED = classify.DECAY_RATIO ** 1.5                 # a2 / a1 at most this: decaying (0.354)
GROWTH_DECIDED = classify.GROWTH ** 1.5                     # a2 / a1 at least this: growing (5.20)
STEADY = (classify.DECAY_RATIO ** 0.5, classify.GROWTH ** 0.5)   # a2 / a1 within: steady (0.707, 1.73)
REASONS = ("growth", "switching", "floor", "decay", "smooth")
OUTCOME_OF = {"growth": "diverged", "switching": "chattering", "floor": "converged", "decay": "converged",
              "smooth": "converged"}


def thresholds() -> Dict[str, float]:
    """The rule's constants, for summary.json."""
    return {"window_samples_min": W, "half_tail_windows": HALF_WINDOWS, "margin": MARGIN,
            "decay_decided": DECAY_DECIDED, "growth_decided": GROWTH_DECIDED, "steady_low": STEADY[0],
            "steady_high": STEADY[1]}


@dataclass
class Decision:
    """What decided a run early: the reason (``REASONS``), its outcome, the sample and the figures."""

    reason: str
    outcome: str
    window: int                        # windows seen when it was decided
    figures: Dict[str, Any] = field(default_factory=dict)


class Decider:
    """The rule over the windows of one run of ``n`` samples of ``Ts`` [s] (module docstring).

    ``omega`` [rad/s]: the reference's frequency (the tail test's count scales with it); ``growth_floor``:
    the growth envelope's floor (phi [rad/s], or tracking.E_FLOOR [rad]); ``layer``: our controller's
    boundary layer phi [rad/s] (None for another controller); ``bound``: the growth signal's bound."""

    def __init__(self, n: int, Ts: float, omega: float, growth_floor: float, layer: Optional[float],
                 bound: float, tail_n: Optional[int] = None):
        self.n, self.Ts, self.omega = n, Ts, abs(omega)
        self.growth_floor, self.layer, self.bound = growth_floor, layer, bound
        h = 0.1 * n                                   # samples in each half of the tail
        # the virtual tail: the last 20 % of ``tail_n`` samples (default n), in whole windows; a ratio
        # over one of its halves is raised to the power h / (its samples) to be one over h
        tail_n = n if tail_n is None else min(n, int(tail_n))
        self.W = window_samples(tail_n)               # samples per window
        self.L = max(1, round(0.1 * tail_n / self.W))  # windows in each half of the virtual tail
        self.e = h / (self.L * self.W)
        self.h = h
        # growth is measured over halves of the tail itself (h), never extrapolated from shorter ones
        self.Lg = max(self.L, round(h / self.W))
        tail = 0.2 * n
        # the sign changes the tail test asks for over the tail (classify.classify)
        self.c_thr = max(classify.MIN_SIGN_CHANGES, classify.MIN_SIGN_RATE * tail,
                         classify.REF_FACTOR * self.omega / math.pi * tail * Ts)
        self.c_scale = tail / (2 * self.L * self.W)   # virtual tail's count -> the tail's, at the same rate
        self.grow: List[float] = []
        self.amps: List[List[float]] = []
        self.changes: List[List[int]] = []
        self.floor = 0.0
        self.decision: Optional[Decision] = None
        # a run too short to be decided before its end (the virtual tail holds at least two windows)
        self.enabled = 2 * self.L * self.W < n

    def start_of(self, window: int) -> float:
        """Time [s] of the first sample of window ``window`` (0: the run's start)."""
        return window * self.W * self.Ts

    def window(self, grow: float, amps: Sequence[float], changes: Sequence[int], floor: float) -> Optional[Decision]:
        """One more window's figures: growth envelope, switching envelopes and sign changes (one per
        switching signal) and the switching floor now; the decision, once there is one."""
        self.grow.append(grow)
        if not self.amps:
            self.amps = [[] for _ in amps]
            self.changes = [[] for _ in changes]
        for a, x in zip(self.amps, amps):
            a.append(x)
        for c, x in zip(self.changes, changes):
            c.append(x)
        self.floor = floor
        if self.decision is None and self.enabled and len(self.grow) >= 2 * self.L:
            self.decision = self._decide()
        return self.decision

    def _decide(self) -> Optional[Decision]:
        L, e = self.L, self.e
        k = len(self.grow)
        g = self.grow[-2 * L:]
        g1, g2 = max(g[:L]), max(g[L:])
        rg = _ratio(g2, g1, e)
        counts = [sum(c[-2 * L:]) for c in self.changes]
        j = max(range(len(counts)), key=lambda i: counts[i])
        # the switching signal's sign changes in each half of the virtual tail, at their rate over the tail
        c1, c2 = (sum(self.changes[j][-2 * L:-L]) * 2 * self.c_scale, sum(self.changes[j][-L:]) * 2 * self.c_scale)
        a = self.amps[j][-2 * L:]
        a1, a2 = max(a[:L]), max(a[L:])
        ra = _ratio(a2, a1, e)
        count = counts[j] * self.c_scale
        layer = self.layer
        halves_left = max(0.0, (self.n - k * self.W) / self.h)
        fig = {"t": k * self.W * self.Ts, "a1": a1, "a2": a2, "ratio": ra, "growth_ratio": rg, "g2": g2,
               "sign_changes_per_tail": count, "sign_changes_needed": self.c_thr, "floor": self.floor,
               "half_windows": L}
        # diverged: sustained growth over the last two halves of the tail and the half before them (so that
        # a growth that ends in a jump to a large limit cycle is not taken for it), growing in every window
        # of the last half, above the growth floor (and outside our layer)
        Lg = self.Lg
        if k >= 3 * Lg:
            G = self.grow[-3 * Lg:]
            h0, h1, h2 = max(G[:Lg]), max(G[Lg:2 * Lg]), max(G[2 * Lg:])
            eg = self.h / (Lg * self.W)
            if (_ratio(h2, h1, eg) >= GROWTH_DECIDED and _ratio(h1, h0, eg) >= GROWTH_DECIDED
                    and h2 > self.growth_floor and all(y > x for x, y in zip(G[2 * Lg - 1:], G[2 * Lg:]))
                    and (layer is None or min(G[2 * Lg:]) > layer)):
                fig.update(growth_ratio=_ratio(h2, h1, eg), g2=h2, half_windows=Lg)
                return Decision("growth", "diverged", k, fig)
        # no other decision while the growth envelope could still reach the bound by the end of the run
        # growing at the most that still looks steady (STEADY's upper edge per half-tail)
        if rg > STEADY[1] or g2 * STEADY[1] ** halves_left >= self.bound:
            return None
        # chattering: switching at a steady amplitude above the floor, now and at the end
        if (min(c1, c2) >= MARGIN * self.c_thr and STEADY[0] <= ra <= STEADY[1] and STEADY[0] <= rg
                and a2 >= MARGIN * self.floor and a2 * min(1.0, ra) ** halves_left >= MARGIN * self.floor):
            return Decision("switching", "chattering", k, fig)
        # converged: not growing (the latest half of the virtual tail no higher than its first half, nor its
        # latest quarter than the one before), with evidence past the run's first transient: for our
        # controller those latest quarters inside the layer (past the reaching phase), for another the
        # latest half no higher than the half-tail before the virtual tail either; then below the floor,
        # or decaying, or smooth
        m = (L + 1) // 2
        if layer is None and k < 3 * L or layer is not None and not max(self.grow[-2 * m:]) < layer:
            return None
        recent = _ratio(max(a[-m:]), max(a[-2 * m:-m]), self.h / (m * self.W))
        a0 = max(self.amps[j][-3 * L:-2 * L]) if k >= 3 * L else math.inf
        if ra > 1.0 or recent > 1.0 or (layer is None and a2 > a0):
            return None
        fig["recent_ratio"] = recent
        if a2 <= self.floor / MARGIN:
            return Decision("floor", "converged", k, fig)
        # decaying: over the virtual tail, over its latest half, and over the half-tail before it (a
        # geometric decay shows the same ratio in each; the fall of a transient to a steady response does
        # not), all of it inside the layer
        if (ra <= DECAY_DECIDED and recent <= DECAY_DECIDED and k >= 3 * L and _ratio(a1, a0, e) <= DECAY_DECIDED
                and (layer is None or max(self.grow[-3 * L:]) < layer)):
            return Decision("decay", "converged", k, fig)
        if max(c1, c2) <= self.c_thr / MARGIN and (layer is None or g2 < layer / MARGIN):
            return Decision("smooth", "converged", k, fig)
        return None


def window_samples(n: int) -> int:
    """Samples per window of a run of ``n`` samples: W, or a multiple of W such that each half of the
    tail (0.1 n) holds about HALF_WINDOWS windows (the rule's cost per sample falls as the run grows)."""
    return W * max(1, int(0.1 * n // (HALF_WINDOWS * W)))


def _ratio(num: float, den: float, exponent: float) -> float:
    """(num / den) ** exponent, with 0 / 0 = 1 and x / 0 = inf (and no overflow: at most e^700)."""
    if den > 0.0:
        return math.exp(min(700.0, exponent * (math.log(num) - math.log(den)))) if num > 0.0 else 0.0
    return 1.0 if num == 0.0 else math.inf


def describe(d: Decision) -> str:
    """One line: why the run was decided early."""
    f = d.figures
    return {"growth": f"sustained growth: a2/a1 = {f['growth_ratio']:.3g} >= {GROWTH_DECIDED:.3g}",
            "switching": f"steady switching: {f['sign_changes_per_tail']:.3g} sign changes per tail "
                         f"(>= {MARGIN:g} x {f['sign_changes_needed']:.3g}), a2/a1 = {f['ratio']:.3g}",
            "floor": f"below the floor: a2 = {f['a2']:.3g} <= {f['floor']:.3g} / {MARGIN:g}",
            "decay": f"decaying: a2/a1 = {f['ratio']:.3g} <= {DECAY_DECIDED:.3g}",
            "smooth": f"steady, not switching: {f['sign_changes_per_tail']:.3g} sign changes per tail "
                      f"(<= {f['sign_changes_needed']:.3g} / {MARGIN:g})"}[d.reason]


def as_dict(d: Optional[Decision]) -> Dict[str, Any]:
    """summary.json's ``early_stop`` entry."""
    if d is None:
        return {"decided_by": "tail", "thresholds": thresholds()}
    return {"decided_by": d.reason, "t_decided": d.figures["t"], "why": describe(d), "figures": dict(d.figures),
            "thresholds": thresholds()}
