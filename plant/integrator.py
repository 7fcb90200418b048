"""Integration of the arm between communication points, joint friction included.

State y = (q1, q2, qd1, qd2) [rad, rad, rad/s, rad/s]; the joint torques
u = tau + tau_dist [N.m] are held over each call of ``advance``.

Friction per joint i: viscous b_i qd_i plus Coulomb fc_i sgn(qd_i), which is
discontinuous at qd_i = 0.  A smooth integrator stepping across that jump
either stalls (step size collapses) or chatters (qd_i flips sign every step).
The adaptive integrator therefore treats each Coulomb joint as a hybrid mode:

* sliding (+1 / -1): friction is the constant fc_i * mode over the step, so the
  right-hand side is smooth and Dormand-Prince 5(4) keeps its order;
* stuck (0): qd_i = 0 and qdd_i = 0 exactly; the friction torque is whatever
  holds the joint, computed from the equations of motion.

A step in which a sliding joint's rate changes sign is an event: its time is
located on the cubic Hermite interpolant of qd_i (value and slope at both ends,
no extra evaluations), the step is redone to land on it, and the rate is set to
exactly zero.  At zero rate the new modes are chosen consistently
(Karnopp's stick-slip rule for a coupled arm): a joint sticks if the friction
needed to hold it is at most fc_i, else it slides the way its acceleration
points.  A stuck joint is released at the end of the first step in which the
holding friction would exceed fc_i.  Friction then only ever removes energy.

``EulerIntegrator`` is the thesis' difference model: one forward-Euler step per
communication step, with fc_i sgn(qd_i) taken at the start of the step.
Standard library only (bundled into the plant FMU).
"""
from __future__ import annotations

import math
from math import cos, isfinite, sin
from typing import Optional, Tuple, cast

from scara_cosim.plant import dynamics

State = Tuple[float, float, float, float]

# Dormand-Prince 5(4) tableau.
_C2, _C3, _C4, _C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
_E1, _E3, _E4, _E5, _E6, _E7 = (71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200,
                                22 / 525, -1 / 40)

_MAX_STEPS = 100000     # per call of advance(): beyond this the step is refused, not hung
_MAX_EVENT_ITER = 8     # Hermite refinements of one zero crossing


class IntegrationError(RuntimeError):
    """The integrator could not reach the end of the communication step."""


class ArmIntegrator:
    """Adaptive Dormand-Prince 5(4) integration of the arm with stick-slip Coulomb friction."""

    def __init__(self, k: dynamics.Coefficients, fc: Tuple[float, float], b: Tuple[float, float],
                 rtol: float, atol: float, y0: State) -> None:
        self.k = k
        self.fc1, self.fc2 = fc
        self.b1, self.b2 = b
        self.rtol, self.atol = rtol, atol
        self.y = cast(State, tuple(float(v) for v in y0))
        # mode +1/-1 sliding, 0 stuck; joints without Coulomb friction stay "sliding"
        self.m1 = 1 if self.y[2] >= 0 else -1
        self.m2 = 1 if self.y[3] >= 0 else -1
        self.h = 0.0            # step size carried from call to call [s]; 0: choose one
        self.n_eval = 0         # derivative evaluations so far (see _terms)
        self.n_events = 0       # changes of friction mode (stick, slip, reversal) so far
        self.gravity = k.g1c != 0.0 or k.g2c != 0.0
        self.coulomb = self.fc1 > 0.0 or self.fc2 > 0.0
        # (state, _terms(state)) of the last evaluation
        self._cache: Optional[Tuple[State, Tuple[float, float, float, float, float]]] = None
        self._modes_changed()

    def _modes_changed(self) -> None:
        """The Coulomb torques of sliding joints under the current modes (constant until they change)."""
        self._f = (self.fc1 * self.m1, self.fc2 * self.m2)

    # -- right-hand side ---------------------------------------------------
    def _terms(self, y: State) -> Tuple[float, float, float, float, float]:
        """(J11, J12, J22, w1, w2) at y: the mass matrix and every torque that is not an input [N.m].

        This is the costly part of a derivative (the trigonometry); it is cached for the
        last state it was computed at, so a new input at the same state (the next
        communication step, the qdd output) costs only ``_combine``.  ``n_eval`` counts
        these evaluations.
        """
        cache = self._cache
        if cache is not None and cache[0] is y:
            return cache[1]
        terms = self._terms_at(*y)
        self._cache = (y, terms)
        return terms

    def _terms_at(self, q1: float, q2: float, v1: float, v2: float) -> Tuple[float, float, float, float, float]:
        """``_terms`` at the state (q1, q2, v1, v2), not cached (counted in ``n_eval``)."""
        self.n_eval += 1
        k = self.k
        bc = k.b * cos(q2)
        h = k.b * sin(q2)
        w1 = -h * (2.0 * v1 + v2) * v2 + self.b1 * v1
        w2 = h * v1 * v1 + self.b2 * v2
        if self.gravity:
            s12 = k.g2c * sin(q1 + q2)
            w1 += k.g1c * sin(q1) + s12
            w2 += s12
        return k.a + 2.0 * bc, k.d + bc, k.d, w1, w2

    def _rate(self, q1: float, q2: float, v1: float, v2: float, u1: float, u2: float) -> Tuple[float, float]:
        """(qdd1, qdd2) at a state under the current modes, not cached: ``_solve``'s result for the
        intermediate stages of a step, whose states are never evaluated again."""
        if not (self.m1 and self.m2):
            a1, a2, _, _ = self._solve((q1, q2, v1, v2), u1, u2, self.m1, self.m2)
            return a1, a2
        # _terms_at written out (one call frame less per stage; the same arithmetic, bit for bit:
        # tests/plant/test_integrator.py compares the two)
        self.n_eval += 1
        k = self.k
        bc = k.b * cos(q2)
        h = k.b * sin(q2)
        w1 = -h * (2.0 * v1 + v2) * v2 + self.b1 * v1
        w2 = h * v1 * v1 + self.b2 * v2
        if self.gravity:
            s12 = k.g2c * sin(q1 + q2)
            w1 += k.g1c * sin(q1) + s12
            w2 += s12
        j11, j12, j22 = k.a + 2.0 * bc, k.d + bc, k.d
        f1, f2 = self._f
        r1 = u1 - w1
        r2 = u2 - w2
        r1 -= f1
        r2 -= f2
        det = j11 * j22 - j12 * j12
        return (j22 * r1 - j12 * r2) / det, (j11 * r2 - j12 * r1) / det

    def _solve(self, y: State, u1: float, u2: float, m1: int, m2: int) -> Tuple[float, float, float, float]:
        """(qdd1, qdd2, f1, f2): accelerations and Coulomb friction torques under the modes m."""
        j11, j12, j22, w1, w2 = self._terms(y)
        r1 = u1 - w1
        r2 = u2 - w2
        if m1 and m2:
            f1, f2 = self.fc1 * m1, self.fc2 * m2
            r1 -= f1
            r2 -= f2
            det = j11 * j22 - j12 * j12
            return (j22 * r1 - j12 * r2) / det, (j11 * r2 - j12 * r1) / det, f1, f2
        if m1 == 0 and m2 == 0:
            return 0.0, 0.0, r1, r2
        if m1 == 0:
            f2 = self.fc2 * m2
            a2 = (r2 - f2) / j22
            return 0.0, a2, r1 - j12 * a2, f2
        f1 = self.fc1 * m1
        a1 = (r1 - f1) / j11
        return a1, 0.0, f1, r2 - j12 * a1

    def accel(self, y: State, u1: float, u2: float) -> Tuple[float, float]:
        """Joint accelerations [rad/s^2] at state y under the current friction modes."""
        if not (self.m1 and self.m2):
            a1, a2, _, _ = self._solve(y, u1, u2, self.m1, self.m2)
            return a1, a2
        # every joint sliding: _solve's first branch written out (its f1, f2 are self._f), the
        # terms from the cache when y is the state they were computed at (two call frames less)
        cache = self._cache
        j11, j12, j22, w1, w2 = cache[1] if cache is not None and cache[0] is y else self._terms(y)
        f1, f2 = self._f
        r1 = u1 - w1
        r2 = u2 - w2
        r1 -= f1
        r2 -= f2
        det = j11 * j22 - j12 * j12
        return (j22 * r1 - j12 * r2) / det, (j11 * r2 - j12 * r1) / det

    # -- friction modes ----------------------------------------------------
    def _choose_modes(self, y: State, u1: float, u2: float) -> None:
        """Consistent modes for the Coulomb joints at zero rate (stick if friction can hold)."""
        opts1 = (0, 1, -1) if self.fc1 > 0.0 and y[2] == 0.0 else (self.m1,)
        opts2 = (0, 1, -1) if self.fc2 > 0.0 and y[3] == 0.0 else (self.m2,)
        if len(opts1) == 1 and len(opts2) == 1:
            return
        best: Optional[Tuple[int, int]] = None
        best_bad = math.inf
        for m1 in opts1:
            for m2 in opts2:
                a1, a2, f1, f2 = self._solve(y, u1, u2, m1, m2)
                bad = 0.0
                for m, a, f, fc, free in ((m1, a1, f1, self.fc1, len(opts1) == 1),
                                          (m2, a2, f2, self.fc2, len(opts2) == 1)):
                    if free:
                        continue
                    if m == 0:
                        bad += max(0.0, abs(f) - fc * (1.0 + 1e-12))
                    elif m * a <= 0.0:
                        bad += abs(a) + 1e-300
                if bad == 0.0:
                    best = (m1, m2)
                    break
                if bad < best_bad:
                    best, best_bad = (m1, m2), bad
            else:
                continue
            break
        if best != (self.m1, self.m2):
            self.m1, self.m2 = cast(Tuple[int, int], best)     # set above (bad < inf) unless NaN
            self._modes_changed()
            self.n_events += 1

    def _stuck_slips(self, y: State, u1: float, u2: float) -> bool:
        """True when a stuck joint would need more than its Coulomb torque to stay stuck."""
        if self.m1 and self.m2:
            return False
        _, _, f1, f2 = self._solve(y, u1, u2, self.m1, self.m2)
        return ((self.m1 == 0 and abs(f1) > self.fc1 * (1.0 + 1e-12))
                or (self.m2 == 0 and abs(f2) > self.fc2 * (1.0 + 1e-12)))

    # -- one Dormand-Prince step ------------------------------------------
    def _step(self, y: State, k1: Tuple[float, float], h: float, u1: float,
              u2: float) -> Tuple[State, float, Tuple[float, float]]:
        """(y_new, error_norm, accel_at_y_new) of one DP5(4) step of size h [s] from y with y' = (v, k1)."""
        q1, q2, v1, v2 = y
        a11, a12 = k1
        # stage derivatives are (v, a); positions advance with v, rates with a
        s = self._rate
        v21, v22 = v1 + h * _A21 * a11, v2 + h * _A21 * a12
        a21, a22 = s(q1 + h * _A21 * v1, q2 + h * _A21 * v2, v21, v22, u1, u2)
        v31 = v1 + h * (_A31 * a11 + _A32 * a21)
        v32 = v2 + h * (_A31 * a12 + _A32 * a22)
        a31, a32 = s(q1 + h * (_A31 * v1 + _A32 * v21), q2 + h * (_A31 * v2 + _A32 * v22), v31, v32, u1, u2)
        v41 = v1 + h * (_A41 * a11 + _A42 * a21 + _A43 * a31)
        v42 = v2 + h * (_A41 * a12 + _A42 * a22 + _A43 * a32)
        a41, a42 = s(q1 + h * (_A41 * v1 + _A42 * v21 + _A43 * v31),
                     q2 + h * (_A41 * v2 + _A42 * v22 + _A43 * v32), v41, v42, u1, u2)
        v51 = v1 + h * (_A51 * a11 + _A52 * a21 + _A53 * a31 + _A54 * a41)
        v52 = v2 + h * (_A51 * a12 + _A52 * a22 + _A53 * a32 + _A54 * a42)
        a51, a52 = s(q1 + h * (_A51 * v1 + _A52 * v21 + _A53 * v31 + _A54 * v41),
                     q2 + h * (_A51 * v2 + _A52 * v22 + _A53 * v32 + _A54 * v42), v51, v52, u1, u2)
        v61 = v1 + h * (_A61 * a11 + _A62 * a21 + _A63 * a31 + _A64 * a41 + _A65 * a51)
        v62 = v2 + h * (_A61 * a12 + _A62 * a22 + _A63 * a32 + _A64 * a42 + _A65 * a52)
        a61, a62 = s(q1 + h * (_A61 * v1 + _A62 * v21 + _A63 * v31 + _A64 * v41 + _A65 * v51),
                     q2 + h * (_A61 * v2 + _A62 * v22 + _A63 * v32 + _A64 * v42 + _A65 * v52), v61, v62, u1, u2)
        n1 = q1 + h * (_B1 * v1 + _B3 * v31 + _B4 * v41 + _B5 * v51 + _B6 * v61)
        n2 = q2 + h * (_B1 * v2 + _B3 * v32 + _B4 * v42 + _B5 * v52 + _B6 * v62)
        n3 = v1 + h * (_B1 * a11 + _B3 * a31 + _B4 * a41 + _B5 * a51 + _B6 * a61)
        n4 = v2 + h * (_B1 * a12 + _B3 * a32 + _B4 * a42 + _B5 * a52 + _B6 * a62)
        y_new = (n1, n2, n3, n4)
        a71, a72, _, _ = self._solve(y_new, u1, u2, self.m1, self.m2)    # cached: y_new is the next y
        e1 = h * (_E1 * v1 + _E3 * v31 + _E4 * v41 + _E5 * v51 + _E6 * v61 + _E7 * n3)
        e2 = h * (_E1 * v2 + _E3 * v32 + _E4 * v42 + _E5 * v52 + _E6 * v62 + _E7 * n4)
        e3 = h * (_E1 * a11 + _E3 * a31 + _E4 * a41 + _E5 * a51 + _E6 * a61 + _E7 * a71)
        e4 = h * (_E1 * a12 + _E3 * a32 + _E4 * a42 + _E5 * a52 + _E6 * a62 + _E7 * a72)
        rt, at = self.rtol, self.atol
        # RMS of the error over the scale at + rt max(|old|, |new|) of each component
        x, z = abs(q1), abs(n1)
        e1 /= at + rt * (x if x >= z else z)
        x, z = abs(q2), abs(n2)
        e2 /= at + rt * (x if x >= z else z)
        x, z = abs(v1), abs(n3)
        e3 /= at + rt * (x if x >= z else z)
        x, z = abs(v2), abs(n4)
        e4 /= at + rt * (x if x >= z else z)
        err = math.sqrt(0.25 * (e1 * e1 + e2 * e2 + e3 * e3 + e4 * e4))
        return y_new, err, (a71, a72)

    def _crossing(self, y0: State, k0: Tuple[float, float], y1: State, k1: Tuple[float, float], h: float) -> float:
        """Fraction of the step [0, 1] at which the first sliding Coulomb joint's rate reaches zero."""
        theta = 1.0
        if not self.coulomb:
            return theta
        for i, m, fc in ((0, self.m1, self.fc1), (1, self.m2, self.fc2)):
            if fc > 0.0 and m and y1[2 + i] * m < 0.0:
                # cubic Hermite of v on [0, 1]: values v0, v1, slopes h*a0, h*a1; bisect for its zero
                p0, p1, d0, d1 = y0[2 + i], y1[2 + i], h * k0[i], h * k1[i]
                lo, hi = 0.0, 1.0
                for _ in range(60):
                    t = 0.5 * (lo + hi)
                    t2, t3 = t * t, t * t * t
                    v = ((2 * t3 - 3 * t2 + 1) * p0 + (t3 - 2 * t2 + t) * d0
                         + (-2 * t3 + 3 * t2) * p1 + (t3 - t2) * d1)
                    if v * m > 0.0:
                        lo = t
                    else:
                        hi = t
                theta = min(theta, hi)
        return theta

    # -- public ------------------------------------------------------------
    def advance(self, t0: float, t1: float, u1: float, u2: float) -> None:
        """Integrate the state from t0 to t1 [s] with the joint torques u [N.m] held."""
        y = self.y
        if self.coulomb and ((self.fc1 > 0.0 and self.m1 and y[2] == 0.0)
                             or (self.fc2 > 0.0 and self.m2 and y[3] == 0.0) or self._stuck_slips(y, u1, u2)):
            self._choose_modes(y, u1, u2)
        k0 = self.accel(y, u1, u2)
        t = t0
        h = self.h if self.h > 0.0 else self._initial_step(y, k0, t1 - t0)
        steps = 0
        event_iter = 0
        t_abs = abs(t1)
        t_last = t1 - 1e-12 * (t_abs if t_abs > 1.0 else 1.0)     # a step reaching this far ends at t1
        coulomb = self.coulomb
        while t < t1:
            steps += 1
            if steps > _MAX_STEPS:
                raise IntegrationError(f"more than {_MAX_STEPS} integrator steps in [{t0}, {t1}] s")
            last = t + h >= t_last
            hh = t1 - t if last else h
            y1, err, k1 = self._step(y, k0, hh, u1, u2)
            if not (err <= 1.0):
                if not math.isfinite(err):
                    if not all(math.isfinite(v) for v in y1):
                        hh_new = 0.1 * hh
                    else:
                        hh_new = 0.2 * hh
                else:
                    hh_new = hh * max(0.1, 0.9 * err ** -0.2)
                if hh_new < 1e-14 * max(1.0, abs(t)):
                    raise IntegrationError(f"step size underflow at t = {t!r} s (state {y})")
                h = hh_new
                continue
            theta = self._crossing(y, k0, y1, k1, hh) if coulomb else 1.0
            if theta < 1.0 and event_iter < _MAX_EVENT_ITER:
                # land on the zero crossing: redo the step with the located fraction
                event_iter += 1
                y1, err, k1 = self._step(y, k0, theta * hh, u1, u2)
                hh = theta * hh
                last = False
            t = t1 if last else t + hh
            y = y1
            k0 = k1
            if not last:
                h = hh * min(5.0, max(0.2, 0.9 * max(err, 1e-10) ** -0.2)) if theta == 1.0 else h
            if not coulomb:
                continue
            # snap rates that reached zero and choose new modes
            changed = False
            for i, m, fc in ((0, self.m1, self.fc1), (1, self.m2, self.fc2)):
                if fc > 0.0 and m:
                    vi = y[2 + i]
                    if vi * m <= 0.0 or (theta < 1.0 and abs(vi) <= 10.0 * self.atol):
                        y = (y[0], y[1], 0.0, y[3]) if i == 0 else (y[0], y[1], y[2], 0.0)
                        changed = True
            if changed:
                event_iter = 0
                self._choose_modes(y, u1, u2)
                k0 = self.accel(y, u1, u2)
            elif not (self.m1 and self.m2) and self._stuck_slips(y, u1, u2):
                self._choose_modes(y, u1, u2)
                k0 = self.accel(y, u1, u2)
        self.h = h
        self.y = y
        if not (isfinite(y[0]) and isfinite(y[1]) and isfinite(y[2]) and isfinite(y[3])):
            raise IntegrationError(f"state is not finite at t = {t1!r} s: {y}")

    def _initial_step(self, y: State, k0: Tuple[float, float], span: float) -> float:
        """A first step size [s] from the size of the state and its derivative (Hairer's rule, cheap form)."""
        d0 = max(abs(v) for v in y) + 1e-12
        d1 = max(abs(y[2]), abs(y[3]), abs(k0[0]), abs(k0[1])) + 1e-12
        h = 0.01 * d0 / d1 * (self.rtol / 1e-6) ** 0.2 if d1 > 1e-10 else span
        return min(span, max(h, 1e-6 * span))


class EulerIntegrator:
    """The thesis' difference model: one forward-Euler step per communication step."""

    def __init__(self, k: dynamics.Coefficients, fc: Tuple[float, float], b: Tuple[float, float],
                 y0: State) -> None:
        self.k = k
        self.fc1, self.fc2 = fc
        self.b1, self.b2 = b
        self.y = cast(State, tuple(float(v) for v in y0))
        self.n_eval = 0
        self.n_events = 0

    def accel(self, y: State, u1: float, u2: float) -> Tuple[float, float]:
        """Joint accelerations [rad/s^2] with fc sgn(qd) + b qd friction taken at y."""
        self.n_eval += 1
        q1, q2, v1, v2 = y
        f1 = self.fc1 * ((v1 > 0) - (v1 < 0)) + self.b1 * v1
        f2 = self.fc2 * ((v2 > 0) - (v2 < 0)) + self.b2 * v2
        return dynamics.forward(self.k, q1, q2, v1, v2, u1 - f1, u2 - f2)

    def advance(self, t0: float, t1: float, u1: float, u2: float) -> None:
        """x(k+1) = x(k) + h v(k), v(k+1) = v(k) + h a(k) with h = t1 - t0 [s]."""
        h = t1 - t0
        q1, q2, v1, v2 = self.y
        a1, a2 = self.accel(self.y, u1, u2)
        y = self.y = (q1 + h * v1, q2 + h * v2, v1 + h * a1, v2 + h * a2)
        if not (isfinite(y[0]) and isfinite(y[1]) and isfinite(y[2]) and isfinite(y[3])):
            raise IntegrationError(f"state is not finite at t = {t1!r} s: {self.y}")
