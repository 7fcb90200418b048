"""Both FMUs as a host sees them through fmpy: interface, refusals, reset, sampling semantics.

Expected interface tables here are written from the issue's variable list and
docs/model.md sections 1, 2 and 4 (thesis values), not read from plant/controller
variables.py.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_lifetime import CalledAfterFatal, abandoned

from scara_cosim.controller import signals
from scara_cosim.controller.laws import dsmc
from scara_cosim.plant import dynamics, integrator

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4

# name: (unit or None, start)   -- docs/model.md section 1 thesis values; L2 = 0.6; grav = 0 (SCARA)
PLANT_PARAMS = {
    "J1": ("kg.m2", 10.0), "J2": ("kg.m2", 5.0), "M1": ("kg", 1.0), "M2": ("kg", 0.5),
    "L1": ("m", 1.0), "L2": ("m", 0.6), "l1": ("m", 0.5), "l2": ("m", 0.3), "grav": ("m/s2", 0.0),
    "fc1": ("N.m", 0.0), "fc2": ("N.m", 0.0), "b1": ("N.m.s/rad", 0.0), "b2": ("N.m.s/rad", 0.0),
    "q1_0": ("rad", 0.0), "q2_0": ("rad", 0.0), "qd1_0": ("rad/s", 0.0), "qd2_0": ("rad/s", 0.0),
    "integrator": (None, 0), "rtol": (None, None), "atol": (None, None),
    "payload": ("kg", 0.0),                                           # issue 16
}
PLANT_INPUTS = {"tau1": "N.m", "tau2": "N.m", "tau_dist1": "N.m", "tau_dist2": "N.m"}
PLANT_OUTPUTS = {"q1": "rad", "q2": "rad", "qd1": "rad/s", "qd2": "rad/s", "qdd1": "rad/s2", "qdd2": "rad/s2",
                 "E_kin": "J", "E_pot": "J", "E_total": "J", "x_tip": "m", "y_tip": "m"}
PLANT_EXTRA = {"n_deriv"}            # beyond the list: derivative evaluations (Integer output)
# docs/model.md sections 2 and 4: Fig. 13-18 design, q_d1 = -cos t, q_d2 = 2 - cos t
CTRL_PARAMS = {
    "Ts": ("s", 0.01), "lambda": ("1/s", 5.0), "phi": ("rad/s", 0.02), "gamma": ("rad/s", 0.01), "alpha": (None, 0.5),
    "computation_delay": (None, False), "law": (None, 0), "delay_fraction": (None, 0.0),   # issue 15
    "st_k1": (None, 3.0), "st_k2": ("rad/s3", 2.0), "st_L": ("rad/s3", 1.0),      # the super-twisting law
    "J1": ("kg.m2", 10.0), "J2": ("kg.m2", 5.0), "M1": ("kg", 1.0), "M2": ("kg", 0.5),
    "L1": ("m", 1.0), "l1": ("m", 0.5), "l2": ("m", 0.3),
    "ref_offset1": ("rad", 0.0), "ref_amp1": ("rad", 1.0), "ref_offset2": ("rad", 2.0), "ref_amp2": ("rad", 1.0),
    "ref_omega": ("rad/s", 1.0),
    # issue 16: the nominal payload, and the sampling and output effects (all ideal by default)
    "payload": ("kg", 0.0), "L2": ("m", 0.6), "encoder_counts": (None, 0), "rate_source": (None, 0),
    "noise_q": ("rad", 0.0), "noise_seed": (None, 0), "tau_max1": ("N.m", 0.0), "tau_max2": ("N.m", 0.0),
    # the rate estimators (rate_source 2, 3, 4)
    "observer_pole": (None, 0.8), "observer_noise_ratio": (None, 0.0), "smo_pole": (None, 0.8),
    "smo_layer": ("rad", 0.005), "red_L": ("rad/s2", 1.0),
}
CTRL_EXTRA = {"grav"}                # beyond the list: the nominal model's gravity
CTRL_INPUTS = {"q1": "rad", "q2": "rad", "qd1": "rad/s", "qd2": "rad/s"}
CTRL_OUTPUTS = {"tau1": "N.m", "tau2": "N.m", "s1": "rad/s", "s2": "rad/s", "e1": "rad", "e2": "rad",
                "q1_d": "rad", "q2_d": "rad"}
CTRL_FEEDTHROUGH = {"tau1", "tau2", "s1", "s2", "e1", "e2"}
# SI base-unit exponents (kg, m, s, rad) of every unit used
BASE = {"kg.m2": dict(kg=1, m=2), "kg": dict(kg=1), "m": dict(m=1), "m/s2": dict(m=1, s=-2),
        "N.m": dict(kg=1, m=2, s=-2), "N.m.s/rad": dict(kg=1, m=2, s=-1, rad=-1), "rad": dict(rad=1),
        "rad/s": dict(rad=1, s=-1), "rad/s2": dict(rad=1, s=-2), "rad/s3": dict(rad=1, s=-3), "J": dict(kg=1, m=2, s=-2),
        "s": dict(s=1), "1/s": dict(s=-1), "Hz": dict(s=-1)}
# issue 16: the TorqueDisturbance FMU
DIST_PARAMS = {"kind": (None, 0), "amplitude1": ("N.m", 0.0), "amplitude2": ("N.m", 0.0), "t_start": ("s", 0.0),
               "frequency": ("Hz", 0.0), "phase": ("rad", 0.0), "bandwidth": ("Hz", 1.0), "seed": (None, 0)}
DIST_OUTPUTS = {"d1": "N.m", "d2": "N.m"}


def _start(v):
    if v.type == "Boolean":
        return {"true": True, "false": False, "1": True, "0": False}[str(v.start).lower()]
    return int(v.start) if v.type == "Integer" else float(v.start)


# -- interface -----------------------------------------------------------------------------
@pytest.mark.parametrize("model, params, inputs, outputs, extra", [
    ("ScaraPlant", PLANT_PARAMS, PLANT_INPUTS, PLANT_OUTPUTS, PLANT_EXTRA),
    ("DsmcController", CTRL_PARAMS, CTRL_INPUTS, CTRL_OUTPUTS, CTRL_EXTRA),
    ("TorqueDisturbance", DIST_PARAMS, {}, DIST_OUTPUTS, set()),
])
def test_variables_causality_variability_unit_start(fmus, model, params, inputs, outputs, extra):
    f = fmus[model]
    vs = f.variables
    assert set(vs) == set(params) | set(inputs) | set(outputs) | extra
    assert len({v.valueReference for v in f.md.modelVariables}) == len(vs)
    for name, (unit, start) in params.items():
        v = vs[name]
        assert (v.causality, v.variability) == ("parameter", "fixed"), name
        assert v.unit == unit, name
        if start is not None:
            assert v.start is not None and _start(v) == start, name
    for name, unit in inputs.items():
        v = vs[name]
        assert (v.causality, v.variability, v.type, v.unit) == ("input", "continuous", "Real", unit), name
        assert float(v.start) == 0.0
    for name, unit in outputs.items():
        v = vs[name]
        assert (v.causality, v.variability, v.type, v.unit) == ("output", "continuous", "Real", unit), name
    if model != "TorqueDisturbance":
        assert vs["computation_delay" if model == "DsmcController" else "integrator"].type == (
            "Boolean" if model == "DsmcController" else "Integer")
    # every unit is defined, with the right SI base units
    defs = {u.name: u for u in f.md.unitDefinitions}
    used = {v.unit for v in f.md.modelVariables if v.unit}
    assert used <= set(defs)
    for name in used:
        bu = defs[name].baseUnit
        for dim in ("kg", "m", "s", "rad", "A", "K", "mol", "cd"):
            assert getattr(bu, dim) == BASE[name].get(dim, 0), (name, dim)


def test_plant_extras_and_tolerance_starts(fmus):
    vs = fmus["ScaraPlant"].variables
    assert (vs["n_deriv"].causality, vs["n_deriv"].type, vs["n_deriv"].variability) == ("output", "Integer", "discrete")
    assert 0.0 < float(vs["rtol"].start) < 1.0 and float(vs["atol"].start) > 0.0
    assert (fmus["DsmcController"].variables["grav"].causality,
            float(fmus["DsmcController"].variables["grav"].start)) == ("parameter", 0.0)


@pytest.mark.parametrize("model", ["ScaraPlant", "DsmcController"])
def test_validate_fmu_finds_nothing(fmus, model):
    assert validate_fmu(str(fmus[model].path)) == []


def _structure(path):
    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    vars_ = [sv.get("name") for sv in root.find("ModelVariables")]
    outs = {}
    for u in root.find("ModelStructure").find("Outputs"):
        deps = u.get("dependencies")
        outs[vars_[int(u.get("index")) - 1]] = None if deps is None else {vars_[int(i) - 1] for i in deps.split()}
    initial = {vars_[int(u.get("index")) - 1] for u in root.find("ModelStructure").find("InitialUnknowns")}
    return outs, initial


def test_plant_outputs_have_no_direct_dependency_on_inputs(fmus):
    outs, initial = _structure(fmus["ScaraPlant"].path)
    assert set(outs) == set(PLANT_OUTPUTS) | {"n_deriv"}
    # the attribute must be present and empty: absent would mean "depends on everything"
    assert all(deps == set() for deps in outs.values()), outs
    assert initial == set(outs)


def test_plant_outputs_do_not_change_when_inputs_are_set(instantiate):
    plant = instantiate("ScaraPlant")
    plant.init(grav=9.81, q1_0=0.4, qd2_0=0.3)
    plant.set(tau1=1.0, tau2=-0.5)
    plant.step(0.0, 0.01)
    before = plant.get(*PLANT_OUTPUTS)
    plant.set(tau1=50.0, tau2=20.0, tau_dist1=-3.0, tau_dist2=4.0)
    assert plant.get(*PLANT_OUTPUTS) == before
    plant.step(0.01, 0.01)
    assert plant.get(*PLANT_OUTPUTS) != before


def test_plant_initial_unknowns_in_initialization_mode(instantiate):
    """The outputs are InitialUnknowns: in Initialization Mode they follow the parameters set."""
    plant = instantiate("ScaraPlant")
    plant.slave.setupExperiment(startTime=0.0)
    plant.slave.enterInitializationMode()
    plant.set(grav=9.81, q1_0=0.3, q2_0=-0.2, qd1_0=0.1, tau1=0.5)
    k = dynamics.coefficients(10.0, 5.0, 1.0, 0.5, 1.0, 0.5, 0.3, 9.81)
    y0 = (0.3, -0.2, 0.1, 0.0)
    in_init = plant.get(*PLANT_OUTPUTS)
    kin, pot = dynamics.energy(k, *y0)
    assert in_init[:4] == list(y0)
    assert in_init[4:6] == list(dynamics.forward(k, *y0, 0.5, 0.0))
    assert in_init[6:9] == [kin, pot, kin + pot]
    plant.set(J2=0.0, M2=0.0)                   # will be refused: reading outputs must not fail
    assert plant.get(*PLANT_OUTPUTS) == in_init
    plant.set(J2=5.0, M2=0.5)
    plant.slave.exitInitializationMode()
    assert plant.get(*PLANT_OUTPUTS) == in_init  # the same values after initialisation
    assert plant.messages == []


def test_controller_tau_s_e_depend_directly_on_the_inputs(fmus):
    outs, initial = _structure(fmus["DsmcController"].path)
    assert set(outs) == set(CTRL_OUTPUTS)
    for name, deps in outs.items():
        assert deps == (set(CTRL_INPUTS) if name in CTRL_FEEDTHROUGH else set()), name
    assert initial == set(outs)
    # fmpy reads the same
    md = fmus["DsmcController"].md
    tau1 = next(u for u in md.outputs if u.variable.name == "tau1")
    assert {v.name for v in tau1.dependencies} == set(CTRL_INPUTS)


def test_default_experiment(fmus):
    assert float(fmus["DsmcController"].md.defaultExperiment.stepSize) == 0.01
    assert float(fmus["DsmcController"].md.defaultExperiment.stepSize) == CTRL_PARAMS["Ts"][1]
    assert float(fmus["ScaraPlant"].md.defaultExperiment.stepSize) == 0.01


# -- refused values ---------------------------------------------------------------------------
def refused(inst, params=None, inputs=None):
    """Initialise with ``params`` (then set ``inputs`` in step mode); return the FMICallException."""
    with pytest.raises(FMICallException) as info:
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        if params:
            inst.set(**params)
        inst.slave.exitInitializationMode()
        if inputs:
            inst.set(**inputs)
    return info.value


BAD = [
    # (model, params, inputs, words that the one message must contain)
    ("DsmcController", dict(Ts=0.0), None, ["Ts", "(0, inf)"]),
    ("DsmcController", dict(Ts=-0.01), None, ["Ts", "(0, inf)"]),
    ("DsmcController", dict(Ts=math.inf), None, ["Ts", "(0, inf)"]),
    ("DsmcController", dict(phi=0.0), None, ["phi", "(0, inf)"]),
    ("DsmcController", dict(phi=-0.02), None, ["phi", "(0, inf)"]),
    ("DsmcController", {"lambda": 0.0}, None, ["lambda", "(0, inf)"]),
    ("DsmcController", {"lambda": -5.0}, None, ["lambda", "(0, inf)"]),
    ("DsmcController", dict(gamma=-0.001), None, ["gamma", "[0, inf)"]),
    ("DsmcController", dict(alpha=0.0), None, ["alpha", "(0, 2)"]),
    ("DsmcController", dict(alpha=2.0), None, ["alpha", "(0, 2)"]),
    ("DsmcController", dict(alpha=-0.5), None, ["alpha", "(0, 2)"]),
    ("DsmcController", dict(alpha=math.nan), None, ["alpha", "(0, 2)"]),
    ("DsmcController", dict(J2=0.0, M2=0.0), None, ["J2", "M2", "must be > 0"]),
    ("DsmcController", dict(J1=-1.0), None, ["J1", "[0, inf)"]),
    ("DsmcController", dict(l2=-0.3), None, ["l2", "[0, inf)"]),
    ("DsmcController", None, dict(q1=math.nan), ["q1", "finite"]),
    ("DsmcController", None, dict(qd2=-math.inf), ["qd2", "finite"]),
    ("ScaraPlant", dict(J2=0.0, M2=0.0), None, ["J2", "M2", "must be > 0"]),
    ("ScaraPlant", dict(J1=0.0, M1=0.0, J2=0.0), None, ["J1", "M1", "must be > 0"]),
    ("ScaraPlant", dict(J1=-10.0), None, ["J1", "[0, inf)"]),
    ("ScaraPlant", dict(M2=-0.5), None, ["M2", "[0, inf)"]),
    ("ScaraPlant", dict(L1=-1.0), None, ["L1", "[0, inf)"]),
    ("ScaraPlant", dict(rtol=0.0), None, ["rtol", "(0, 1)"]),
    ("ScaraPlant", dict(rtol=-1e-9), None, ["rtol", "(0, 1)"]),
    ("ScaraPlant", dict(atol=0.0), None, ["atol", "(0, inf)"]),
    ("ScaraPlant", dict(atol=-1e-10), None, ["atol", "(0, inf)"]),
    ("ScaraPlant", dict(integrator=2), None, ["integrator", "{0, 1}"]),
    ("ScaraPlant", dict(q1_0=math.nan), None, ["q1_0", "finite"]),
    ("ScaraPlant", None, dict(tau1=math.nan), ["tau1", "finite"]),
    ("ScaraPlant", None, dict(tau_dist2=math.inf), ["tau_dist2", "finite"]),
]


@pytest.mark.parametrize("model, params, inputs, words", BAD,
                         ids=[f"{m}-{p or i}" for m, p, i, _ in BAD])
def test_bad_values_are_refused_with_one_message(instantiate, model, params, inputs, words):
    inst = instantiate(model)
    exc = refused(inst, params, inputs)
    assert exc.status in (ERROR, FATAL)
    assert len(inst.messages) == 1, inst.messages
    msg = inst.messages[0]
    assert msg.status in (ERROR, FATAL)
    for w in words:
        assert w in msg.text, (w, msg.text)


def test_host_survives_abandoning_refused_instances(instantiate):
    """Refuse, abandon, instantiate again, many times, then collect garbage and run normally.

    A refusal is fmi2Fatal, after which FMI 2.0 allows no call at all: each refused instance is
    abandoned (kept referenced, never reset nor freed), and a call to it is stopped before it
    reaches the FMU.  pythonfmu 0.7 releases the slave's objects when it reports the refusal; the
    FMU makes up for that release (fmi_runtime/shell.refuse), so the many abandoned instances leave
    nothing freed for the garbage collector to find."""
    import gc
    for i in range(6):
        for model, params in (("DsmcController", dict(Ts=-1.0)), ("ScaraPlant", dict(rtol=0.0))):
            inst = instantiate(model)
            assert refused(inst, params).status == FATAL
            inst.free()
            assert inst in abandoned()
        again = instantiate("DsmcController")  # refusal, then no reset: a new instance, refusal
        refused(again, dict(alpha=3.0))
        with pytest.raises(CalledAfterFatal, match="fmi2Reset called after the instance returned fatal"):
            again.slave.reset()
        again.free()
        fresh = instantiate("DsmcController")
        refused(fresh, dict(alpha=3.0))
        fresh.free()
        assert again in abandoned() and fresh in abandoned()
    gc.collect()
    ctrl = instantiate("DsmcController")
    ctrl.init()
    ctrl.set(q1=0.1, q2=0.2, qd1=0.0, qd2=0.0)
    ctrl.step(0.0, 0.01)
    assert math.isfinite(ctrl.get1("tau1"))
    gc.collect()


def test_jacobian_problem_is_not_reported_for_the_defaults(instantiate):
    for model in ("ScaraPlant", "DsmcController"):
        inst = instantiate(model)
        inst.init()
        assert inst.messages == []


@pytest.mark.parametrize("params, words", [
    (dict(phi=0.01, gamma=0.01), ["phi", "gamma"]),                 # phi <= gamma (beta = 1.5)
    (dict(phi=0.005, gamma=0.0, alpha=0.5), None),                  # fine: no warning
    (dict(phi=0.05, gamma=0.01, alpha=1.9), ["beta", "(0, 2)"]),    # beta = 2.1, phi > gamma
])
def test_thesis_conditions_are_warnings_not_errors(instantiate, params, words):
    ctrl = instantiate("DsmcController")
    ctrl.init(**params)                     # no exception
    if words is None:
        assert ctrl.messages == []
        return
    assert len(ctrl.messages) == 1, ctrl.messages
    assert ctrl.messages[0].status == WARNING
    for w in words:
        assert w in ctrl.messages[0].text
    ctrl.set(q1=0.1, q2=0.2, qd1=0.0, qd2=0.0)
    ctrl.step(0.0, 0.01)
    assert math.isfinite(ctrl.get1("tau1"))


def test_fixed_parameter_cannot_change_after_initialisation(instantiate):
    plant = instantiate("ScaraPlant")
    plant.init()
    with pytest.raises(FMICallException):
        plant.set(J1=3.0)
    assert len(plant.messages) == 1 and "J1" in plant.messages[0].text


def test_plant_refuses_a_step_from_the_wrong_time(instantiate):
    plant = instantiate("ScaraPlant")
    plant.init()
    plant.step(0.0, 0.01)
    with pytest.raises(FMICallException) as info:
        plant.step(0.5, 0.01)
    assert info.value.status in (DISCARD, ERROR)
    assert len(plant.messages) == 1 and "0.5" in plant.messages[0].text


# -- the plant FMU equals its integrator ---------------------------------------------------------
def test_plant_fmu_outputs_equal_the_integrator_and_dynamics(instantiate):
    params = dict(grav=9.81, fc1=0.3, fc2=0.2, b1=0.1, b2=0.05, q1_0=0.8, q2_0=-0.4, qd1_0=0.5, qd2_0=-0.2)
    plant = instantiate("ScaraPlant")
    plant.init(**params)
    h, n = 0.01, 200
    k = dynamics.coefficients(10.0, 5.0, 1.0, 0.5, 1.0, 0.5, 0.3, 9.81)
    rtol, atol = plant.get("rtol", "atol")
    ig = integrator.ArmIntegrator(k, (0.3, 0.2), (0.1, 0.05), rtol, atol, (0.8, -0.4, 0.5, -0.2))
    for i in range(n):
        u = (3.0 * math.sin(2.0 * i * h), -1.0 + 0.5 * math.cos(i * h))
        d = (0.1, -0.05)
        plant.set(tau1=u[0], tau2=u[1], tau_dist1=d[0], tau_dist2=d[1])
        plant.step(i * h, h)
        ig.advance(i * h, i * h + h, u[0] + d[0], u[1] + d[1])    # the FMU ends at t + h
        out = dict(zip(PLANT_OUTPUTS, plant.get(*PLANT_OUTPUTS)))
        assert (out["q1"], out["q2"], out["qd1"], out["qd2"]) == ig.y      # bit for bit
        assert (out["qdd1"], out["qdd2"]) == ig.accel(ig.y, u[0] + d[0], u[1] + d[1])
        kin, pot = dynamics.energy(k, *ig.y)
        assert (out["E_kin"], out["E_pot"], out["E_total"]) == (kin, pot, kin + pot)
        x = 1.0 * math.sin(ig.y[0]) + 0.6 * math.sin(ig.y[0] + ig.y[1])
        y = -1.0 * math.cos(ig.y[0]) - 0.6 * math.cos(ig.y[0] + ig.y[1])
        assert (out["x_tip"], out["y_tip"]) == pytest.approx((x, y), abs=1e-15)
    # n_deriv counts every evaluation of the mass matrix and the non-input torques; per
    # communication step: 6 for the step (the first stage and the qdd output reuse the
    # evaluation at the end of the last step); measured ~6; budget 11
    n_deriv = plant.get1("n_deriv")
    # the FMU's qdd output at exitInitializationMode evaluates y0, which its first step reuses;
    # the bare integrator evaluates y0 in its first step instead: the same count
    assert n_deriv == ig.n_eval
    assert n_deriv / n <= 11


def test_fig11_through_the_plant_fmu(instantiate):
    """grav = 9.81, fc1 = fc2 = 1, q0 = (1, 0.5), no torque: E_total never rises; rates end exactly 0."""
    plant = instantiate("ScaraPlant")
    plant.init(grav=9.81, fc1=1.0, fc2=1.0, q1_0=1.0, q2_0=0.5)
    h, n = 0.01, 2000
    E = [plant.get1("E_total")]
    for i in range(n):
        plant.step(i * h, h)
        E.append(plant.get1("E_total"))
    E = np.array(E)
    assert np.diff(E).max() <= 64 * np.finfo(float).eps * 9.81 * 1.15      # see test_integrator
    assert plant.get("qd1", "qd2", "qdd1", "qdd2") == [0.0, 0.0, 0.0, 0.0]
    assert E[-1] < E[0] - 5.0
    assert plant.get1("n_deriv") / n <= 12


# -- both FMUs, reset ---------------------------------------------------------------------------
def _configure(plant, ctrl):
    for f in (plant, ctrl):
        f.slave.setupExperiment(startTime=0.0)
        f.slave.enterInitializationMode()
    plant.set(grav=9.81, fc1=0.2, fc2=0.1, q1_0=0.3, qd2_0=0.4)
    ctrl.set(grav=9.81, phi=0.03)
    plant.slave.exitInitializationMode()
    ctrl.slave.exitInitializationMode()


def test_reset_then_rerun_is_bit_identical(instantiate, gs):
    plant, ctrl = instantiate("ScaraPlant"), instantiate("DsmcController")
    _configure(plant, ctrl)
    first = gs(plant, ctrl, 150, 0.01, record_plant=("q1", "q2", "qd1", "qd2", "qdd1", "E_total"))
    n1 = plant.get1("n_deriv")
    plant.slave.reset()
    ctrl.slave.reset()
    _configure(plant, ctrl)
    second = gs(plant, ctrl, 150, 0.01, record_plant=("q1", "q2", "qd1", "qd2", "qdd1", "E_total"))
    assert second == first
    assert plant.get1("n_deriv") == n1
    # and a fresh pair of instances gives the same
    p2, c2 = instantiate("ScaraPlant"), instantiate("DsmcController")
    _configure(p2, c2)
    assert gs(p2, c2, 150, 0.01, record_plant=("q1", "q2", "qd1", "qd2", "qdd1", "E_total")) == first
    assert plant.messages == [] and ctrl.messages == []


# -- controller sampling semantics -----------------------------------------------------------------
OUT = tuple(CTRL_OUTPUTS)


def measurement(t):
    """A synthetic measurement sequence (open loop): smooth, not the reference."""
    return dict(q1=-0.9 + 0.3 * math.sin(2 * t), q2=1.1 + 0.2 * t, qd1=0.6 * math.cos(2 * t), qd2=0.2 - 0.1 * t)


def law_samples(n, Ts=0.01):
    """The DSMC law run in-process on the measurement sequence: sample k for k = 0..n-1."""
    ref = signals.Reference(0.0, 1.0, 2.0, 1.0, 1.0)
    law = dsmc.Dsmc(Ts, 5.0, 0.02, 0.01, 0.5, ref, dynamics.coefficients(10.0, 5.0, 1.0, 0.5, 1.0, 0.5, 0.3, 0.0))
    out = []
    for k in range(n):
        m = measurement(k * Ts)
        s = law.compute(k, m["q1"], m["q2"], m["qd1"], m["qd2"])
        law.commit(s)
        out.append(tuple(s))
    return out


def blank(t=0.0):
    return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -math.cos(t), 2.0 - math.cos(t))


N = 60


def test_direct_feedthrough_outputs_are_the_law_at_each_instant(instantiate):
    ctrl = instantiate("DsmcController")
    ctrl.init()
    want = law_samples(N)
    for k in range(N):
        ctrl.set(**measurement(k * 0.01))
        assert tuple(ctrl.get(*OUT)) == want[k]
        ctrl.step(k * 0.01, 0.01)


def test_computation_delay_shows_sample_k_from_the_next_instant(instantiate):
    ctrl = instantiate("DsmcController")
    ctrl.init(computation_delay=True)
    want = law_samples(N)
    for k in range(N):
        before = tuple(ctrl.get(*OUT))
        ctrl.set(**measurement(k * 0.01))
        after = tuple(ctrl.get(*OUT))
        assert before == after                     # outputs never depend on the current inputs
        assert after == (blank() if k == 0 else want[k - 1])
        ctrl.step(k * 0.01, 0.01)


def test_reading_twice_or_setting_the_same_inputs_twice_does_not_advance(instantiate):
    for delay in (False, True):
        plain, busy = instantiate("DsmcController"), instantiate("DsmcController")
        plain.init(computation_delay=delay)
        busy.init(computation_delay=delay)
        for k in range(N):
            m = measurement(k * 0.01)
            plain.set(**m)
            a = tuple(plain.get(*OUT))
            busy.set(**m)
            b1 = tuple(busy.get(*OUT))
            b2 = tuple(busy.get(*OUT))
            busy.set(**m)
            b3 = tuple(busy.get(*OUT))
            busy.set(q1=5.0, q2=-3.0, qd1=1.0, qd2=2.0)     # a different measurement, then back
            busy.get(*OUT)
            busy.set(**m)
            b4 = tuple(busy.get(*OUT))
            assert a == b1 == b2 == b3 == b4
            plain.step(k * 0.01, 0.01)
            busy.step(k * 0.01, 0.01)


@pytest.mark.parametrize("delay", [False, True])
def test_master_step_of_a_quarter_sample_holds_the_outputs(instantiate, delay):
    ctrl = instantiate("DsmcController")
    ctrl.init(computation_delay=delay)
    want = law_samples(N // 2)
    Ts, h = 0.01, 0.0025
    for j in range(4 * (N // 2)):
        t = j * h
        k, sub = divmod(j, 4)
        ctrl.set(**measurement(k * Ts)) if sub == 0 else ctrl.set(**measurement(t))   # inputs keep moving
        got = tuple(ctrl.get(*OUT))
        if delay:
            expect = blank() if k == 0 else want[k - 1]
        else:
            expect = want[k]                 # at the instant: from the inputs; after it: held
        assert got == expect, (j, got, expect)
        ctrl.step(t, h)


def test_step_crossing_a_sample_instant_is_discarded_naming_ts(instantiate):
    ctrl = instantiate("DsmcController")
    ctrl.init()
    want = law_samples(3)
    ctrl.set(**measurement(0.0))
    with pytest.raises(FMICallException) as info:
        ctrl.step(0.0, 0.015)
    assert info.value.status == DISCARD
    assert len(ctrl.messages) == 1 and "Ts = 0.01" in ctrl.messages[0].text
    # nothing was committed: the run goes on as if the bad step had not been tried
    assert tuple(ctrl.get(*OUT)) == want[0]
    ctrl.step(0.0, 0.01)
    for sub in range(3):
        ctrl.set(**measurement(0.01))
        ctrl.step(0.01 + sub * 0.0025, 0.0025)
    with pytest.raises(FMICallException) as info:         # from 0.0175 to 0.0225 crosses 0.02
        ctrl.step(0.0175, 0.005)
    assert info.value.status == DISCARD
    assert len(ctrl.messages) == 2 and "Ts = 0.01" in ctrl.messages[1].text
    ctrl.step(0.0175, 0.0025)
    ctrl.set(**measurement(0.02))
    assert tuple(ctrl.get(*OUT)) == want[2]


def test_jacobi_master_sees_direct_feedthrough_one_sample_late(instantiate):
    """Read the outputs before setting the inputs at t_k (Jacobi): the held sample k-1 (docstring)."""
    ctrl = instantiate("DsmcController")
    ctrl.init()
    want = law_samples(N)
    for k in range(N):
        got = tuple(ctrl.get(*OUT))
        assert got == (blank() if k == 0 else want[k - 1])
        ctrl.set(**measurement(k * 0.01))
        ctrl.step(k * 0.01, 0.01)


# -- fmi2GetReal / fmi2SetReal: the fast paths give what the general ones give ----------------------
@pytest.mark.parametrize("model", ["ScaraPlant", "DsmcController"])
def test_every_way_of_asking_for_the_outputs_gives_the_same_values(instantiate, model):
    """All Real outputs in table order (served whole), one at a time, reversed, and mixed with a
    parameter and an input (the general path through the variables' getters) agree exactly."""
    from scara_cosim.controller import variables as cv
    from scara_cosim.plant import variables as pv
    table = pv if model == "ScaraPlant" else cv
    inst = instantiate(model)
    inst.init()
    if model == "DsmcController":
        inst.set(q1=0.1, q2=0.2, qd1=-0.3, qd2=0.4)
    else:
        inst.set(tau1=3.0, tau2=-1.0)
        inst.step(0.0, 0.01)
    names = [n for n in table.OUTPUTS if table.ROWS[n].type == "Real"]
    vrs = [inst.vr(n) for n in names]
    whole = inst.slave.getReal(vrs)
    single = [inst.slave.getReal([vr])[0] for vr in vrs]
    backwards = inst.slave.getReal(vrs[::-1])[::-1]
    param, inp = table.TABLE[0].name, table.INPUTS[0]
    mixed = inst.slave.getReal([inst.vr(param)] + vrs + [inst.vr(inp)])
    assert whole == single == backwards == mixed[1:-1]
    assert mixed[0] == table.ROWS[param].start and mixed[-1] == inst.get1(inp)
    assert not inst.messages


@pytest.mark.parametrize("order", ["in table order", "reversed", "one at a time"])
def test_inputs_set_any_way_reach_the_model_alike(instantiate, gs, order):
    """The controller's inputs set as one run (a slice), reversed (value by value) or one at a
    time give the same torque; setting inputs before initialisation together with parameters (the
    general path) works too."""
    values = dict(q1=0.1, q2=0.2, qd1=-0.3, qd2=0.4)
    ref = instantiate("DsmcController")
    ref.init()
    ref.slave.setReal([ref.vr(n) for n in values], list(values.values()))
    want = ref.get("tau1", "tau2", "s1", "s2")
    inst = instantiate("DsmcController")
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    inst.slave.setReal([inst.vr("lambda"), inst.vr("q1")], [5.0, 0.0])     # parameter and input: general path
    inst.slave.exitInitializationMode()
    names = list(values)
    if order == "reversed":
        names = names[::-1]
    if order == "one at a time":
        for n in names:
            inst.slave.setReal([inst.vr(n)], [values[n]])
    else:
        inst.slave.setReal([inst.vr(n) for n in names], [values[n] for n in names])
    assert inst.get("tau1", "tau2", "s1", "s2") == want
    assert not inst.messages
