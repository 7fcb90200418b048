"""The discrete-time sliding mode control law (docs/model.md section 2), one sample at a time.

Per joint i at sample k (t_k = k Ts):

    e(k)   = q(t_k) - q_d(t_k),   ev(k) = qd(t_k) - v_d(t_k),   s(k) = ev(k) + lambda e(k)
    De(k)  = e(k) - e(k-1) (k >= 1),   De(0) = Ts ev(0)
    Dvd(k) = v_d(t_(k+1)) - v_d(t_k)
    Q(k)   = (alpha |s| + gamma) / Ts  if |s| > phi,  else (alpha phi + gamma) / Ts
    a(k)   = (Dvd(k) - lambda De(k)) / Ts - Q(k) sat(s(k) / phi)
    tau(k) = C^(q, qd) qd + g^(q) + J^(q) a(k)      (the nominal model)

``compute`` evaluates the law without changing the controller; ``commit`` makes a
computed sample the previous one.  The reference and the sample record are
``controller/signals.py``.  Standard library only (bundled into the
controller FMU).
"""
from __future__ import annotations

from typing import Optional, Tuple

from scara_cosim.controller import signals
from scara_cosim.plant import dynamics


def sat(x: float) -> float:
    """x clipped to [-1, 1]."""
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


class Dsmc:
    """The DSMC law with its one sample of memory (e(k-1))."""

    def __init__(self, Ts: float, lam: float, phi: float, gamma: float, alpha: float,
                 reference: signals.Reference, nominal: dynamics.Coefficients) -> None:
        self.Ts, self.lam, self.phi, self.gamma, self.alpha = Ts, lam, phi, gamma, alpha
        self.reference = reference
        self.nominal = nominal
        self.e_prev: Optional[Tuple[float, float]] = None   # e(k-1); None before sample 0
        # the last two reference evaluations (t, at(t)): sample k's t_(k+1) is sample k+1's t_k
        self._ref: Tuple = (None, None, None, None)

    def _reference(self, t: float) -> Tuple[float, float, float, float]:
        """``reference.at(t)``, remembered for the last two times asked."""
        memo = self._ref
        if memo[0] == t:
            return memo[1]
        if memo[2] == t:
            return memo[3]
        value = self.reference.at(t)
        self._ref = (t, value, memo[0], memo[1])
        return value

    def compute(self, k: int, q1: float, q2: float, qd1: float, qd2: float) -> signals.Sample:
        """Sample k from the measurement at t_k = k Ts: angles [rad], rates [rad/s]."""
        return self.compute_at(k * self.Ts, (k + 1) * self.Ts, q1, q2, qd1, qd2)

    def compute_at(self, t: float, t_next: float, q1: float, q2: float, qd1: float, qd2: float) -> signals.Sample:
        """The law at time ``t`` [s] (reference there, Dvd up to ``t_next`` = t + Ts [s]) from the state
        (angles [rad], rates [rad/s]) at ``t``; both times are passed so that ``compute`` keeps its floats."""
        Ts, lam, phi = self.Ts, self.lam, self.phi
        r1, r2, w1, w2 = self._reference(t)
        _, _, w1n, w2n = self._reference(t_next)
        e1, e2 = q1 - r1, q2 - r2
        ev1, ev2 = qd1 - w1, qd2 - w2
        s1, s2 = ev1 + lam * e1, ev2 + lam * e2
        if self.e_prev is None:
            de1, de2 = Ts * ev1, Ts * ev2
        else:
            de1, de2 = e1 - self.e_prev[0], e2 - self.e_prev[1]
        # Q(k) sat(s/phi) per joint, as _reach and sat compute them
        alpha, gamma = self.alpha, self.gamma
        m = abs(s1)
        q = (alpha * (m if m > phi else phi) + gamma) / Ts
        x = s1 / phi
        a1 = (w1n - w1 - lam * de1) / Ts - q * (-1.0 if x < -1.0 else (1.0 if x > 1.0 else x))
        m = abs(s2)
        q = (alpha * (m if m > phi else phi) + gamma) / Ts
        x = s2 / phi
        a2 = (w2n - w2 - lam * de2) / Ts - q * (-1.0 if x < -1.0 else (1.0 if x > 1.0 else x))
        tau1, tau2 = dynamics.inverse(self.nominal, q1, q2, qd1, qd2, a1, a2)
        return signals.new_sample((tau1, tau2, s1, s2, e1, e2, r1, r2))

    def _reach(self, s: float) -> float:
        """Q(k) [1/s^2 . s = rad/s^2 per unit sat] for the sliding variable s [rad/s]."""
        mag = abs(s) if abs(s) > self.phi else self.phi
        return (self.alpha * mag + self.gamma) / self.Ts

    def commit(self, sample: signals.Sample) -> None:
        """Make ``sample`` the previous sample (its errors become e(k-1))."""
        self.e_prev = (sample.e1, sample.e2)
