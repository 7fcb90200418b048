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


# =========================================================================================================
# Test FMUs for a generic master: a quantising sensor, a DC motor and its sampled PI controller.
#
# - ``c_quantiser``: the native C sensor "Quantiser" (FMI 2.0 or 3.0) to put between the arm and a
#   controller: direct feedthrough, no state.
# - ``py_dc_motor``: the pythonfmu "DcMotor" (another field: no q1/q2), fixed-step RK4.
# - ``c_pi_controller``: the native C sampled PI "PiController" (FMI 2.0 or 3.0), a speed loop
#   (rad/s -> V) or a position loop (rad -> rad/s) for a cascade at two rates.
# Sources: tests/foreign/sampled_fmi2.c, sampled_fmi3.c (one strict FMI wrapper) around quantiser.h and
# pi_core.h, and tests/foreign/dc_motor.py.  The test-side analysis below (numpy) gives the exact
# sampled response of the motor loops, their closed-loop spectral radius and the critical sample period.
# =========================================================================================================

UNITS.update({
    "V": {"kg": "1", "m": "2", "s": "-3", "A": "-1"},
    "A": {"A": "1"},
    "Ohm": {"kg": "1", "m": "2", "s": "-3", "A": "-2"},
    "H": {"kg": "1", "m": "2", "s": "-2", "A": "-2"},
    "V.s/rad": {"kg": "1", "m": "2", "s": "-2", "A": "-1", "rad": "-1"},
    "V/rad": {"kg": "1", "m": "2", "s": "-3", "A": "-1", "rad": "-1"},
    "N.m/A": {"kg": "1", "m": "2", "s": "-2", "A": "-1"},
    "1/s2": {"s": "-2"},
})

# (name, value reference, causality, variability, unit, start (None for outputs), description)
_Real = Tuple[str, int, str, str, str, Optional[float], str]
QUANTISER_DEFAULTS = {"resolution_angle": 2.0 * 3.141592653589793 / 4096.0, "resolution_rate": 0.01}
_QUANTISER_REALS: List[_Real] = [
    *((f"in_{n}", vr, "input", "continuous", u, 0.0, f"{n} as measured, before quantisation")
      for n, vr, u in (("q1", 1, "rad"), ("q2", 2, "rad"), ("qd1", 3, "rad/s"), ("qd2", 4, "rad/s"))),
    *((n, vr, "output", "continuous", u, None, f"in_{n} rounded to the nearest multiple of {r} (halves away from 0)")
      for n, vr, u, r in (("q1", 5, "rad", "resolution_angle"), ("q2", 6, "rad", "resolution_angle"),
                          ("qd1", 7, "rad/s", "resolution_rate"), ("qd2", 8, "rad/s", "resolution_rate"))),
    ("resolution_angle", 10, "parameter", "fixed", "rad", QUANTISER_DEFAULTS["resolution_angle"],
     "Resolution of the angles (0: pass through)"),
    ("resolution_rate", 11, "parameter", "fixed", "rad/s", QUANTISER_DEFAULTS["resolution_rate"],
     "Resolution of the rates (0: pass through)"),
]
_QUANTISER_DEPS = {5: (1,), 6: (2,), 7: (3,), 8: (4,)}     # output vr -> the input vrs it depends on

# role -> units (measured/reference, command, kp, ki) and defaults of the PI controller
PI_ROLES: Dict[str, Dict] = {
    "speed": {"units": ("rad/s", "V", "V.s/rad", "V/rad"),
              "defaults": {"kp": 100.0, "ki": 200.0, "Ts": 0.01, "command_min": -1000.0, "command_max": 1000.0,
                           "reference": 1.0}},
    "position": {"units": ("rad", "rad/s", "1/s", "1/s2"),
                 "defaults": {"kp": 3.0, "ki": 0.0, "Ts": 0.04, "command_min": -100.0, "command_max": 100.0,
                              "reference": 1.0}},
}
_PI_DEFINES = {"kp": "PI_KP", "ki": "PI_KI", "Ts": "PI_TS", "command_min": "PI_UMIN", "command_max": "PI_UMAX",
               "reference": "PI_REFERENCE"}


def _pi_reals(role: str) -> List[_Real]:
    y, u, kp, ki = PI_ROLES[role]["units"]
    d = PI_ROLES[role]["defaults"]
    return [("measured", 1, "input", "continuous", y, 0.0, "Measured value y"),
            ("reference", 2, "input", "continuous", y, d["reference"], "Reference r (its start: the set point)"),
            ("command", 3, "output", "discrete", u, None, "Command u = sat(kp (r - y) + I), held between samples"),
            ("kp", 10, "parameter", "fixed", kp, d["kp"], "Proportional gain"),
            ("ki", 11, "parameter", "fixed", ki, d["ki"], "Integral gain: I += ki Ts (r - y) at each sample"),
            ("Ts", 12, "parameter", "fixed", "s", d["Ts"], "Sample period: samples at t0 + k Ts"),
            ("command_min", 13, "parameter", "fixed", u, d["command_min"], "Lower limit of the command"),
            ("command_max", 14, "parameter", "fixed", u, d["command_max"], "Upper limit of the command")]


def _sampled_description(identifier: str, fmi_version: int, token: str, text: str, reals: Sequence[_Real],
                         deps: Mapping[int, Sequence[int]], step_size: float) -> bytes:
    """modelDescription.xml of a native Real-valued model of sampled_fmi2.c / sampled_fmi3.c."""
    v3 = fmi_version == 3
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0" if v3 else "2.0", "modelName": identifier, ("instantiationToken" if v3 else "guid"): token,
        "description": text, "generationTool": "scara-cosim tests: foreign_fmus (hand-written C)",
        "variableNamingConvention": "flat"})
    cs = {"modelIdentifier": identifier, "canHandleVariableCommunicationStepSize": "true"}
    if not v3:
        cs["canBeInstantiatedOnlyOncePerProcess"] = "false"
    ET.SubElement(root, "CoSimulation", cs)
    root.append(_unit_definitions([r[4] for r in reals] + (["s"] if v3 else [])))   # FMI 3.0: the unit of time
    cats = ET.SubElement(root, "LogCategories")
    for name, what in (("logStatusError", "wrong calls and invalid parameters"),
                       ("logStatusOK", "initialization and termination (logging on)"),
                       ("logEvents", "the samples a doStep took (logging on)")):
        ET.SubElement(cats, "Category", name=name, description=what)
    ET.SubElement(root, "DefaultExperiment", startTime="0", stopTime="10", stepSize=repr(step_size))
    mv = ET.SubElement(root, "ModelVariables")
    if v3:
        ET.SubElement(mv, "Float64", name="time", valueReference="0", causality="independent",
                      variability="continuous", unit="s", description="Simulation time")
    index = {}
    for name, vr, causality, variability, unit, start, what in reals:
        attrs = {"name": name, "valueReference": str(vr), "causality": causality, "variability": variability,
                 "description": what}
        typed = {"unit": unit} if start is None else {"unit": unit, "start": repr(start)}
        if v3:
            ET.SubElement(mv, "Float64", {**attrs, **typed})
        else:
            ET.SubElement(ET.SubElement(mv, "ScalarVariable", attrs), "Real", typed)
        index[vr] = len(mv)
    ms = ET.SubElement(root, "ModelStructure")
    outputs = [r[1] for r in reals if r[2] == "output"]
    ref = (lambda vr: str(vr)) if v3 else (lambda vr: str(index[vr]))
    for group in ("Output", "InitialUnknown"):
        parent = ms if v3 else ET.SubElement(ms, group + "s")
        for vr in outputs:
            attrs = {"dependencies": " ".join(ref(d) for d in deps.get(vr, ()))}
            attrs.update({"valueReference": str(vr)} if v3 else {"index": ref(vr)})
            ET.SubElement(parent, group if v3 else "Unknown", attrs)
    return _xml(root)


def _build_sampled(dest: Path, identifier: str, header: str, fmi_version: int, md_args: Tuple,
                   defines: Mapping[str, str]) -> None:
    """Compile sampled_fmi{2,3}.c around ``header`` and zip it with its model description into ``dest``."""
    if gcc() is None:
        pytest.skip("gcc not found: the native C test FMUs cannot be compiled")
    if fmi_version not in (2, 3):
        raise ValueError(f"fmi_version={fmi_version!r}: allowed 2 or 3")
    text, reals, deps, step = md_args
    token = "{%s}" % uuid.uuid5(uuid.NAMESPACE_URL, f"foreign-sampled/{dest.name}/{fmi_version}")
    ext = {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")
    headers = os.path.join(os.path.dirname(fmpy.__file__), "c-code")
    with tempfile.TemporaryDirectory(prefix="foreign-sampled-") as tmp:
        lib = Path(tmp) / (identifier + ext)
        flags = {"MODEL_HEADER": f'"{header}"', "MODEL_TOKEN": f'"{token}"', **defines}
        cmd = [gcc() or "gcc", "-O1", "-Wall", "-Wextra", "-Wno-unused-parameter", "-fPIC", "-shared",
               f"-I{headers}", f"-I{SOURCES}", *(f"-D{k}={v}" for k, v in flags.items()), "-o", str(lib),
               str(SOURCES / f"sampled_fmi{fmi_version}.c"), "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"compiling {header} failed:\n{' '.join(cmd)}\n{r.stderr}")
        with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml",
                       _sampled_description(identifier, fmi_version, token, text, reals, deps, step))
            z.write(lib, f"{_binary_folder(fmi_version)}/{lib.name}")


def c_quantiser(folder: Path, fmi_version: int = 2) -> Path:
    """The native C sensor "Quantiser" (FMI ``fmi_version`` 2 or 3 Co-Simulation) in ``folder``.

    Inputs in_q1, in_q2 [rad], in_qd1, in_qd2 [rad/s] (value references 1-4); outputs q1, q2 [rad], qd1, qd2
    [rad/s] (5-8), each the nearest multiple of its resolution, ``r * round(x / r)`` with halves rounded away
    from zero (C99 round), the input itself when r = 0; fixed parameters resolution_angle [rad] (10, default
    2 pi / 4096, a 12-bit encoder) and resolution_rate [rad/s] (11, default 0.01); a negative or non-finite
    resolution is refused by exitInitializationMode with one logged line.  Direct feedthrough declared: each
    output depends on its own input only.  No state; DefaultExperiment stepSize 0.01 s, variable steps
    allowed.  Wire it arm -> Quantiser (q1 -> in_q1, ...) -> controller (q1 -> q1, ...).  FMI 3.0: the
    independent variable time has value reference 0.  Strict call sequence (sampled_fmi2.c).
    """
    name = "Quantiser" + ("_fmi3" if fmi_version == 3 else "") + ".fmu"
    md_args = ("Quantising sensor of a two-joint arm: rounds angles and rates to a resolution (hand-written C)",
               _QUANTISER_REALS, _QUANTISER_DEPS, 0.01)
    return _cached(("quantiser", fmi_version), folder, name,
                   lambda dest: _build_sampled(dest, "Quantiser", "quantiser.h", fmi_version, md_args, {}))


def c_pi_controller(folder: Path, role: str = "speed", fmi_version: int = 2, feedthrough: bool = True) -> Path:
    """The native C sampled PI controller "PiController" (FMI ``fmi_version`` 2 or 3 Co-Simulation) in ``folder``.

    Input measured y (value reference 1), input reference r (2, its start value the set point), output command
    u (3, held between samples); fixed parameters kp (10), ki (11), Ts [s] (12), command_min (13), command_max
    (14).  At each sample t_k = t0 + k Ts: e = r - y, v = kp e + I, u = min(max(v, command_min), command_max),
    then I += ki Ts e unless v is beyond a limit and e drives it further (conditional integration); I_0 = 0.
    A doStep over [t, t + h) takes every sample in it with the inputs set before it.  ``feedthrough``: at a
    sample instant the output is the law of the current inputs (declared: command depends on measured and
    reference); without: over [t_k, t_(k+1)) the command of the sample before (one sample of delay, 0 first;
    declared: no dependencies).  DefaultExperiment stepSize = Ts.

    ``role`` "speed": y, r [rad/s], u [V], kp [V.s/rad] 100, ki [V/rad] 200, Ts 0.01 s, limits +-1000 V, set
    point 1 rad/s (the inner loop of the DC motor, ``py_dc_motor``).  "position": y, r [rad], u [rad/s],
    kp [1/s] 3, ki [1/s2] 0, Ts 0.04 s, limits +-100 rad/s, set point 1 rad (the outer loop of a cascade:
    its command is the speed loop's reference).  The analytic facts of the loops: ``motor_loop``.
    """
    if role not in PI_ROLES:
        raise ValueError(f"role={role!r}: allowed {', '.join(PI_ROLES)}")
    d = PI_ROLES[role]["defaults"]
    defines = {_PI_DEFINES[k]: repr(float(v)) for k, v in d.items()}
    defines["PI_FEEDTHROUGH"] = str(int(feedthrough))
    text = (f"Sampled PI controller ({role} loop), saturation and conditional integration, "
            + ("direct feedthrough" if feedthrough else "one sample of delay") + " (hand-written C)")
    deps = {3: (1, 2)} if feedthrough else {}
    name = f"PiController_{role}" + ("" if feedthrough else "_delayed") + ("_fmi3" if fmi_version == 3 else "")
    return _cached(("pi", role, fmi_version, feedthrough), folder, name + ".fmu",
                   lambda dest: _build_sampled(dest, "PiController", "pi_core.h", fmi_version,
                                               (text, _pi_reals(role), deps, d["Ts"]), defines))


DC_MOTOR_DEFAULTS = {"R": 1.0, "L": 0.5, "Kt": 0.01, "Ke": 0.01, "J": 0.01, "b": 0.1}
DC_MOTOR_UNITS = {"voltage": "V", "load_torque": "N.m", "current": "A", "speed": "rad/s", "angle": "rad",
                  "R": "Ohm", "L": "H", "Kt": "N.m/A", "Ke": "V.s/rad", "J": "kg.m2", "b": "N.m.s/rad",
                  "current_0": "A", "speed_0": "rad/s", "angle_0": "rad", "h_max": "s"}


def py_dc_motor(folder: Path) -> Path:
    """The pythonfmu DC motor "DcMotor" (FMI 2.0 Co-Simulation, fixed-step classical RK4) in ``folder``.

    L di/dt = voltage - R i - Ke omega,  J domega/dt = Kt i - b omega - load_torque,  dtheta/dt = omega
    (tests/foreign/dc_motor.py).  Inputs voltage [V], load_torque [N.m]; outputs current [A], speed [rad/s],
    angle [rad] (its states: no direct feedthrough); parameters R [Ohm] 1, L [H] 0.5, Kt [N.m/A] 0.01, Ke
    [V.s/rad] 0.01, J [kg.m2] 0.01, b [N.m.s/rad] 0.1 (DC_MOTOR_DEFAULTS), current_0 [A], speed_0 [rad/s],
    angle_0 [rad] (0), h_max [s] 1e-3 (each doStep of length H: ceil(H / h_max) RK4 substeps).
    DefaultExperiment stepSize 0.01 s.  Open-loop poles -2.0025, -9.9975 and 0 1/s (the angle); the
    steady state of a constant voltage V and load T: ``dc_motor_steady_state``.
    """
    return _cached(("dcmotor",), folder, "DcMotor.fmu",
                   lambda dest: _pythonfmu(SOURCES / "dc_motor.py", dest, DC_MOTOR_UNITS, 0.01,
                                           outputs_feed_through=False))


# --- test-side analysis of the DC motor loops (numpy/scipy; not in any FMU) -------------------------------

def dc_motor_matrices(R: float = 1.0, L: float = 0.5, Kt: float = 0.01, Ke: float = 0.01, J: float = 0.01,
                      b: float = 0.1):
    """(A, B) of dx/dt = A x + B u, x = (current [A], speed [rad/s], angle [rad]), u = (voltage [V],
    load_torque [N.m])."""
    import numpy as np
    A = np.array([[-R / L, -Ke / L, 0.0], [Kt / J, -b / J, 0.0], [0.0, 1.0, 0.0]])
    B = np.array([[1.0 / L, 0.0], [0.0, -1.0 / J], [0.0, 0.0]])
    return A, B


def zoh(A, B, T: float):
    """The exact discretisation over T [s] of dx/dt = A x + B u with u held: (Phi, Gamma) = (e^(A T),
    int_0^T e^(A s) ds B), the blocks of the exponential of the augmented matrix [[A, B], [0, 0]] T.

    The exponential by scaling and squaring of its Taylor series in plain numpy (small matrices: scipy's
    expm calls multithreaded LAPACK, thousands of times slower on a loaded machine); agrees with
    scipy.linalg.expm to 1e-13 (tests/foreign/test_new_foreign_fmus.py)."""
    import numpy as np
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    M = M * T
    squarings = max(0, int(np.ceil(np.log2(max(np.abs(M).sum(axis=1).max(), 1e-300) / 0.25))))
    X = M / 2.0 ** squarings
    E, term = np.eye(n + m), np.eye(n + m)
    for k in range(1, 18):          # ||X|| <= 1/4: the remainder is below 0.25^18 / 18! ~ 1e-27
        term = term @ X / k
        E = E + term
    for _ in range(squarings):
        E = E @ E
    return E[:n, :n], E[:n, n:]


def dc_motor_steady_state(speed: float, load_torque: float = 0.0, R: float = 1.0, L: float = 0.5,
                          Kt: float = 0.01, Ke: float = 0.01, J: float = 0.01, b: float = 0.1) -> Dict[str, float]:
    """The equilibrium at ``speed`` [rad/s] under ``load_torque`` [N.m]: current = (b speed + load) / Kt [A],
    voltage = R current + Ke speed [V] (the PI's steady command).  Defaults, 1 rad/s, no load: 10 A, 10.01 V."""
    current = (b * speed + load_torque) / Kt
    return {"current": current, "voltage": R * current + Ke * speed}


_PI_KEYS = ("kp", "ki", "command_min", "command_max")


def _pi(gains: Optional[Mapping[str, float]], role: str) -> Tuple[float, float, float, float]:
    d = {**PI_ROLES[role]["defaults"], **(gains or {})}
    unknown = sorted(set(gains or {}) - set(_PI_KEYS))
    if unknown:
        raise ValueError(f"PI gains {unknown}: allowed {', '.join(_PI_KEYS)}")
    return float(d["kp"]), float(d["ki"]), float(d["command_min"]), float(d["command_max"])


def _pi_sample(e: float, integ: float, ki_ts: float, kp: float, lo: float, hi: float) -> Tuple[float, float]:
    """(u, I_next) of one sample of the PI law of pi_core.h, written again."""
    v = kp * e + integ
    u = min(max(v, lo), hi)
    frozen = (v > hi and e > 0.0) or (v < lo and e < 0.0)
    return u, integ if frozen else integ + ki_ts * e


def motor_loop(T: float, steps: int, inner: Optional[Mapping[str, float]] = None,
               outer: Optional[Mapping[str, float]] = None, ratio: int = 4, reference: float = 1.0,
               load_torque: float = 0.0, delay: int = 0, motor: Optional[Mapping[str, float]] = None,
               state0: Sequence[float] = (0.0, 0.0, 0.0), command0: float = 0.0) -> Dict[str, Sequence[float]]:
    """The exact sampled response of the DC motor under the sampled PI, at t_k = k T [s], k = 0..steps-1.

    The motor's zero-order-hold discretisation ``zoh`` is exact for a held voltage, so these are the values a
    co-simulation reaches up to the plant's RK4 error (relative 1e-10 at h_max = 1e-3 s, T = 0.01 s).
    ``inner``: the speed PI's kp, ki, command_min, command_max (defaults PI_ROLES["speed"]), sample period T.
    Without ``outer``, ``reference`` is its speed reference [rad/s]; with ``outer`` (the position PI's gains,
    defaults PI_ROLES["position"]; sample period ratio T) it is the angle reference [rad] and the outer
    command, held over ratio T, is the speed reference (its build with feedthrough, read after it was given
    the angle at its sample instants).

    ``delay`` 0: the command of the sample at t_k acts over [t_k, t_(k+1)); 1: the command of the sample
    before (``command0`` over [t_0, t_1)).  Which one a master makes (checked in
    tests/foreign/test_new_foreign_fmus.py with hand-written loops of the FMUs), at each t_k:
      - feedthrough build; y(t_k) given to the PI, its command read, both stepped: delay 0 (the master honours
        the declared feedthrough);
      - feedthrough build; its command read before y(t_k) is given (plain Jacobi): delay 1 with kp replaced
        by kp + ki T and command0 = kp (r - y_start), y_start the start value of measured (0);
      - feedthrough build; y(t_k) given, the PI stepped to t_(k+1) and its command read there, then the motor
        stepped (Gauss-Seidel, controller first): delay 0 with kp replaced by kp + ki T;
      - delayed build; y(t_k) given before the PI's step (Jacobi or resolved): delay 1, command0 = 0;
      - delayed build, Gauss-Seidel controller first: delay 0.
    A master that steps the motor first and gives the PI y(t_(k+1)) before stepping it from t_k lets the PI
    sample the future: none of these.

    Returns arrays t, current, speed, angle (the state at t_k), command (the voltage over [t_k, t_(k+1))) and,
    with ``outer``, speed_reference.
    """
    import numpy as np
    A, B = dc_motor_matrices(**(motor or {}))
    Phi, Gam = zoh(A, B, T)
    kp, ki, lo, hi = _pi(inner, "speed")
    x = np.array(state0, dtype=float)
    integ = integ_o = 0.0
    u_prev, w_prev, w = float(command0), 0.0, 0.0
    rows = []
    for k in range(steps):
        if outer is not None:
            if k % ratio == 0:
                kpo, kio, loo, hio = _pi(outer, "position")
                w_new, integ_o = _pi_sample(reference - x[2], integ_o, kio * ratio * T, kpo, loo, hio)
                w, w_prev = (w_prev, w_new) if delay else (w_new, w_new)
            r = w
        else:
            r = reference
        u, integ = _pi_sample(r - x[1], integ, ki * T, kp, lo, hi)
        applied, u_prev = (u_prev, u) if delay else (u, u)
        rows.append((k * T, x[0], x[1], x[2], applied, r))
        x = Phi @ x + Gam @ np.array([applied, load_torque])
    a = np.array(rows)
    out = {"t": a[:, 0], "current": a[:, 1], "speed": a[:, 2], "angle": a[:, 3], "command": a[:, 4]}
    if outer is not None:
        out["speed_reference"] = a[:, 5]
    return out


def loop_matrix(T: float, inner: Optional[Mapping[str, float]] = None, outer: Optional[Mapping[str, float]] = None,
                ratio: int = 4, delay: int = 0, motor: Optional[Mapping[str, float]] = None):
    """The closed-loop transition matrix of the unsaturated loop of ``motor_loop`` over one period (T without
    ``outer``, ratio T with it), on the states that can move: (current, speed, I, [u_prev]) for the speed loop
    (the angle does not feed back), plus the angle and the outer I (when ki > 0) and its delay state for the
    cascade.  Delay 0, speed loop: [[Phi - kp Gam_v C, Gam_v], [-ki T C, 1]] with C = (0, 1) on (i, omega)."""
    import numpy as np
    A, B = dc_motor_matrices(**(motor or {}))
    Phi, Gam = zoh(A, B, T)
    kp, ki, _, _ = _pi(inner, "speed")
    g, C = Gam[:, 0], np.array([0.0, 1.0, 0.0])
    if outer is None:
        if delay == 0:   # z = (i, omega, theta, I): u = kp (0 - omega) + I
            M = np.block([[Phi - kp * np.outer(g, C), g[:, None]], [-ki * T * C[None, :], np.ones((1, 1))]])
            keep = [0, 1, 3]
        else:            # z = (i, omega, theta, I, u_prev)
            M = np.zeros((5, 5))
            M[:3, :3], M[:3, 4] = Phi, g
            M[3, :3], M[3, 3] = -ki * T * C, 1.0
            M[4, :3], M[4, 3] = -kp * C, 1.0
            keep = [0, 1, 3, 4]
        return M[np.ix_(keep, keep)]
    # the cascade: probe the linear map of one outer period with unit states (reference and load 0)
    kpo, kio, _, _ = _pi(outer, "position")
    n = 7        # (i, omega, theta, I, u_prev, I_outer, w_prev)
    M = np.zeros((n, n))
    for j in range(n):
        z = np.eye(n)[j]
        x, integ, u_prev, integ_o, w_prev = z[:3].copy(), z[3], z[4], z[5], z[6]
        w_new = kpo * (0.0 - x[2]) + integ_o
        integ_o += kio * ratio * T * (0.0 - x[2])
        w, w_prev = (w_prev, w_new) if delay else (w_new, w_new)
        for _ in range(ratio):
            e = w - x[1]
            u = kp * e + integ
            integ += ki * T * e
            applied, u_prev = (u_prev, u) if delay else (u, u)
            x = Phi @ x + g * applied
        M[:, j] = [*x, integ, u_prev, integ_o, w_prev]
    keep = [0, 1, 2, 3] + ([5] if kio != 0.0 else []) + ([4, 6] if delay else [])
    return M[np.ix_(keep, keep)]


def spectral_radius(M) -> float:
    """max |eigenvalue| of M: < 1 the sampled loop is asymptotically stable, > 1 it diverges."""
    import numpy as np
    return float(max(abs(np.linalg.eigvals(M))))


def critical_sample_period(radius, lo: float = 1e-4, hi: float = 2.0, scan: int = 120, tol: float = 1e-10) -> float:
    """The smallest T [s] in [lo, hi] with radius(T) = 1: a geometric scan up from ``lo`` to the first T with
    radius >= 1, then bisection to ``tol``.  ``radius``: T -> spectral radius, e.g. ``lambda T:
    spectral_radius(loop_matrix(T))``.  Defaults (speed loop kp 100 V.s/rad, ki 200 V/rad): 0.16960 s with
    delay 0, 0.037682 s with delay 1 (tests/foreign/test_new_foreign_fmus.py checks both against the roots
    of the closed-loop characteristic polynomial).  The cascade (``outer={}``, ratio 4): 0.16903 s with delay
    0, 0.047695 s with delay 1; with T = 0.01 s fixed it loses stability at ratio 76 (delay 0), 35 (delay 1)."""
    import numpy as np
    grid = np.geomspace(lo, hi, scan)
    if radius(grid[0]) >= 1.0:
        raise ValueError(f"radius({lo}) >= 1: the loop is unstable at the smallest period scanned")
    above = next((i for i, T in enumerate(grid) if radius(T) >= 1.0), None)
    if above is None:
        raise ValueError(f"no period in [{lo}, {hi}] s makes the loop unstable")
    a, b = grid[above - 1], grid[above]
    while b - a > tol:
        m = 0.5 * (a + b)
        a, b = (m, b) if radius(m) < 1.0 else (a, m)
    return float(0.5 * (a + b))
