"""ScaraPlant as an FMI 3.0 Model Exchange FMU (``build --fmi-version 3 --interface model-exchange``).

* the build: fmpy's validation is clean; Model Exchange only, four continuous states q1, q2, qd1,
  qd2 with their derivatives, nominals, dependencies; the Co-Simulation plant's variables;
  deterministic; the controller and disturbance beside it are ``build --fmi-version 3``'s, byte
  for byte, and the default interface (co-simulation) is that build, byte for byte;
* another tool's solver: fmpy.simulate_fmu with CVODE under a constant and a piecewise-constant
  torque equals our Co-Simulation plant within 100 x CVODE's local tolerance, and converges to it
  as the tolerance shrinks;
* Coulomb friction by event indicators: under CVODE's root finding the arm sticks and breaks away
  at the samples where the Co-Simulation plant's event search has it stuck and sliding;
* our own loop (``run --engine model-exchange``, scipy's DOP853 between the communication points)
  equals the Co-Simulation loop within n x (atol + rtol |x|), n the number of communication steps,
  and keeps the thesis' five outcomes; Jacobi, substeps, a disturbance and Coulomb friction too;
* a strict host's event iteration (every flag of fmi3UpdateDiscreteStates true before the call, as
  fmusim and the standard's pseudo-code): every flag comes back as the plant answers it, and the
  iteration ends;
* a fractional delay (t_k + d Ts a communication point of the one master) equals the Co-Simulation loop
  within the same bound;
* the Euler integrator is refused with one line, nothing written.
"""
from __future__ import annotations

import zipfile
from ctypes import byref
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from scara_cosim import api, cli
from scara_cosim.fmutools import build, build_fmi3, build_me
from scara_cosim.plant import model_exchange as me, variables
from scara_cosim.system import scenario

THESIS = ("thesis-fig13", "thesis-fig19", "thesis-fig25", "thesis-fig29", "thesis-fig35")
STATES = list(me.STATES)
START = {"b1": 0.3, "b2": 0.2, "grav": 9.81, "q1_0": 0.2, "q2_0": -0.4}
RTOL_CVODE = 1e-8


def _md(path: Path):
    return fmpy.read_model_description(str(path), validate=True)


def test_fmpy_validation_is_clean_and_model_exchange_only(me_dir):
    plant = me_dir / "ScaraPlant.fmu"
    assert validate_fmu(str(plant)) == []
    md = _md(plant)
    assert md.fmiVersion == "3.0" and md.modelExchange is not None and md.coSimulation is None
    assert [d.variable.name for d in md.derivatives] == list(me.DERIVATIVES)
    assert [d.variable.derivative.name for d in md.derivatives] == STATES
    by_name = {v.name: v for v in md.modelVariables}
    for s, d, unit in zip(STATES, me.DERIVATIVES, me.DER_UNITS):
        assert float(by_name[s].nominal) == 1.0 and float(by_name[d].nominal) == 1.0
        assert by_name[d].unit == unit and by_name[s].unit == variables.ROWS[s].unit
    deps = {d.variable.name: sorted(v.name for v in d.dependencies) for d in md.derivatives}
    assert deps["der(q1)"] == ["qd1"]
    assert deps["der(qd1)"] == sorted(STATES + list(variables.INPUTS))
    assert {u.variable.name for u in md.initialUnknowns} == set(variables.OUTPUTS) | set(me.DERIVATIVES)
    assert [z.variable.name for z in md.eventIndicators] == list(me.INDICATORS)
    for model in ("DsmcController", "TorqueDisturbance"):
        assert validate_fmu(str(me_dir / f"{model}.fmu")) == []


def test_same_variables_as_the_cosimulation_plant(me_dir, tmp_path):
    build_fmi3.build_all(tmp_path)
    cs = {v.name: v for v in _md(tmp_path / "ScaraPlant.fmu").modelVariables}
    mx = {v.name: v for v in _md(me_dir / "ScaraPlant.fmu").modelVariables}
    assert set(mx) == set(cs) | set(me.DERIVATIVES) | set(me.INDICATORS)
    for name, v in cs.items():
        w = mx[name]
        assert (w.causality, w.variability, w.unit, w.start, w.description) == \
            (v.causality, v.variability, v.unit, v.start, v.description), name
        if name != "time":
            assert w.valueReference == v.valueReference
    for model in ("DsmcController", "TorqueDisturbance"):       # byte for byte build_fmi3's
        assert (me_dir / f"{model}.fmu").read_bytes() == (tmp_path / f"{model}.fmu").read_bytes()


def test_build_is_deterministic_and_the_default_interface_unchanged(me_dir, tmp_path):
    assert cli.main(["build", "--fmi-version", "3", "--interface", "model-exchange", "--out", str(tmp_path / "a")]) == 0
    for model in build.MODELS:
        assert (tmp_path / "a" / f"{model}.fmu").read_bytes() == (me_dir / f"{model}.fmu").read_bytes()
    assert cli.main(["build", "--fmi-version", "3", "--out", str(tmp_path / "d")]) == 0
    build_fmi3.build_all(tmp_path / "c")
    for model in build.MODELS:
        assert (tmp_path / "d" / f"{model}.fmu").read_bytes() == (tmp_path / "c" / f"{model}.fmu").read_bytes()
    # the Co-Simulation FMUs bundle no Model Exchange module (their build ids and bytes are today's)
    assert ("plant", "fmu_me") not in build.runtime_modules("ScaraPlant")
    with zipfile.ZipFile(tmp_path / "c" / "ScaraPlant.fmu") as zf:
        assert not [n for n in zf.namelist() if "fmu_me" in n or "model_exchange" in n]


def test_model_exchange_needs_fmi3(capsys):
    assert cli.main(["build", "--interface", "model-exchange"]) == 2
    assert capsys.readouterr().err.strip().endswith(
        "interface 'model-exchange' needs fmi_version '3' (FMI 3.0, pythonfmu3): pythonfmu (FMI 2.0) builds "
        "Co-Simulation FMUs only")


# -- fmpy's CVODE ------------------------------------------------------------------------------------

def _signal(rows):
    names = ("time", "tau1", "tau2", "tau_dist1", "tau_dist2")
    return np.array([r + (0.0, 0.0) for r in rows], dtype=[(n, np.float64) for n in names])


CONSTANT = _signal([(0.0, 5.0, -2.0), (3.0, 5.0, -2.0)])
STEPS = _signal([(0.0, 5.0, -2.0), (1.0, 5.0, -2.0), (1.0, -3.0, 1.0), (2.0, -3.0, 1.0), (2.0, 0.0, 4.0),
                 (3.0, 0.0, 4.0)])


def _cvode(me_dir: Path, signal, rtol: float):
    return fmpy.simulate_fmu(str(me_dir / "ScaraPlant.fmu"), fmi_type="ModelExchange", solver="CVode",
                             stop_time=3.0, output_interval=0.01, relative_tolerance=rtol, start_values=START,
                             input=signal, output=STATES)


def _cs(fmu_dir: Path, signal):
    return fmpy.simulate_fmu(str(fmu_dir / "ScaraPlant.fmu"), stop_time=3.0, output_interval=0.01,
                             start_values=START, input=signal, output=STATES)


def _error(a, b) -> float:
    """max |a - b| over the states at b's times, relative to CVODE's tolerance scale 1 + max |x|."""
    worst = 0.0
    for n in STATES:
        keep = np.r_[np.diff(a["time"]) > 0, True]          # an event repeats its time: the last value
        at = np.interp(b["time"], a["time"][keep], a[n][keep])
        worst = max(worst, float(np.max(np.abs(at - b[n]))) / (1.0 + float(np.max(np.abs(b[n])))))
    return worst


@pytest.mark.parametrize("signal", [CONSTANT, STEPS], ids=["constant", "piecewise-constant"])
def test_fmpy_cvode_equals_the_cosimulation_plant(me_dir, fmu_dir, signal):
    """CVODE keeps each step's local error within rtol (|x| + nominal), nominal 1 (abstol = rtol x nominal);
    the global error over the 300 output intervals is asserted within 100 x that, and it shrinks
    with the tolerance (the Co-Simulation plant, at rtol 1e-11, is the reference)."""
    cs = _cs(fmu_dir, signal)
    coarse = _error(_cvode(me_dir, signal, RTOL_CVODE), cs)
    assert coarse <= 100 * RTOL_CVODE
    fine = _error(_cvode(me_dir, signal, RTOL_CVODE / 100), cs)
    assert fine < coarse / 10
    assert abs(cs["qd1"][-1]) > 0.1          # the arm moves: the comparison is not of zeros


STICK = {"fc1": 2.0, "fc2": 1.0, "b1": 0.1, "qd1_0": 0.1, "qd2_0": -0.5}
BREAK_AWAY = _signal([(0.0, 0.5, 0.2), (2.0, 0.5, 0.2), (2.0, 6.0, 0.2), (3.0, 6.0, 0.2)])


def test_the_arm_sticks_and_breaks_away_as_in_the_cosimulation_plant(me_dir, fmu_dir):
    """Torques (0.5, 0.2) N.m below fc (2, 1) N.m: both joints come to rest and stick; at t = 2 s
    tau1 = 6 N.m > fc1 breaks joint 1 away (and joint 2 with it, through the coupling)."""
    out = fmpy.simulate_fmu(str(me_dir / "ScaraPlant.fmu"), fmi_type="ModelExchange", solver="CVode",
                            stop_time=3.0, output_interval=0.01, relative_tolerance=RTOL_CVODE,
                            start_values=STICK, input=BREAK_AWAY, output=STATES)
    cs = fmpy.simulate_fmu(str(fmu_dir / "ScaraPlant.fmu"), stop_time=3.0, output_interval=0.01,
                           start_values=STICK, input=BREAK_AWAY, output=STATES)
    assert _error(out, cs) <= 100 * RTOL_CVODE
    keep = np.r_[np.diff(out["time"]) > 0, True]
    for rate in ("qd1", "qd2"):
        stuck_cs = cs[rate] == 0.0
        stuck_me = np.interp(cs["time"], out["time"][keep], out[rate][keep]) == 0.0
        assert stuck_cs.any() and not stuck_cs[cs["time"] > 2.05].any()          # stuck, then free
        assert np.array_equal(stuck_me, stuck_cs), rate


# -- a strict host's event iteration ---------------------------------------------------------------

FLAGS = ("discreteStatesNeedUpdate", "terminateSimulation", "nominalsOfContinuousStatesChanged",
         "valuesOfContinuousStatesChanged", "nextEventTimeDefined")


def _event_iteration(fmu, limit: int = 100):
    """The standard's event iteration, stricter: every flag set TRUE (and nextEventTime -1) before each call
    of the binary's fmi3UpdateDiscreteStates; (the calls it took, the flags of the last call).  A plant that
    never writes discreteStatesNeedUpdate = false fails after ``limit`` calls."""
    from fmpy.fmi3 import fmi3Boolean, fmi3Float64

    for n in range(1, limit + 1):
        flags = [fmi3Boolean(True) for _ in FLAGS]
        next_time = fmi3Float64(-1.0)
        fmu.fmi3UpdateDiscreteStates(fmu.component, *(byref(f) for f in flags), byref(next_time))
        if not flags[0].value:
            return n, dict(zip(FLAGS, (bool(f.value) for f in flags)))
    pytest.fail(f"discreteStatesNeedUpdate still true after {limit} calls of fmi3UpdateDiscreteStates")


def test_a_strict_hosts_event_iteration_ends(me_dir, tmp_path):
    """At the initial event (both joints sliding: nothing changes) and at a joint whose rate reached zero
    (qd1 = 1e-12 rad/s: set to exactly 0 and stuck, torque 0.5 N.m < fc1), the plant answers every flag;
    the host had put true in all of them."""
    from fmpy.fmi3 import FMU3Model, fmi3Float64

    path = me_dir / "ScaraPlant.fmu"
    md = _md(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU3Model(guid=md.instantiationToken, unzipDirectory=fmpy.extract(str(path), str(tmp_path / "x")),
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="strict")
    fmu.instantiate()          # freed only at the end: a failed call may have been fmi3Fatal
    values = {**STICK, "tau1": 0.5, "tau2": 0.2}
    fmu.setFloat64([vr[n] for n in values], list(values.values()))
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    calls, flags = _event_iteration(fmu)
    assert calls == 1 and not any(flags.values()), flags
    fmu.enterContinuousTimeMode()
    fmu.setTime(0.5)
    fmu.setContinuousStates((fmi3Float64 * 4)(0.3, -0.2, 1e-12, -0.5), 4)
    fmu.enterEventMode()
    calls, flags = _event_iteration(fmu)
    assert calls == 1 and flags == {**dict.fromkeys(FLAGS, False), "valuesOfContinuousStatesChanged": True}
    x = (fmi3Float64 * 4)()
    fmu.getContinuousStates(x, 4)
    assert list(x) == [0.3, -0.2, 0.0, -0.5]
    fmu.enterContinuousTimeMode()
    fmu.terminate()
    fmu.freeInstance()


# -- our loop: run --engine model-exchange -----------------------------------------------------------

def _both(name, me_dir, fmu_dir, sets=(), stop_time=None):
    sc = scenario.load(name, list(sets) + ([] if stop_time is None else [f"experiment.stop_time={stop_time!r}"]))
    ours = api.simulate(sc, engine="model-exchange", fmus=me_dir)
    ref = api.simulate(sc, fmus=fmu_dir)
    return sc, ours, ref


def _assert_within_rtol(sc, ours, ref):
    """Both loops integrate the same piecewise-constant-input arm with error control (rtol, atol) at every
    step: the n communication steps each add at most (atol + rtol |x|) to the difference."""
    a, b = ours.data, ref.data
    n = len(b["time"])
    assert len(a["time"]) == n and np.array_equal(a["time"], b["time"])
    rtol, atol = sc.plant["rtol"], sc.plant["atol"]
    for col in STATES + ["tau1", "tau2", "s1", "s2"]:
        scale = float(np.max(np.abs(b[col])))
        assert float(np.max(np.abs(a[col] - b[col]))) <= n * (atol + rtol * scale), col


# the longest runs (fig13, fig35: 20 s and more, five times as long under coverage) untraced (pytest-cov's
# no_cover); fig19, fig25 and fig29 run the same lines of both loops, converging and diverging, traced
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.no_cover) if n in ("thesis-fig13", "thesis-fig35")
                                  else n for n in THESIS])
def test_thesis_scenarios_keep_their_outcomes(me_dir, fmu_dir, name):
    """The outcome of the continuous setup (the adaptive Co-Simulation plant: fig19 converges there, it
    chatters in the thesis' Euler model only); a run that does not diverge, the whole trajectory."""
    sc, ours, ref = _both(name, me_dir, fmu_dir)
    assert ours.outcome == ref.outcome
    assert ours.summary["t_diverged"] == ref.summary["t_diverged"]
    if ref.outcome != "diverged":
        _assert_within_rtol(sc, ours, ref)


@pytest.mark.parametrize("sets", [
    ["master.algorithm=jacobi", "plant.grav=9.81", "plant.b1=0.5", "plant.q1_0=0.3"],
    ["experiment.plant_substeps=3", "plant.payload=0.5", "plant.b2=0.2", "controller.computation_delay=true"],
], ids=["jacobi-gravity-viscous", "substeps-payload-delay"])
def test_loop_equals_the_cosimulation_loop(me_dir, fmu_dir, sets):
    sc, ours, ref = _both("thesis-fig13", me_dir, fmu_dir, sets, stop_time=3.0)
    _assert_within_rtol(sc, ours, ref)
    assert ours.summary["plant_derivative_evaluations"] > 0


def test_loop_with_a_disturbance(me_dir, fmu_dir):
    sc, ours, ref = _both("robust-step-disturbance", me_dir, fmu_dir, ["disturbance.t_start=1.0"], stop_time=3.0)
    assert np.max(np.abs(ref.data["d1"])) > 0
    assert np.array_equal(ours.data["d1"], ref.data["d1"])
    _assert_within_rtol(sc, ours, ref)


def test_loop_with_coulomb_friction(me_dir, fmu_dir):
    """Friction large enough to hold joint 1 at rest between samples: the same samples stuck."""
    sc, ours, ref = _both("thesis-fig13", me_dir, fmu_dir, ["plant.fc1=200.0", "plant.fc2=20.0"], stop_time=3.0)
    _assert_within_rtol(sc, ours, ref)
    stuck = ref.data["qd1"] == 0.0
    assert stuck[1:].any() and np.array_equal(ours.data["qd1"] == 0.0, stuck)


def test_loop_with_a_fractional_delay(me_dir, fmu_dir):
    """The torque of sample k from t_k + d Ts: a communication point of both loops (two rows per sample), where
    the Model Exchange plant's integration stops and its input changes."""
    sc, ours, ref = _both("thesis-fig13", me_dir, fmu_dir, ["controller.delay_fraction=0.3", "controller.law=2"],
                          stop_time=3.0)
    assert len(ref.data["time"]) == 2 * 300 + 1 and ref.data["time"][1] == pytest.approx(0.003, abs=1e-15)
    _assert_within_rtol(sc, ours, ref)
    assert np.abs(ref.data["tau1"]).max() > 10.0


@pytest.mark.parametrize("sets, line", [
    (["plant.integrator=1"], "engine 'model-exchange': plant.integrator = 1: the Model Exchange plant is "
                             "integrated by its importer"),
])
def test_refused_before_anything_is_written(me_dir, tmp_path, capsys, sets, line):
    out = tmp_path / "out"
    argv = ["run", "--engine", "model-exchange", "--fmus", str(me_dir), "--out", str(out), "--quiet"]
    assert cli.main(argv + [a for s in sets for a in ("--set", s)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and line in err[0]
    assert not out.exists()


def test_a_cosimulation_plant_is_refused(fmu_dir, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["run", "--engine", "model-exchange", "--fmus", str(fmu_dir), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not an FMI 3.0 Model Exchange FMU" in err[0]
    assert not out.exists()


def test_the_engine_builds_its_fmus_when_missing(tmp_path, monkeypatch):
    folder = tmp_path / "fmi3-me"
    monkeypatch.setattr(build_me, "default_out", lambda: folder)
    assert build_me.needs_build(folder)
    res = api.simulate(scenario.load("thesis-fig13", ["experiment.stop_time=0.1"]), engine="model-exchange")
    assert res.complete and len(res.data["time"]) == 11
    assert not build_me.needs_build(folder)
    assert res.summary["fmu_guids"]["ScaraPlant"] == _md(folder / "ScaraPlant.fmu").instantiationToken


def test_a_state_the_plant_refuses_ends_the_run_with_its_message(me_dir, monkeypatch):
    """A solver that hands the plant a non-finite state: fmi3SetContinuousStates fails (fmi3Fatal, the
    plant's one line), the run is a failed co-simulation, and the instances are never called again."""
    import scipy.integrate

    real = scipy.integrate.solve_ivp

    def broken(fun, span, y0, **kw):
        sol = real(fun, span, y0, **kw)
        if span[0] >= 0.05:
            sol.y[:, -1] = np.nan
        return sol
    monkeypatch.setattr(scipy.integrate, "solve_ivp", broken)
    with pytest.raises(api.SimulationError) as err:
        api.simulate(scenario.load("thesis-fig13", ["experiment.stop_time=0.2"]), engine="model-exchange",
                     fmus=me_dir)
    assert "plant DOP853 integration failed at t = 0.05 s (fatal): [plant FATAL] " in str(err.value)
    assert "set_continuous_states: 4 values [nan, nan, nan, nan], expected 4 finite values" in str(err.value)
    assert not err.value.result.complete
