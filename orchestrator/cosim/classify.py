"""The outcome of a run: "converged", "chattering" or "diverged" (one classifier for run, reproduce, sweep).

Thresholds (also written into every summary.json):

* diverged: |q1| or |q2| >= Q_BOUND rad, or |s1| or |s2| >= S_BOUND rad/s, or a
  non-finite value (the run stops there and records the time), or |s| still
  growing through the tail: its maximum over the last 10 % of the run is more
  than GROWTH times that over the 10 % before, and above phi.
* chattering: over the last 20 % of the run (the tail) s1 or s2 changes sign
  at least MIN_SIGN_CHANGES times, at least once every 1/MIN_SIGN_RATE samples
  and at least REF_FACTOR times as often as a signal at the reference frequency
  does (2 omega/2pi per second): a switching of the loop's own, not the smooth
  residual that follows the reference and its harmonics in a stable loop, which
  changes sign a fixed number of times per reference period however long the
  run and however few samples a period has; at a non-decaying amplitude: the maximum of |s| over the last 10 % is at
  least DECAY_RATIO of that over the 10 % before, and at least FLOOR_PHI * phi
  (so rounding noise about s = 0 is not chattering).
* chattering, too: a slow oscillation of the loop's own (a limit cycle), which the rates above
  miss.  A stable loop driven by the reference q_d = o - A cos(omega t) settles on a response of
  the reference's period T_ref = 2 pi / omega, however nonlinear the law; so over the tail
  s1 or s2 differs from itself k reference periods earlier by at least PERIOD_MISMATCH of its
  amplitude, beyond what the linear interpolation of the samples at t - k T_ref can explain
  (k: of those the tail holds, the one whose k T_ref is nearest a whole number of samples; the
  interpolation's error bound, from s's second differences, is subtracted: a response of the
  reference's period with harmonics that a few samples per period resolve poorly is not a
  mismatch), with at least MIN_SIGN_CHANGES sign changes, at a non-decaying amplitude
  (DECAY_RATIO as above) of at least phi (outside the boundary layer).  Needs omega != 0 and a
  tail of at least 1.5 T_ref from its first sample (the comparison then covers >= T_ref / 2).
  An oscillation whose period divides T_ref (nearly) looks like a response to the reference: not seen.
* converged: everything else (s settles inside the layer, the error decays, or s follows the
  reference with its period).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

Q_BOUND = 50.0          # rad
S_BOUND = 1.0e3         # rad/s
GROWTH = 3.0
MIN_SIGN_CHANGES = 10
MIN_SIGN_RATE = 0.1     # sign changes per sample
REF_FACTOR = 4.0        # sign changes per second, over those of the reference (omega / pi)
DECAY_RATIO = 0.5
FLOOR_PHI = 1e-3
TAIL = 0.2              # fraction of the run that is the tail
PERIOD_MISMATCH = 0.25  # max |s(t) - s(t - T_ref)| over max |s| that is no response to the reference [-]

OUTCOMES = ("converged", "chattering", "diverged")


def thresholds() -> Dict[str, float]:
    """The classifier's constants, for summary.json."""
    return {"q_bound_rad": Q_BOUND, "s_bound_rad_per_s": S_BOUND, "growth": GROWTH,
            "min_sign_changes": MIN_SIGN_CHANGES, "min_sign_changes_per_sample": MIN_SIGN_RATE,
            "min_sign_changes_over_reference": REF_FACTOR,
            "decay_ratio": DECAY_RATIO,
            "floor_phi": FLOOR_PHI, "tail_fraction": TAIL, "reference_period_mismatch": PERIOD_MISMATCH}


def out_of_bounds(q1: float, q2: float, s1: float, s2: float) -> bool:
    """True when a state has passed a divergence bound or is not finite (NaN fails every comparison)."""
    return not (abs(q1) < Q_BOUND and abs(q2) < Q_BOUND and abs(s1) < S_BOUND and abs(s2) < S_BOUND)


@dataclass
class TailStats:
    """Statistics over the tail of a run, accumulated chunk by chunk (columns in rad, rad/s)."""

    t_tail: float                      # tail start [s]
    t_mid: float                       # start of the last half of the tail [s]
    max_e: float = 0.0
    max_s: float = 0.0
    max_s_first: float = 0.0           # max |s| in [t_tail, t_mid)
    max_s_last: float = 0.0            # max |s| in [t_mid, end]
    t_last: float = 0.0                # latest time seen [s]
    sign_changes: Dict[str, int] = field(default_factory=lambda: {"s1": 0, "s2": 0})
    _last_sign: Dict[str, float] = field(default_factory=lambda: {"s1": 0.0, "s2": 0.0})
    # the tail's samples of s (a row whose value differs from the row before), for reference_mismatch
    _samples: Dict[str, List[Tuple[np.ndarray, np.ndarray]]] = field(
        default_factory=lambda: {"s1": [], "s2": []}, compare=False, repr=False)
    _last_value: Dict[str, float] = field(default_factory=lambda: {"s1": math.nan, "s2": math.nan},
                                          compare=False, repr=False)

    def update(self, t: np.ndarray, e: Tuple[np.ndarray, np.ndarray], s: Tuple[np.ndarray, np.ndarray]) -> None:
        """Add rows with times t [s], errors e [rad] and sliding variables s [rad/s]."""
        if t.size:
            self.t_last = max(self.t_last, float(t[-1]))
        mask = t >= self.t_tail
        if not mask.any():
            return
        late = t >= self.t_mid
        for e_i in e:
            self.max_e = max(self.max_e, float(np.max(np.abs(e_i[mask]))))
        for name, s_i in zip(("s1", "s2"), s):
            a = np.abs(s_i)
            self.max_s = max(self.max_s, float(np.max(a[mask])))
            first = mask & ~late
            if first.any():
                self.max_s_first = max(self.max_s_first, float(np.max(a[first])))
            if late.any():
                self.max_s_last = max(self.max_s_last, float(np.max(a[late])))
            sg = np.sign(s_i[mask])
            sg = sg[sg != 0]
            if sg.size:
                prev = self._last_sign[name]
                seq = np.concatenate(([prev], sg)) if prev else sg
                self.sign_changes[name] += int(np.count_nonzero(seq[1:] != seq[:-1]))
                self._last_sign[name] = float(sg[-1])
            v, tv = s_i[mask], t[mask]
            new = np.concatenate(([v[0] != self._last_value[name]], v[1:] != v[:-1]))
            if new.any():
                self._samples[name].append((tv[new], v[new]))
            self._last_value[name] = float(v[-1])

    def reference_mismatch(self, period: float, ts: Optional[float] = None) -> Optional[float]:
        """max over s1, s2 of (max |s(t) - s(t - L)| - e_L) / max |s| over the tail's samples at t with
        t - L at or after the tail's first sample, for the lag L = k period (k = 1 when ``ts`` [s] is
        None; else the k, among those that leave >= period / 2 to compare, whose L is nearest a whole
        number of samples).  s at t - L is linearly interpolated between samples; e_L = delta (1 -
        delta) / 2 max |second difference of s| bounds that interpolation's error (delta: L's
        fractional part in samples), so a response of the reference's period, harmonics included,
        is not taken for a mismatch.  A joint constant there counts 0; None when no L leaves
        period / 2 to compare."""
        worst: Optional[float] = None
        for parts in self._samples.values():
            if not parts:
                continue
            t = np.concatenate([p[0] for p in parts])
            v = np.concatenate([p[1] for p in parts])
            t0 = max(self.t_tail, float(t[0]))
            ks = range(1, int((self.t_last - t0 - 0.5 * period) // period) + 1)
            if not ks:
                continue
            if ts is None:
                k, delta = 1, 0.5
            else:
                k = min(ks, key=lambda j: abs(j * period / ts - round(j * period / ts)))
                delta = abs(k * period / ts - round(k * period / ts))
            lag = k * period
            w = t >= t0 + lag
            amp = float(np.max(np.abs(v[w]))) if w.any() else 0.0
            worst = 0.0 if worst is None else worst
            if amp > 0.0:
                bound = delta * (1.0 - delta) / 2.0 * float(np.max(np.abs(np.diff(v, 2)))) if v.size > 2 else 0.0
                gap = float(np.max(np.abs(v[w] - np.interp(t[w] - lag, t, v))))
                worst = max(worst, max(gap - bound, 0.0) / amp)
        return worst


def classify(stats: TailStats, phi: float, Ts: float, bound_passed: bool, omega_ref: float = 0.0) -> str:
    """The outcome from the tail statistics; ``phi`` [rad/s] is the boundary layer, ``Ts`` [s] the
    sampling period, ``omega_ref`` [rad/s] the reference's angular frequency."""
    if bound_passed:
        return "diverged"
    a1, a2 = stats.max_s_first, stats.max_s_last
    if a2 > GROWTH * a1 and a2 > phi:
        return "diverged"
    changes = max(stats.sign_changes.values())
    duration = max(stats.t_last - stats.t_tail, Ts)
    samples = duration / Ts
    if (changes >= MIN_SIGN_CHANGES and changes >= MIN_SIGN_RATE * samples
            and changes >= REF_FACTOR * abs(omega_ref) / math.pi * duration
            and a2 >= DECAY_RATIO * a1 and a2 >= FLOOR_PHI * phi):
        return "chattering"
    if omega_ref != 0.0 and changes >= MIN_SIGN_CHANGES and a2 >= DECAY_RATIO * a1 and a2 >= phi:
        mismatch = stats.reference_mismatch(2.0 * math.pi / abs(omega_ref), Ts)
        if mismatch is not None and mismatch >= PERIOD_MISMATCH:
            return "chattering"          # a slow oscillation of the loop's own (module docstring)
    return "converged"
