"""FMUs of other kinds than ours, built at test time: FMI 1.0 Co-Simulation, Integer / Boolean / Enumeration and
FMI 3.0 sized types, and an FMI 2.0 Model Exchange FMU.  Nothing here or in their C sources (tests/foreign/)
imports scara_cosim; each is written from its FMI standard and its model's textbook equations.

- ``c_lag1_fmi1``: "Lag1", a first-order lag, FMI 1.0 Co-Simulation (lag1_fmi1.c: its own FMI 1.0 types and
  prototypes, functions prefixed Lag1_), with an Enumeration and a Boolean input, an Integer and a Boolean output.
- ``c_stepper``: "Stepper", FMI 2.0 Co-Simulation: Integer count, Enumeration phase, Boolean odd, Real level of
  the time (stepper_fmi2.c).
- ``c_sink``: "Sink", FMI 3.0 Co-Simulation: Int32, Int64, UInt8, Boolean, Enumeration, Float32 inputs and
  outputs (sink_fmi3.c).
- ``c_ball_me``: "Ball", a bouncing ball pushed by an input, FMI 2.0 or 3.0 Model Exchange, with a state event
  (the floor), a time event (a kick) and an Integer output (the bounces) (ball_fmi2me.c, ball_fmi3me.c);
  ``ball_exact`` its exact solution under a sampled P law.

Every builder builds into ``folder`` and returns the .fmu path (cached per process, as foreign_fmus does) and
skips the test when gcc is missing.  Each model description is checked against its FMI schema (fmpy).
"""
from __future__ import annotations

import math
import sys
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import fmpy
import foreign_fmus as F
import numpy as np
import pytest
from fmpy import read_model_description

EXT = {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")


def _token(name: str) -> str:
    return "{%s}" % uuid.uuid5(uuid.NAMESPACE_URL, f"kinds-fmus/{name}")


def _build(dest: Path, identifier: str, source: str, version: int, xml: bytes, token: str) -> None:
    if F.gcc() is None:
        pytest.skip("gcc not found: the native C test FMUs cannot be compiled")
    with tempfile.TemporaryDirectory(prefix="kinds-fmu-") as tmp:
        lib = Path(tmp) / (identifier + EXT)
        macro = "LAG1_GUID" if version == 1 else "MODEL_TOKEN"
        F._compile(source, lib, {macro: f'"{token}"'})     # type: ignore[dict-item]
        md = Path(tmp) / "modelDescription.xml"
        md.write_bytes(xml)
        read_model_description(str(md), validate=True)    # the FMI schema of its version
        folder = f"binaries/{fmpy.platform_tuple if version == 3 else fmpy.platform}"
        with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", xml)
            z.write(lib, f"{folder}/{lib.name}")


def _sv(parent: ET.Element, name: str, vr: int, causality: Optional[str], variability: Optional[str], kind: str,
        attrs: Optional[Mapping[str, str]] = None, description: str = "", **extra: str) -> ET.Element:
    """An FMI 1.0 / 2.0 ScalarVariable with its type element."""
    a = {"name": name, "valueReference": str(vr)}
    if causality:
        a["causality"] = causality
    if variability:
        a["variability"] = variability
    if description:
        a["description"] = description
    a.update(extra)
    sv = ET.SubElement(parent, "ScalarVariable", a)
    ET.SubElement(sv, kind, dict(attrs or {}))
    return sv


# --- Lag1: FMI 1.0 Co-Simulation -------------------------------------------------------------------------

LAG1_DEFAULTS = {"T": 0.05, "K": 1.0, "y0": 0.0}


def _lag1_description(token: str) -> bytes:
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "1.0", "modelName": "Lag1", "modelIdentifier": "Lag1", "guid": token,
        "description": "First-order lag T dy/dt = K u - y, integrated exactly over each step (hand-written C)",
        "generationTool": "scara-cosim tests: kinds_fmus (hand-written C)", "variableNamingConvention": "flat",
        "numberOfContinuousStates": "0", "numberOfEventIndicators": "0"})
    units = ET.SubElement(root, "UnitDefinitions")
    ET.SubElement(units, "BaseUnit", unit="s")
    types = ET.SubElement(root, "TypeDefinitions")
    enum = ET.SubElement(ET.SubElement(types, "Type", name="LagMode"), "EnumerationType")
    ET.SubElement(enum, "Item", name="track", description="y follows K u")
    ET.SubElement(enum, "Item", name="hold", description="y frozen")
    ET.SubElement(root, "DefaultExperiment", startTime="0", stopTime="1", tolerance="1e-6")
    mv = ET.SubElement(root, "ModelVariables")
    _sv(mv, "u", 0, "input", "continuous", "Real", {"start": "0"}, "Input u")
    y = _sv(mv, "y", 1, "output", "continuous", "Real", {}, "Output y (a state: no direct dependency)")
    ET.SubElement(y, "DirectDependency")
    _sv(mv, "T", 2, "internal", "parameter", "Real", {"start": "0.05", "unit": "s"}, "Time constant")
    _sv(mv, "K", 3, "internal", "parameter", "Real", {"start": "1"}, "Gain")
    _sv(mv, "y0", 4, "internal", "parameter", "Real", {"start": "0"}, "Initial output")
    _sv(mv, "fatal_time", 5, "internal", "parameter", "Real", {"start": "-1", "unit": "s"},
        "fmiDoStep from t >= fatal_time returns fmiFatal (< 0: never)")
    _sv(mv, "mode", 10, "input", "discrete", "Enumeration", {"declaredType": "LagMode", "start": "1"},
        "1 track, 2 hold")
    _sv(mv, "enabled", 11, "input", "discrete", "Boolean", {"start": "true"}, "false: the input is taken as 0")
    steps = _sv(mv, "steps", 12, "output", "discrete", "Integer", {}, "Completed steps")
    ET.SubElement(steps, "DirectDependency")
    holding = _sv(mv, "holding", 13, "output", "discrete", "Boolean", {}, "mode == hold")
    ET.SubElement(ET.SubElement(holding, "DirectDependency"), "Name").text = "mode"
    impl = ET.SubElement(ET.SubElement(root, "Implementation"), "CoSimulation_StandAlone")
    ET.SubElement(impl, "Capabilities", canHandleVariableCommunicationStepSize="true", canHandleEvents="true",
                  canRejectSteps="false", canInterpolateInputs="false", maxOutputDerivativeOrder="0",
                  canRunAsynchronuously="false", canSignalEvents="false", canBeInstantiatedOnlyOncePerProcess="false",
                  canNotUseMemoryManagementFunctions="false")
    return F._xml(root)


def c_lag1_fmi1(folder: Path) -> Path:
    """"Lag1" (FMI 1.0 Co-Simulation, native C) in ``folder``: T dy/dt = K u_eff - y, u_eff = enabled ? u : 0,
    exact over each step with u held; input u (vr 0), output y (1), parameters T [s] 0.05 (2), K 1 (3), y0 0 (4),
    fatal_time [s] -1 (5: from then on fmiDoStep returns fmiFatal), Enumeration input mode (10: 1 track,
    2 hold), Boolean input enabled (11), Integer output steps (12: completed steps), Boolean output holding
    (13: mode == hold, directly dependent on mode).  ``Lag1_calls_after_fatal()`` in its binary counts every
    call made after its fmiFatal."""
    token = _token("Lag1")
    return F._cached(("kinds", "lag1"), folder, "Lag1.fmu",
                     lambda dest: _build(dest, "Lag1", "lag1_fmi1.c", 1, _lag1_description(token), token))


# --- Stepper: FMI 2.0 Co-Simulation -----------------------------------------------------------------------

def _fmi2_root(name: str, token: str, description: str, interface: str, **extra: str) -> ET.Element:
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": name, "guid": token, "description": description,
        "generationTool": "scara-cosim tests: kinds_fmus (hand-written C)", "variableNamingConvention": "flat",
        **extra})
    attrs = {"modelIdentifier": name}
    if interface == "CoSimulation":
        attrs["canHandleVariableCommunicationStepSize"] = "true"
    ET.SubElement(root, interface, attrs)
    return root


def _phase_type(root: ET.Element, fmi3: bool) -> None:
    types = ET.SubElement(root, "TypeDefinitions")
    enum = (ET.SubElement(types, "EnumerationType", name="Phase") if fmi3
            else ET.SubElement(ET.SubElement(types, "SimpleType", name="Phase"), "Enumeration"))
    for n, v in (("A", "1"), ("B", "2"), ("C", "3")):
        ET.SubElement(enum, "Item", name=n, value=v)


def _fmi2_structure(root: ET.Element, outputs: Sequence[Tuple[int, str]], derivatives: Sequence[Tuple[int, str]] = (),
                    initial: Sequence[int] = ()) -> None:
    ms = ET.SubElement(root, "ModelStructure")
    outs = ET.SubElement(ms, "Outputs")
    for index, deps in outputs:
        ET.SubElement(outs, "Unknown", index=str(index), dependencies=deps)
    if derivatives:
        der = ET.SubElement(ms, "Derivatives")
        for index, deps in derivatives:
            ET.SubElement(der, "Unknown", index=str(index), dependencies=deps)
    init = ET.SubElement(ms, "InitialUnknowns")
    for index in sorted(initial or [i for i, _ in outputs]):
        ET.SubElement(init, "Unknown", index=str(index))


def _stepper_description(token: str) -> bytes:
    root = _fmi2_root("Stepper", token, "count = floor(rate t), phase = 1 + count mod 3, odd, level = 0.1 count "
                      "(hand-written C)", "CoSimulation")
    _phase_type(root, False)
    ET.SubElement(root, "DefaultExperiment", startTime="0", stopTime="1", stepSize="0.05")
    mv = ET.SubElement(root, "ModelVariables")
    _sv(mv, "rate", 1, "parameter", "fixed", "Real", {"start": "10"}, "Counts per second")
    _sv(mv, "count", 10, "output", "discrete", "Integer", {}, "floor(rate t)")
    _sv(mv, "phase", 11, "output", "discrete", "Enumeration", {"declaredType": "Phase"}, "1 + count mod 3")
    _sv(mv, "odd", 12, "output", "discrete", "Boolean", {}, "count is odd")
    _sv(mv, "level", 13, "output", "discrete", "Real", {}, "0.1 count")
    _fmi2_structure(root, [(2, ""), (3, ""), (4, ""), (5, "")])
    return F._xml(root)


def c_stepper(folder: Path) -> Path:
    """"Stepper" (FMI 2.0 Co-Simulation, native C) in ``folder``: no inputs; fixed parameter rate [1/s] 10 (vr 1);
    outputs at the communication point t: Integer count = floor(rate t + 1e-9) (10), Enumeration Phase phase =
    1 + count mod 3 (11: A 1, B 2, C 3), Boolean odd = count odd (12), Real level = 0.1 count (13)."""
    token = _token("Stepper")
    return F._cached(("kinds", "stepper"), folder, "Stepper.fmu",
                     lambda dest: _build(dest, "Stepper", "stepper_fmi2.c", 2, _stepper_description(token), token))


# --- Sink: FMI 3.0 Co-Simulation ---------------------------------------------------------------------------

# (name, vr, FMI 3.0 type, causality, variability, start, dependencies)
_SINK: List[Tuple[str, int, str, str, str, Optional[str], str]] = [
    ("count_in", 1, "Int32", "input", "discrete", "0", ""),
    ("phase_code", 2, "Int32", "input", "discrete", "1", ""),
    ("phase_in", 3, "Enumeration", "input", "discrete", "1", ""),
    ("odd_in", 4, "Boolean", "input", "discrete", "false", ""),
    ("scale", 5, "Float32", "input", "continuous", "1", ""),
    ("count_real", 10, "Float64", "output", "discrete", None, "1 5"),
    ("total", 11, "Int64", "output", "discrete", None, ""),
    ("code8", 12, "UInt8", "output", "discrete", None, "2"),
    ("even", 13, "Boolean", "output", "discrete", None, "4"),
    ("phase_out", 14, "Enumeration", "output", "discrete", None, "3"),
    ("mode_out", 15, "Int32", "output", "discrete", None, "1"),
    ("scale32", 16, "Float32", "output", "continuous", None, "5"),
]


def _sink_description(token: str) -> bytes:
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": "Sink", "instantiationToken": token,
        "description": "Values of many FMI 3.0 types in and out (hand-written C)",
        "generationTool": "scara-cosim tests: kinds_fmus (hand-written C)", "variableNamingConvention": "flat"})
    ET.SubElement(root, "CoSimulation", modelIdentifier="Sink", canHandleVariableCommunicationStepSize="true")
    _phase_type(root, True)
    ET.SubElement(root, "DefaultExperiment", startTime="0", stopTime="1", stepSize="0.05")
    mv = ET.SubElement(root, "ModelVariables")
    ET.SubElement(mv, "Float64", name="time", valueReference="0", causality="independent", variability="continuous")
    for name, vr, kind, causality, variability, start, _ in _SINK:
        a = {"name": name, "valueReference": str(vr), "causality": causality, "variability": variability}
        if kind == "Enumeration":
            a["declaredType"] = "Phase"
        if start is not None:
            a["start"] = start
        ET.SubElement(mv, kind, a)
    ms = ET.SubElement(root, "ModelStructure")
    for tag in ("Output", "InitialUnknown"):
        for _, vr, _, causality, _, _, deps in _SINK:
            if causality == "output":
                ET.SubElement(ms, tag, valueReference=str(vr), dependencies=deps)
    return F._xml(root)


def c_sink(folder: Path) -> Path:
    """"Sink" (FMI 3.0 Co-Simulation, native C) in ``folder``: inputs count_in (Int32), phase_code (Int32),
    phase_in (Enumeration Phase), odd_in (Boolean), scale (Float32, start 1); outputs count_real = count_in scale
    (Float64), total = the sum of count_in over the steps taken (Int64, a state), code8 = phase_code (UInt8),
    even = not odd_in (Boolean), phase_out = phase_in (Enumeration), mode_out = 1 + (count_in // 5) mod 2 (Int32),
    scale32 = scale (Float32); all but total follow the inputs of the instant (declared)."""
    token = _token("Sink")
    return F._cached(("kinds", "sink"), folder, "Sink.fmu",
                     lambda dest: _build(dest, "Sink", "sink_fmi3.c", 3, _sink_description(token), token))


# --- Ball: FMI 2.0 Model Exchange ----------------------------------------------------------------------------

BALL_DEFAULTS: Dict[str, float] = {"g": 9.81, "e": 0.8, "h0": 1.0, "v0": 0.0, "kick_time": -1.0, "kick": 0.0}
BALL_TOLERANCE = 1e-7          # its DefaultExperiment tolerance


def _ball_description(token: str) -> bytes:
    root = _fmi2_root("Ball", token, "Bouncing ball pushed by an input, with a kick at a time event (hand-written C)",
                      "ModelExchange", numberOfEventIndicators="1")
    cats = ET.SubElement(root, "LogCategories")
    ET.SubElement(cats, "Category", name="logEvents", description="bounces and the kick")
    ET.SubElement(cats, "Category", name="logStatusError", description="wrong calls")
    ET.SubElement(root, "DefaultExperiment", startTime="0", stopTime="2", tolerance=repr(BALL_TOLERANCE))
    mv = ET.SubElement(root, "ModelVariables")
    _sv(mv, "h", 1, "output", "continuous", "Real", {}, "Height [m] (a state)", initial="calculated")
    _sv(mv, "v", 2, "output", "continuous", "Real", {}, "Velocity [m/s] (a state)", initial="calculated")
    _sv(mv, "der(h)", 3, "local", "continuous", "Real", {"derivative": "1"}, "dh/dt = v", initial="calculated")
    _sv(mv, "der(v)", 4, "local", "continuous", "Real", {"derivative": "2"}, "dv/dt = -g + a", initial="calculated")
    _sv(mv, "a", 5, "input", "continuous", "Real", {"start": "0"}, "Pushing acceleration [m/s2]")
    for i, (name, value) in enumerate(BALL_DEFAULTS.items()):
        _sv(mv, name, 6 + i, "parameter", "fixed", "Real", {"start": repr(value)}, name)
    _sv(mv, "bounces", 12, "output", "discrete", "Integer", {}, "Bounces so far", initial="calculated")
    _fmi2_structure(root, [(1, ""), (2, ""), (12, "")], [(3, "2"), (4, "5")], [1, 2, 3, 4, 12])
    return F._xml(root)


def _ball3_description(token: str) -> bytes:
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": "Ball", "instantiationToken": token,
        "description": "Bouncing ball pushed by an input, with a kick at a time event (hand-written C)",
        "generationTool": "scara-cosim tests: kinds_fmus (hand-written C)", "variableNamingConvention": "flat"})
    ET.SubElement(root, "ModelExchange", modelIdentifier="Ball")
    cats = ET.SubElement(root, "LogCategories")
    ET.SubElement(cats, "Category", name="logEvents", description="bounces and the kick")
    ET.SubElement(cats, "Category", name="logStatusError", description="wrong calls")
    ET.SubElement(root, "DefaultExperiment", startTime="0", stopTime="2", tolerance=repr(BALL_TOLERANCE))
    mv = ET.SubElement(root, "ModelVariables")

    def var(kind: str, name: str, vr: int, causality: str, variability: str, **a: str) -> None:
        ET.SubElement(mv, kind, {"name": name, "valueReference": str(vr), "causality": causality,
                                 "variability": variability, **a})
    var("Float64", "time", 0, "independent", "continuous")
    var("Float64", "h", 1, "output", "continuous", initial="calculated")
    var("Float64", "v", 2, "output", "continuous", initial="calculated")
    var("Float64", "der(h)", 3, "local", "continuous", derivative="1")
    var("Float64", "der(v)", 4, "local", "continuous", derivative="2")
    var("Float64", "a", 5, "input", "continuous", start="0")
    for i, (name, value) in enumerate(BALL_DEFAULTS.items()):
        var("Float64", name, 6 + i, "parameter", "fixed", start=repr(value))
    var("Int32", "bounces", 12, "output", "discrete")
    var("Float64", "z", 13, "local", "continuous", description="The event indicator (= h)")
    ms = ET.SubElement(root, "ModelStructure")
    for vr in (1, 2, 12):
        ET.SubElement(ms, "Output", valueReference=str(vr), dependencies="")
    ET.SubElement(ms, "ContinuousStateDerivative", valueReference="3", dependencies="2")
    ET.SubElement(ms, "ContinuousStateDerivative", valueReference="4", dependencies="5")
    for vr in (1, 2, 3, 4, 12):
        ET.SubElement(ms, "InitialUnknown", valueReference=str(vr))
    ET.SubElement(ms, "EventIndicator", valueReference="13")
    return F._xml(root)


def c_ball_me(folder: Path, fmi_version: int = 2) -> Path:
    """"Ball" (FMI ``fmi_version`` 2 or 3 Model Exchange, native C) in ``folder``: dh/dt = v, dv/dt = -g + a;
    bounces when h reaches 0 going down (v := -e v; event indicator h); at t = kick_time (>= 0) v := v + kick
    (a time event).  Outputs h [m], v [m/s] (its states), Integer (FMI 3.0: Int32) bounces; input a [m/s2];
    parameters BALL_DEFAULTS; DefaultExperiment tolerance BALL_TOLERANCE."""
    token = _token(f"Ball{fmi_version}")
    if fmi_version == 3:
        return F._cached(("kinds", "ball3"), folder, "Ball_fmi3.fmu",
                         lambda dest: _build(dest, "Ball", "ball_fmi3me.c", 3, _ball3_description(token), token))
    return F._cached(("kinds", "ball"), folder, "Ball.fmu",
                     lambda dest: _build(dest, "Ball", "ball_fmi2me.c", 2, _ball_description(token), token))


# --- the exact solution of the ball under a sampled P law (no FMU) ---------------------------------------------

KICK_TIME, KICK = 0.31, 2.0           # [s], [m/s]: a kick between the samples at 0.30 s and 0.32 s


def ball_exact(n: int, T: float, g: float = 9.81, e: float = 0.8, h0: float = 1.0, kp: float = 3.0,
                r: float = 1.0) -> np.ndarray:
    """(t, h, v, bounces, a) at t_k = k T of the ball under the sampled P law a_k = kp (r - h_k) (the position
    PI with ki = 0, its limits far away), exactly: over each interval the acceleration c = a_k - g is constant,
    so h is a parabola; a bounce is its first root going down (v := -e v), the kick adds KICK at KICK_TIME."""
    h, v, bounces, kicked = h0, 0.0, 0, False
    out = []
    for k in range(n + 1):
        a = min(max(kp * (r - h), -100.0), 100.0)
        out.append((k * T, h, v, bounces, a))
        t, end, c = k * T, (k + 1) * T, a - g
        while t < end:
            limit = KICK_TIME if not kicked and t <= KICK_TIME < end else end
            disc = v * v - 2.0 * c * h
            hit = None
            if disc >= 0.0:
                for s in sorted(((-v + math.sqrt(disc)) / c, (-v - math.sqrt(disc)) / c)):
                    if s > 1e-12 and v + c * s < 0.0:
                        hit = s
                        break
            if hit is not None and t + hit <= limit:
                h, v, t, bounces = 0.0, -e * (v + c * hit), t + hit, bounces + 1
                continue
            dt = limit - t
            h, v, t = h + v * dt + 0.5 * c * dt * dt, v + c * dt, limit
            if limit == KICK_TIME and not kicked:
                v, kicked = v + KICK, True
    return np.array(out)
