"""An SSP 1.0 or 2.0 system structure read and flattened: its FMU components (nested systems' by their
path, ``sub.comp``), the connections between them traced through every system connector, and the
values that parameter bindings give (``read``).

* **Components**: every ``ssd:Component`` of an FMU, at any depth (an ``ssd:System`` inside
  ``ssd:Elements``, or a component of type ``application/x-ssp-definition``, another .ssd of the
  package): named by the element names from the top system down, joined by ".".
* **Connections** go from ``startElement.startConnector`` to ``endElement.endConnector`` (an output to
  an input; written the other way round between two components they are turned round); an end without
  an element is the connector of the system itself.  Each FMU input is traced back to what drives it:
  an FMU output (a link: ``dst = factor * src + offset``, each hop's transformation or unit conversion
  composed), a system connector with a value (a system-level parameter: the input's start value), or
  nothing (an unconnected input keeps its start value).  Real, Integer, Boolean and Enumeration
  connectors connect to their own type; Integer and Enumeration to each other.
* **Transformations**: ``ssc:LinearTransformation`` (Real), ``ssc:IntegerMappingTransformation``,
  ``ssc:BooleanMappingTransformation`` and ``ssc:EnumerationMappingTransformation`` (a table of
  values); without one, a Real value is converted between the connectors' units (``ssd:Units``,
  ``ssv:Units``, the FMUs' UnitDefinitions) unless ``suppressUnitConversion``.
* **Parameter bindings**: inline ``ssv:ParameterSet`` or a ``.ssv`` member, with ``prefix`` and an
  ``ssd:ParameterMapping`` (inline ``ssm:ParameterMapping`` or a ``.ssm`` member: each entry maps a
  parameter of the set to a target name, through its transformation; parameters no entry names apply
  by their own names), on a component (its FMU's variable names) or on a system (``element.variable``
  below it, or a connector of the system itself).  A binding on an enclosing system wins over one on
  the element itself; within one element the later binding wins.
* **Step sizes** (``steps``): each component's ``osp:StepSizeHint``; the ``osp:FixedStepAlgorithm
  baseStepSize``; OMSimulator's ``oms:FixedStepMaster stepSize``.

Every refusal is one ``UserError`` line naming the package and its member.  What this reads but the
master cannot run is refused by ``ssp_system``.
"""
from __future__ import annotations

import io
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

from scara_cosim.errors import UserError
from scara_cosim.interop import ssp_units
from scara_cosim.interop.ssp_bindings import (
    FMU_TYPES,
    MAPPINGS,
    NS,
    SSD_TYPE,
    TYPES,
    VERSIONS,
    Bindings,
    Connector,
    Key,
    _mapped,
    _parser,
    _show,
    _table,
    apply,
    local,
)
from scara_cosim.interop.ssp_source import Source
from scara_cosim.interop.ssp_units import Unit


@dataclass
class Comp:
    """One FMU component."""

    name: str                          # its path, "sub.comp"
    member: str                        # the FMU in the package
    md: Any = field(repr=False)        # fmpy's model description
    implementation: str                # any, CoSimulation, ModelExchange
    hint: Optional[float]              # osp:StepSizeHint [s]
    connectors: Dict[str, Connector]
    values: Dict[str, Any] = field(default_factory=dict)
    value_sources: Dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Hop:
    """A value's path into an FMU input: from ``src`` (an FMU output) or a constant ``value``."""

    dst: Key
    src: Optional[Key]
    factor: float = 1.0
    offset: float = 0.0
    table: Tuple[Tuple[Any, Any], ...] = ()      # a mapping transformation: (source value, target value)
    value: Any = None                             # a system connector's value (src None)


@dataclass
class Flat:
    """What ``read`` gives."""

    source: Source
    version: str                       # "1.0" or "2.0"
    name: str                          # the SSD's name
    system: str                        # the top system's name
    components: Dict[str, Comp]        # document order, depth first
    hops: List[Hop]                    # every driven FMU input
    open_inputs: List[Key]             # FMU inputs nothing drives (they keep their start values)
    start_time: float
    stop_time: Optional[float]
    base_step: Optional[float]         # osp:FixedStepAlgorithm baseStepSize
    oms_step: Optional[float]          # oms:FixedStepMaster stepSize
    algorithm: Optional[str]           # this project's own master annotation (our export), else None
    osp: bool                          # the package names libcosim's fixed-step algorithm
    enumerations: List[str] = field(default_factory=list)     # its Enumeration connectors and parameter values
    notes: List[str] = field(default_factory=list)
    warnings: List[str] = field(default_factory=list)


class _Reader(Bindings):
    def __init__(self, src: Source):
        self.src = src
        self.comps: Dict[str, Comp] = {}
        self.sysconn: Dict[Key, Connector] = {}
        self.edges: List[Tuple[Key, Key, Any, str]] = []      # (start, end, transformation element, text)
        self.sysvalues: Dict[Key, Any] = {}
        self.units: Dict[str, Unit] = {}
        self.fmu_units: Dict[str, Unit] = {}
        self.levels: Dict[Tuple[str, str], int] = {}           # (component, variable) -> depth of its binding
        self.elements: Dict[str, Dict[str, str]] = {}          # system path -> its elements' kinds
        self.unmatched: Dict[Tuple[str, str], List[str]] = {}
        self.unmatched_hint: Dict[Tuple[str, str], str] = {}
        self.undeclared: Dict[str, str] = {}
        self.visiting: List[str] = []
        self.enumerations: List[str] = []

    def fail(self, member: str, text: str) -> UserError:
        return UserError(f"{self.src.name}: {member}: {text}")

    def xml(self, member: str) -> Any:
        from lxml import etree
        try:
            return etree.fromstring(self.src.read(member), _parser())
        except etree.XMLSyntaxError as exc:
            raise self.fail(member, f"not well-formed XML ({exc})") from None

    # -- the document ----------------------------------------------------------------------------
    def document(self, member: str) -> Tuple[Any, str]:
        root = self.xml(member)
        if root.tag != f"{{{NS['ssd']}}}SystemStructureDescription":
            raise self.fail(member, f"not an ssd:SystemStructureDescription (got {local(root)} in "
                                    f"{root.nsmap.get(root.prefix, 'no namespace')})")
        version = root.get("version", "")
        if version not in VERSIONS:
            raise self.fail(member, f"SSP version {version!r} (readable: SSP 1.0 and 2.0)")
        if version == "1.0":
            problem = _schema_problem(root)
            if problem:
                raise self.fail(member, f"fails the SSP 1.0 schema (SystemStructureDescription.xsd, {problem})")
        for u in root.findall("ssd:Units/ssc:Unit", NS):
            ssp_units.declare(self.units, ssp_units.from_element(u), f"{self.src.name}: {member}")
        system = root.find("ssd:System", NS)
        if system is None:
            raise self.fail(member, "has no ssd:System")
        return root, version

    def system(self, member: str, el: Any, path: str, depth: int) -> None:
        """Read system ``el`` (at ``path``; "" is the top) and everything below it."""
        if el.find("ssd:SignalDictionaries", NS) is not None:
            raise self.fail(member, f"system {el.get('name')!r} has signal dictionaries: not supported (connect "
                                    f"the components' connectors directly)")
        for c in el.findall("ssd:Connectors/ssd:Connector", NS):
            conn = Connector(path, c.get("name"), c.get("kind"), self.ctype(member, c, None, path), _unit(c), True)
            self.sysconn[(path, conn.name)] = conn
        elements: Dict[str, str] = {}
        self.elements[path] = elements
        for e in el.findall("ssd:Elements/*", NS):
            kind, name = local(e), e.get("name")
            full = f"{path}.{name}" if path else name
            where = f"element {full}"
            if kind == "System":
                self.system(member, e, full, depth + 1)
                elements[name] = "system"
            elif kind == "Component" and e.get("type") == SSD_TYPE:
                sub = self.src.member(e.get("source", ""), member, where)
                if sub in self.visiting:
                    raise self.fail(member, f"{where} includes {sub}, which includes it (a cycle)")
                self.visiting.append(sub)
                root, _ = self.document(sub)
                self.system(sub, root.find("ssd:System", NS), full, depth + 1)
                self.visiting.pop()
                self.bindings(member, e, full, "system", depth)
                elements[name] = "system"
            elif kind == "Component":
                if e.get("type") not in FMU_TYPES:
                    raise self.fail(member, f"{where} is of type {e.get('type')!r}: supported are FMUs "
                                            f"(application/x-fmu-sharedlibrary) and nested .ssd files ({SSD_TYPE}); "
                                            f"a nested .ssp archive can be unzipped into the package")
                self.component(member, e, full, depth + 1)
                elements[name] = "component"
            elif kind == "SignalDictionaryReference":
                raise self.fail(member, f"{where} is a signal dictionary reference: not supported")
            else:
                raise self.fail(member, f"{where} is an ssd:{kind}: not an element SSP defines here")
        for c in el.findall("ssd:Connections/ssd:Connection", NS):
            self.connection(member, c, path, elements)
        self.bindings(member, el, path, "system", depth, elements)

    # -- components ------------------------------------------------------------------------------
    def component(self, member: str, e: Any, full: str, depth: int) -> None:
        from fmpy import read_model_description
        fmu = self.src.member(e.get("source", ""), member, f"component {full}")
        try:
            md = read_model_description(io.BytesIO(self.src.read(fmu)), validate=False)
        except UserError:
            raise
        except Exception as exc:        # fmpy raises several kinds for a bad archive or XML
            raise UserError(f"{self.src.name}: component {full}: {fmu} is not an FMU fmpy can read "
                            f"({' '.join(str(exc).split())})") from None
        for u in md.unitDefinitions or []:
            self.fmu_units.setdefault(u.name, ssp_units.from_fmu(u))
        variables = {v.name: v for v in md.modelVariables}
        conns: Dict[str, Connector] = {}
        for c in e.findall("ssd:Connectors/ssd:Connector", NS):
            name = c.get("name")
            v = variables.get(name)
            if v is None:
                raise UserError(f"{self.src.name}: component {full} declares connector {name!r}, which its FMU "
                                f"{md.modelName} ({fmu}) has no variable of")
            conns[name] = self.fmu_connector(member, full, c, v)
        hint = _annotation(e, "StepSizeHint", "value")
        self.comps[full] = Comp(full, fmu, md, e.get("implementation", "any"), hint, conns)
        self.bindings(member, e, full, "component", depth)

    def fmu_connector(self, member: str, comp: str, c: Any, v: Any) -> Connector:
        vtype = TYPES.get(v.type, v.type)
        ctype = self.ctype(member, c, vtype, comp)
        if ctype != vtype:
            raise UserError(f"{self.src.name}: connector {comp}.{c.get('name')} is declared {ctype}, but the "
                            f"FMU's variable is {vtype}")
        kind = c.get("kind") if c is not None else None
        unit = (_unit(c) if c is not None else None) or _var_unit(v)
        items = tuple((it.name, int(it.value)) for it in v.declaredType.items) if (
            vtype == "Enumeration" and v.declaredType is not None) else ()
        return Connector(comp, v.name, kind or v.causality, vtype, unit, False, items)

    def ctype(self, member: str, c: Any, default: Optional[str], owner: str) -> str:
        typed = [t for t in c if local(t) in TYPES] if c is not None else []
        if not typed:
            if default is None:
                raise self.fail(member, f"connector {owner + '.' if owner else ''}{c.get('name')} of a system has "
                                        f"no type (ssc:Real, ssc:Integer, ...)")
            return default
        if TYPES[local(typed[0])] == "Enumeration":
            self.enumerations.append(f"connector {owner + '.' if owner else ''}{c.get('name')} ({member})")
        return TYPES[local(typed[0])]

    def connector(self, owner: str, name: str, member: str, text: str) -> Connector:
        if owner in self.comps:
            comp = self.comps[owner]
            if name in comp.connectors:
                return comp.connectors[name]
            v = next((x for x in comp.md.modelVariables if x.name == name), None)
            if v is None:
                raise self.fail(member, f"{text}: component {owner} has no connector {name!r} (its connectors: "
                                        f"{', '.join(comp.connectors) or 'none'})")
            comp.connectors[name] = self.fmu_connector(member, owner, None, v)
            return comp.connectors[name]
        got = self.sysconn.get((owner, name))
        if got is None:
            where = f"system {owner}" if owner else "the top system"
            names = [k[1] for k in self.sysconn if k[0] == owner]
            raise self.fail(member, f"{text}: {where} has no connector {name!r} (its connectors: "
                                    f"{', '.join(names) or 'none'})")
        return got

    # -- connections -----------------------------------------------------------------------------
    def connection(self, member: str, c: Any, path: str, elements: Dict[str, str]) -> None:
        ends = []
        for side in ("start", "end"):
            elem, conn = c.get(f"{side}Element") or None, c.get(f"{side}Connector")   # "": the system itself
            if elem is not None and elem not in elements:
                raise self.fail(member, f"connection {c.get('startElement') or ''}.{c.get('startConnector')} -> "
                                        f"{c.get('endElement') or ''}.{c.get('endConnector')}: no element {elem!r} "
                                        f"in {'system ' + path if path else 'the top system'} (elements: "
                                        f"{', '.join(elements) or 'none'})")
            owner = (f"{path}.{elem}" if path else elem) if elem is not None else path
            ends.append((owner, conn))
        text = f"connection {_show(ends[0])} -> {_show(ends[1])}"
        a, b = (self.connector(o, n, member, text) for o, n in ends)
        if not a.system and not b.system and a.kind == "input" and b.kind == "output":
            ends.reverse()
            a, b = b, a
        if a.type != b.type and {a.type, b.type} != {"Integer", "Enumeration"}:
            raise self.fail(member, f"{text} joins connectors of types {a.type} and {b.type} (a connection joins "
                                    f"connectors of one type, or Integer and Enumeration)")
        if "Clock" in (a.type, b.type):
            raise self.fail(member, f"{text} is a Clock connection, an SSP 2.0 feature not supported (supported: "
                                    f"Real, Integer, Boolean and Enumeration connections)")
        if "Binary" in (a.type, b.type) or "String" in (a.type, b.type):
            raise self.fail(member, f"{text} carries a {a.type}: supported are Real, Integer, Boolean and "
                                    f"Enumeration connections")
        tr = [t for t in c if local(t) not in ("ConnectionGeometry", "Annotations", "Annotation")]
        if tr and local(tr[0]) not in ("LinearTransformation",) + MAPPINGS:
            raise self.fail(member, f"{text} has a {local(tr[0])}: not a transformation SSP defines "
                                    f"(LinearTransformation, {', '.join(MAPPINGS)})")
        suppress = c.get("suppressUnitConversion") in ("true", "1")
        self.edges.append((ends[0], ends[1], (tr[0] if tr else None, suppress, member), text))

    # -- tracing ---------------------------------------------------------------------------------
    def trace(self) -> Tuple[List[Hop], List[Key]]:
        driver: Dict[Key, Tuple[Key, Any, str]] = {}
        for start, end, tr, text in self.edges:
            if end in driver:
                raise UserError(f"{self.src.name}: {tr[2]}: {text}: {_show(end)} is driven twice (also by "
                                f"{_show(driver[end][0])})")
            driver[end] = (start, tr, text)
        hops, open_inputs = [], []
        for comp in self.comps.values():
            for v in comp.md.modelVariables:         # an input the SSD declares no connector of is open too
                if v.causality == "input" and v.name not in comp.connectors:
                    comp.connectors[v.name] = self.fmu_connector(comp.member, comp.name, None, v)
            for conn in comp.connectors.values():
                key = (comp.name, conn.name)
                if conn.kind not in ("input", "parameter", "inout"):
                    continue
                hop = self.source(key, conn, driver, [])
                if hop is None:
                    if conn.kind == "input":
                        open_inputs.append(key)
                    continue
                if hop.src is not None and conn.kind == "parameter":
                    raise UserError(f"{self.src.name}: {driver[key][1][2]}: {driver[key][2]} ends at the parameter "
                                    f"{_show(key)}, which an output cannot drive during the run (bind its value)")
                hops.append(hop)
        return hops, open_inputs

    def source(self, key: Key, conn: Connector, driver: Dict[Key, Tuple[Key, Any, str]],
               seen: List[Key]) -> Optional[Hop]:
        if key not in driver:
            return None
        start, (tr, suppress, member), text = driver[key]
        a = self.connector(start[0], start[1], member, text)
        fo: Tuple[float, float] = (1.0, 0.0)
        table: Tuple[Tuple[Any, Any], ...] = ()
        if tr is not None and local(tr) == "LinearTransformation":
            fo = (float(tr.get("factor", "1.0")), float(tr.get("offset", "0.0")))
        elif tr is not None:
            table = _table(tr, a.items, conn.items)
        elif a.type == "Real" and conn.type == "Real" and not suppress:
            fo = self.convert(a.unit, conn.unit, {**self.fmu_units, **self.units},
                                      f"{self.src.name}: {member}: {text}")
        if not a.system:
            if a.kind not in ("output", "inout"):
                raise UserError(f"{self.src.name}: {member}: {text} starts at {_show(start)}, a {a.kind}: a "
                                f"connection between components starts at an output")
            return Hop(key, start, fo[0], fo[1], table)
        if start in seen:
            raise UserError(f"{self.src.name}: {member}: {text}: the system connectors form a loop")
        if start in self.sysvalues:
            x = self.sysvalues[start]
            x = apply(tr, x, conn.items) if tr is not None and table == () and local(tr) != "LinearTransformation" \
                else (fo[0] * x + fo[1] if isinstance(x, float) else x)
            return Hop(key, None, value=float(x) if conn.type == "Real" else x)
        up = self.source(start, a, driver, seen + [start])
        if up is None:
            return None
        if up.src is None:
            x = up.value
            return Hop(key, None, value=fo[0] * x + fo[1] if isinstance(x, float) else _mapped(table, x))
        if table and up.table:
            return Hop(key, up.src, table=tuple((s, dict(table).get(t, t)) for s, t in up.table))
        f, o = ssp_units.compose((up.factor, up.offset), fo)
        return Hop(key, up.src, f, o, table or up.table)


def _unit(c: Any) -> Optional[str]:
    typed = [t for t in c if local(t) in TYPES]
    return typed[0].get("unit") if typed else None


def _var_unit(v: Any) -> Optional[str]:
    unit = getattr(v, "unit", None)
    if not unit and getattr(v, "declaredType", None) is not None:
        unit = getattr(v.declaredType, "unit", None)
    return unit or None


def _annotation(el: Any, what: str, attr: str) -> Optional[float]:
    """``attr`` of the first osp ``what`` below ``el``'s annotations, as seconds."""
    for a in el.findall("ssd:Annotations/ssc:Annotation", NS):
        hit = a.find(f".//osp:{what}", NS)
        if hit is not None and hit.get(attr) is not None:
            return float(hit.get(attr))
    return None


def _oms_step(root: Any) -> Optional[float]:
    for a in root.iter(f"{{{NS['ssc']}}}Annotation"):
        for el in a.iter():
            if isinstance(el.tag, str) and local(el) == "FixedStepMaster" and el.get("stepSize"):
                return float(el.get("stepSize"))
    return None


def _schema_problem(root: Any) -> Optional[str]:
    from lxml import etree

    from scara_cosim.interop.ssp import schema_dir
    schema = etree.XMLSchema(etree.parse(str(schema_dir() / "SystemStructureDescription.xsd"), _parser()))
    if schema.validate(etree.fromstring(etree.tostring(root), _parser())):
        return None
    e = schema.error_log[0]
    return f"line {e.line}: {e.message}"


def read(src: Source) -> Flat:
    """The package ``src`` flattened (module docstring); UserError (one line) for what cannot be read."""
    from scara_cosim.interop.ssp import MASTER_NS
    r = _Reader(src)
    root, version = r.document(src.ssd)
    system = root.find("ssd:System", NS)
    r.system(src.ssd, system, "", 0)
    if not r.comps:
        raise r.fail(src.ssd, "the system has no FMU component")
    hops, open_inputs = r.trace()
    exp = root.find("ssd:DefaultExperiment", NS)
    start = float(exp.get("startTime", "0.0")) if exp is not None else 0.0
    stop = exp.get("stopTime") if exp is not None else None
    base = _annotation(exp, "FixedStepAlgorithm", "baseStepSize") if exp is not None else None
    osp = exp is not None and exp.find(".//osp:FixedStepAlgorithm", NS) is not None
    own = root.find(f".//{{{MASTER_NS}}}Master")
    return Flat(src, version, root.get("name") or "", system.get("name") or "", r.comps, hops, open_inputs,
                start, None if stop is None else float(stop), base, _oms_step(root),
                None if own is None else str(own.get("algorithm")), osp, r.enumerations,
                warnings=r.unmatched_warnings())
