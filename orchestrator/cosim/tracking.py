"""The outcome of a loop whose controller is not ours: from what every loop has.

A foreign controller has no sliding variable s, so the rules of ``classify.py`` cannot be used.
Every loop has the joint angles, the reference the scenario declares and the torques that
drive the plant.  With e = q - q_d [rad] and tau [N.m] at the sample instants t_k:

* diverged: an angle passes ``classify.Q_BOUND`` or a value is not finite (the run stops there),
  or |e| still grows through the tail: its maximum over the last 10 % of the run is more than
  ``classify.GROWTH`` times that over the 10 % before, and above ``E_FLOOR``.
* chattering: the torque switches at the sample rate: over the tail (the last 20 % of the run)
  the increments tau(t_k) - tau(t_(k-1)) of a joint change sign at least
  ``classify.MIN_SIGN_CHANGES`` times, at least once every 1/``classify.MIN_SIGN_RATE``
  samples and at least ``classify.REF_FACTOR`` times as often as a signal at the reference
  frequency does, at a non-decaying amplitude (the increments' maximum over the last 10 % is at
  least ``classify.DECAY_RATIO`` of that over the 10 % before) of at least ``TAU_FLOOR`` of the
  largest torque of the run (so rounding noise at a set point is not chattering).
* converged: everything else.

The same thresholds as the sliding rules, applied to the torque's increments instead of s: a
smooth torque that follows the reference changes the sign of its increment twice per reference
period, a switching one at every sample or two.
"""
from __future__ import annotations

import math
from typing import Any, Dict, Optional, Tuple

import numpy as np

from scara_cosim.cosim import classify

E_FLOOR = 1e-6          # rad: a tail error below this never counts as growing
TAU_FLOOR = 1e-3        # of max |tau| over the run: increments below are not a switching torque


def thresholds() -> Dict[str, float]:
    """The rule's constants, for summary.json."""
    return {"q_bound_rad": classify.Q_BOUND, "growth": classify.GROWTH, "e_floor_rad": E_FLOOR,
            "min_sign_changes": classify.MIN_SIGN_CHANGES,
            "min_sign_changes_per_sample": classify.MIN_SIGN_RATE,
            "min_sign_changes_over_reference": classify.REF_FACTOR, "decay_ratio": classify.DECAY_RATIO,
            "tau_floor_of_max": TAU_FLOOR, "tail_fraction": classify.TAIL}


def _max(a: np.ndarray) -> float:
    return float(np.max(np.abs(a))) if a.size else 0.0


def outcome(t: np.ndarray, e: np.ndarray, tau: np.ndarray, Ts: float, omega_ref: float,
            bound_passed: bool, tail: Optional[Tuple[float, float]] = None) -> Dict[str, Any]:
    """The outcome and its figures from the sample-instant series t [s], e (n x 2) [rad] and
    tau (n x 2) [N.m] of what ran; ``bound_passed``: the run stopped at a divergence bound; ``tail``:
    (start, start of its second half) [s] of the tail (default: the last 20 % and 10 % of the run)."""
    t_end = float(t[-1]) if t.size else 0.0
    t_tail, t_mid = (1 - classify.TAIL) * t_end, (1 - classify.TAIL / 2) * t_end
    if tail is not None:
        t_tail, t_mid = tail
    in_tail, late = t >= t_tail, t >= t_mid
    first = in_tail & ~late
    max_e = _max(e[in_tail])
    figures: Dict[str, Any] = {"max_abs_e_tail": max_e, "max_abs_tau": _max(tau),
                                           "torque_sign_changes_tail": 0.0}
    if bound_passed or not (np.isfinite(e).all() and np.isfinite(tau).all()):
        figures["outcome"] = "diverged"
        return figures
    e1, e2 = _max(e[first]), _max(e[late])
    if e2 > classify.GROWTH * e1 and e2 > E_FLOOR:
        figures["outcome"] = "diverged"
        return figures
    d = np.diff(tau[in_tail], axis=0)
    dt_late = late[in_tail][1:]
    changes, a1, a2 = 0, 0.0, 0.0
    for j in range(tau.shape[1]):
        sg = np.sign(d[:, j])
        sg = sg[sg != 0]
        c = int(np.count_nonzero(sg[1:] != sg[:-1])) if sg.size else 0
        if c > changes:
            changes, a1, a2 = c, _max(d[~dt_late, j]), _max(d[dt_late, j])
    figures["torque_sign_changes_tail"] = float(changes)
    duration = max(t_end - t_tail, Ts)
    samples = duration / Ts
    if (changes >= classify.MIN_SIGN_CHANGES and changes >= classify.MIN_SIGN_RATE * samples
            and changes >= classify.REF_FACTOR * abs(omega_ref) / math.pi * duration
            and a2 >= classify.DECAY_RATIO * a1 and a2 >= TAU_FLOOR * _max(tau)):
        figures["outcome"] = "chattering"
        return figures
    figures["outcome"] = "converged"
    return figures
