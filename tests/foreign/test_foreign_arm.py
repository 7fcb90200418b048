"""The foreign arm TextbookArm (tests/foreign_fmus.py) alone in fmpy, and in a loop with the foreign C PD controller.

Its energy without torque and friction, its monotone loss to friction, its error against scipy's solution
of SPEC.md section 1 (fourth order in h_max), its disturbance inputs, and the PD loop near a set point
against the sampled linear loop.  Nothing here imports scara_cosim.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, Sequence

import foreign_fmus as F
import numpy as np
import pytest
from fmpy import read_model_description
from foreign_fmus import Slave
from scipy.integrate import solve_ivp

TS = 0.01


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("foreign_arm")


ARM = {"J1": 10.0, "J2": 5.0, "M1": 1.0, "M2": 0.5, "L1": 1.0, "l1": 0.5, "l2": 0.3}


def inertia(q2: float, p: Dict[str, float]) -> np.ndarray:
    """J(q) of SPEC.md section 1 [kg.m2]."""
    c = math.cos(q2)
    j11 = (p["J1"] + p["J2"] + p["M1"] * p["l1"] ** 2
           + p["M2"] * (p["L1"] ** 2 + p["l2"] ** 2 + 2 * p["L1"] * p["l2"] * c))
    j12 = p["M2"] * (p["l2"] ** 2 + p["L1"] * p["l2"] * c) + p["J2"]
    return np.array([[j11, j12], [j12, p["M2"] * p["l2"] ** 2 + p["J2"]]])


def energy(x: Sequence[float], p: Dict[str, float]) -> float:
    """E = 1/2 qd' J qd + V of SPEC.md section 1 [J]."""
    qd = np.array(x[2:4])
    a, b = p["M1"] * p["l1"] + p["M2"] * p["L1"], p["M2"] * p["l2"]
    v = -p["grav"] * (a * math.cos(x[0]) + b * math.cos(x[0] + x[1]))
    return 0.5 * qd @ inertia(x[1], p) @ qd + v


def spec_rhs(x: Sequence[float], tau: Sequence[float], p: Dict[str, float]) -> np.ndarray:
    """SPEC.md section 1 solved for qdd (viscous and Coulomb friction): d(q1, q2, qd1, qd2)/dt."""
    q1, q2, v1, v2 = x
    h = p["M2"] * p["L1"] * p["l2"] * math.sin(q2)
    cqd = np.array([-h * (2 * v1 * v2 + v2 ** 2), h * v1 ** 2])
    a, b = p["M1"] * p["l1"] + p["M2"] * p["L1"], p["M2"] * p["l2"]
    g = p["grav"] * np.array([a * math.sin(q1) + b * math.sin(q1 + q2), b * math.sin(q1 + q2)])
    qdd = np.linalg.solve(inertia(q2, p), np.asarray(tau) - cqd - g - np.array([p["b1"] * v1 + p["fc1"] * np.sign(v1),
                                                                               p["b2"] * v2 + p["fc2"] * np.sign(v2)]))
    return np.array([v1, v2, qdd[0], qdd[1]])


def run_arm(fmu: Path, start: Dict[str, float], torques: np.ndarray, h: float = TS) -> np.ndarray:
    """States (q1, q2, qd1, qd2) at t = 0, h, ..., the torques (tau1, tau2) held over each step."""
    s = Slave(fmu, start=start)
    try:
        out = [s.get(["q1", "q2", "qd1", "qd2"])]
        for k, tau in enumerate(torques):
            s.set({"tau1": tau[0], "tau2": tau[1]})
            s.step(k * h, h)
            out.append(s.get(["q1", "q2", "qd1", "qd2"]))
    finally:
        s.close()
    return np.array(out)


def test_arm_model_description_units_and_no_feedthrough(folder):
    md = read_model_description(F.py_rk4_plant(folder), validate=True)
    v = {x.name: x for x in md.modelVariables}
    assert [o.variable.name for o in md.outputs] == ["q1", "q2", "qd1", "qd2"]
    assert all(o.dependencies == [] for o in md.outputs)
    assert {n: v[n].unit for n in ("tau1", "tau_dist2", "q1", "qd2", "J1", "h_max")} == {
        "tau1": "N.m", "tau_dist2": "N.m", "q1": "rad", "qd2": "rad/s", "J1": "kg.m2", "h_max": "s"}
    assert {n: float(v[n].start) for n in ARM} == ARM
    bare = read_model_description(F.py_rk4_plant(folder, disturbance_inputs=False), validate=True)
    assert [x.name for x in bare.modelVariables if x.causality == "input"] == ["tau1", "tau2"]


def test_both_arm_variants_run_side_by_side_in_one_process(folder):
    torques = np.tile([1.5, -0.5], (10, 1))
    with_inputs = Slave(F.py_rk4_plant(folder))
    try:
        bare = run_arm(F.py_rk4_plant(folder, disturbance_inputs=False), {}, torques)
        full = run_arm(F.py_rk4_plant(folder), {}, torques)
    finally:
        with_inputs.close()
    assert bare[-1, 2] > 0.0 and np.array_equal(bare, full)


@pytest.mark.parametrize("grav", [0.0, 9.81])
def test_arm_conserves_energy_without_torque_and_friction(folder, grav):
    p = {**ARM, "grav": grav}
    x = run_arm(F.py_rk4_plant(folder), {"grav": grav, "q1_0": 0.4, "q2_0": 1.2, "qd1_0": 1.5, "qd2_0": -2.0},
                np.zeros((200, 2)))
    e = np.array([energy(row, p) for row in x])
    assert np.ptp(x[:, 1]) > 1.0                                 # it moved: the coupling terms worked
    assert np.max(np.abs(e - e[0])) <= 1e-10 * abs(e[0])


def test_arm_loses_energy_monotonically_to_viscous_friction(folder):
    p = {**ARM, "grav": 9.81}
    x = run_arm(F.py_rk4_plant(folder), {"grav": 9.81, "b1": 2.0, "b2": 1.0, "q1_0": 1.0, "q2_0": -0.5},
                np.zeros((300, 2)))
    e = np.array([energy(row, p) for row in x])
    assert np.all(np.diff(e) < 0.0) and e[-1] < e[0] - 1.0


def _scipy_reference(p, x0, torques) -> np.ndarray:
    out = [np.array(x0)]
    for k, tau in enumerate(torques):
        r = solve_ivp(lambda t, x, tau=tau: spec_rhs(x, tau, p), (k * TS, (k + 1) * TS), out[-1],
                      method="DOP853", rtol=1e-13, atol=1e-13)
        out.append(r.y[:, -1])
    return np.array(out)


def test_arm_matches_scipy_with_the_error_of_a_fourth_order_method(folder):
    p = {**ARM, "grav": 9.81, "b1": 0.5, "b2": 0.3, "fc1": 0.0, "fc2": 0.0}
    start = {"grav": 9.81, "b1": 0.5, "b2": 0.3, "q1_0": 0.2, "q2_0": 0.7, "qd1_0": -0.4, "qd2_0": 1.1}
    k = np.arange(100)[:, None]
    torques = np.hstack([30.0 * np.sin(0.11 * k), 10.0 * np.cos(0.07 * k)])
    ref = _scipy_reference(p, [0.2, 0.7, -0.4, 1.1], torques)
    fmu = F.py_rk4_plant(folder)
    err = {h: np.max(np.abs(run_arm(fmu, {**start, "h_max": h}, torques) - ref)) for h in (TS, TS / 2, 1e-4)}
    order = math.log2(err[TS] / err[TS / 2])
    assert 3.7 < order < 4.3                                     # RK4: the error falls as h^4
    assert err[1e-4] <= 2 * err[TS] * (1e-4 / TS) ** 4 + 1e-11   # at the default h_max: h^4 down to round-off


def test_arm_coulomb_friction_matches_scipy_while_the_joints_keep_moving(folder):
    p = {**ARM, "grav": 0.0, "b1": 0.0, "b2": 0.0, "fc1": 2.0, "fc2": 1.0}
    start = {"fc1": 2.0, "fc2": 1.0, "q2_0": 0.5, "qd1_0": 1.0, "qd2_0": -1.5}
    torques = np.zeros((30, 2))
    ref = _scipy_reference(p, [0.0, 0.5, 1.0, -1.5], torques)
    x = run_arm(F.py_rk4_plant(folder), start, torques)
    assert np.all(ref[:, 2] > 0.1) and np.all(ref[:, 3] < -0.1)   # no velocity crosses zero: sign(qd) is smooth
    assert energy(ref[-1], p) < energy(ref[0], p) - 0.1          # and the friction took energy out
    assert np.max(np.abs(x - ref)) <= 1e-10


def test_arm_disturbance_inputs_add_to_the_torque(folder):
    fmu = F.py_rk4_plant(folder)
    torques = np.tile([5.0, -2.0], (20, 1))
    s = Slave(fmu)
    try:
        for k in range(20):
            s.set({"tau1": 2.0, "tau2": -3.0, "tau_dist1": 3.0, "tau_dist2": 1.0})
            s.step(k * TS, TS)
        split = s.get(["q1", "q2", "qd1", "qd2"])
    finally:
        s.close()
    assert split == pytest.approx(list(run_arm(fmu, {}, torques)[-1]), rel=1e-14, abs=1e-15)


def test_c_pd_and_rk4_arm_follow_the_sampled_linear_loop_to_the_set_point(folder):
    """The two foreign FMUs in a loop of their own at Ts = 0.01 s, default gains, set point q* = (0, 2) rad.

    Near q* the loop is linear: e = q - q*, M = J(q*), the torque -Kp e_k - Kd ed_k held over each sample, so
    x_(k+1) = Phi x_k with the exact zero-order-hold update of M e'' = u.  From t = 8 s (|e| ~ 1e-6 rad, so the
    neglected terms, quadratic in e, are ~1e-6 of it) 200 samples of the co-simulation follow Phi^200.
    """
    ctl = Slave(F.c_pd_controller(folder), start={"mode": 1})
    arm = Slave(F.py_rk4_plant(folder))
    states = []
    try:
        for k in range(1001):
            y = arm.get(["q1", "q2", "qd1", "qd2"])
            states.append(np.array(y) - [0.0, 2.0, 0.0, 0.0])
            ctl.set(dict(zip(("q1", "q2", "qd1", "qd2"), y)))
            arm.set(dict(zip(("tau1", "tau2"), ctl.get(["tau1", "tau2"]))))
            ctl.step(k * TS, TS)
            arm.step(k * TS, TS)
    finally:
        ctl.close()
        arm.close()
    minv = np.linalg.inv(inertia(2.0, ARM))
    ad = np.block([[np.eye(2), TS * np.eye(2)], [np.zeros((2, 2)), np.eye(2)]])
    bd = np.vstack([TS ** 2 / 2 * minv, TS * minv])
    gains = np.hstack([np.diag([400.0, 200.0]), np.diag([80.0, 40.0])])
    phi = ad - bd @ gains
    assert max(abs(np.linalg.eigvals(phi))) < 1.0                # the default gains: a stable sampled loop
    predicted = np.linalg.matrix_power(phi, 200) @ states[800]
    assert np.linalg.norm(states[1000]) < 0.1 * np.linalg.norm(states[800])
    assert np.linalg.norm(states[1000] - predicted) <= 1e-3 * np.linalg.norm(states[1000])
