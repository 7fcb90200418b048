"""plant.integrator against independent references.

References: scipy's DOP853 at rtol 1e-12 / atol 1e-14 on the equations of docs/model.md section 1 of
motion (assembled here with numpy, not with plant.dynamics' solver), the work
of a torque held over each communication step (exactly u_k . (q_(k+1) - q_k)),
and closed-form motions of a joint under constant net torque in stick-slip cases.

The default tolerances are the plant FMU's start values (plant.variables).
The measured figures quoted in comments are from the version of the code this
suite was written against; the bounds asserted are the requirements (issue 2)
or, for costs, stated budgets with a margin.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from scara_cosim.plant import dynamics, integrator, variables

P = variables.ROWS
RTOL, ATOL = P["rtol"].start, P["atol"].start
THESIS = dict(J1=10.0, J2=5.0, M1=1.0, M2=0.5, L1=1.0, l1=0.5, l2=0.3)
EPS = np.finfo(float).eps


def coeffs(grav):
    p = THESIS
    return dynamics.coefficients(p["J1"], p["J2"], p["M1"], p["M2"], p["L1"], p["l1"], p["l2"], grav)


# -- reference model (docs/model.md section 1, written out with numpy) ---------------------
def ref_parts(grav, y):
    q1, q2, v1, v2 = y
    M1, M2, L1, l1, l2, J1, J2 = (THESIS[n] for n in ("M1", "M2", "L1", "l1", "l2", "J1", "J2"))
    c2 = math.cos(q2)
    J = np.array([[J1 + J2 + M1 * l1 ** 2 + M2 * (L1 ** 2 + l2 ** 2 + 2 * L1 * l2 * c2),
                   M2 * (l2 ** 2 + L1 * l2 * c2) + J2],
                  [M2 * (l2 ** 2 + L1 * l2 * c2) + J2, M2 * l2 ** 2 + J2]])
    h = M2 * L1 * l2 * math.sin(q2)
    cqd = np.array([-h * (2 * v1 * v2 + v2 ** 2), h * v1 ** 2])
    g = grav * np.array([(M1 * l1 + M2 * L1) * math.sin(q1) + M2 * l2 * math.sin(q1 + q2), M2 * l2 * math.sin(q1 + q2)])
    return J, cqd, g


def ref_rhs(grav, u, friction=(0.0, 0.0), b=(0.0, 0.0)):
    """y' for constant torque u and a constant friction torque (fc_i * mode_i) plus viscous b.

    The formulas of docs/model.md section 1 written out in plain floats (Cramer's rule for the 2x2 solve): this runs
    in every DOP853 stage, so it is kept cheap; ``ref_parts`` is the same model with numpy."""
    M1, M2, L1, l1, l2, J1, J2 = (THESIS[n] for n in ("M1", "M2", "L1", "l1", "l2", "J1", "J2"))
    u1 = u[0] - friction[0]
    u2 = u[1] - friction[1]
    b1, b2 = b
    G1, G2 = grav * (M1 * l1 + M2 * L1), grav * M2 * l2

    def f(t, y):
        q1, q2, v1, v2 = y
        c2 = math.cos(q2)
        j11 = J1 + J2 + M1 * l1 ** 2 + M2 * (L1 ** 2 + l2 ** 2 + 2 * L1 * l2 * c2)
        j12 = M2 * (l2 ** 2 + L1 * l2 * c2) + J2
        j22 = M2 * l2 ** 2 + J2
        h = M2 * L1 * l2 * math.sin(q2)
        s12 = math.sin(q1 + q2)
        r1 = u1 + h * (2 * v1 * v2 + v2 ** 2) - G1 * math.sin(q1) - G2 * s12 - b1 * v1
        r2 = u2 - h * v1 ** 2 - G2 * s12 - b2 * v2
        det = j11 * j22 - j12 * j12
        return [v1, v2, (j22 * r1 - j12 * r2) / det, (j11 * r2 - j12 * r1) / det]
    return f


def test_reference_rhs_agrees_with_its_numpy_form():
    for y in ((0.3, -1.2, 0.7, 2.0), (2.0, 0.4, -1.5, 0.1)):
        J, cqd, g = ref_parts(9.81, y)
        u, fr, b = (1.0, -2.0), (0.5, -0.3), (0.2, 0.1)
        a = np.linalg.solve(J, np.array(u) - cqd - g - np.array(fr) - np.array(b) * np.array(y[2:]))
        assert ref_rhs(9.81, u, fr, b)(0.0, y) == pytest.approx([y[2], y[3], a[0], a[1]], rel=1e-13, abs=1e-13)


def ref_energy(grav, y):
    J, _, _ = ref_parts(grav, y)
    qd = np.asarray(y[2:])
    M1, M2, L1, l1, l2 = (THESIS[n] for n in ("M1", "M2", "L1", "l1", "l2"))
    V = -grav * ((M1 * l1 + M2 * L1) * math.cos(y[0]) + M2 * l2 * math.cos(y[0] + y[1]))
    return 0.5 * qd @ J @ qd + V


def run(ig, h, n, torque=lambda t: (0.0, 0.0)):
    """Advance over n communication steps of h; states (n+1, 4), torques (n, 2), evaluations per step."""
    ys, us, evals = [ig.y], [], []
    for k in range(n):
        u = torque(k * h)
        before = ig.n_eval
        ig.advance(k * h, (k + 1) * h, *u)
        evals.append(ig.n_eval - before)
        ys.append(ig.y)
        us.append(u)
    return np.array(ys), np.array(us), np.array(evals)


def dop853_piecewise(grav, y0, h, n, torque=lambda t: (0.0, 0.0), **kw):
    y = np.array(y0, float)
    out = [y]
    for k in range(n):
        sol = solve_ivp(ref_rhs(grav, torque(k * h), **kw), (k * h, (k + 1) * h), y,
                        method="DOP853", rtol=1e-12, atol=1e-14)
        assert sol.success
        y = sol.y[:, -1]
        out.append(y)
    return np.array(out)


# -- smooth motion: accuracy, energy, cost ------------------------------------------
# Communication steps: 0.01 (the FMUs' default experiment) and the thesis' sampling periods
# 0.05 and 0.2 (the master steps the plant by Ts unless told to substep).
STEPS = (0.01, 0.05, 0.2)
# Derivative evaluations per communication step, on average: 1 at the start of each step
# (the torque may have changed there) plus 6 per Dormand-Prince step (FSAL); at h = 0.01 one
# internal step suffices, so 7. Measured 7.0 / 15.4 / 50.9; budgets ~1.5x that.
EVAL_BUDGET = {0.01: 10.0, 0.05: 23.0, 0.2: 76.0}
FREE_Y0 = (1.0, 0.5, 0.3, -0.4)


def check_costs(evals, h):
    assert evals.mean() <= EVAL_BUDGET[h]
    if h == 0.01:
        # after the first step (which also chooses the initial step size) at most 2 internal steps
        assert evals[1:].max() <= 13
        assert evals[0] <= 40


@pytest.mark.parametrize("h", STEPS)
def test_free_motion_20s_matches_dop853_and_conserves_energy(h):
    """grav = 9.81, nonzero angles and rates, no torque, no friction, over 20 s."""
    grav, n = 9.81, int(round(20.0 / h))
    k = coeffs(grav)
    ig = integrator.ArmIntegrator(k, (0.0, 0.0), (0.0, 0.0), RTOL, ATOL, FREE_Y0)
    ys, _, evals = run(ig, h, n)
    ts = np.arange(n + 1) * h
    ref = solve_ivp(ref_rhs(grav, (0.0, 0.0)), (0.0, n * h), FREE_Y0, method="DOP853",
                    rtol=1e-12, atol=1e-14, t_eval=ts)
    assert ref.success
    angle_err = np.abs(ys[:, :2] - ref.y.T[:, :2]).max()
    assert angle_err <= 1e-8                      # requirement; measured 4e-13 .. 7e-11
    E = np.array([ref_energy(grav, y) for y in ys])
    assert abs(E[0]) > 1.0                        # the relative measure is not against ~0
    drift = np.abs(E - E[0]).max() / abs(E[0])
    assert drift <= 1e-9                          # requirement; measured 5e-13 .. 7e-11
    # the motion is not trivial: both joints swing through a sizeable range
    assert np.ptp(ys[:, 0]) > 1.0 and np.ptp(ys[:, 1]) > 0.5
    check_costs(evals, h)


TORQUE_CASES = {
    # angles stay within a few rad
    "bounded": ((1.0, 0.5, 0.5, -1.0), lambda t: (5.0 * math.sin(3.0 * t), 2.0 * math.cos(2.0 * t))),
    # joint 1 winds up to ~48 rad: the relative tolerance then allows larger absolute errors
    "winding": ((1.0, -2.0, 2.0, -3.0), lambda t: (20.0 * math.sin(3.0 * t), 10.0 * math.cos(2.0 * t))),
}


@pytest.mark.parametrize("case, h", [("bounded", 0.01), ("bounded", 0.05), ("bounded", 0.2),
                                     ("winding", 0.01), ("winding", 0.2)])
def test_held_time_varying_torque_20s_matches_dop853_and_work_balance(case, h):
    """A torque that changes every communication step and is held over it, with initial rates."""
    grav, n = 9.81, int(round(20.0 / h))
    y0, torque = TORQUE_CASES[case]
    k = coeffs(grav)
    ig = integrator.ArmIntegrator(k, (0.0, 0.0), (0.0, 0.0), RTOL, ATOL, y0)
    ys, us, evals = run(ig, h, n, torque)
    ref = dop853_piecewise(grav, y0, h, n, torque)
    assert np.abs(ys[:, :2] - ref[:, :2]).max() <= 1e-8      # measured 6e-13 .. 2.4e-9
    # the torque does work: E_k - E_0 = sum_j u_j . (q_(j+1) - q_j) exactly for a held torque
    E = np.array([ref_energy(grav, y) for y in ys])
    work = np.concatenate([[0.0], np.cumsum(np.sum(us * np.diff(ys[:, :2], axis=0), axis=1))])
    assert np.abs(work).max() > 2.0                           # not a trivial balance
    balance = np.abs(E - E[0] - work).max() / np.abs(E).max()
    assert balance <= 1e-9                                    # measured 2e-13 .. 1e-10
    check_costs(evals, h)


def test_viscous_friction_matches_dop853_and_dissipates():
    grav, h, n, b = 9.81, 0.01, 500, (0.4, 0.2)
    y0 = (1.0, 0.5, 0.5, -1.0)
    k = coeffs(grav)
    ig = integrator.ArmIntegrator(k, (0.0, 0.0), b, RTOL, ATOL, y0)
    ys, _, _ = run(ig, h, n)
    ref = dop853_piecewise(grav, y0, h, n, b=b)
    assert np.abs(ys[:, :2] - ref[:, :2]).max() <= 1e-8
    E = np.array([ref_energy(grav, y) for y in ys])
    assert np.all(np.diff(E) < 0.0)             # viscous friction removes energy while moving


# -- Coulomb friction: the thesis' Fig. 11 ------------------------------------------
def consistent_modes(grav, y, u, fc):
    """Brute force over the 9 stick/slip combinations at zero rates: the ones that are consistent."""
    J, cqd, g = ref_parts(grav, y)
    r = np.asarray(u) - cqd - g
    found = []
    for m1 in (0, 1, -1):
        for m2 in (0, 1, -1):
            m = (m1, m2)
            free = [i for i in range(2) if m[i]]
            stuck = [i for i in range(2) if not m[i]]
            a = np.zeros(2)
            if free:
                Jf = J[np.ix_(free, free)]
                a[free] = np.linalg.solve(Jf, r[free] - np.array([fc[i] * m[i] for i in free]))
            f_hold = r - J @ a        # friction torque on every joint
            ok = all(abs(f_hold[i]) <= fc[i] for i in stuck) and all(a[i] * m[i] > 0 for i in free)
            if ok:
                found.append(m)
    return found


FIG11 = [
    # (fc, initial angles)
    (1.0, (1.0, 0.5)),
    (0.5, (1.0, 0.5)),
    (2.0, (1.5, -1.0)),
]


@pytest.mark.parametrize("fc, q0", FIG11)
def test_fig11_coulomb_friction_energy_never_rises_and_arm_comes_to_rest(fc, q0):
    grav, h, n_max = 9.81, 0.01, 4000
    k = coeffs(grav)
    y0 = (*q0, 0.0, 0.0)
    ig = integrator.ArmIntegrator(k, (fc, fc), (0.0, 0.0), RTOL, ATOL, y0)
    E = [sum(dynamics.energy(k, *ig.y))]
    evals, rest_at = [], None
    for i in range(n_max):
        before = ig.n_eval
        ig.advance(i * h, (i + 1) * h, 0.0, 0.0)
        evals.append(ig.n_eval - before)
        E.append(sum(dynamics.energy(k, *ig.y)))
        if ig.m1 == 0 and ig.m2 == 0:
            rest_at = (i + 1) * h
            break
    assert rest_at is not None, f"not at rest after {n_max * h} s: {ig.y}, modes {ig.m1, ig.m2}"
    assert rest_at < 35.0                                # measured 15.4 / 24.9 / 12.3 s
    y_rest = ig.y
    assert y_rest[2] == 0.0 and y_rest[3] == 0.0         # exactly zero, not merely small
    # stays put: 2 s more, bit for bit, with no further mode change
    events_at_rest = ig.n_events
    for i in range(200):
        ig.advance(rest_at + i * h, rest_at + (i + 1) * h, 0.0, 0.0)
        assert ig.y == y_rest
    assert ig.n_events == events_at_rest
    # at rest, friction can hold gravity in both joints (independent formula for g)
    _, _, g = ref_parts(grav, y_rest)
    assert abs(g[0]) <= fc * (1 + 1e-12) and abs(g[1]) <= fc * (1 + 1e-12)
    # energy: never rises by more than rounding. E ~ 11 J; evaluating it costs ~20 flops, so
    # rounding is ~20 ulp(11 J) ~ 4e-14 J; allowed 64 eps * (g1c + g2c) ~ 1.6e-13 J (measured: 0)
    E = np.array(E)
    scale = k.g1c + k.g2c
    assert np.diff(E).max() <= 64 * EPS * scale
    assert E[-1] < E[0] - 0.1 * abs(E[0] - (-scale))     # and it did fall substantially
    # neither stalls nor chatters: mode changes are few (each stop of a joint costs one or two),
    # evaluations stay near the smooth cost of 7 per communication step
    assert ig.n_events <= 30                             # measured 9 / 14 / 7
    assert np.mean(evals) <= 12.0                        # measured ~8.0
    assert max(evals) <= 200                             # an event costs a few step redos


def test_fig11_first_sliding_phase_matches_dop853_and_first_stop_time():
    """Before the first stop the friction is constant: compare with DOP853 and its located event."""
    grav, fc, h = 9.81, 1.0, 0.01
    y0 = (1.0, 0.5, 0.0, 0.0)
    modes = consistent_modes(grav, y0, (0.0, 0.0), (fc, fc))
    assert len(modes) == 1 and 0 not in modes[0]           # both joints must slide
    m = modes[0]

    def stop(i):
        def ev(t, y):
            return y[2 + i]

        ev.terminal = True
        ev.direction = -m[i]          # the rate crosses zero from the side of its mode
        return ev

    # the rates start at zero: start the events' watch just after t = 0 with the exact start state
    ref = solve_ivp(ref_rhs(grav, (0.0, 0.0), friction=(fc * m[0], fc * m[1])), (0.0, 30.0), y0,
                    method="DOP853", rtol=1e-12, atol=1e-14, events=[stop(0), stop(1)],
                    dense_output=True, first_step=1e-6)
    t_stop = min(te[0] for te in ref.t_events if len(te))
    k = coeffs(grav)
    ig = integrator.ArmIntegrator(k, (fc, fc), (0.0, 0.0), RTOL, ATOL, y0)
    i, events_before = 0, None
    while (i + 1) * h < t_stop:
        ig.advance(i * h, (i + 1) * h, 0.0, 0.0)
        i += 1
        if events_before is None:
            events_before = ig.n_events     # the start (both rates zero) is itself a mode choice
            assert (ig.m1, ig.m2) == m
        assert np.abs(np.array(ig.y[:2]) - ref.sol(i * h)[:2]).max() <= 1e-8
    assert ig.n_events == events_before      # no event before the reference's first stop
    ig.advance(i * h, (i + 1) * h, 0.0, 0.0)
    assert ig.n_events > events_before       # ... and one within the step that contains it
    assert i * h < t_stop <= (i + 1) * h


# -- stick-slip with an applied torque -------------------------------------------------
FC = (1.0, 1.0)


def horizontal(y0, fc=FC):
    return integrator.ArmIntegrator(coeffs(0.0), fc, (0.0, 0.0), RTOL, ATOL, y0)


def j_at(q2):
    J, _, _ = ref_parts(0.0, (0.0, q2, 0.0, 0.0))
    return J


def test_torque_below_coulomb_level_stays_stuck():
    y0 = (0.3, 0.0, 0.0, 0.0)
    assert consistent_modes(0.0, y0, (0.9, -0.5), FC) == [(0, 0)]
    ig = horizontal(y0)
    run(ig, 0.01, 100, lambda t: (0.9, -0.5))
    assert ig.y == y0                                  # bit for bit: not a creep
    assert (ig.m1, ig.m2) == (0, 0)
    assert ig.accel(ig.y, 0.9, -0.5) == (0.0, 0.0)


def test_torque_above_coulomb_level_breaks_joint_free_closed_form():
    """tau1 = 1.5 > fc1 at q2 = 0: joint 1 slides with a1 = (tau1 - fc1) / J11(0); joint 2 holds."""
    y0 = (0.3, 0.0, 0.0, 0.0)
    u = (1.5, 0.0)
    assert consistent_modes(0.0, y0, u, FC) == [(1, 0)]
    J = j_at(0.0)
    a1 = (u[0] - FC[0]) / J[0, 0]
    assert abs(J[0, 1] * a1) < FC[1]                    # why joint 2 stays stuck (0.16 < 1)
    ig = horizontal(y0)
    h, n = 0.01, 200
    ys, _, _ = run(ig, h, n, lambda t: u)
    ts = np.arange(n + 1) * h
    assert np.all(ys[:, 1] == 0.0) and np.all(ys[:, 3] == 0.0)
    # h = b sin q2 = 0 keeps the motion exactly uniformly accelerated
    assert np.abs(ys[:, 2] - a1 * ts).max() <= 1e-12
    assert np.abs(ys[:, 0] - (0.3 + 0.5 * a1 * ts ** 2)).max() <= 1e-12
    assert (ig.m1, ig.m2) == (1, 0)


def test_stuck_joint_breaks_free_when_the_torque_rises_mid_run():
    y0 = (0.3, 0.0, 0.0, 0.0)
    ig = horizontal(y0)
    h = 0.01
    run(ig, h, 50, lambda t: (0.5, 0.0))
    assert ig.y == y0
    t_on = 50 * h
    for k in range(50, 150):
        ig.advance(k * h, (k + 1) * h, 1.5, 0.0)
    a1 = 0.5 / j_at(0.0)[0, 0]
    T = 150 * h - t_on
    assert ig.y[2] == pytest.approx(a1 * T, rel=1e-12)
    assert ig.y[0] == pytest.approx(0.3 + 0.5 * a1 * T ** 2, rel=1e-12)
    assert ig.y[1] == 0.0 and ig.y[3] == 0.0


def test_coupling_breaks_the_other_joint_free():
    """tau2 = 2 on joint 2 only: holding joint 1 would need |J12 a2| = 1.03 > fc1, so both slide."""
    y0 = (0.0, 0.0, 0.0, 0.0)
    u = (0.0, 2.0)
    J = j_at(0.0)
    assert abs(J[0, 1] * (u[1] - FC[1]) / J[1, 1]) > FC[0]
    modes = consistent_modes(0.0, y0, u, FC)
    assert len(modes) == 1 and 0 not in modes[0]
    m = modes[0]
    ig = horizontal(y0)
    h, n = 0.01, 100
    ys, _, _ = run(ig, h, n, lambda t: u)
    assert (ig.m1, ig.m2) == m
    assert np.all(np.sign(ys[1:, 2:]) == np.array(m))
    ref = dop853_piecewise(0.0, y0, h, n, lambda t: u, friction=(FC[0] * m[0], FC[1] * m[1]))
    assert np.abs(ys[:, :2] - ref[:, :2]).max() <= 1e-8


def test_sliding_joint_stops_and_sticks_under_a_torque_below_the_coulomb_level():
    """qd1 = 0.05 against fc1 = 1 with tau1 = 0.5: decelerates at (1 - 0.5) / J11, stops, sticks."""
    y0 = (0.3, 0.0, 0.05, 0.0)
    u = (0.5, 0.0)
    dec = (FC[0] - u[0]) / j_at(0.0)[0, 0]
    t_stop = 0.05 / dec                                 # ~1.61 s
    q_stop = 0.3 + 0.05 ** 2 / (2 * dec)
    ig = horizontal(y0)
    h = 0.01
    n = int(t_stop / h) + 100
    ys, _, _ = run(ig, h, n, lambda t: u)
    ts = np.arange(n + 1) * h
    moving = ts < t_stop
    assert np.abs(ys[moving, 2] - (0.05 - dec * ts[moving])).max() <= 1e-12
    assert np.all(ys[~moving, 2] == 0.0) and np.all(ys[:, 3] == 0.0)
    assert np.abs(ys[~moving, 0] - q_stop).max() <= 1e-10
    assert np.all(ys[~moving, 0] == ys[-1, 0])          # stuck: no creep after the stop
    assert (ig.m1, ig.m2) == (0, 0)
    assert ig.n_events <= 3                             # start (joint 2 sticks), the stop


# -- the thesis' difference model -------------------------------------------------------
def test_euler_integrator_is_one_forward_euler_step():
    grav, fc, b = 9.81, (0.3, 0.2), (0.1, 0.05)
    y0 = (0.4, -0.7, 0.8, -0.6)
    u = (2.0, -1.0)
    h = 0.05
    ig = integrator.EulerIntegrator(coeffs(grav), fc, b, y0)
    ig.advance(0.0, h, *u)
    J, cqd, g = ref_parts(grav, y0)
    friction = np.array([fc[0] * np.sign(y0[2]) + b[0] * y0[2], fc[1] * np.sign(y0[3]) + b[1] * y0[3]])
    a = np.linalg.solve(J, np.asarray(u) - cqd - g - friction)
    expect = np.array(y0) + h * np.array([y0[2], y0[3], a[0], a[1]])
    assert np.abs(np.array(ig.y) - expect).max() <= 1e-14
    assert ig.n_eval == 1


@pytest.mark.parametrize("grav", [0.0, 9.81])
def test_rate_written_out_equals_the_solve_of_the_terms_bit_for_bit(grav):
    """_rate (the DP5 stages' derivative, _terms_at written out) and accel (_solve's sliding branch
    written out) give _solve's accelerations to the last bit, and _rate counts one evaluation, over
    random states, torques and sliding modes (with viscous and Coulomb friction)."""
    import random

    k = dynamics.coefficients(10.0, 5.0, 1.0, 0.5, 1.0, 0.5, 0.3, grav)
    rng = random.Random(4)
    for m1, m2 in ((1, 1), (-1, 1), (1, -1), (-1, -1)):
        a = integrator.ArmIntegrator(k, (0.3, 0.2), (0.1, 0.05), 1e-9, 1e-12, (0.0, 0.0, float(m1), float(m2)))
        b = integrator.ArmIntegrator(k, (0.3, 0.2), (0.1, 0.05), 1e-9, 1e-12, (0.0, 0.0, float(m1), float(m2)))
        assert (a.m1, a.m2) == (m1, m2)
        for _ in range(200):
            q1, q2 = rng.uniform(-7, 7), rng.uniform(-7, 7)
            v1, v2 = rng.uniform(-30, 30), rng.uniform(-30, 30)
            u1, u2 = rng.uniform(-500, 500), rng.uniform(-500, 500)
            n_a, n_b = a.n_eval, b.n_eval
            got = a._rate(q1, q2, v1, v2, u1, u2)
            b._cache = None
            want = b._solve((q1, q2, v1, v2), u1, u2, m1, m2)[:2]
            assert got == want and all(math.copysign(1, x) == math.copysign(1, y) for x, y in zip(got, want))
            assert a.n_eval - n_a == 1 and b.n_eval - n_b == 1
            y = (q1, q2, v1, v2)                           # accel (sliding branch written out) too,
            assert a.accel(y, u1, u2) == b._solve(y, u1, u2, m1, m2)[:2]   # first from fresh terms,
            assert a.accel(y, -u2, u1) == b._solve(y, -u2, u1, m1, m2)[:2]  # then from the cached ones
