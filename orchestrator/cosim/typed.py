"""Values that are not FMI Real (double): Integer, Boolean and Enumeration (and FMI 3.0's Float32 and every
integer width), as the master reads, records and sets them.

Each variable is read and set through the functions of its **family**, the FMI type its version exchanges it
as: FMI 1.0 and 2.0 Integer (an Enumeration too) and Boolean; FMI 3.0 Float32, Int8 ... UInt64, Boolean, and
Int64 for an Enumeration.  A family's C type is the one its functions take: FMI 1.0 Integer int and Boolean
char (unsigned: 0 or 1), FMI 2.0 Integer and Boolean int, FMI 3.0 the sized types and bool.

A component's outputs of these families that are recorded (columns) or drive an input are read together,
one call per family, into a buffer of that C type, at every point where the component's Real outputs are
read; a recorded one is copied into the row as a double.  An input of such a family is set from its link's
source as it is (an integer as an integer, a Boolean as true or false: ``!= 0``), or through its link's
mapping table (an SSP mapping transformation); a Real source reaches a Float32 input through its link's
transform.  Which kinds a link may join is ``system.model.link_problem``.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

from scara_cosim.system.model import System

REAL_FAMILIES = ("Real", "Float64")          # read straight into the row (cosim/loop.py)


def family(version: str, var: Any) -> str:
    """The family of ``var`` (a foreign.Var) in an FMU of FMI ``version``: Real, Integer, Boolean, String
    (FMI 1.0 and 2.0), or the FMI 3.0 type it is exchanged as (an Enumeration as Int64)."""
    if version.startswith("3."):
        if var.type == "Enumeration":
            return "Int64"
        return var.raw or {"Real": "Float64", "Integer": "Int32"}.get(var.type, var.type)
    return {"Enumeration": "Integer"}.get(var.type, var.type)


def ctype(version: str, fam: str) -> Any:
    """The C type of a value of family ``fam`` in FMI ``version``."""
    if version.startswith("3."):
        return {"Float64": ctypes.c_double, "Float32": ctypes.c_float, "Int8": ctypes.c_int8,
                "UInt8": ctypes.c_uint8, "Int16": ctypes.c_int16, "UInt16": ctypes.c_uint16,
                "Int32": ctypes.c_int32, "UInt32": ctypes.c_uint32, "Int64": ctypes.c_int64,
                "UInt64": ctypes.c_uint64, "Boolean": ctypes.c_bool}[fam]
    if fam == "Boolean":
        return ctypes.c_uint8 if version == "1.0" else ctypes.c_int
    return {"Real": ctypes.c_double, "Integer": ctypes.c_int}[fam]


def function(version: str, what: str, fam: str) -> str:
    """The name of the FMI function that does ``what`` ("Get" or "Set") for family ``fam``."""
    prefix = "fmi3" if version.startswith("3.") else "fmi" if version == "1.0" else "fmi2"
    return f"{prefix}{what}{fam}"


@dataclass
class Group:
    """A component's values of one family read (or set) in one call."""

    family: str
    names: List[str]
    vrs: Any                                   # c_uint array
    buf: Any                                   # array of the family's C type
    get: str = ""                              # the FMI functions' names (for messages)
    set: str = ""
    columns: List[Tuple[int, int]] = field(default_factory=list)    # (position in buf, column of the row)


class Reads:
    """Every component's typed outputs that are read: recorded ones and link sources, by family."""

    def __init__(self, system: System, versions: List[str], vr_of: Any, pos: Dict[Tuple[str, str], int]):
        self.versions = list(versions)             # each component's FMI version
        self.groups: Dict[int, List[Group]] = {}
        self.where: Dict[Tuple[str, str], Tuple[int, int, int]] = {}   # (comp, var) -> (i, group, position)
        sources = {(k.src, k.src_var) for k in system.links}
        for i, c in enumerate(system.components):
            names = [n for n in c.other_output_names() if (c.name, n) in pos or (c.name, n) in sources]
            by: Dict[str, List[str]] = {}
            for n in names:
                by.setdefault(family(versions[i], c.info.variables[n]), []).append(n)
            groups: List[Group] = []
            for fam, ns in by.items():
                vrs = (ctypes.c_uint * len(ns))(*(vr_of(i, n) for n in ns))
                g = Group(fam, ns, vrs, (ctype(versions[i], fam) * len(ns))(), function(versions[i], "Get", fam),
                          function(versions[i], "Set", fam))
                for q, n in enumerate(ns):
                    if (c.name, n) in pos:
                        g.columns.append((q, pos[(c.name, n)]))
                    self.where[(c.name, n)] = (i, len(groups), q)
                groups.append(g)
            if groups:
                self.groups[i] = groups

    def copy(self, i: int, row: Any) -> None:
        """Component i's typed outputs just read, into their columns of ``row`` (as doubles)."""
        for g in self.groups.get(i, ()):
            for q, col in g.columns:
                row[col] = g.buf[q]


def source_value(reads: Reads, row: Any, pos: Dict[Tuple[str, str], int], src: str, var: str) -> Optional[Any]:
    """The value of output ``src.var`` as last read: its typed buffer's, else its column's (None: neither)."""
    w = reads.where.get((src, var))
    if w is not None:
        i, gi, q = w
        return reads.groups[i][gi].buf[q]
    col = pos.get((src, var))
    return None if col is None else row[col]


def convert(value: Any, fam: str, factor: float = 1.0, offset: float = 0.0, link: Any = None) -> Any:
    """``value`` as an input of family ``fam`` takes it (a Real one through the link's transform; an Integer,
    Enumeration or Boolean one through ``link``'s mapping table, when it has one)."""
    if fam == "Boolean":
        return bool(link.mapped(value != 0)) if link is not None and link.table else value != 0
    if fam in ("Float32", "Float64", "Real"):
        return factor * value + offset if (factor, offset) != (1.0, 0.0) else value
    return int(link.mapped(value)) if link is not None and link.table else int(value)
