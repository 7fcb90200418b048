"""An FMU this project did not build, read from its modelDescription: variables, units, feedthrough.

For a foreign FMU the model description is the one table of its parameters: names, causality,
variability, type, start, min and max, enumeration items and units are all read from it, and
a scenario's values are checked against it (``coerce``), nothing hard-coded.  Units convert
as FMI defines them: a unit's value in SI base units is ``factor * x + offset``
(``<BaseUnit factor= offset=>``); two units convert when their base-unit exponents agree.
"""
from __future__ import annotations

import difflib
import hashlib
import math
import re
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

from scara_cosim.errors import UserError

REAL_TYPES = ("Real", "Float64", "Float32")
INT_TYPES = ("Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Unit:
    """A declared unit: its name, base-unit exponents (None: declared without a BaseUnit), factor, offset."""

    name: str
    exponents: Optional[Tuple[int, ...]]
    factor: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Var:
    """One scalar variable of a foreign FMU."""

    name: str
    vr: int
    type: str                      # "Real" | "Integer" | "Boolean" | "Enumeration" | "String" (FMI 3.0 names mapped)
    causality: str
    variability: str
    start: Any
    min: Optional[float]
    max: Optional[float]
    unit: Optional[Unit]
    items: Tuple[Tuple[str, int], ...] = ()     # enumeration (name, value)
    description: str = ""
    raw: str = ""                  # the type as the model description names it (FMI 3.0: Float64, Int32, ...)


@dataclass
class FmuInfo:
    """What the master needs of an FMU's model description."""

    path: Path
    sha256: str
    fmi_version: str
    model_name: str
    guid: str
    generation_tool: str
    variables: Dict[str, Var]
    default_step: Optional[float]
    feedthrough: Dict[str, Optional[List[str]]] = field(default_factory=dict)  # output -> inputs (None: all)
    pythonfmu: bool = False
    author: str = ""
    variable_step: bool = True                  # canHandleVariableCommunicationStepSize
    tolerated: Tuple[str, ...] = ()             # what its model description gets wrong and is read through

    def names(self, causality: str) -> List[str]:
        """Names of the variables of ``causality`` (model description order)."""
        return [v.name for v in self.variables.values() if v.causality == causality]

    def direct_feedthrough(self, outputs: List[str], inputs: List[str]) -> bool:
        """True when one of ``outputs`` depends directly on one of ``inputs`` (ModelStructure)."""
        for out in outputs:
            deps = self.feedthrough.get(out)
            if deps is None or any(i in deps for i in inputs):
                return True
        return False


def sha256(path: Path) -> str:
    """SHA-256 of a file, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _float(x: Any) -> Optional[float]:
    if x is None or x == "":
        return None
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def _type(t: str) -> str:
    if t in REAL_TYPES:
        return "Real"
    if t in INT_TYPES:
        return "Integer"
    return t


def _start(kind: str, raw: Any) -> Any:
    if raw is None:
        return None
    if kind == "Real":
        return _float(raw)
    if kind in ("Integer", "Enumeration"):
        try:
            return int(raw)
        except (TypeError, ValueError):
            return None
    if kind == "Boolean":
        return str(raw).strip().lower() in ("true", "1")
    return raw


_CACHE: Dict[Tuple[str, float, int, str], FmuInfo] = {}


def model_description(path: Path) -> Tuple[Any, Tuple[str, ...]]:
    """(fmpy's model description of the FMU at ``path``, what it gets wrong and is read through): validated by
    fmpy (its schema and its checks), but for two slips of exporting tools that change nothing the master
    does: a name that local variables only share (FMI 1.0 "internal": no connection, binding or column can
    name them; the first is kept), and a variable that is not Real declared "continuous" (read as
    "discrete").  Anything else raises fmpy's exception."""
    from fmpy import read_model_description
    from fmpy.model_description import ValidationError
    from fmpy.validation import validate_model_description
    try:
        return read_model_description(str(path)), ()
    except ValidationError:
        md = read_model_description(str(path), validate=False)
        problems = validate_model_description(md)
        local: Dict[str, bool] = {}
        for v in md.modelVariables:
            local[v.name] = local.get(v.name, True) and (v.causality or "local") in ("local", "internal")
        kept = []
        for text in problems:
            m = re.match(r'The variable name "(.*)" \(line \d+\) is not unique\.$', text)
            if m is not None and local.get(m.group(1)):
                kept.append(text)
            elif re.match(r'The variable ".*" \(line \d+\) is of type \w+ and must have variability != '
                          r'"continuous"\.$', text):
                kept.append(text)
        if len(kept) != len(problems):
            raise
        return md, tuple(kept)


def describe(path: Path, role: str = "FMU", interface: str = "cs") -> FmuInfo:
    """Read ``path``'s model description (cached by path, mtime, size and interface); UserError when it is
    not a usable FMU of ``interface``: "cs" an FMI 1.0, 2.0 or 3.0 Co-Simulation FMU, "me" an FMI 2.0 or 3.0
    Model Exchange FMU (integrated by the master).

    FMI 1.0 names are mapped as fmpy maps them (a variable of variability "parameter" is a parameter,
    "internal" is local); an output's DirectDependency lists the inputs it depends on (none given: all),
    and Capabilities canHandleVariableCommunicationStepSize is read from the Implementation element."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{role} FMU {path} {'is not a file' if path.exists() else 'does not exist'}")
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime, st.st_size, interface)
    if key in _CACHE:
        return _CACHE[key]
    try:
        md, tolerated = model_description(path)
    except zipfile.BadZipFile:
        raise UserError(f"{role} FMU {path} is not an FMU archive (not a zip file, or truncated)") from None
    except Exception as exc:      # fmpy raises plain exceptions for a missing or invalid XML
        raise UserError(f"{role} FMU {path} has no valid modelDescription.xml: {' '.join(str(exc).split())}") from None
    if interface == "me":
        if md.fmiVersion not in ("2.0", "3.0") or md.modelExchange is None:
            what = "FMI 1.0" if md.fmiVersion == "1.0" else "not a Model Exchange FMU"
            raise UserError(f"{role} FMU {path} is {what}: a Model Exchange component must be an FMI 2.0 or 3.0 "
                            f"Model Exchange FMU")
    elif md.fmiVersion not in ("1.0", "2.0", "3.0"):
        raise UserError(f"{role} FMU {path} is FMI {md.fmiVersion}: only FMI 1.0, 2.0 and 3.0 are supported")
    elif md.coSimulation is None:
        kinds = "Model Exchange" if md.modelExchange is not None else "no"
        raise UserError(f"{role} FMU {path} has {kinds} interface but not Co-Simulation: only Co-Simulation "
                        f"FMUs can stand in the loop")
    units = {u.name: u for u in (md.unitDefinitions or [])}
    types = {t.name: t for t in (md.typeDefinitions or [])}
    variables: Dict[str, Var] = {}
    for v in md.modelVariables:
        if v.name in variables:          # a name local variables share (``model_description``): the first kept
            continue
        declared = v.declaredType if v.declaredType is not None else types.get(getattr(v, "declaredType", None))
        kind = _type(v.type)
        unit_name = v.unit or (declared.unit if declared is not None else None)
        unit = None
        if unit_name:
            d = units.get(unit_name)
            b = d.baseUnit if d is not None else None
            unit = (Unit(unit_name, tuple(getattr(b, n) for n in BASE), float(b.factor), float(b.offset))
                    if b is not None else Unit(unit_name, None))
        items: Tuple[Tuple[str, int], ...] = ()
        if kind == "Enumeration" and declared is not None:
            items = tuple((it.name, int(it.value)) for it in declared.items)
        lo = _float(v.min) if v.min is not None else _float(declared.min if declared is not None else None)
        hi = _float(v.max) if v.max is not None else _float(declared.max if declared is not None else None)
        variability = "discrete" if v.variability == "continuous" and kind != "Real" else v.variability or ""
        variables[v.name] = Var(v.name, int(v.valueReference), kind, v.causality or "local", variability,
                                _start(kind, v.start), lo, hi, unit, items, v.description or "", v.type)
    feed: Dict[str, Optional[List[str]]] = {}
    for u in md.outputs or []:
        feed[u.variable.name] = None if u.dependencies is None else [d.name for d in u.dependencies]
    step = _float(md.defaultExperiment.stepSize) if md.defaultExperiment is not None else None
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
        root = ET.fromstring(zf.read("modelDescription.xml")) if md.fmiVersion == "1.0" else None
    tool = md.generationTool or ""
    cs = md.coSimulation
    variable_step = bool(getattr(cs, "canHandleVariableCommunicationStepSize", True))
    if root is not None:
        feed, variable_step = _fmi1_structure(root)
    info = FmuInfo(path, sha256(path), md.fmiVersion, md.modelName, md.guid or md.instantiationToken or "",
                   tool, variables, step if step and step > 0 else None, feed,
                   pythonfmu="resources/slavemodule.txt" in names, author=md.author or "",
                   variable_step=variable_step, tolerated=tolerated)
    _CACHE[key] = info
    return info


def _fmi1_structure(root: ET.Element) -> Tuple[Dict[str, Optional[List[str]]], bool]:
    """(output -> the inputs it depends on (None: all), canHandleVariableCommunicationStepSize) of an FMI 1.0
    model description: its outputs' DirectDependency elements and its Implementation's Capabilities."""
    feed: Dict[str, Optional[List[str]]] = {}
    for sv in root.iter("ScalarVariable"):
        if sv.get("causality") != "output":
            continue
        dd = sv.find("DirectDependency")
        feed[str(sv.get("name"))] = None if dd is None else [str(n.text or "").strip() for n in dd.findall("Name")]
    caps = root.find("Implementation/*/Capabilities")
    flag = caps.get("canHandleVariableCommunicationStepSize", "false") if caps is not None else "false"
    return feed, flag.strip().lower() in ("true", "1")


def did_you_mean(word: str, options: List[str]) -> str:
    close = difflib.get_close_matches(word, options, n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _listing(names: List[str], limit: int = 30) -> str:
    return ", ".join(names[:limit]) + (f", ... ({len(names)} in all)" if len(names) > limit else "")


def coerce(info: FmuInfo, section: str, key: str, value: Any) -> Any:
    """``value`` for the parameter ``key`` of a foreign FMU, checked against its model description
    (name, causality, variability, type, min and max, enumeration items); UserError in one line."""
    where = f"{section}.{key} = {value!r}"
    var = info.variables.get(key)
    if var is None:
        params = [n for n, v in info.variables.items() if v.causality == "parameter"]
        raise UserError(f"unknown key {section}.{key}{did_you_mean(key, list(info.variables))}; "
                        f"parameters of {info.path.name}: {_listing(params) or 'none'}")
    if var.causality != "parameter":
        raise UserError(f"{where}: {key} is {'an' if var.causality[0] in 'aeiou' else 'a'} {var.causality} of "
                        f"{info.path.name}, not a parameter; only parameters can be set")
    if var.variability == "constant":
        raise UserError(f"{where}: {key} is a constant of {info.path.name} and cannot be set")
    if var.type == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserError(f"{where} must be a number (a Real parameter of {info.path.name})")
        try:
            out: Any = float(value)
        except OverflowError:
            raise UserError(f"{where} is not a finite number") from None
        if not math.isfinite(out):
            raise UserError(f"{where} is not a finite number")
    elif var.type == "Integer":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                isinstance(value, float) and not value.is_integer()):
            raise UserError(f"{where} must be an integer (an Integer parameter of {info.path.name})")
        out = int(value)
    elif var.type == "Boolean":
        if not isinstance(value, bool):
            raise UserError(f"{where} must be true or false (a Boolean parameter of {info.path.name})")
        out = value
    elif var.type == "Enumeration":
        names = {n: v for n, v in var.items}
        allowed = ", ".join(f'{v} or "{n}"' for n, v in var.items)
        if isinstance(value, str) and value in names:
            out = names[value]
        elif isinstance(value, int) and not isinstance(value, bool) and value in names.values():
            out = int(value)
        else:
            raise UserError(f"{where} is not an item of the enumeration {key} of {info.path.name}"
                            f"{did_you_mean(str(value), list(names))}; allowed: {allowed}")
        return out
    elif var.type == "String":
        if not isinstance(value, str):
            raise UserError(f"{where} must be text (a String parameter of {info.path.name})")
        return value
    else:
        raise UserError(f"{where}: {key} has the type {var.type}, which cannot be set from a scenario")
    if var.min is not None and out < var.min or var.max is not None and out > var.max:
        lo = "-inf" if var.min is None else f"{var.min:g}"
        hi = "inf" if var.max is None else f"{var.max:g}"
        raise UserError(f"{where} is outside [{lo}, {hi}] (min and max of {key} in {info.path.name})")
    return out


def conversion(src: Optional[Unit], dst: Optional[Unit], what: str) -> Tuple[float, float]:
    """(a, b) with dst_value = a * src_value + b; UserError naming ``what`` when the units do not convert.

    An end that declares no unit takes the value as it is."""
    if src is None or dst is None or src.name == dst.name:
        return 1.0, 0.0
    if src.exponents is None or dst.exponents is None:
        bare = src.name if src.exponents is None else dst.name
        raise UserError(f"{what}: units {src.name!r} and {dst.name!r} do not convert ({bare!r} is declared "
                        f"without a BaseUnit, so its relation to the other is unknown)")
    if src.exponents != dst.exponents:
        raise UserError(f"{what}: units {src.name!r} and {dst.name!r} do not convert (different base units: "
                        f"{_base(src)} and {_base(dst)})")
    return src.factor / dst.factor, (src.offset - dst.offset) / dst.factor


def _base(u: Unit) -> str:
    parts = [f"{n}^{e}" if e != 1 else n for n, e in zip(BASE, u.exponents or ()) if e]
    return ".".join(parts) or "1"


def to_si(unit: Optional[Unit]) -> Tuple[float, float]:
    """(a, b) with the SI value = a * x + b (no unit, or one without BaseUnit: as it is)."""
    if unit is None or unit.exponents is None:
        return 1.0, 0.0
    return unit.factor, unit.offset
