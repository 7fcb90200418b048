"""SSP 1.0 export: the co-simulated system as a System Structure and Parameterization package.

An ``.ssp`` file is a zip archive holding

    SystemStructure.ssd          the system: two components, six connections, the
                                 scenario's parameter values, a DefaultExperiment
    resources/ScaraPlant.fmu     the plant FMU        (component "plant")
    resources/DsmcController.fmu the controller FMU   (component "controller")
    resources/TorqueDisturbance.fmu  only for a scenario with a [disturbance] section
                                 (component "disturbance": a third component, two more
                                 connections d1 -> plant.tau_dist1, d2 -> plant.tau_dist2,
                                 step-size hint Ts / plant_substeps)

The .ssd follows the Modelica Association's SSP 1.0 schemas (validated
against the normative XSDs that fmpy ships in ``fmpy/ssp/schema`` before the
file is written).  Every FMU variable but the two disturbance inputs is a connector of its component (with
its kind, type and unit; units defined once in ``ssd:Units`` from the FMUs'
own UnitDefinitions).  Each component has one ``ssd:ParameterBinding`` with an
inline ``ssv:ParameterSet`` holding every parameter value the scenario uses,
defaults included, so the package alone reproduces the run.

Connections: plant q1, q2, qd1, qd2 -> controller q1, q2, qd1, qd2 and
controller tau1, tau2 -> plant tau1, tau2.  Every input connector is connected:
the plant's disturbance inputs tau_dist1, tau_dist2 are not exposed as
connectors (SSP lets a component expose a subset of its FMU's variables), so
every tool leaves them at the FMU's start value 0.  (fmpy 0.3.32's
simulate_ssp wires an unconnected input connector to the previous input's
source, fmpy issue #690; system-level input connectors feeding them would be
the standard's other way, but libcosim 0.11.2 refuses a connection without a
startElement: "No such node (<xmlattr>.startElement)".)

The SSP standard says nothing about the master algorithm; the package carries
the Open Simulation Platform's annotations (``com.opensimulationplatform``)
that libcosim reads: a fixed-step algorithm whose base step is the plant's
communication step Ts / plant_substeps and, per component, a step-size hint
(plant: Ts / plant_substeps, controller: Ts).  libcosim counts time in integer
nanoseconds and truncates a duration read from the file, so the numbers
written are the doubles nearest to the whole-nanosecond steps that truncate to
them (see ``osp_seconds``).  Other tools ignore those annotations.

libcosim's fixed-step algorithm is Jacobi-style (every FMU steps, then the
outputs are passed on): with computation_delay = false the controller's torque
reaches the plant one sample late (docs/model.md section 5; docs/interop.md).

A fractional computation delay 0 < d < 1 (the torque of sample k from t_k + d Ts): every
component, the controller too, steps Ts / M, M = ``fixed_substeps`` (a multiple of plant_substeps
with d M whole), so t_k + d Ts is a communication point and a Jacobi master runs our master's loop
with plant_substeps = M (docs/interop.md section 5a).  A d without such an M is refused.

The archive is written whole (temporary file in the target folder, then a
rename), with sorted entries and fixed timestamps: the same scenario and FMUs
give the same .ssp, byte for byte.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterable, Mapping, Optional, Tuple, cast

from scara_cosim import atomic
from scara_cosim.errors import UserError
from scara_cosim.interop.ssp_files import (
    NS as NS,
    check_file_target as check_file_target,
    check_target as check_target,
    fmi2_problem as fmi2_problem,
    require_fmi2 as require_fmi2,
    schema_dir as schema_dir,
    schema_problems as schema_problems,
)
from scara_cosim.system.model import Component, System

SSD_NAME = "SystemStructure.ssd"
PLANT, CONTROLLER, DISTURBANCE = "plant", "controller", "disturbance"   # component (instance) names
MODELS = {PLANT: "ScaraPlant", CONTROLLER: "DsmcController", DISTURBANCE: "TorqueDisturbance"}
SOURCES = {PLANT: "resources/ScaraPlant.fmu", CONTROLLER: "resources/DsmcController.fmu",
           DISTURBANCE: "resources/TorqueDisturbance.fmu"}
FMU_MIME = "application/x-fmu-sharedlibrary"
OSP_ANNOTATION = "com.opensimulationplatform"
# our master's algorithm when it is not Gauss-Seidel (read back by ssp_scenario; other tools ignore it)
MASTER_ANNOTATION = "org.scara-cosim"
MASTER_NS = "urn:scara-cosim:ssp"



def connections(system: System) -> Tuple[Tuple[str, str, str, str], ...]:
    """(start element, start connector, end element, end connector) of every connection of ``system``."""
    return tuple((k.src, k.src_var, k.dst, k.dst_var) for k in system.links)


def transformations(system: System) -> Dict[Tuple[str, str, str, str], Tuple[float, float]]:
    """The connections that transform their value: connection -> (factor, offset), end = factor * start + offset."""
    return {(k.src, k.src_var, k.dst, k.dst_var): (k.factor, k.offset) for k in system.links
            if (k.factor, k.offset) != (1.0, 0.0)}


def source_name(c: Component) -> str:
    """The FMU's name inside the package: resources/<Model>.fmu for ours, resources/<component>-<file> else."""
    if c.ours:
        return SOURCES.get(c.name, f"resources/{c.info.model_name}.fmu")
    return f"resources/{c.name}-{Path(str(c.fmu)).name}"


_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_KIND = {"parameter": "parameter", "calculatedParameter": "calculatedParameter",
         "input": "input", "output": "output"}


# -- time in libcosim's integer nanoseconds ----------------------------------------

def nanoseconds(seconds: float) -> Optional[int]:
    """``seconds`` as a whole number of nanoseconds (None when it is not one, to 1e-6 ns relative)."""
    n = seconds * 1e9
    if not math.isfinite(n) or n < 1:
        return None
    k = round(n)
    return k if abs(n - k) <= 1e-6 * k else None


def osp_seconds(ns: int) -> float:
    """The double nearest to ``ns`` nanoseconds that libcosim reads back as exactly ``ns``.

    libcosim converts a duration in seconds with a truncating cast
    (``duration_cast<nanoseconds>``, i.e. ``int(d * 1e9)``): 0.0029 s would
    become 2899999 ns.  The value returned is ``ns * 1e-9`` moved up by as few
    ulps as needed (at most a few), so every tool reads practically the same
    step and libcosim reads the exact one."""
    d = ns / 1e9
    while int(d * 1e9) < ns:
        d = math.nextafter(d, math.inf)
    return d


# The finest grid a fixed-step system is given for a fractional delay: at most this many steps per Ts.
MAX_FIXED_SUBSTEPS = 1000
_GRID_TOL = 1e-9      # |d - i / M| allowed, as cosim/fractional.points and the controller FMU (1e-9 Ts)


def _delayed(system: System) -> Optional[Component]:
    """The component whose results show at a fraction of its step (our controller's fractional delay)."""
    return next((c for c in system.components if 0.0 < c.delay < 1.0), None)


def fixed_substeps(system: System) -> int:
    """M: the steps per period Ts of every FMU of a fixed-step system (libcosim, an SSP package) for ``system``.

    Without a fractional delay it is the fastest component's steps per period m (the plant's substeps; the
    controller steps once per Ts).  With a component delaying its result to t_k + d Ts, every FMU steps
    Ts / M, with M the smallest multiple of m (M <= MAX_FIXED_SUBSTEPS) for which d M is whole
    (|d - i/M| <= 1e-9): the controller, stepped that finely, holds its output, takes sample k at t_k and
    shows it from the communication point t_k + d Ts, and a Jacobi master passes it on there, as our
    master does with plant_substeps = M.  UserError when no such M exists."""
    m = max(c.steps for c in system.components)
    delayed = _delayed(system)
    if delayed is None:
        return m
    d = delayed.delay
    for M in range(m, max(m, MAX_FIXED_SUBSTEPS) + 1, m):
        # t_k + d Ts must be a grid point strictly inside the sample (a d within the tolerance of 0 or
        # 1 would put it on t_k or t_(k+1), where the controller refuses the step that crosses it)
        if abs(d * M - round(d * M)) <= _GRID_TOL * M and 1 <= round(d * M) <= M - 1:
            return M
    raise UserError(f"{delayed.name}.delay_fraction = {d!r} ({system.period_source} = {system.period!r} s, "
                    f"experiment.plant_substeps = {m}): a fixed-step system (libcosim, an SSP package) steps every "
                    f"FMU Ts / M and needs d M whole and 0 < d M < M, with M a multiple of {m} up to "
                    f"{max(m, MAX_FIXED_SUBSTEPS)}, and there is none; allowed: "
                    f"d = i / M for such an M (e.g. 0.5, 0.25, 0.37), or run it with our master (engine fmpy)")


def fixed_step_system(system: System) -> System:
    """``system`` as a fixed-step system runs it: its fastest components stepped ``fixed_substeps`` times per
    period (the plant's substeps M; ``system`` itself when that is its own).  The delayed component keeps its
    steps (our controller: one per period, its result shown from t_k + d Ts), also when it was among the
    fastest (plant_substeps = 1): the system is the scenario with experiment.plant_substeps = M."""
    import dataclasses

    M = fixed_substeps(system)
    m = max(c.steps for c in system.components)
    if M == m:
        return system
    comps = tuple(dataclasses.replace(c, steps=M) if c.steps == m and not 0.0 < c.delay < 1.0 else c
                  for c in system.components)
    source = system.source
    if source is not None and hasattr(source, "experiment"):
        source = dataclasses.replace(source, experiment={**source.experiment, "plant_substeps": M})
    return dataclasses.replace(system, components=comps, source=source)


@dataclass(frozen=True)
class Timing:
    """The steps of a system in libcosim's integer nanoseconds."""

    base_ns: int          # the fastest component's step Ts / M (M = fixed_substeps)
    period_ns: int        # Ts
    substeps: int         # M: base steps per period
    n_samples: int        # periods to the stop time
    delayed: bool         # with a fractional delay every FMU steps base_ns

    @property
    def n_steps(self) -> int:
        return self.n_samples * self.substeps

    @property
    def stop_ns(self) -> int:
        return self.n_steps * self.base_ns

    def every(self, c: Component) -> int:
        """Base steps per step of component ``c``."""
        return 1 if self.delayed else self.substeps // c.steps

    @property
    def controller_every(self) -> int:
        """Base steps per step of a component that steps once per period (1 with a fractional delay)."""
        return 1 if self.delayed else self.substeps


def timing(system: System) -> Timing:
    """The system's steps in whole nanoseconds (``fixed_substeps`` of them per period); UserError when
    libcosim cannot run them exactly."""
    Ts, m = system.period, max(c.steps for c in system.components)
    M = fixed_substeps(system)
    ts_ns = nanoseconds(Ts)
    what = system.period_source or "the sample period"
    if ts_ns is None:
        raise UserError(f"{what} = {Ts!r} s is not a whole number of nanoseconds: libcosim counts "
                        f"time in integer nanoseconds (allowed: a multiple of 1e-9 s)")
    if ts_ns % M:
        if M == m:
            raise UserError(f"{what} = {Ts!r} s / experiment.plant_substeps = {m} is not a whole number "
                            f"of nanoseconds ({ts_ns} ns / {m}): libcosim counts time in integer nanoseconds "
                            f"(allowed: plant_substeps dividing {ts_ns})")
        d = cast(Component, _delayed(system)).delay
        raise UserError(f"controller.delay_fraction = {d!r}: libcosim must step every FMU Ts / {M} ({what} "
                        f"= {Ts!r} s, experiment.plant_substeps = {m}) and {ts_ns} ns / {M} is not a whole number "
                        f"of nanoseconds (libcosim's time); allowed: a Ts whose nanoseconds {M} divides, or "
                        f"another d, or run it with our master (engine fmpy)")
    for c in system.components:
        if M % c.steps:
            raise UserError(f"{c.name} steps {c.steps} times per period, which does not divide the {M} steps of "
                            f"the fixed-step grid")
    return Timing(ts_ns // M, ts_ns, M, system.n_periods, _delayed(system) is not None)


# -- the .ssd ------------------------------------------------------------------

def _fmt_real(x: float) -> str:
    return repr(float(x))


def _fmt_value(kind: str, value) -> str:
    if kind == "Real":
        return _fmt_real(value)
    if kind == "Boolean":
        return "true" if value else "false"
    if kind in ("String", "Enumeration") and isinstance(value, str):
        return value
    return str(int(value))


def _tag(prefix: str, name: str) -> str:
    return f"{{{NS[prefix]}}}{name}"


def _version() -> str:
    try:
        from importlib.metadata import version
        return version("scara-cosim")
    except Exception:
        return "0"


def system_structure(system: System, model_descriptions: Dict[str, Any],
                     sources: Optional[Dict[str, str]] = None,
                     omit: Optional[Mapping[str, Iterable[str]]] = None) -> bytes:
    """The SystemStructure.ssd text for ``system``.

    ``model_descriptions``: component name -> fmpy ModelDescription of its FMU (connectors and units are
    taken from them).  ``sources``: component name -> FMU URI relative to the .ssd (default: ``source_name``).
    ``omit``: component name -> variables written neither as connectors nor as parameters (they keep the
    FMU's start values).  An input that no connection drives is no connector either (SSP lets a component
    expose a subset of its FMU's variables)."""
    from lxml import etree

    sources = {c.name: source_name(c) for c in system.components} if sources is None else dict(sources)
    M = fixed_substeps(system)               # the fastest steps, or finer for a fractional delay
    delayed = _delayed(system) is not None
    stop = system.n_periods * system.period
    ts_ns = nanoseconds(system.period)
    hints: Dict[str, float] = {}
    for c in system.components:
        n = M if delayed or c.steps == max(x.steps for x in system.components) else c.steps
        exact = ts_ns is not None and ts_ns % n == 0
        hints[c.name] = osp_seconds(cast(int, ts_ns) // n) if exact else system.period / n
    base = min(hints.values())

    E = etree.Element
    S = etree.SubElement
    root = E(_tag("ssd", "SystemStructureDescription"), nsmap=dict(NS))
    root.set("version", "1.0")
    root.set("name", system.name)
    description = getattr(system.source, "experiment", {}).get("description") if system.source is not None else ""
    if description:
        root.set("description", description)
    root.set("generationTool", f"scara-cosim {_version()}")

    if system.record == "arm":
        el_system = S(root, _tag("ssd", "System"), name="scara")
        el_system.set("description", "Two-link SCARA arm (ScaraPlant) under discrete-time sliding mode control "
                                     "(DsmcController) sampled at Ts = controller.Ts")
    else:
        el_system = S(root, _tag("ssd", "System"), name="system")
        el_system.set("description", f"{len(system.components)} components sampled at Ts = {system.period!r} s "
                                     f"({system.period_source})")
    elements = S(el_system, _tag("ssd", "Elements"))
    units_used: Dict[str, Any] = {}
    enums_used: Dict[str, Any] = {}      # enumeration types, by name (ssd:Enumerations)
    driven = {(b, cb) for _, _, b, cb in connections(system)}
    for comp in system.components:
        name = comp.name
        md = model_descriptions[name]
        left_out = set((omit or {}).get(name, ()))
        undriven = {v.name for v in md.modelVariables if v.causality == "input" and (name, v.name) not in driven}
        hidden = left_out | undriven
        for u in md.unitDefinitions:
            units_used.setdefault(u.name, u)
        el = S(elements, _tag("ssd", "Component"), name=name, type=FMU_MIME, source=sources[name])
        el.set("description", md.description or "")
        conns = S(el, _tag("ssd", "Connectors"))
        by_name = {}
        for v in md.modelVariables:
            kind = _KIND.get(v.causality)
            if kind is None:
                continue
            by_name[v.name] = v
            if v.name in hidden:
                continue
            c = S(conns, _tag("ssd", "Connector"), name=v.name, kind=kind)
            if v.description:
                c.set("description", v.description)
            t = S(c, _tag("ssc", v.type))
            if v.type == "Real" and v.unit:
                t.set("unit", v.unit)
            if v.type == "Enumeration" and v.declaredType is not None:   # it names its type (required)
                t.set("name", v.declaredType.name)
                enums_used.setdefault(v.declaredType.name, v.declaredType)
        bindings = S(el, _tag("ssd", "ParameterBindings"))
        binding = S(bindings, _tag("ssd", "ParameterBinding"))
        pvalues = S(binding, _tag("ssd", "ParameterValues"))
        # one name for every component's set: Ecos applies only the sets of the one name it is given
        pset = S(pvalues, _tag("ssv", "ParameterSet"), version="1.0", name=system.name)
        params = S(pset, _tag("ssv", "Parameters"))
        set_units = set()
        for pname, value in comp.values.items():
            v = by_name.get(pname)
            if v is None or v.causality != "parameter" or pname in left_out:
                if comp.ours:
                    raise UserError(f"{name} parameter {pname!r} is not a parameter of {comp.info.model_name}.fmu: "
                                    f"rebuild the FMUs with 'scara-cosim build'")
                continue
            p = S(params, _tag("ssv", "Parameter"), name=pname)
            if v.type == "Enumeration":
                items = {int(i.value): i.name for i in (v.declaredType.items if v.declaredType else [])}
                value = items.get(int(value), value)
            t = S(p, _tag("ssv", v.type), value=_fmt_value(v.type, value))
            if v.type == "Real" and v.unit:
                t.set("unit", v.unit)
                set_units.add(v.unit)
        if set_units:
            _units(S(pset, _tag("ssv", "Units")), [units_used[u] for u in sorted(set_units)])
        ann = S(S(el, _tag("ssd", "Annotations")), _tag("ssc", "Annotation"), type=OSP_ANNOTATION)
        S(ann, _tag("osp", "StepSizeHint"), value=_fmt_real(hints[name]))

    wires = S(el_system, _tag("ssd", "Connections"))
    linear = transformations(system)
    for a, ca, b, cb in connections(system):
        wire = S(wires, _tag("ssd", "Connection"), startElement=a, startConnector=ca,
                 endElement=b, endConnector=cb)
        if (a, ca, b, cb) in linear:       # a unit conversion between the two ends' declared units
            f, o = linear[(a, ca, b, cb)]
            S(wire, _tag("ssc", "LinearTransformation"), factor=_fmt_real(f), offset=_fmt_real(o))

    if enums_used:
        enums = S(root, _tag("ssd", "Enumerations"))
        for ename in sorted(enums_used):
            enum = S(enums, _tag("ssc", "Enumeration"), name=ename)
            for item in enums_used[ename].items:
                S(enum, _tag("ssc", "Item"), name=item.name, value=str(int(item.value)))
    if units_used:
        _units(S(root, _tag("ssd", "Units")), [units_used[n] for n in sorted(units_used)])

    exp = S(root, _tag("ssd", "DefaultExperiment"), startTime="0.0", stopTime=_fmt_real(stop))
    anns = S(exp, _tag("ssd", "Annotations"))
    ann = S(anns, _tag("ssc", "Annotation"), type=OSP_ANNOTATION)
    alg = S(ann, _tag("osp", "Algorithm"))
    S(alg, _tag("osp", "FixedStepAlgorithm"), baseStepSize=_fmt_real(base), numWorkerThreads="1")
    if system.algorithm != "gauss-seidel":     # our master's algorithm, for `run` of the package
        own = S(anns, _tag("ssc", "Annotation"), type=MASTER_ANNOTATION)
        etree.SubElement(own, f"{{{MASTER_NS}}}Master", nsmap={"scara": MASTER_NS},
                         algorithm=system.algorithm)

    etree.indent(root, space="  ")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _units(parent, units: Iterable[Any]) -> None:
    from lxml import etree

    for u in units:
        el = etree.SubElement(parent, _tag("ssc", "Unit"), name=u.name)
        b = etree.SubElement(el, _tag("ssc", "BaseUnit"))
        bu = u.baseUnit
        if bu is None:
            continue
        for k in _BASE_UNITS:
            e = getattr(bu, k, 0) or 0
            if e:
                b.set(k, str(int(e)))
        if getattr(bu, "factor", 1.0) not in (None, 1.0):
            b.set("factor", _fmt_real(bu.factor))
        if getattr(bu, "offset", 0.0) not in (None, 0.0):
            b.set("offset", _fmt_real(bu.offset))


def export(system: System, out: Path, omit: Optional[Mapping[str, Iterable[str]]] = None) -> Path:
    """Write the SSP package of ``system`` (every component's FMU file given: ``System.with_fmus``) to ``out``;
    ``omit`` as in ``system_structure``.  Returns ``out``."""
    from scara_cosim.cosim.master import open_file

    out = check_target(out)
    mds, blobs, sources = {}, {}, {}
    for comp in system.components:
        fmu = open_file(comp)
        require_fmi2(fmu, "an SSP package (fmpy's simulate_ssp and libcosim 0.11 load FMI 2.0 FMUs)")
        sources[comp.name] = source_name(comp)
        mds[comp.name] = fmu.model_description
        blobs[sources[comp.name]] = Path(str(comp.fmu)).read_bytes()
    ssd = system_structure(system, mds, sources, omit)
    problems = schema_problems(ssd)
    if problems:    # a bug here, not bad input
        raise RuntimeError("the generated SystemStructure.ssd violates the SSP 1.0 schema: " + problems[0])
    entries = {SSD_NAME: ssd, **blobs}
    atomic.write_zip(out, entries, stored=(".fmu",))  # the FMUs are zip archives already
    return out


def read_parameters(ssd: bytes) -> Dict[str, Dict[str, Tuple[str, str]]]:
    """Component -> parameter name -> (type, value text) from an .ssd (for checks and tools)."""
    from lxml import etree

    root = etree.fromstring(ssd)
    out: Dict[str, Dict[str, Tuple[str, str]]] = {}
    for comp in root.iterfind(".//ssd:Component", namespaces=NS):
        params = out.setdefault(comp.get("name"), {})
        for p in comp.iterfind(".//ssv:Parameter", namespaces=NS):
            typed = p[0]
            params[p.get("name")] = (etree.QName(typed).localname, typed.get("value"))
    return out
