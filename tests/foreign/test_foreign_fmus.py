"""The controllers written independently of scara_cosim (tests/foreign_fmus.py), each checked alone in fmpy.

The PD controllers' torques against the PD formula computed here, the delay of the variant without
feedthrough, the degree controller against the C one, the bad FMUs failing as designed, and every foreign
FMU through fmpy's validation (the arm: test_foreign_arm.py).  Nothing here imports scara_cosim.

An instance that returned fatal (the raising controller) is never called again, not even freed, as FMI 2.0
requires; every logger handed to fmpy stays alive for the life of the process (tests/fmu_lifetime.py).
"""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import fmpy
import fmu_lifetime
import foreign_fmus as F
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_lifetime import ERROR, FATAL, CalledAfterFatal, abandoned
from foreign_fmus import Slave

TS = 0.01


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("foreign")


def pd_formula(t: float, y: Sequence[float], p: Dict[str, float], mode: int = 0, law: int = 1,
               enabled: bool = True) -> List[float]:
    """The textbook sampled PD law at t [s] for y = (q1, q2, qd1, qd2): (tau1, tau2) [N.m]."""
    out = []
    for i in (0, 1):
        off, amp, w = p[f"ref_offset{i + 1}"], p[f"ref_amp{i + 1}"], p["ref_omega"]
        q_d, v_d = (off, 0.0) if mode == 1 else (off - amp * math.cos(w * t), amp * w * math.sin(w * t))
        tau = p[f"kp{i + 1}"] * (q_d - y[i]) + (p[f"kd{i + 1}"] * (v_d - y[2 + i]) if law == 1 else 0.0)
        out.append(tau if enabled else 0.0)
    return out


def measurements(n: int) -> np.ndarray:
    """n deterministic, irregular measurements (q1, q2 [rad], qd1, qd2 [rad/s])."""
    k = np.arange(n)[:, None]
    return np.sin(0.7 * k + np.array([0.0, 1.0, 2.0, 3.0])) * np.array([1.5, 2.5, 3.0, 4.0])


# --- the native PD controller -----------------------------------------------------------------------------

@pytest.mark.parametrize("fmi_version", [2, 3])
@pytest.mark.parametrize("feedthrough", [True, False])
def test_c_pd_model_description_declares_units_types_and_dependencies(folder, fmi_version, feedthrough):
    fmu = F.c_pd_controller(folder, fmi_version, feedthrough)
    md = read_model_description(fmu, validate=True)
    assert md.fmiVersion == f"{fmi_version}.0" and md.coSimulation.modelIdentifier == "PdController"
    assert md.defaultExperiment.stepSize == "0.01"
    v = {x.name: x for x in md.modelVariables}
    units = {u.name: u for u in md.unitDefinitions}
    assert {n: v[n].unit for n in ("q1", "qd1", "tau2", "kp1", "kd2", "Ts")} == {
        "q1": "rad", "qd1": "rad/s", "tau2": "N.m", "kp1": "N.m/rad", "kd2": "N.m.s/rad", "Ts": "s"}
    assert (units["N.m"].baseUnit.kg, units["N.m"].baseUnit.m, units["N.m"].baseUnit.s) == (1, 2, -2)
    assert [o.variable.name for o in md.outputs] == ["tau1", "tau2"]
    deps = [sorted(d.name for d in o.dependencies) for o in md.outputs]
    assert deps == ([["q1", "q2", "qd1", "qd2"]] * 2 if feedthrough else [[], []])
    assert (v["mode"].type, v["mode"].min, v["mode"].max) == (("Int32" if fmi_version == 3 else "Integer"), "0", "1")
    assert v["enabled"].type == "Boolean" and v["law"].type == "Enumeration"
    assert [(i.name, i.value) for i in v["law"].declaredType.items] == [("PD", "1"), ("P", "2")]


def test_c_pd_holds_no_python(folder):
    import zipfile
    with zipfile.ZipFile(F.c_pd_controller(folder)) as z:
        names = z.namelist()
    assert names == ["modelDescription.xml", f"binaries/{fmpy.platform}/PdController.so"]


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_c_pd_torque_is_the_pd_formula_of_the_current_inputs(folder, fmi_version):
    p = {**F.PD_DEFAULTS, "kp1": 123.0, "kp2": 45.0, "kd1": 6.5, "kd2": 0.75, "ref_offset1": 0.3,
         "ref_amp1": 0.8, "ref_offset2": -1.1, "ref_amp2": 1.7, "ref_omega": 2.3}
    s = Slave(F.c_pd_controller(folder, fmi_version), start=p)
    try:
        for k, y in enumerate(measurements(40)):
            s.set(dict(zip(("q1", "q2", "qd1", "qd2"), y)))
            assert s.get(["tau1", "tau2"]) == pytest.approx(pd_formula(k * TS, y, p), rel=1e-13, abs=1e-12)
            s.step(k * TS, TS)
    finally:
        s.close()


@pytest.mark.parametrize("fmi_version", [2, 3])
@pytest.mark.parametrize("mode,law,enabled", [(1, 1, True), (0, 2, True), (0, 1, False)])
def test_c_pd_integer_enumeration_and_boolean_parameters(folder, fmi_version, mode, law, enabled):
    p = dict(F.PD_DEFAULTS)
    s = Slave(F.c_pd_controller(folder, fmi_version), start={"mode": mode, "law": law, "enabled": enabled})
    try:
        y = measurements(6)
        for k in range(6):
            s.set(dict(zip(("q1", "q2", "qd1", "qd2"), y[k])))
            assert s.get(["tau1", "tau2"]) == pytest.approx(pd_formula(k * TS, y[k], p, mode, law, enabled),
                                                            rel=1e-13, abs=1e-12)
            s.step(k * TS, TS)
    finally:
        s.close()


def test_c_pd_refuses_an_integer_out_of_its_range(folder):
    with pytest.raises(FMICallException, match="fmi2SetInteger failed with status 3"):
        Slave(F.c_pd_controller(folder), start={"mode": 2})


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_without_feedthrough_the_torque_of_y_k_appears_at_t_k_plus_1(folder, fmi_version):
    now = Slave(F.c_pd_controller(folder, fmi_version, feedthrough=True))
    late = Slave(F.c_pd_controller(folder, fmi_version, feedthrough=False))
    try:
        assert late.get(["tau1", "tau2"]) == [0.0, 0.0]           # before the first sample: nothing held
        previous = None
        for k, y in enumerate(measurements(30)):
            for s in (now, late):
                s.set(dict(zip(("q1", "q2", "qd1", "qd2"), y)))
            if previous is not None:
                assert late.get(["tau1", "tau2"]) == previous    # exactly the torque of the sample before
            previous = now.get(["tau1", "tau2"])
            for s in (now, late):
                s.step(k * TS, TS)
    finally:
        now.close()
        late.close()


def test_between_samples_the_feedthrough_controller_holds_its_torque(folder):
    s = Slave(F.c_pd_controller(folder), start={"Ts": 4 * 0.005})
    try:
        y = measurements(12)
        held = None
        for k in range(12):                                     # steps of Ts / 4
            s.set(dict(zip(("q1", "q2", "qd1", "qd2"), y[k])))
            tau = s.get(["tau1", "tau2"])
            if k % 4 == 0:
                assert tau == pytest.approx(pd_formula(k * 0.005, y[k], F.PD_DEFAULTS), rel=1e-13)
                held = tau
            else:
                assert tau == held
            s.step(k * 0.005, 0.005)
    finally:
        s.close()


# --- the degree controller --------------------------------------------------------------------------------

def test_degree_controller_declares_degrees_and_kilonewton_metres(folder):
    md = read_model_description(F.py_pd_controller_deg(folder), validate=True)
    v = {x.name: x for x in md.modelVariables}
    assert {n: v[n].unit for n in ("angle1", "rate2", "torque1", "kp1", "kd2", "period")} == {
        "angle1": "deg", "rate2": "deg/s", "torque1": "kN.m", "kp1": "kN.m/deg", "kd2": "kN.m.s/deg",
        "period": "s"}
    units = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert (units["deg"].rad, units["deg"].factor) == (1, math.pi / 180)
    assert (units["deg/s"].rad, units["deg/s"].s, units["deg/s"].factor) == (1, -1, math.pi / 180)
    assert (units["kN.m"].kg, units["kN.m"].m, units["kN.m"].s, units["kN.m"].factor) == (1, 2, -2, 1000.0)
    assert [o.variable.name for o in md.outputs] == ["torque1", "torque2"]
    assert md.defaultExperiment.stepSize == "0.01"


def test_degree_controller_computes_the_c_controllers_torque_in_its_units(folder):
    c = Slave(F.c_pd_controller(folder))
    deg = Slave(F.py_pd_controller_deg(folder))
    try:
        for k, y in enumerate(measurements(25)):
            c.set(dict(zip(("q1", "q2", "qd1", "qd2"), y)))
            deg.set(dict(zip(("angle1", "angle2", "rate1", "rate2"), np.degrees(y))))
            tau = c.get(["tau1", "tau2"])
            assert [1000.0 * t for t in deg.get(["torque1", "torque2"])] == pytest.approx(tau, rel=1e-12, abs=1e-9)
            c.step(k * TS, TS)
            deg.step(k * TS, TS)
    finally:
        c.close()
        deg.close()


# --- the bad ones -----------------------------------------------------------------------------------------

def test_missing_output_has_no_tau2(folder):
    md = read_model_description(F.bad_controller(folder, "missing_output"), validate=True)
    assert [o.variable.name for o in md.outputs] == ["tau1"]


def test_bad_units_declares_q1_in_metres_which_is_no_angle(folder):
    md = read_model_description(F.bad_controller(folder, "bad_units"), validate=True)
    q1 = next(v for v in md.modelVariables if v.name == "q1")
    m = next(u for u in md.unitDefinitions if u.name == q1.unit).baseUnit
    assert q1.unit == "m" and (m.m, m.rad) == (1, 0)


def _step_until_failure(fmu: Path, logger=None) -> Tuple[float, int, Slave]:
    """Step from t = 0 until a step fails: (its start time [s] or inf, its status, the closed Slave).

    After an error the instance is freed; after fatal it is abandoned, never called again (Slave.close)."""
    s = Slave(fmu, logger=logger)
    try:
        for k in range(20):
            try:
                s.step(k * TS, TS)
            except FMICallException as exc:
                return k * TS, exc.status, s
    finally:
        s.close()
    return math.inf, 0, s


def test_error_controller_returns_error_with_a_logged_message_from_error_time(folder):
    messages = []

    def logger(env, instance, status, category, message):
        messages.append((status, message.decode()))

    t, status, s = _step_until_failure(F.bad_controller(folder, "error"), logger)
    assert t == pytest.approx(F.FAULT_TIME) and status == ERROR
    assert messages == [(3, "controller fault at t = 0.05 s (error_time = 0.05 s)")]
    assert not s.fatal and s not in abandoned()                 # an error: freed (no terminate)


def test_two_loggers_alive_at_once_each_get_their_own_instances_messages(folder):
    """fmpy's proxy formats the native messages for ONE logger pointer; the two instances' messages still
    reach each its own logger, formatted (instantiate_fmu(logger=...) would give both to the second)."""
    got: Dict[str, List[str]] = {"a": [], "b": []}

    def logger(name):
        return lambda env, instance, status, category, message: got[name].append(message.decode())

    fmu = F.bad_controller(folder, "error")
    a = Slave(fmu, start={"error_time": 0.02}, logger=logger("a"))
    b = Slave(fmu, start={"error_time": 0.03}, logger=logger("b"))
    try:
        for s in (a, b):
            with pytest.raises(FMICallException, match="status 3"):
                for k in range(10):
                    s.step(k * TS, TS)
    finally:
        a.close()
        b.close()
    assert got == {"a": ["controller fault at t = 0.02 s (error_time = 0.02 s)"],
                   "b": ["controller fault at t = 0.03 s (error_time = 0.03 s)"]}


def test_raising_controller_fails_its_step_from_raise_time(folder):
    t, status, s = _step_until_failure(F.bad_controller(folder, "raise"))
    assert t == pytest.approx(F.FAULT_TIME) and status == FATAL   # pythonfmu: an exception is fmi2Fatal
    assert s.fatal and s in abandoned()                          # never terminated nor freed
    with pytest.raises(CalledAfterFatal, match="fmi2Terminate called after the instance returned fatal"):
        s.fmu.terminate()                                       # refused before it reaches the FMU


def test_nan_controller_returns_nan_torque_from_nan_time(folder):
    s = Slave(F.bad_controller(folder, "nan"))
    try:
        finite = []
        for k in range(10):
            finite.append(all(math.isfinite(t) for t in s.get(["tau1", "tau2"])))
            s.step(k * TS, TS)
    finally:
        s.close()
    assert finite == [k * TS < F.FAULT_TIME - 1e-12 for k in range(10)]


CRASH_RUN = """
import sys
import fmpy
fmpy.simulate_fmu(sys.argv[1], stop_time=float(sys.argv[2]), step_size=0.01, output_interval=0.01,
                  start_values={"crash_time": float(sys.argv[3])})
print("survived")
"""


@pytest.mark.parametrize("crash_time,code", [(0.05, -11), (1.0, 0)])
def test_crash_controller_dies_of_sigsegv_from_crash_time(folder, crash_time, code):
    fmu = F.bad_controller(folder, "crash")
    r = subprocess.run([sys.executable, "-c", CRASH_RUN, str(fmu), "0.2", str(crash_time)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == code, r.stderr
    assert ("survived" in r.stdout) == (code == 0)


def test_the_native_builders_skip_when_gcc_is_missing(tmp_path, monkeypatch):
    monkeypatch.setattr(F, "gcc", lambda: None)
    with pytest.raises(pytest.skip.Exception, match="gcc not found"):
        F._build_native(tmp_path / "x.fmu", 2, True, "")


def test_the_builders_refuse_unknown_variants(folder):
    with pytest.raises(ValueError, match="fmi_version=4: allowed 2 or 3"):
        F.c_pd_controller(folder, 4)
    with pytest.raises(ValueError, match="kind='oops': allowed missing_output, bad_units, crash"):
        F.bad_controller(folder, "oops")


BUILDS = {
    "pd2": lambda d: F.c_pd_controller(d), "pd2_delayed": lambda d: F.c_pd_controller(d, 2, False),
    "pd3": lambda d: F.c_pd_controller(d, 3), "pd3_delayed": lambda d: F.c_pd_controller(d, 3, False),
    "deg": F.py_pd_controller_deg, "arm": F.py_rk4_plant, "arm_nodist": lambda d: F.py_rk4_plant(d, False),
    **{f"bad_{kind}": (lambda d, kind=kind: F.bad_controller(d, kind)) for kind in F.BAD_KINDS},
}


@pytest.mark.parametrize("name", sorted(BUILDS))
def test_every_foreign_fmu_passes_fmpys_validation(folder, name):
    assert validate_fmu(str(BUILDS[name](folder))) == []


def test_a_second_folder_gets_a_copy_of_the_cached_build(folder, tmp_path):
    first = F.c_pd_controller(folder)
    again = F.c_pd_controller(tmp_path)
    assert again == tmp_path / first.name and again.read_bytes() == first.read_bytes()


def test_no_foreign_source_imports_scara_cosim():
    import ast
    sources = [Path(F.__file__), Path(fmu_lifetime.__file__), *sorted(F.SOURCES.glob("*.py"))]
    found = []
    for path in sources:
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            found += [f"{path.name}: {n}" for n in names if n.split(".")[0] == "scara_cosim"]
    assert len(sources) >= 7 and found == []
