"""The implicit (Acary-Brogliato) discretization of the DSMC law (docs/model.md section 2.6), one sample at a time.

Per joint i at sample k (t_k = k Ts), with the same sliding variable and nominal model as the thesis' law:

    e(k) = q(t_k) - q_d(t_k),   ev(k) = qd(t_k) - v_d(t_k),   s(k) = ev(k) + lambda e(k)
    xi(k)    = proj_[-1,1](s(k) / gamma)          (0 when gamma = 0)
    s~(k+1)  = (s(k) - gamma xi(k)) / (1 + alpha)
    a(k)     = [s~(k+1) - s(k) - lambda Ts ev(k) + Dvd(k) + lambda (Dqd(k) - Ts v_d(t_k))]
               / (Ts (1 + lambda Ts / 2))
    tau(k)   = C^(q, qd) qd + g^(q) + J^(q) a(k)

with Dqd(k) = q_d(t_(k+1)) - q_d(t_k) [rad] and Dvd(k) = v_d(t_(k+1)) - v_d(t_k) [rad/s].
s~(k+1) is the backward-Euler step of the thesis' reaching law, s~ = s - alpha s~ - gamma xi with xi in
Sgn(s~) (set-valued at 0); its unique solution is the projection above.  a(k) is the held acceleration
with which the exact zero-order-hold model of the linearised arm reaches s(k+1) = s~(k+1): s reaches 0
in finitely many samples and stays there (no boundary layer; phi is not used).  No memory.
Standard library only (bundled into the controller FMU).
"""
from __future__ import annotations

from scara_cosim.controller import signals
from scara_cosim.controller.laws import dsmc
from scara_cosim.plant import dynamics


class Implicit:
    """The implicit DSMC law: switching gain gamma [rad/s], reaching rate alpha [-]."""

    def __init__(self, Ts: float, lam: float, gamma: float, alpha: float,
                 reference: signals.Reference, nominal: dynamics.Coefficients) -> None:
        self.Ts, self.lam, self.gamma, self.alpha = Ts, lam, gamma, alpha
        self.reference = reference
        self.nominal = nominal

    def target(self, s: float) -> float:
        """s~(k+1) [rad/s]: the solution of s~ = s - alpha s~ - gamma Sgn(s~) for s(k) = s [rad/s]."""
        xi = dsmc.sat(s / self.gamma) if self.gamma > 0.0 else 0.0
        return (s - self.gamma * xi) / (1.0 + self.alpha)

    def _accel(self, s: float, ev: float, dqd: float, dvd: float, vd: float) -> float:
        """a(k) [rad/s^2] of one joint from s(k), ev(k), Dqd(k), Dvd(k) and v_d(t_k)."""
        Ts, lam = self.Ts, self.lam
        return ((self.target(s) - s - lam * Ts * ev + dvd + lam * (dqd - Ts * vd))
                / (Ts * (1.0 + lam * Ts / 2.0)))

    def compute(self, k: int, q1: float, q2: float, qd1: float, qd2: float) -> signals.Sample:
        """Sample k from the measurement at t_k = k Ts: angles [rad], rates [rad/s]."""
        Ts, lam = self.Ts, self.lam
        r1, r2, w1, w2 = self.reference.at(k * Ts)
        r1n, r2n, w1n, w2n = self.reference.at((k + 1) * Ts)
        e1, e2 = q1 - r1, q2 - r2
        ev1, ev2 = qd1 - w1, qd2 - w2
        s1, s2 = ev1 + lam * e1, ev2 + lam * e2
        a1 = self._accel(s1, ev1, r1n - r1, w1n - w1, w1)
        a2 = self._accel(s2, ev2, r2n - r2, w2n - w2, w2)
        tau1, tau2 = dynamics.inverse(self.nominal, q1, q2, qd1, qd2, a1, a2)
        return signals.new_sample((tau1, tau2, s1, s2, e1, e2, r1, r2))

    def commit(self, sample: signals.Sample) -> None:
        """Nothing to remember: the implicit law has no memory."""
