"""The closed loop as one FMU: fmpy 0.3.32's container FMU holding both FMUs (``scara-cosim export-fmu``).

``ScaraClosedLoop.fmu`` is an FMI 3.0 Co-Simulation FMU whose binary is fmpy's
prebuilt ``container_fmu`` (x86_64-linux, x86_64-windows, x86_64/aarch64-darwin);
``resources/`` holds the two FMUs, extracted (``resources/ScaraPlant/``,
``resources/DsmcController/``; ``resources/TorqueDisturbance/`` too for a
scenario with a [disturbance] section), and ``container.json`` (components,
connections, variables).  Its variables:

* ``time`` (value reference 0: the container's convention, never mapped);
* one parameter per scenario value, ``plant.<name>`` / ``controller.<name>``
  (/ ``disturbance.<name>``), start = the scenario's value (the container sets
  it at instantiation; a host may set another start value), mapped to the
  nested FMU's parameter;
* outputs: the arm's (q1 .. y_tip) and the controller's tau1, tau2, s1, s2
  (and the disturbance's d1, d2, which drive the plant's tau_dist1, tau_dist2).

Fixed internal step: Ts / plant_substeps (= the sampling period Ts when
plant_substeps = 1); a host's communication step must be a whole multiple of it.

The container's master (fmpy's native/container-fmu, lib.rs ``doFixedStep``):
every nested FMU steps from t with the inputs it has, then every connection is
applied in the listed order (get, then set), then t += h; at
exitInitializationMode the connections are applied once before the nested FMUs
leave initialisation (so the plant's initial state reaches the controller).
A Jacobi master.  The connections are listed torque first (controller tau ->
plant, then plant q, qd -> controller): with computation_delay = false each
torque then reaches the plant one sample late, the loop of our Jacobi master
(listed the other way round, the first sample's torque would be lost and the
rest applied at once: a mixture of neither).  With computation_delay = true
the order does not matter and every column equals our run.

A loop with a foreign FMU (docs/foreign.md): the foreign FMU is nested as it is, every Real output of
its component is an output of the container (``role.name`` where two components share a name), its
parameters and those of ours are parameters, and the connections are the loop's.  fmpy's container
copies values along a connection unconverted: a loop whose connections convert units is refused.

Logging: nest FMI 3.0 FMUs (``export-fmu`` does by default).  fmpy 0.3.32's container
(native/container-fmu, fmi/src/fmi2.rs ``FMU2::instantiate``) builds the
``fmi2CallbackFunctions`` it hands a nested FMI 2.0 FMU's fmi2Instantiate as a
local variable and passes its address; the table is gone when fmi2Instantiate
returns.  pythonfmu keeps that pointer (``Fmi2Logger::f_``) and calls
``f_->logger`` whenever the model logs with logging on, so the first message
(a warning at fmi2ExitInitializationMode, a failed plant step) jumps through a
stale stack slot and the host dies with SIGSEGV.  FMI 3.0 passes the logger and
its environment by value (the environment is a heap box that lives as long as
the container), so nested FMI 3.0 FMUs log safely.  ``nesting_warnings`` says so
for FMI 2.0 FMUs given explicitly.

pythonfmu FMUs inside it need what they always need: a Python host provides
libpython; a host that is not Python needs FMUs built with
``build --standalone-host`` (or LD_PRELOAD of libpython).  Without either,
fmpy 0.3.32's container binary does not report the failed load: it panics
(``not yet implemented`` in its error branch) and aborts the host process.
"""
from __future__ import annotations

import hashlib
import tempfile
import uuid
import zipfile
from pathlib import Path
from typing import Any, Dict, List, Tuple

from scara_cosim import atomic
from scara_cosim.errors import UserError
from scara_cosim.interop import ssp
from scara_cosim.system.model import System

MODEL_NAME = "ScaraClosedLoop"
# our arm's outputs of the container (a loop of other FMUs shows every Real output of every component)
EXPOSED: Dict[str, Tuple[str, ...]] = {
    "plant": ("q1", "q2", "qd1", "qd2", "qdd1", "qdd2", "E_kin", "E_pot", "E_total", "x_tip", "y_tip"),
    "controller": ("tau1", "tau2", "s1", "s2"),
    "disturbance": ("d1", "d2"),               # only with a [disturbance] section
}
_TYPE3 = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean",
          "Float64": "Float64", "Int32": "Int32"}


def _start(value) -> str:
    return ("true" if value else "false") if isinstance(value, bool) else repr(value)


def check_target(out: Path) -> Path:
    """``out`` as a writable .fmu path; UserError otherwise."""
    return ssp.check_file_target(out, ".fmu", "the closed-loop FMU")


def configuration(system: System):
    """The fmpy.container_fmu Configuration of ``system`` (every component's FMU file given)."""
    import attrs
    from fmpy import read_model_description
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable, Unknown

    comps, mds, variables = {}, {}, {}
    for c in system.components:
        path = Path(str(c.fmu))
        md = read_model_description(str(path))
        mds[c.name], variables[c.name] = md, {v.name: v for v in md.modelVariables}
        comps[c.name] = Component(name=c.name, filename=path, modelDescription=md)
    own = [ModelVariable(name="time", type="Float64", causality="independent", variability="continuous",
                         description="Simulation time", unit="s")]
    mappings = {}
    for c in system.components:
        for name, value in c.values.items():
            v = variables[c.name].get(name)
            if v is None or v.causality != "parameter":
                continue
            if v.type not in _TYPE3:       # an Enumeration or String of another tool's FMU: its start value stays
                start = c.info.variables[name].start
                if str(value) != str(start):
                    raise UserError(f"export-fmu: {c.name}.{name} is {v.type}, which fmpy's container cannot map; "
                                    f"leave it at its start value {start!r}")
                continue
            cv = ModelVariable(name=f"{c.name}.{name}", type=_TYPE3[v.type], causality="parameter",
                               variability="fixed", initial="exact", description=v.description,
                               start=_start(value), unit=v.unit)
            own.append(cv)
            mappings[cv] = [(comps[c.name], v)]
    outputs = []
    exposed = _exposed(system, mds)
    for c in system.components:
        for name, shown in exposed[c.name]:
            v = variables[c.name][name]
            cv = ModelVariable(name=shown, type="Float64", causality="output", variability="continuous",
                               description=f"{c.name}.{name}: {v.description}", unit=v.unit)
            own.append(cv)
            outputs.append(cv)
            mappings[cv] = [(comps[c.name], v)]
    connections = []
    for a, ca, b, cb in _connections(system):
        va, vb = variables[a][ca], variables[b][cb]
        connections.append(Connection(comps[a], [attrs.evolve(va, type=_TYPE3[va.type])],
                                      comps[b], [attrs.evolve(vb, type=_TYPE3[vb.type])]))
    h = system.period / ssp.fixed_substeps(system)    # the fastest step; finer for a fractional delay
    token = hashlib.sha256(repr((sorted((c, mds[c].guid) for c in mds),
                                 *(sorted(c.values.items()) for c in system.components), h)).encode()).hexdigest()[:32]
    what = ("Two-link SCARA arm (ScaraPlant) under discrete-time sliding mode control (DsmcController)"
            if system.record == "arm" else f"{', '.join(c.name for c in system.components)}")
    md = ModelDescription(
        fmiVersion="3.0", modelName=MODEL_NAME, instantiationToken="{" + str(uuid.UUID(token)) + "}",
        description=f"{what}, closed loop, scenario {system.name} (fmpy container FMU)",
        generationTool="scara-cosim export-fmu (fmpy.container_fmu)", variableNamingConvention="structured",
        coSimulation=CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=h, needsExecutionTool=True,
                                  canHandleVariableCommunicationStepSize=True),
        defaultExperiment=DefaultExperiment(startTime="0.0", stopTime=repr(system.n_periods * system.period),
                                            stepSize=repr(h)),
        modelVariables=own)
    units: Dict[str, Any] = {}
    for m in mds.values():
        for u in m.unitDefinitions:
            units.setdefault(u.name, u)
    md.unitDefinitions = [units[n] for n in sorted(units)]
    md.outputs = [Unknown(variable=v) for v in outputs]
    md.initialUnknowns = [Unknown(variable=v) for v in outputs]
    return Configuration(parallelDoStep=False, modelDescription=md, components=list(comps.values()),
                         connections=connections, variableMappings=mappings)


def _exposed(system: System, mds: Dict[str, Any]) -> Dict[str, List[Tuple[str, str]]]:
    """Component -> (variable, container output name) of the outputs it shows: our arm's as EXPOSED; any
    other loop's every Real output of every component, ``component.name`` where two share a name."""
    if system.record == "arm":
        return {c: [(n, n) for n in EXPOSED[c]] for c in mds}
    outs = {c: [v.name for v in md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]
            for c, md in mds.items()}
    count: Dict[str, int] = {}
    for names in outs.values():
        for n in names:
            count[n] = count.get(n, 0) + 1
    return {c: [(n, f"{c}.{n}" if count[n] > 1 else n) for n in names] for c, names in outs.items()}


def _connections(system: System) -> Tuple[Tuple[str, str, str, str], ...]:
    """The system's connections in the order the container applies them: by their sources in the exchange
    order (for the arm: the torques first, then the angles, then the disturbance's: see the docstring)."""
    converted = [f"{k.dst}.{k.dst_var} = {k.src}.{k.src_var}" for k in system.links if not k.identity]
    if converted:
        raise UserError(f"export-fmu: fmpy's container FMU copies values along a connection unconverted, and "
                        f"{converted[0]} converts units; connect variables of equal units, or use export-ssp "
                        f"(its connections carry the conversion)")
    order = {name: i for i, name in enumerate(system.exchange_order())}
    return tuple(sorted(ssp.connections(system), key=lambda c: order[c[0]]))


def export(system: System, out: Path) -> Path:
    """Write the closed loop of ``system`` (every component's FMU file given: ``System.with_fmus``; FMI 2.0 or
    3.0) as one FMU to ``out`` (written whole; the same system and FMUs give the same file, byte for byte)."""
    from fmpy.container_fmu.cli import create_container_fmu

    from scara_cosim.cosim.master import open_file

    out = check_target(out)
    for c in system.components:
        open_file(c)                    # loadable here, complete; ours: the right FMUs
    config = configuration(system)
    with tempfile.TemporaryDirectory(prefix="scara_container_") as tmp:
        work = Path(tmp) / "unzipped"
        work.mkdir()                              # create_container_fmu removes and recreates it
        raw = Path(tmp) / "raw.fmu"
        create_container_fmu(config, work, raw)
        with zipfile.ZipFile(raw) as zf:          # drop the stray Container.zip fmpy 0.3.32 adds
            entries = {i.filename: zf.read(i) for i in zf.infolist()
                       if not i.is_dir() and i.filename != "Container.zip"}
    atomic.write_zip(out, entries)
    return out


def nesting_warnings(system: System) -> List[str]:
    """One warning line when FMUs to nest are FMI 2.0 (a host with logging on crashes at their first message:
    see the module's docstring); none for FMI 3.0 FMUs."""
    from fmpy import read_model_description

    fmi2 = sorted({c.info.model_name for c in system.components if c.fmu is not None
                   and read_model_description(str(c.fmu)).fmiVersion.startswith("2.")})
    if not fmi2:
        return []
    return [f"{', '.join(fmi2)} are FMI 2.0 FMUs: fmpy's container hands a nested FMI 2.0 FMU a callback table "
            f"that does not outlive its instantiation, so a host with logging on (fmpy debug_logging, fmusim "
            f"--logging-on) crashes at the first message they log; nest FMI 3.0 FMUs (export-fmu without --fmus "
            f"builds them; `scara-cosim build --fmi-version 3`)"]


def warnings_for(system: System) -> List[str]:
    """What the container does differently from our Gauss-Seidel run of ``system`` (one line each)."""
    from scara_cosim.system import ours
    ctrl, plant = system.by_role("controller"), system.by_role("plant")
    if ctrl is None or plant is None:
        return []
    into = [k.src_var for k in system.links if k.dst == plant.name and k.src == ctrl.name]
    if not ours.feeds_through(ctrl.info, ctrl.values, into):     # outputs independent of the current inputs
        return []
    if ours.recognise(ctrl.info) is None:
        return ["the controller FMU declares direct feedthrough: the container's master is Jacobi-style, so each "
                "torque reaches the plant one sample late (the loop of master.algorithm = \"jacobi\")"]
    return ["controller.computation_delay = false: the container's master is Jacobi-style, so each torque "
            "reaches the plant one sample late (the loop of master.algorithm = \"jacobi\" and of "
            "computation_delay = true), and the tau/s outputs show the sample computed from the inputs just "
            "set, not the one applied; use --set controller.computation_delay=true for one loop everywhere"]
