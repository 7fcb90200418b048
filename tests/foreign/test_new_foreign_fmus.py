"""The test FMUs for a generic master (tests/foreign_fmus.py, "Test FMUs for a generic master"), each checked
alone with plain fmpy, and the analysis that loop tests assert against, checked two ways.

The Quantiser against numpy's rounding, the DC motor against the exact solution of its linear ODE and
against RK4 written again here, the PI controller against the discrete PI law computed here, the strict
call sequence of the native FMUs, and the closed-loop facts (critical sample period, exact sampled
response) against the roots of the characteristic polynomial and against small hand-written loops of the
FMUs.  Nothing here imports scara_cosim.  No FMU is called after it answered fmi2Fatal.

The FMI 2.0 messages come through fmpy's logger proxy, whose one process-wide slot holds a raw pointer to
the last logger given to it: the logger here is a module global (it lives as long as the process) and
takes the slot before every instantiation.
"""
from __future__ import annotations

import itertools
import math
import shutil
from ctypes import byref
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import foreign_fmus as F
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

# --- a process-lived FMI 2.0 logger, routed by instance name ----------------------------------------------

_ROUTES: Dict[str, List[Tuple[int, str, str]]] = {}


def _logger2(env, instance_name, status, category, message) -> None:
    _ROUTES.setdefault(instance_name.decode(), []).append((int(status), category.decode(), message.decode()))


_LOGGER2 = fmi2CallbackLoggerTYPE(_logger2)
_CALLBACKS2 = fmi2CallbackFunctions()
_CALLBACKS2.logger = _LOGGER2
_CALLBACKS2.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
_CALLBACKS2.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
_NAMES = itertools.count()
_KEEP: List[object] = []        # every fmpy FMU object made here: its callbacks outlive its instance


def _take_logger_slot() -> None:
    from fmpy.logging import addLoggerProxy
    fresh = fmi2CallbackFunctions()          # the proxy takes the logger of a struct it has not proxied yet
    fresh.logger = _LOGGER2
    addLoggerProxy(byref(fresh))             # the slot: _LOGGER2
    addLoggerProxy(byref(_CALLBACKS2))       # _CALLBACKS2.logger: the proxy (once)


class Native:
    """One instance of an FMI 2.0 or 3.0 Co-Simulation FMU in fmpy's low-level API, by variable names, with
    the messages it logged (status, category, text)."""

    def __init__(self, fmu: Path, logging: bool = False) -> None:
        self.md = read_model_description(fmu, validate=True)
        self.v3 = self.md.fmiVersion == "3.0"
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = extract(fmu)
        self.name = f"{self.md.modelName}_{next(_NAMES)}"
        args = dict(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=self.md.coSimulation.modelIdentifier,
                    instanceName=self.name)
        if self.v3:
            self.fmu = FMU3Slave(**args)
            _KEEP.append(self.fmu)
            self.fmu.instantiate(loggingOn=logging, logMessage=self._log3)
        else:
            self.fmu = FMU2Slave(**args)
            _KEEP.append(self.fmu)
            _take_logger_slot()
            self.fmu.instantiate(callbacks=_CALLBACKS2, loggingOn=logging)

    def _log3(self, env, status, category, message) -> None:
        _ROUTES.setdefault(self.name, []).append((int(status), category.decode(), message.decode()))

    @property
    def messages(self) -> List[Tuple[int, str, str]]:
        return _ROUTES.get(self.name, [])

    def init(self, **start: float) -> None:
        if self.v3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self.set(**start)
        self.fmu.exitInitializationMode()

    def set(self, **values: float) -> None:
        for name, value in values.items():
            (self.fmu.setFloat64 if self.v3 else self.fmu.setReal)([self.vr[name]], [value])

    def get(self, *names: str) -> List[float]:
        return list((self.fmu.getFloat64 if self.v3 else self.fmu.getReal)([self.vr[n] for n in names]))

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(t, h)

    def free(self) -> None:
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)

    def close(self) -> None:
        self.fmu.terminate()
        self.free()


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Dict[str, Path]:
    d = tmp_path_factory.mktemp("new-foreign")
    return {"quantiser2": F.c_quantiser(d), "quantiser3": F.c_quantiser(d, fmi_version=3),
            "pi": F.c_pi_controller(d), "pi_delayed": F.c_pi_controller(d, feedthrough=False),
            "pi3": F.c_pi_controller(d, fmi_version=3), "pi_delayed3": F.c_pi_controller(d, "speed", 3, False),
            "pi_position": F.c_pi_controller(d, "position"), "motor": F.py_dc_motor(d)}


def test_every_new_fmu_passes_fmpy_validation(built):
    assert {k: validate_fmu(str(p)) for k, p in built.items()} == {k: [] for k in built}


# --- the Quantiser -------------------------------------------------------------------------------------

def _round_half_away(x: np.ndarray, r: float) -> np.ndarray:
    """r * (x / r rounded to the nearest integer, halves away from zero), by truncation: exact in floats."""
    f = x / r
    n = np.trunc(f)
    return r * (n + np.sign(f) * (np.abs(f - n) >= 0.5))


QUANT_NAMES = ("q1", "q2", "qd1", "qd2")


def _quantise(fmu: Path, inputs: Sequence[float], **params: float) -> List[float]:
    s = Native(fmu)
    try:
        s.init(**params)
        s.set(**{f"in_{n}": x for n, x in zip(QUANT_NAMES, inputs)})
        out = s.get(*QUANT_NAMES)
        s.step(0.0, 0.01)
        assert s.get(*QUANT_NAMES) == out          # no state: the same inputs, the same outputs
    finally:
        s.close()
    return out


@pytest.mark.parametrize("version", ["quantiser2", "quantiser3"])
def test_quantiser_rounds_halves_away_from_zero(built, version):
    # binary fractions, so that x / r is exactly a half: 0.5, -0.5, 2.5, -2.5 (half to even: 0, 0, 2, -2)
    out = _quantise(built[version], [0.125, -0.125, 0.3125, -0.3125], resolution_angle=0.25, resolution_rate=0.125)
    assert out == [0.25, -0.25, 0.375, -0.375]
    assert _quantise(built[version], [0.625, 0.1, 0.0, 0.0], resolution_angle=0.25)[:2] == [0.75, 0.0]


@pytest.mark.parametrize("version", ["quantiser2", "quantiser3"])
def test_quantiser_equals_numpy_rounding_at_its_default_resolutions(built, version):
    rng = np.random.default_rng(7)
    ra, rr = F.QUANTISER_DEFAULTS["resolution_angle"], F.QUANTISER_DEFAULTS["resolution_rate"]
    assert ra == 2 * math.pi / 4096
    for x in rng.uniform(-4.0, 4.0, size=(5, 4)):
        got = _quantise(built[version], list(x))
        want = np.concatenate([_round_half_away(x[:2], ra), _round_half_away(x[2:], rr)])
        assert got == list(want)
        assert np.all(np.abs(np.array(got) - x) <= np.array([ra, ra, rr, rr]) / 2 * (1 + 1e-12))


def test_quantiser_zero_resolution_passes_through(built):
    x = [0.123456789, -2.5, 1e-7, -3.3]
    assert _quantise(built["quantiser2"], x, resolution_angle=0.0, resolution_rate=0.0) == x


@pytest.mark.parametrize("version", ["quantiser2", "quantiser3"])
def test_quantiser_declares_feedthrough_units_and_variable_steps(built, version):
    md = read_model_description(built[version])
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.defaultExperiment.stepSize == "0.01"
    units = {v.name: v.unit for v in md.modelVariables}
    assert {n: units[n] for n in ("in_q1", "in_qd2", "q2", "qd1", "resolution_angle", "resolution_rate")} == {
        "in_q1": "rad", "in_qd2": "rad/s", "q2": "rad", "qd1": "rad/s", "resolution_angle": "rad",
        "resolution_rate": "rad/s"}
    assert {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs} == {
        n: [f"in_{n}"] for n in QUANT_NAMES}
    assert {v.name: v.valueReference for v in md.modelVariables if v.causality != "independent"} == {
        "in_q1": 1, "in_q2": 2, "in_qd1": 3, "in_qd2": 4, "q1": 5, "q2": 6, "qd1": 7, "qd2": 8,
        "resolution_angle": 10, "resolution_rate": 11}


@pytest.mark.parametrize("version", ["quantiser2", "quantiser3"])
def test_quantiser_refuses_a_negative_resolution_in_one_line(built, version):
    s = Native(built[version])
    s.fmu.enterInitializationMode(**({"startTime": 0.0} if s.v3 else {}))
    s.set(resolution_rate=-0.5)
    with pytest.raises(FMICallException, match="status 3"):
        s.fmu.exitInitializationMode()
    fn = "fmi3ExitInitializationMode" if s.v3 else "fmi2ExitInitializationMode"
    assert s.messages == [(3, "logStatusError",
                           f"{fn}: resolution_rate = -0.5 rad/s: must be finite and >= 0 (0: pass through)")]
    s.free()


# --- the strict call sequence ----------------------------------------------------------------------------

@pytest.mark.parametrize("version", ["quantiser2", "pi", "quantiser3", "pi3"])
def test_a_second_terminate_is_an_illegal_call_sequence(built, version):
    s = Native(built[version], logging=True)
    s.init()
    s.step(0.0, 0.01)
    s.fmu.terminate()
    with pytest.raises(FMICallException, match="status 3"):
        s.fmu.terminate()
    fn = "fmi3Terminate" if s.v3 else "fmi2Terminate"
    assert s.messages[-2:] == [(0, "logStatusOK", "terminated at t = 0.01 s"),
                               (3, "logStatusError", f"{fn}: Illegal call sequence.")]
    assert s.messages[0][:2] == (0, "logStatusOK") and s.messages[0][2].startswith("initialized at t = 0 s: ")
    s.free()


def test_fmi2_calls_out_of_sequence_are_refused(built):
    s = Native(built["pi"])
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.0, 0.01)                              # before initialization
    with pytest.raises(FMICallException):
        s.fmu.getReal([s.vr["command"]])                     # nothing to read before initialization mode
    s.init()
    with pytest.raises(FMICallException):
        s.fmu.enterInitializationMode()                      # twice
    with pytest.raises(FMICallException):
        s.set(Ts=0.02)                                       # a fixed parameter after initialization
    with pytest.raises(FMICallException):
        s.set(command=1.0)                                   # an output
    assert [m[2] for m in s.messages] == [
        "fmi2DoStep: Illegal call sequence.", "fmi2GetReal: Illegal call sequence.",
        "fmi2EnterInitializationMode: Illegal call sequence.",
        "fmi2SetReal: Ts (value reference 12) is a fixed parameter: it cannot be set after initialization",
        "fmi2SetReal: value reference 3 (command) is not an input or a parameter"]
    s.close()


@pytest.mark.parametrize("version", ["pi", "pi3"])
def test_a_step_from_the_wrong_time_is_refused_and_ends_the_run(built, version):
    s = Native(built[version])
    s.init()
    s.step(0.0, 0.01)
    with pytest.raises(FMICallException):
        s.step(0.03, 0.01)
    with pytest.raises(FMICallException):
        s.fmu.terminate()                                    # in the error state only reset and free
    p = "fmi3" if s.v3 else "fmi2"
    assert [m[2] for m in s.messages] == [
        f"{p}DoStep: currentCommunicationPoint = 0.029999999999999999 s, expected 0.01 s (the end of the previous "
        "step)", f"{p}Terminate: Illegal call sequence."]
    s.fmu.reset()                                            # back to instantiated: a new run
    s.init(kp=1.0, ki=0.0)
    assert s.get("command") == [1.0]                          # kp (r - y), r = 1 rad/s, y = 0
    s.close()


def test_fmi3_step_mode_is_entered_by_exit_initialization_mode(built):
    s = Native(built["quantiser3"])
    s.init()
    with pytest.raises(FMICallException):
        s.fmu.enterStepMode()                                # legal only from Event Mode, which it has not
    assert s.messages == [(3, "logStatusError", "fmi3EnterStepMode: Illegal call sequence.")]
    s.step(0.0, 0.01)                                        # still in Step Mode
    s.close()


def test_a_wrong_guid_is_refused_by_instantiate(built, tmp_path):
    md = read_model_description(built["quantiser2"])
    d = extract(built["quantiser2"], unzipdir=str(tmp_path / "x"))
    fmu = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=d,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="wrong_guid")
    _KEEP.append(fmu)
    _take_logger_slot()
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(callbacks=_CALLBACKS2)
    assert _ROUTES["wrong_guid"] == [(3, "logStatusError", "fmi2Instantiate: wrong GUID "
                                      f"{{00000000-0000-0000-0000-000000000000}}, expected {md.guid}.")]


# --- the DC motor ------------------------------------------------------------------------------------------

def _motor_run(fmu: Path, steps: int, H: float, voltage: float, load: float, **params: float) -> np.ndarray:
    s = Native(fmu)
    s.init(voltage=voltage, load_torque=load, **params)
    rows = [s.get("current", "speed", "angle")]
    for k in range(steps):
        s.step(k * H, H)
        rows.append(s.get("current", "speed", "angle"))
    s.close()
    return np.array(rows)


def _exact(T: float, steps: int, voltage: float, load: float) -> np.ndarray:
    A, B = F.dc_motor_matrices(**F.DC_MOTOR_DEFAULTS)
    Phi, Gam = F.zoh(A, B, T)
    x, rows = np.zeros(3), [np.zeros(3)]
    for _ in range(steps):
        x = Phi @ x + Gam @ [voltage, load]
        rows.append(x)
    return np.array(rows)


def _rk4(h: float, n: int, voltage: float, load: float) -> np.ndarray:
    """Classical RK4 on x' = A x + B u, u held, written as its stability polynomial: the state after n steps."""
    A, B = F.dc_motor_matrices(**F.DC_MOTOR_DEFAULTS)
    b = B @ [voltage, load]
    x = np.zeros(3)
    for _ in range(n):
        k1 = A @ x + b
        k2 = A @ (x + h / 2 * k1) + b
        k3 = A @ (x + h / 2 * k2) + b
        k4 = A @ (x + h * k3) + b
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_motor_open_loop_equals_the_exact_solution_to_the_rk4_error(built):
    got = _motor_run(built["motor"], 100, 0.01, 2.0, 0.005)      # 1 s, h_max = 1e-3 s: 10 substeps a step
    want = _exact(0.01, 100, 2.0, 0.005)
    scale = np.abs(want).max(axis=0)
    assert np.all(np.abs(got - want).max(axis=0) / scale < 1e-10)
    assert np.abs(got[-1] - _rk4(1e-3, 1000, 2.0, 0.005)).max() < 1e-14
    # and the final value of the linear ODE: speed = (Kt V - R load) / (R b + Kt Ke)
    long = _exact(0.5, 40, 2.0, 0.005)[-1]
    assert long[1] == pytest.approx((0.01 * 2.0 - 1.0 * 0.005) / (1.0 * 0.1 + 0.01 * 0.01), rel=1e-12)
    assert F.dc_motor_steady_state(long[1], 0.005)["voltage"] == pytest.approx(2.0, rel=1e-12)


def test_motor_rk4_error_is_of_fourth_order_in_h_max(built):
    want = _exact(0.1, 10, 1.0, 0.0)[-1]
    errors = []
    for h in (0.05, 0.025, 0.0125):
        got = _motor_run(built["motor"], 10, 0.1, 1.0, 0.0, h_max=h)[-1]
        assert np.abs(got - _rk4(h, int(round(1.0 / h)), 1.0, 0.0)).max() < 1e-14   # the FMU is RK4 at h_max
        errors.append(np.abs(got - want).max())
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert 13.0 < ratios[0] < 19.0 and 14.5 < ratios[1] < 17.5, ratios            # 2^4 = 16


def test_motor_refuses_a_non_positive_h_max(built):
    s = Native(built["motor"], logging=True)
    s.init(h_max=0.0)
    with pytest.raises(FMICallException, match="status 2"):       # fmi2Discard: the step is refused
        s.step(0.0, 0.01)
    assert (3, "logStatusError", "h_max = 0.0 s: the internal step must be > 0") in s.messages
    s.free()


def test_motor_declares_units_and_no_feedthrough(built):
    md = read_model_description(built["motor"])
    units = {v.name: v.unit for v in md.modelVariables}
    assert {n: units[n] for n in ("voltage", "load_torque", "current", "speed", "angle", "R", "L", "Kt", "Ke")} == {
        "voltage": "V", "load_torque": "N.m", "current": "A", "speed": "rad/s", "angle": "rad", "R": "Ohm",
        "L": "H", "Kt": "N.m/A", "Ke": "V.s/rad"}
    assert all(u.dependencies == [] for u in md.outputs)
    assert md.defaultExperiment.stepSize == "0.01"


# --- the PI controller -------------------------------------------------------------------------------------

def _pi_expected(ts: np.ndarray, ys: np.ndarray, rs: np.ndarray, kp: float, ki: float, Ts: float, lo: float,
                 hi: float, feedthrough: bool) -> List[float]:
    """The command read at each t_j after setting y_j, r_j, from the law of pi_core.h written again."""
    n_samples = int(math.floor(ts[-1] / Ts + 1e-9)) + 1
    u, integ = [], 0.0
    for k in range(n_samples):                 # sample k: the inputs held at t_k (set at the last t_j <= t_k)
        j = int(np.searchsorted(ts, k * Ts + 1e-9 * Ts, side="right")) - 1
        e = rs[j] - ys[j]
        v = kp * e + integ
        u.append(min(max(v, lo), hi))
        if not ((v > hi and e > 0) or (v < lo and e < 0)):
            integ += ki * Ts * e
    out = []
    for t in ts:
        m = int(math.floor(t / Ts + 1e-6))     # t in [t_m, t_(m+1))
        out.append(u[m] if feedthrough else (u[m - 1] if m >= 1 else 0.0))
    return out


@pytest.mark.parametrize("h_over_ts", [0.5, 1.0, 2.0, 0.3])
@pytest.mark.parametrize("which", ["pi", "pi_delayed", "pi3", "pi_delayed3"])
def test_pi_command_equals_the_discrete_pi_law(built, which, h_over_ts):
    Ts, kp, ki, lo, hi = 0.01, 40.0, 900.0, -25.0, 30.0        # limits reached: conditional integration at work
    h = h_over_ts * Ts
    ts = np.arange(0, math.ceil(0.5 / h)) * h                   # 0.5 s: the reference steps down at 0.25 s
    ys, rs = 0.6 * np.sin(7.0 * ts) + 0.2 * ts, np.where(ts < 0.25, 1.0, -0.5)
    s = Native(built[which])
    s.init(kp=kp, ki=ki, Ts=Ts, command_min=lo, command_max=hi)
    got = []
    for j, t in enumerate(ts):
        s.set(measured=float(ys[j]), reference=float(rs[j]))
        got.append(s.get("command")[0])
        s.step(float(t), h)
    s.close()
    want = _pi_expected(ts, ys, rs, kp, ki, Ts, lo, hi, feedthrough="delayed" not in which)
    assert got == pytest.approx(want, rel=1e-13, abs=1e-12)
    assert max(want) == hi and min(want) == lo


@pytest.mark.parametrize("role", ["speed", "position"])
def test_pi_declares_its_structure_and_its_role(built, role, tmp_path):
    fmu = built["pi" if role == "speed" else "pi_position"]
    md = read_model_description(fmu)
    d = F.PI_ROLES[role]["defaults"]
    assert float(md.defaultExperiment.stepSize) == d["Ts"]
    assert {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"} == {
        k: d[k] for k in ("kp", "ki", "Ts", "command_min", "command_max")}
    units = {v.name: v.unit for v in md.modelVariables}
    y, u, kp, ki = F.PI_ROLES[role]["units"]
    assert (units["measured"], units["reference"], units["command"], units["kp"], units["ki"]) == (y, y, u, kp, ki)
    assert [[d.name for d in o.dependencies] for o in md.outputs] == [["measured", "reference"]]
    delayed = read_model_description(F.c_pi_controller(tmp_path, role, feedthrough=False))
    assert [o.dependencies for o in delayed.outputs] == [[]]
    # the compiled defaults are the declared ones: kp (r - y) + I at t = 0, r its start value, y = 0
    s = Native(fmu)
    s.init()
    assert s.get("command", "kp", "ki", "Ts") == [min(d["kp"] * d["reference"], d["command_max"]), d["kp"], d["ki"],
                                                  d["Ts"]]
    s.close()


def test_pi_refuses_crossed_limits_in_one_line(built):
    s = Native(built["pi"])
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set(command_min=5.0, command_max=-5.0)
    with pytest.raises(FMICallException):
        s.fmu.exitInitializationMode()
    assert s.messages == [(3, "logStatusError", "fmi2ExitInitializationMode: command_min = 5 > command_max = -5: "
                                                "the limits must satisfy command_min <= command_max")]
    s.free()


# --- the analysis the loop tests assert against -------------------------------------------------------------

def _char_poly_radius(T: float, delay: int, kp: float = 100.0, ki: float = 200.0) -> float:
    """The largest |root| of the closed-loop characteristic polynomial of the sampled speed loop, written from
    the pulse transfer function of the ZOH motor, G(z) = C adj(zI - Phi) Gamma / det(zI - Phi), with Phi =
    V e^(Lambda T) V^-1 from the eigenvalues of A (two real ones), Gamma = A^-1 (Phi - I) B, C = (0, 1):
    den = z^2 - tr(Phi) z + det(Phi), num = Gamma_2 z + Phi_21 Gamma_1 - Phi_11 Gamma_2, and the PI
    kp + ki T / (z - 1): delay 0: (z - 1) den + (kp (z - 1) + ki T) num; delay 1: z (z - 1) den + the same."""
    A, B = F.dc_motor_matrices(**F.DC_MOTOR_DEFAULTS)
    A2, b2 = A[:2, :2], B[:2, 0]
    lam, V = np.linalg.eig(A2)
    Phi = (V * np.exp(lam * T)) @ np.linalg.inv(V)
    Gam = np.linalg.solve(A2, (Phi - np.eye(2)) @ b2)
    den = np.poly1d([1.0, -np.trace(Phi), np.linalg.det(Phi)])
    num = np.poly1d([Gam[1], Phi[1, 0] * Gam[0] - Phi[0, 0] * Gam[1]])
    z1, pi_num = np.poly1d([1.0, -1.0]), np.poly1d([kp, -kp + ki * T])
    poly = (z1 * den if delay == 0 else np.poly1d([1.0, 0.0]) * z1 * den) + pi_num * num
    return float(max(abs(poly.roots)))


def test_zoh_equals_scipy_expm():
    from scipy.linalg import expm
    A, B = F.dc_motor_matrices(**F.DC_MOTOR_DEFAULTS)
    for T in (1e-4, 0.01, 0.3, 5.0):
        M = np.zeros((5, 5))
        M[:3, :3], M[:3, 3:] = A * T, B * T
        E = expm(M)
        Phi, Gam = F.zoh(A, B, T)
        assert np.abs(Phi - E[:3, :3]).max() < 1e-13 and np.abs(Gam - E[:3, 3:]).max() < 1e-13 * max(1.0, T)


@pytest.mark.parametrize("delay, expected", [(0, 0.16960), (1, 0.037682)])
def test_critical_sample_period_two_ways(delay, expected):
    Tc = F.critical_sample_period(lambda T: F.spectral_radius(F.loop_matrix(T, delay=delay)))
    assert Tc == pytest.approx(expected, abs=1e-5)
    assert _char_poly_radius(Tc, delay) == pytest.approx(1.0, abs=1e-7)
    assert _char_poly_radius(0.99 * Tc, delay) < 1.0 < _char_poly_radius(1.01 * Tc, delay)
    for T in (0.01, 0.5 * Tc, 2.0 * Tc):
        assert F.spectral_radius(F.loop_matrix(T, delay=delay)) == pytest.approx(_char_poly_radius(T, delay), rel=1e-9)


def test_the_loop_reaches_the_steady_state_of_the_physics():
    for load in (0.0, 0.03):
        out = F.motor_loop(0.01, 1500, load_torque=load)            # 15 s
        ss = F.dc_motor_steady_state(1.0, load)
        assert out["speed"][-1] == pytest.approx(1.0, abs=1e-9)   # integral action: no steady error
        assert out["current"][-1] == pytest.approx(ss["current"], rel=1e-9)
        assert out["command"][-1] == pytest.approx(ss["voltage"], rel=1e-9)
    out = F.motor_loop(0.01, 1500, outer={}, load_torque=0.03)
    assert out["angle"][-1] == pytest.approx(1.0, abs=1e-9) and abs(out["speed"][-1]) < 1e-9


ORDERS = ("resolved", "read_first", "controller_first")


def _loop(built: Dict[str, Path], T: float, steps: int, ctrl: str, order: str = "resolved",
          outer_ratio: Optional[int] = None, **pi: float) -> Dict[str, np.ndarray]:
    """A hand-written fixed-step loop of the FMUs at period T.  At each t_k the motor's outputs are read, then
    ``order`` "resolved": give the PI y(t_k), read its command, give it to the motor, step both from t_k;
    "read_first": read the PI's command, then give it y(t_k), then step both (plain Jacobi);
    "controller_first": give the PI y(t_k), step it to t_(k+1), read its command there, give it to the motor,
    step the motor (Gauss-Seidel, controller first).  With ``outer_ratio``: the position PI closes an outer
    loop at ratio T (given the angle, its command read and given to the speed PI, then stepped over ratio T)."""
    motor, inner = Native(built["motor"]), Native(built[ctrl])
    motor.init()
    inner.init(Ts=T, **pi)
    outer = None
    if outer_ratio:
        outer = Native(built["pi_position"])
        outer.init(Ts=outer_ratio * T)
    rows = []
    for k in range(steps):
        t = k * T
        current, speed, angle = motor.get("current", "speed", "angle")
        if outer is not None and k % outer_ratio == 0:
            outer.set(measured=angle)
            inner.set(reference=outer.get("command")[0])
            outer.step(t, outer_ratio * T)
        if order == "read_first":
            command = inner.get("command")[0]
            inner.set(measured=speed)
        else:
            inner.set(measured=speed)
        if order == "controller_first":
            inner.step(t, T)
            command = inner.get("command")[0]
        elif order == "resolved":
            command = inner.get("command")[0]
        motor.set(voltage=command)
        rows.append((current, speed, angle, command))
        if order != "controller_first":
            inner.step(t, T)
        motor.step(t, T)
    for s in (motor, inner) + ((outer,) if outer else ()):
        s.close()
    a = np.array(rows)
    return {"current": a[:, 0], "speed": a[:, 1], "angle": a[:, 2], "command": a[:, 3]}


KP, KI = F.PI_ROLES["speed"]["defaults"]["kp"], F.PI_ROLES["speed"]["defaults"]["ki"]
# case -> (PI build, loop order, motor_loop's arguments): the claims of motor_loop's docstring
LOOP_CASES = {
    "feedthrough_resolved": ("pi", "resolved", {"delay": 0}),
    "delayed_resolved": ("pi_delayed", "resolved", {"delay": 1}),
    "delayed_read_first": ("pi_delayed", "read_first", {"delay": 1}),
    "feedthrough_read_first": ("pi", "read_first", {"delay": 1, "inner": {"kp": KP + KI * 0.01},
                                                    "command0": KP * (1.0 - 0.0)}),     # kp (r - y_start)
    "feedthrough_controller_first": ("pi", "controller_first", {"delay": 0, "inner": {"kp": KP + KI * 0.01}}),
    "delayed_controller_first": ("pi_delayed", "controller_first", {"delay": 0}),
    "fmi3_resolved": ("pi3", "resolved", {"delay": 0}),
}


@pytest.mark.parametrize("case", sorted(LOOP_CASES))
def test_hand_written_loops_of_the_fmus_follow_motor_loop(built, case):
    ctrl, order, args = LOOP_CASES[case]
    got, want = _loop(built, 0.01, 150, ctrl, order), F.motor_loop(0.01, 150, **args)
    for name in ("current", "speed", "angle", "command"):
        scale = float(np.abs(want[name]).max())
        assert np.abs(got[name] - want[name]).max() / scale < 1e-9, name


def test_the_cascade_at_two_rates_follows_motor_loop(built):
    got, want = _loop(built, 0.01, 150, "pi", outer_ratio=4), F.motor_loop(0.01, 150, outer={}, ratio=4)
    for name in ("current", "speed", "angle", "command"):
        assert np.abs(got[name] - want[name]).max() / float(np.abs(want[name]).max()) < 1e-9, name
    assert np.all(want["speed_reference"][:4] == want["speed_reference"][0])     # held over the outer period


def test_beyond_the_critical_sample_period_the_fmu_loop_diverges_as_predicted(built):
    T, limits = 0.25, {"command_min": -1e12, "command_max": 1e12}     # T > 0.1696 s; no saturation
    got, want = _loop(built, T, 120, "pi", **limits), F.motor_loop(T, 120, inner=limits)
    assert np.abs(got["speed"] - want["speed"]).max() / float(np.abs(want["speed"]).max()) < 1e-8
    rho = F.spectral_radius(F.loop_matrix(T))
    assert rho == pytest.approx(1.0542, abs=1e-4)
    growth = np.abs(got["speed"][60:]).max() / np.abs(got["speed"][:60]).max()
    assert growth == pytest.approx(rho ** 60, rel=0.2)           # the envelope grows by rho per period
