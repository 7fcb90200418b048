"""FMUs written independently of scara_cosim, built at test time for the tests of foreign FMUs in the loop.

Nothing here or in tests/foreign/ imports scara_cosim: the physics and the laws are written again from the
textbook (SPEC.md section 1), so that a loop of one of these and one of ours compares two independent
computations.  Every builder builds into ``folder`` and returns the .fmu path; a build is cached per process
(the next call with another folder copies the file).

- ``c_pd_controller``: a native C PD controller (FMI 2.0 or 3.0 Co-Simulation, no Python in it), compiled
  with the system gcc against the FMI headers fmpy ships; with or without direct feedthrough.
- ``py_pd_controller_deg``: a pythonfmu PD controller with other names and units (deg, deg/s, kN.m).
- ``py_rk4_plant``: a pythonfmu arm "TextbookArm", fixed-step classical RK4.
- ``bad_controller``: FMUs that fail on purpose (missing output, unconvertible unit, SIGSEGV, Error, NaN,
  raise).

The source files are in tests/foreign/ (pd_core.h, pd_fmi2.c, pd_fmi3.c and the pythonfmu scripts).
``Slave`` drives one of them (or any FMI 2.0/3.0 Co-Simulation FMU) by variable names with fmpy's low-level API.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import fmpy
import pytest
from fmpy import extract, instantiate_fmu, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmu_lifetime import Watch, abandon, keep_alive, proxied_callbacks

SOURCES = Path(__file__).resolve().parent / "foreign"
PD_IDENTIFIER = "PdController"
BAD_KINDS = ("missing_output", "bad_units", "crash", "error", "nan", "raise")
FAULT_TIME = 0.05   # [s] default time from which the faulty controllers fail
PD_DEFAULTS = {"kp1": 400.0, "kp2": 200.0, "kd1": 80.0, "kd2": 40.0, "Ts": 0.01, "ref_offset1": 0.0,
               "ref_amp1": 1.0, "ref_offset2": 2.0, "ref_amp2": 1.0, "ref_omega": 1.0}
DEG = 0.017453292519943295          # [rad/deg]

# unit name -> BaseUnit attributes (SI exponents, factor)
UNITS: Dict[str, Dict[str, str]] = {
    "rad": {"rad": "1"},
    "rad/s": {"rad": "1", "s": "-1"},
    "deg": {"rad": "1", "factor": repr(DEG)},
    "deg/s": {"rad": "1", "s": "-1", "factor": repr(DEG)},
    "s": {"s": "1"},
    "1/s": {"s": "-1"},
    "m": {"m": "1"},
    "kg": {"kg": "1"},
    "kg.m2": {"kg": "1", "m": "2"},
    "m/s2": {"m": "1", "s": "-2"},
    "N.m": {"kg": "1", "m": "2", "s": "-2"},
    "kN.m": {"kg": "1", "m": "2", "s": "-2", "factor": "1000.0"},
    "N.m/rad": {"kg": "1", "m": "2", "s": "-2", "rad": "-1"},
    "N.m.s/rad": {"kg": "1", "m": "2", "s": "-1", "rad": "-1"},
    "kN.m/deg": {"kg": "1", "m": "2", "s": "-2", "rad": "-1", "factor": repr(1000.0 / DEG)},
    "kN.m.s/deg": {"kg": "1", "m": "2", "s": "-1", "rad": "-1", "factor": repr(1000.0 / DEG)},
}

_CACHE: Dict[Tuple, Path] = {}


def gcc() -> Optional[str]:
    """The system C compiler, or None."""
    return shutil.which("gcc")


def _cached(key: Tuple, folder: Path, name: str, build) -> Path:
    """``folder``/``name``: built by ``build(path)`` once per process, copied on later calls."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    dest = folder / name
    done = _CACHE.get(key)
    if done is not None and done.is_file():
        if done.resolve() != dest.resolve():
            shutil.copyfile(done, dest)
        return dest
    build(dest)
    _CACHE[key] = dest
    return dest


def _unit_definitions(names: Iterable[str]) -> ET.Element:
    defs = ET.Element("UnitDefinitions")
    for name in sorted(set(names)):
        unit = ET.SubElement(defs, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", UNITS[name])
    return defs


def _xml(root: ET.Element) -> bytes:
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


# --- the native PD controller ---------------------------------------------------------------------------

# (name, value reference, causality, variability, unit, description); inputs, outputs, then parameters
_PD_REALS = [
    ("q1", 1, "input", "continuous", "rad", "Measured angle of joint 1"),
    ("q2", 2, "input", "continuous", "rad", "Measured angle of joint 2"),
    ("qd1", 3, "input", "continuous", "rad/s", "Measured velocity of joint 1"),
    ("qd2", 4, "input", "continuous", "rad/s", "Measured velocity of joint 2"),
    ("tau1", 5, "output", "discrete", "N.m", "Torque of joint 1, held between samples"),
    ("tau2", 6, "output", "discrete", "N.m", "Torque of joint 2, held between samples"),
    ("kp1", 10, "parameter", "tunable", "N.m/rad", "Proportional gain of joint 1"),
    ("kp2", 11, "parameter", "tunable", "N.m/rad", "Proportional gain of joint 2"),
    ("kd1", 12, "parameter", "tunable", "N.m.s/rad", "Derivative gain of joint 1"),
    ("kd2", 13, "parameter", "tunable", "N.m.s/rad", "Derivative gain of joint 2"),
    ("Ts", 14, "parameter", "fixed", "s", "Sample period: samples at t_k = k Ts"),
    ("ref_offset1", 15, "parameter", "fixed", "rad", "Reference of joint 1: ref_offset1 - ref_amp1 cos(ref_omega t)"),
    ("ref_amp1", 16, "parameter", "fixed", "rad", "Amplitude of the reference of joint 1"),
    ("ref_offset2", 17, "parameter", "fixed", "rad", "Reference of joint 2: ref_offset2 - ref_amp2 cos(ref_omega t)"),
    ("ref_amp2", 18, "parameter", "fixed", "rad", "Amplitude of the reference of joint 2"),
    ("ref_omega", 19, "parameter", "fixed", "rad/s", "Angular frequency of the reference"),
]
_FAULT_NAMES = {"crash": "crash_time", "error": "error_time", "nan": "nan_time"}
_FAULT_CODES = {"crash": 1, "error": 2, "nan": 3}


def _pd_variables(fault: str) -> List[Tuple]:
    reals = list(_PD_REALS)
    if fault == "missing_output":
        reals = [r for r in reals if r[0] != "tau2"]
    if fault == "bad_units":
        reals[0] = reals[0][:4] + ("m",) + reals[0][5:]
    if fault in _FAULT_NAMES:
        reals.append((_FAULT_NAMES[fault], 20, "parameter", "fixed", "s", f"Time from which the FMU fails ({fault})"))
    return reals


def _pd_description(fmi_version: int, feedthrough: bool, fault: str) -> bytes:
    """modelDescription.xml of the native PD controller."""
    v3 = fmi_version == 3
    reals = _pd_variables(fault)
    token = "{%s}" % uuid.uuid5(uuid.NAMESPACE_URL, f"foreign-pd/{fmi_version}/{feedthrough}/{fault}")
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0" if v3 else "2.0", "modelName": PD_IDENTIFIER,
        ("instantiationToken" if v3 else "guid"): token,
        "description": "Sampled PD controller of a two-joint arm (hand-written C, "
                       + ("direct feedthrough" if feedthrough else "torque of y(t_k) output at t_(k+1)") + ")",
        "generationTool": "scara-cosim tests: foreign_fmus (hand-written C)", "variableNamingConvention": "flat"})
    cs = {"modelIdentifier": PD_IDENTIFIER, "canHandleVariableCommunicationStepSize": "true"}
    if not v3:
        cs["canBeInstantiatedOnlyOncePerProcess"] = "false"
    ET.SubElement(root, "CoSimulation", cs)
    root.append(_unit_definitions(r[4] for r in reals))
    types = ET.SubElement(root, "TypeDefinitions")
    if v3:
        enum = ET.SubElement(types, "EnumerationType", name="PdLaw")
    else:
        enum = ET.SubElement(ET.SubElement(types, "SimpleType", name="PdLaw"), "Enumeration")
    ET.SubElement(enum, "Item", name="PD", value="1", description="kp and kd terms")
    ET.SubElement(enum, "Item", name="P", value="2", description="kp term only")
    ET.SubElement(root, "DefaultExperiment", startTime="0", stopTime="10", stepSize="0.01")
    mv = ET.SubElement(root, "ModelVariables")
    if v3:
        ET.SubElement(mv, "Float64", name="time", valueReference="0", causality="independent",
                      variability="continuous", unit="s", description="Simulation time")
    index = {}
    for name, vr, causality, variability, unit, text in reals:
        attrs = {"name": name, "valueReference": str(vr), "causality": causality, "variability": variability,
                 "description": text}
        start = {"q1": 0.0, "q2": 0.0, "qd1": 0.0, "qd2": 0.0, **PD_DEFAULTS}.get(name, FAULT_TIME)
        typed = {"unit": unit} if causality == "output" else {"unit": unit, "start": repr(start)}
        if v3:
            ET.SubElement(mv, "Float64", {**attrs, **typed})
        else:
            ET.SubElement(ET.SubElement(mv, "ScalarVariable", attrs), "Real", typed)
        index[vr] = len(mv)
    others = [("mode", 30, "Int32", "Integer", {"start": "0", "min": "0", "max": "1"},
               "0: track the cosine reference; 1: hold the set point ref_offset"),
              ("law", 31, "Enumeration", "Enumeration", {"declaredType": "PdLaw", "start": "1"}, "PD or P"),
              ("enabled", 40, "Boolean", "Boolean", {"start": "true"}, "false: zero torque")]
    for name, vr, t3, t2, typed, text in others:
        attrs = {"name": name, "valueReference": str(vr), "causality": "parameter", "variability": "fixed",
                 "description": text}
        if v3:
            ET.SubElement(mv, t3, {**attrs, **typed})
        else:
            ET.SubElement(ET.SubElement(mv, "ScalarVariable", attrs), t2, typed)
    ms = ET.SubElement(root, "ModelStructure")
    outputs = [r[1] for r in reals if r[2] == "output"]
    deps = " ".join(str(vr if v3 else index[vr]) for vr in (1, 2, 3, 4)) if feedthrough else ""
    if v3:
        for vr in outputs:
            ET.SubElement(ms, "Output", valueReference=str(vr), dependencies=deps)
        for vr in outputs:
            ET.SubElement(ms, "InitialUnknown", valueReference=str(vr))
    else:
        out_node, init_node = ET.SubElement(ms, "Outputs"), ET.SubElement(ms, "InitialUnknowns")
        for vr in outputs:
            ET.SubElement(out_node, "Unknown", index=str(index[vr]), dependencies=deps)
        for vr in outputs:
            ET.SubElement(init_node, "Unknown", index=str(index[vr]))
    return _xml(root)


def _compile(source: str, out: Path, defines: Mapping[str, int]) -> None:
    headers = os.path.join(os.path.dirname(fmpy.__file__), "c-code")
    cmd = [gcc() or "gcc", "-O1", "-Wall", "-Wextra", "-Wno-unused-parameter", "-fPIC", "-shared",
           f"-I{headers}", f"-I{SOURCES}", *(f"-D{k}={v}" for k, v in defines.items()),
           "-o", str(out), str(SOURCES / source), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"compiling {source} failed:\n{' '.join(cmd)}\n{r.stderr}")


def _binary_folder(fmi_version: int) -> str:
    return f"binaries/{fmpy.platform_tuple if fmi_version == 3 else fmpy.platform}"


def _build_native(dest: Path, fmi_version: int, feedthrough: bool, fault: str) -> None:
    if gcc() is None:
        pytest.skip("gcc not found: the native C test FMUs cannot be compiled")
    ext = {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")
    with tempfile.TemporaryDirectory(prefix="foreign-pd-") as tmp:
        lib = Path(tmp) / (PD_IDENTIFIER + ext)
        _compile("pd_fmi3.c" if fmi_version == 3 else "pd_fmi2.c", lib,
                 {"PD_FEEDTHROUGH": int(feedthrough), "PD_FAULT": _FAULT_CODES.get(fault, 0)})
        with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", _pd_description(fmi_version, feedthrough, fault))
            z.write(lib, f"{_binary_folder(fmi_version)}/{lib.name}")   # binary only: no sources/ (no c-code)


def c_pd_controller(folder: Path, fmi_version: int = 2, feedthrough: bool = True) -> Path:
    """The native C PD controller "PdController" (FMI ``fmi_version`` 2 or 3 Co-Simulation) in ``folder``.

    Inputs q1, q2 [rad], qd1, qd2 [rad/s]; outputs tau1, tau2 [N.m]; parameters kp1, kp2 [N.m/rad], kd1, kd2
    [N.m.s/rad], Ts [s], ref_offset1, ref_amp1, ref_offset2, ref_amp2 [rad], ref_omega [rad/s], mode
    (Integer 0/1), law (Enumeration PdLaw: 1 PD, 2 P), enabled (Boolean).  Skips the test when gcc is missing.
    """
    if fmi_version not in (2, 3):
        raise ValueError(f"fmi_version={fmi_version!r}: allowed 2 or 3")
    name = "PdController" + ("" if feedthrough else "_delayed") + ("_fmi3" if fmi_version == 3 else "") + ".fmu"
    return _cached(("pd", fmi_version, feedthrough), folder, name,
                   lambda dest: _build_native(dest, fmi_version, feedthrough, ""))


# --- pythonfmu FMUs ---------------------------------------------------------------------------------------

def _pythonfmu(script: Path, dest: Path, units: Mapping[str, str], step_size: float,
               outputs_feed_through: bool = True) -> None:
    """Build ``script`` with pythonfmu into ``dest`` and add units, DefaultExperiment and InitialUnknowns."""
    from pythonfmu.builder import FmuBuilder
    with tempfile.TemporaryDirectory(prefix="foreign-pyfmu-") as tmp:
        built = Path(FmuBuilder.build_FMU(script, dest=tmp))
        _complete(built, dest, units, step_size, outputs_feed_through)


def _complete(src: Path, dest: Path, units: Mapping[str, str], step_size: float, outputs_feed_through: bool) -> None:
    with zipfile.ZipFile(src) as z:
        entries = {i.filename: z.read(i.filename) for i in z.infolist()}
    root = ET.fromstring(entries["modelDescription.xml"])
    after = [i for i, e in enumerate(root) if e.tag == "CoSimulation"][0] + 1
    root.insert(after, _unit_definitions(units.values()))
    for e in [e for e in root if e.tag == "DefaultExperiment"]:
        root.remove(e)
    ex = ET.Element("DefaultExperiment", startTime="0", stopTime="10", stepSize=repr(step_size))
    root.insert([i for i, e in enumerate(root) if e.tag == "ModelVariables"][0], ex)
    for sv in root.find("ModelVariables"):
        if sv.get("name") in units:
            sv.find("Real").set("unit", units[sv.get("name")])
    ms = root.find("ModelStructure")
    outs = ms.find("Outputs")
    if outs is not None:
        init = ET.SubElement(ms, "InitialUnknowns")
        for u in outs:
            if not outputs_feed_through:
                u.set("dependencies", "")
            ET.SubElement(init, "Unknown", index=u.get("index"))
    entries["modelDescription.xml"] = _xml(root)
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in entries.items():
            z.writestr(name, data)


DEG_UNITS = {"angle1": "deg", "angle2": "deg", "rate1": "deg/s", "rate2": "deg/s", "torque1": "kN.m",
             "torque2": "kN.m", "kp1": "kN.m/deg", "kp2": "kN.m/deg", "kd1": "kN.m.s/deg", "kd2": "kN.m.s/deg",
             "period": "s", "target_offset1": "deg", "target_amplitude1": "deg", "target_offset2": "deg",
             "target_amplitude2": "deg", "target_frequency": "rad/s"}


def py_pd_controller_deg(folder: Path) -> Path:
    """The pythonfmu PD controller "DegPdController" (FMI 2.0) in degrees, in ``folder``.

    Inputs angle1, angle2 [deg], rate1, rate2 [deg/s]; outputs torque1, torque2 [kN.m]; parameters kp1, kp2
    [kN.m/deg], kd1, kd2 [kN.m.s/deg], period [s], target_offset1/2, target_amplitude1/2 [deg],
    target_frequency [rad/s].  Its defaults are the C controller's, converted: the same loop.
    """
    return _cached(("deg",), folder, "DegPdController.fmu",
                   lambda dest: _pythonfmu(SOURCES / "deg_pd_controller.py", dest, DEG_UNITS, 0.01))


PLANT_UNITS = {"tau1": "N.m", "tau2": "N.m", "tau_dist1": "N.m", "tau_dist2": "N.m", "q1": "rad", "q2": "rad",
               "qd1": "rad/s", "qd2": "rad/s", "J1": "kg.m2", "J2": "kg.m2", "M1": "kg", "M2": "kg", "L1": "m",
               "l1": "m", "l2": "m", "grav": "m/s2", "b1": "N.m.s/rad", "b2": "N.m.s/rad", "fc1": "N.m",
               "fc2": "N.m", "q1_0": "rad", "q2_0": "rad", "qd1_0": "rad/s", "qd2_0": "rad/s", "h_max": "s"}


def _build_plant(dest: Path, disturbance_inputs: bool) -> None:
    text = (SOURCES / "textbook_arm.py").read_text()
    flag = "DISTURBANCE_INPUTS = True"
    assert flag in text
    with tempfile.TemporaryDirectory(prefix="foreign-arm-") as tmp:
        # a module name of its own per variant: pythonfmu imports the FMU's module by name, and a process that
        # loaded one variant (the build imports it too) would give the other variant the same module
        script = Path(tmp) / ("textbook_arm.py" if disturbance_inputs else "textbook_arm_nodist.py")
        script.write_text(text.replace(flag, f"DISTURBANCE_INPUTS = {disturbance_inputs}"))
        units = {k: v for k, v in PLANT_UNITS.items() if disturbance_inputs or not k.startswith("tau_dist")}
        _pythonfmu(script, dest, units, 0.01, outputs_feed_through=False)


def py_rk4_plant(folder: Path, disturbance_inputs: bool = True) -> Path:
    """The pythonfmu arm "TextbookArm" (FMI 2.0, fixed-step classical RK4 at h_max) in ``folder``.

    Inputs tau1, tau2 [N.m] (and tau_dist1, tau_dist2 [N.m] when ``disturbance_inputs``); outputs q1, q2
    [rad], qd1, qd2 [rad/s] (no direct feedthrough); parameters J1, J2 [kg.m2], M1, M2 [kg], L1, l1, l2 [m],
    grav [m/s2], b1, b2 [N.m.s/rad], fc1, fc2 [N.m], q1_0, q2_0 [rad], qd1_0, qd2_0 [rad/s], h_max [s].
    """
    name = "TextbookArm.fmu" if disturbance_inputs else "TextbookArm_nodist.fmu"
    return _cached(("arm", disturbance_inputs), folder, name, lambda dest: _build_plant(dest, disturbance_inputs))


RAISE_UNITS = {"q1": "rad", "q2": "rad", "qd1": "rad/s", "qd2": "rad/s", "tau1": "N.m", "tau2": "N.m",
               "raise_time": "s"}


def bad_controller(folder: Path, kind: str) -> Path:
    """A controller FMU that fails on purpose, in ``folder``; ``kind`` one of BAD_KINDS.

    missing_output: the C PD without tau2; bad_units: its q1 in "m"; crash: SIGSEGV in doStep from t >=
    crash_time [s]; error: doStep returns fmi2Error (logged) from t >= error_time [s]; nan: NaN torque
    from t >= nan_time [s] (all native C); raise: a pythonfmu PD whose do_step raises from t >= raise_time [s].
    The times default to FAULT_TIME.
    """
    if kind not in BAD_KINDS:
        raise ValueError(f"kind={kind!r}: allowed {', '.join(BAD_KINDS)}")
    if kind == "raise":
        return _cached(("bad", kind), folder, "RaisingController.fmu",
                       lambda dest: _pythonfmu(SOURCES / "raising_controller.py", dest, RAISE_UNITS, 0.01,
                                                outputs_feed_through=False))
    return _cached(("bad", kind), folder, f"BadController_{kind}.fmu",
                   lambda dest: _build_native(dest, 2, True, kind))


# --- driving one FMU by names -----------------------------------------------------------------------------

class Slave:
    """One FMI 2.0 or 3.0 Co-Simulation instance of ``fmu`` in fmpy, by variable names: set, get, step.

    Instantiated, the ``start`` values set in initialization mode, initialized (and in step mode for 3.0).
    ``logger``: fmpy's logger callback (FMI 2.0: env, instance, status, category, message, formatted by
    fmpy's proxy through fmu_lifetime.proxied_callbacks; 3.0: env, status, category, message), kept alive
    for the life of the process.  Once a call returned fatal the instance is never called again (``close``
    abandons it); after an error ``close`` only frees it (fmu_lifetime).
    """

    def __init__(self, fmu: Path, start: Optional[Mapping[str, float]] = None, logger=None):
        self.md = read_model_description(fmu, validate=True)
        self.v3 = self.md.fmiVersion == "3.0"
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.dir = extract(fmu)
        self.closed = False
        if logger is not None and not self.v3:    # formatted by fmpy's proxy, without taking it from others
            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                                 modelIdentifier=self.md.coSimulation.modelIdentifier)
            self.fmu.instantiate(callbacks=proxied_callbacks(logger))
        else:
            self.fmu = instantiate_fmu(self.dir, self.md, logger=logger)
        keep_alive(self.fmu.logMessage if self.v3 else self.fmu.callbacks)
        self.watch = Watch(self.fmu)
        try:
            if self.v3:
                self.fmu.enterInitializationMode(startTime=0.0)
            else:
                self.fmu.setupExperiment(startTime=0.0)
                self.fmu.enterInitializationMode()
            self.set(start or {})
            self.fmu.exitInitializationMode()
            if self.v3:
                self.fmu.enterStepMode()
        except Exception:
            self.close()
            raise

    def set(self, values: Mapping[str, float]) -> None:
        """Set each variable (Real/Float64, Integer/Int32, Enumeration, Boolean) to its value."""
        for name, value in values.items():
            v = self.vars[name]
            if v.type in ("Real", "Float64"):
                (self.fmu.setFloat64 if self.v3 else self.fmu.setReal)([v.valueReference], [value])
            elif v.type == "Boolean":
                self.fmu.setBoolean([v.valueReference], [bool(value)])
            elif self.v3:
                (self.fmu.setInt64 if v.type == "Enumeration" else self.fmu.setInt32)([v.valueReference], [value])
            else:
                self.fmu.setInteger([v.valueReference], [value])

    def get(self, names: Sequence[str]) -> List[float]:
        """The values of the Real (Float64) variables ``names``."""
        vrs = [self.vars[n].valueReference for n in names]
        return list((self.fmu.getFloat64 if self.v3 else self.fmu.getReal)(vrs))

    def step(self, t: float, h: float) -> None:
        """doStep from t [s] over h [s]."""
        self.fmu.doStep(t, h)

    @property
    def fatal(self) -> bool:
        """True once a call returned fatal (the instance is abandoned, never called again)."""
        return self.watch.fatal

    def close(self) -> None:
        """Once: terminate and free the instance (after an error: only free it; after fatal: abandon it, no
        call at all) and remove its extracted folder."""
        if self.closed:
            return
        self.closed = True
        if self.watch.fatal:
            abandon(self)
        else:
            if not self.watch.error:
                self.fmu.terminate()
            self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)

RELAY_UNITS = {"q1": "rad", "q2": "rad", "qd1": "rad/s", "qd2": "rad/s", "tau1": "N.m", "tau2": "N.m",
               "U1": "N.m", "U2": "N.m", "c": "1/s", "offset1": "rad", "amp1": "rad", "offset2": "rad",
               "amp2": "rad", "omega": "rad/s"}


def py_relay_controller(folder: Path) -> Path:
    """The pythonfmu relay controller "RelayController" (FMI 2.0, no direct feedthrough) in ``folder``:
    tau_i = -U_i sign(sigma_i), a switching law that chatters when sampled (tests/foreign/relay_controller.py)."""
    return _cached(("relay",), folder, "RelayController.fmu",
                   lambda dest: _pythonfmu(SOURCES / "relay_controller.py", dest, RELAY_UNITS, 0.01,
                                           outputs_feed_through=False))
