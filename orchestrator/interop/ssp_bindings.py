"""The parameter bindings of an SSP system structure, and what ``ssp_flat`` shares with them: the namespaces,
the connector types, a connector, the transformations.

A binding (``ssd:ParameterBinding``) gives values from an inline ``ssv:ParameterSet`` or a ``.ssv`` member,
with a ``prefix`` and an ``ssd:ParameterMapping`` (inline or a ``.ssm`` member): each entry maps a parameter
of the set to a target name through its transformation, and the parameters no entry names apply by their
own names.  On a component its names are its FMU's variables; on a system ``element.variable`` below it or a
connector of the system itself.  A Real value is converted from its unit to the variable's (``ssv:Units``,
``ssd:Units``, the FMUs' UnitDefinitions) unless a transformation gives it; an Enumeration value is the
item's name.  A binding on an enclosing system wins over one below it; at one level the later one wins.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Tuple

from scara_cosim.errors import UserError
from scara_cosim.interop import ssp_units
from scara_cosim.interop.ssp_units import Unit

SSP1 = "http://ssp-standard.org/SSP1/"
NS = {"ssd": SSP1 + "SystemStructureDescription", "ssc": SSP1 + "SystemStructureCommon",
      "ssv": SSP1 + "SystemStructureParameterValues", "ssm": SSP1 + "SystemStructureParameterMapping",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
VERSIONS = ("1.0", "2.0")
FMU_TYPES = ("application/x-fmu-sharedlibrary", "", None)
SSD_TYPE = "application/x-ssp-definition"
# an SSP connector type (1.0 and 2.0 names) or an FMI variable type -> the type it carries
TYPES = {"Real": "Real", "Float64": "Real", "Float32": "Real", "Integer": "Integer", "Boolean": "Boolean",
         "String": "String", "Enumeration": "Enumeration", "Binary": "Binary", "Clock": "Clock",
         **{f"{s}Int{n}": "Integer" for s in ("", "U") for n in (8, 16, 32, 64)}}
MAPPINGS = ("IntegerMappingTransformation", "BooleanMappingTransformation", "EnumerationMappingTransformation")
Key = Tuple[str, str]                  # (component or system path, connector)

@dataclass
class Connector:
    """A connector of a component or of a system."""

    owner: str                         # component or system path ("" : the top system)
    name: str
    kind: str                          # input, output, parameter, calculatedParameter, inout
    type: str                          # Real, Integer, Boolean, String, Enumeration, Binary
    unit: Optional[str]
    system: bool                       # a system's own connector
    items: Tuple[Tuple[str, int], ...] = ()      # an FMU enumeration's (name, value)


def _parser():
    from lxml import etree
    return etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=False)


def local(el: Any) -> str:
    from lxml import etree
    return etree.QName(el).localname


class Bindings:
    """The binding half of the reader (``ssp_flat._Reader``): what it needs of the reader is declared here."""

    src: Any
    comps: Dict[str, Any]
    sysconn: Dict[Key, Connector]
    sysvalues: Dict[Key, Any]
    units: Dict[str, Unit]
    fmu_units: Dict[str, Unit]
    levels: Dict[Tuple[str, str], int]
    elements: Dict[str, Dict[str, str]]
    unmatched: Dict[Tuple[str, str], List[str]]         # (member, system) -> names of a binding that match nothing
    unmatched_hint: Dict[Tuple[str, str], str]
    undeclared: Dict[str, str]                            # unit -> where it was first met
    enumerations: List[str]                               # the Enumeration connectors and values the package writes

    def convert(self, src: Optional[str], dst: Optional[str], table: Dict[str, Unit], what: str) -> Tuple[float, float]:
        """ssp_units.conversion, but a unit declared nowhere (many tools write units they do not declare) is
        taken as the other one, said once in a warning; units whose base units differ are still refused."""
        missing = [u for u in (src, dst) if u and u not in table]
        if src and dst and src != dst and missing:
            self.undeclared.setdefault(missing[0], what)
            return 1.0, 0.0
        return ssp_units.conversion(src, dst, table, what)

    def unmatched_warnings(self) -> List[str]:
        """One warning per parameter set whose system-level names match nothing of the system."""
        out = []
        for (entry, where), names in self.unmatched.items():
            shown = ", ".join(repr(n) for n in names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
            out.append(f"{self.src.name}: {entry}: {len(names)} parameter(s) bound on {where} name "
                       f"{self.unmatched_hint[(entry, where)]}, not applied: {shown}")
        for unit, what in self.undeclared.items():
            out.append(f"{what}: unit {unit!r} is declared nowhere (ssd:Units, ssv:Units, the FMUs' UnitDefinitions): "
                       f"its values are taken as they are (no conversion)")
        return out

    def fail(self, member: str, text: str) -> UserError:
        return UserError(f"{self.src.name}: {member}: {text}")

    def xml(self, member: str) -> Any:
        raise NotImplementedError

    def fmu_connector(self, member: str, comp: str, c: Any, v: Any) -> Connector:
        raise NotImplementedError

    # -- parameter bindings ----------------------------------------------------------------------
    def bindings(self, member: str, el: Any, owner: str, what: str, depth: int,
                 elements: Optional[Dict[str, str]] = None) -> None:
        for b in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            label = f"component {owner}" if what == "component" else f"system {owner}" if owner else "the top system"
            if b.get("type") not in (None, "", "application/x-ssp-parameter-set"):
                raise self.fail(member, f"the parameter binding of {label} has type {b.get('type')!r} (readable: "
                                        f"application/x-ssp-parameter-set)")
            if b.get("sourceBase", "SSD") not in ("SSD", "component"):
                raise self.fail(member, f"the parameter binding of {label} has sourceBase = "
                                        f"{b.get('sourceBase')!r} (readable: SSD)")
            sets: List[Tuple[Any, str]] = []
            if b.get("source"):
                sv = self.src.member(b.get("source"), member, f"the parameter binding of {label}")
                root = self.xml(sv)
                if root.tag != f"{{{NS['ssv']}}}ParameterSet":
                    raise self.fail(sv, f"not an ssv:ParameterSet (got {local(root)})")
                sets.append((root, sv))
            sets += [(p, member) for p in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS)]
            mapping = self.mapping(member, b, label)
            prefix = b.get("prefix", "")
            for pset, entry in sets:
                units = dict(self.units)
                for u in pset.findall("ssv:Units/ssc:Unit", NS):
                    ssp_units.declare(units, ssp_units.from_element(u), f"{self.src.name}: {entry}")
                for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
                    typed = [t for t in p if local(t) in TYPES]
                    if not typed:
                        raise self.fail(entry, f"parameter {p.get('name')!r} has no value")
                    name = p.get("name")
                    entry_map = mapping.get(name)
                    target = prefix + (entry_map[0] if entry_map else name)
                    self.bind(entry, owner, what, target, typed[0], entry_map[1] if entry_map else None,
                              units, depth, elements or {})

    def mapping(self, member: str, b: Any, label: str) -> Dict[str, Tuple[str, Any]]:
        """source name -> (target name, transformation element or None) of a binding's ParameterMapping."""
        pm = b.find("ssd:ParameterMapping", NS)
        if pm is None:
            return {}
        root, where = pm.find("ssm:ParameterMapping", NS), member
        if pm.get("source"):
            where = self.src.member(pm.get("source"), member, f"the parameter mapping of {label}")
            root = self.xml(where)
        if root is None or root.tag != f"{{{NS['ssm']}}}ParameterMapping":
            raise self.fail(where, f"the parameter mapping of {label} holds no ssm:ParameterMapping")
        out = {}
        for m in root.findall("ssm:MappingEntry", NS):
            tr = [t for t in m if local(t) in ("LinearTransformation",) + MAPPINGS]
            out[m.get("source")] = (m.get("target"), tr[0] if tr else None)
        return out

    def bind(self, entry: str, owner: str, what: str, name: str, typed: Any, tr: Any, units: Dict[str, Unit],
             depth: int, elements: Dict[str, str]) -> None:
        label = f"parameter binding {name!r}"
        if what == "system":
            if (owner, name) in self.sysconn:
                conn = self.sysconn[(owner, name)]
                self.sysvalues[(owner, name)] = self.value(entry, label, typed, tr, conn, units)
                return
            hit = max((e for e in elements if name.startswith(e + ".")), key=len, default=None)
            if hit is None:             # a shared parameter set may hold more than this system has: said, not applied
                where = f"system {owner}" if owner else "the top system"
                conns = [k[1] for k in self.sysconn if k[0] == owner]
                self.unmatched.setdefault((entry, where), []).append(name)
                self.unmatched_hint[(entry, where)] = (f"neither one of its connectors ({', '.join(conns) or 'none'}) "
                                                       f"nor ELEMENT.NAME of one of its elements "
                                                       f"({', '.join(elements) or 'none'})")
                return
            full = f"{owner}.{hit}" if owner else hit
            rest = name[len(hit) + 1:]
            if elements[hit] == "system":
                self.bind(entry, full, "system", rest, typed, tr, units, depth, self.elements.get(full, {}))
                return
            owner, name = full, rest
        comp = self.comps[owner]
        v = next((x for x in comp.md.modelVariables if x.name == name), None)
        if v is None:
            raise self.fail(entry, f"{label}: component {owner}'s FMU {comp.md.modelName} has no variable {name!r}")
        if v.causality not in ("parameter", "structuralParameter", "input") and not (
                comp.md.fmiVersion == "1.0" and v.causality == "internal" and v.variability == "parameter"):
            raise self.fail(entry, f"{label}: {name} is {'an' if v.causality[0] in 'aeiou' else 'a'} {v.causality} "
                                   f"of component {owner} (bindable: parameters and start values of inputs)")
        conn = comp.connectors.get(name) or self.fmu_connector(entry, owner, None, v)
        level = self.levels.get((owner, name))
        if level is not None and level < depth:
            return                                  # bound by an enclosing system already: that binding wins
        self.levels[(owner, name)] = depth
        comp.values[name] = self.value(entry, label, typed, tr, conn, units)
        comp.value_sources[name] = entry

    def value(self, entry: str, label: str, typed: Any, tr: Any, conn: Connector, units: Dict[str, Unit]) -> Any:
        kind = TYPES.get(local(typed), local(typed))
        text = typed.get("value")
        if kind == "Enumeration":
            self.enumerations.append(f"{label} ({entry})")
        if kind not in ("Real", "Integer", "Boolean", "Enumeration", "String"):
            raise self.fail(entry, f"{label} is a {local(typed)} value: readable are Real, Integer, Boolean, "
                                   f"Enumeration and String")
        try:
            if kind == "Real":
                x: Any = float(text)
            elif kind == "Integer":
                x = int(text)
            elif kind == "Boolean":
                if text not in ("true", "false", "1", "0"):
                    raise ValueError(text)
                x = text in ("true", "1")
            else:
                x = "" if text is None else text
        except (TypeError, ValueError):
            raise self.fail(entry, f"{label} = {text!r} is not a valid {kind}") from None
        if tr is not None:
            x = apply(tr, x, conn.items)
        elif kind == "Real" and conn.type == "Real":
            f, o = self.convert(typed.get("unit"), conn.unit, {**self.fmu_units, **units},
                                        f"{self.src.name}: {entry}: {label}")
            x = f * x + o if (f, o) != (1.0, 0.0) else x
        if kind == "Enumeration" and conn.type in ("Enumeration", "Integer") and isinstance(x, str):
            names = dict(conn.items)
            if x not in names:
                raise self.fail(entry, f"{label} = {x!r} is not an item of {conn.owner}.{conn.name} (items: "
                                       f"{', '.join(names) or 'none'})")
            x = names[x]
        kinds = {"Real": (float, int), "Integer": (int,), "Boolean": (bool,), "Enumeration": (int,), "String": (str,)}
        ok = kinds.get(conn.type, ())
        if not isinstance(x, ok) or (conn.type in ("Integer", "Enumeration") and isinstance(x, bool)):
            raise self.fail(entry, f"{label} is a {kind} value, but {conn.owner + '.' if conn.owner else ''}"
                                   f"{conn.name} is of type {conn.type}")
        return float(x) if conn.type == "Real" else x

def _mapped(table: Tuple[Tuple[Any, Any], ...], x: Any) -> Any:
    return dict(table).get(x, x) if table else x


def _table(tr: Any, src_items: Tuple[Tuple[str, int], ...], dst_items: Tuple[Tuple[str, int], ...]
           ) -> Tuple[Tuple[Any, Any], ...]:
    """A mapping transformation's entries as (source value, target value)."""
    kind = local(tr)
    out = []
    for e in tr.findall("ssc:MapEntry", NS):
        s, t = e.get("source"), e.get("target")
        if kind == "IntegerMappingTransformation":
            out.append((int(s), int(t)))
        elif kind == "BooleanMappingTransformation":
            out.append((s in ("true", "1"), t in ("true", "1")))
        else:
            out.append((dict(src_items).get(s, s), dict(dst_items).get(t, t)))
    return tuple(out)


def apply(tr: Any, x: Any, items: Tuple[Tuple[str, int], ...] = ()) -> Any:
    """A transformation element applied to the value ``x``."""
    if local(tr) == "LinearTransformation":
        return float(tr.get("factor", "1.0")) * float(x) + float(tr.get("offset", "0.0"))
    table = dict(_table(tr, items, items))
    return table.get(x, x)


def _show(key: Key) -> str:
    return f"{key[0]}.{key[1]}" if key[0] else key[1]

