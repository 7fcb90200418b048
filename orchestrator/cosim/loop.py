"""The master's loop for one system, written as Python code from its period's schedule (cosim/plan.py),
compiled once per shape of system and cached.

A generic loop that looks up, at every point, who steps and who is read would spend more time deciding
than the FMUs spend computing (an FMI call into a pythonfmu FMU costs about 1 us).  So the schedule is
turned into straight-line code: for each point of the period, in order, the raw FMI calls it makes, with
their value references, buffers and times bound as local variables; a run of points that do the same
(the plant's substeps) becomes an inner loop.  Every status is checked: a status above warning ends the
run through ``fail(component, call, status, time)``.  The outputs of a component that is not one of our
models are checked to be finite numbers as they are read, before any input is set from them
(``not_finite(component, call, time)``); ours refuse to compute a value that is not.

Buffers: one row of doubles holds every column of the result table; each component's Real outputs are
read straight into its slice of the row, and an input set from outputs that lie side by side in the
same order is set from that slice (no copy); otherwise the values are gathered into a small array,
through the link's transform where it has one (an Integer, Enumeration or Boolean value through its link's
mapping table).  The reference and error columns (a tracking outcome)
are computed into the row before it is recorded.

Times come from indices, each component's from its own grid: (k N_i + j) h_i (a delay point:
(k N_i + j + d) h_i), the step from one of its points to the next is their difference, and the row of a
point carries the time of its fastest component (the final row: n P).
"""
from __future__ import annotations

import ctypes
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from scara_cosim.cosim import typed
from scara_cosim.cosim.plan import Plan, Point
from scara_cosim.system.model import System

_CACHE: Dict[str, Any] = {}


class CallFailed(Exception):
    """An FMI call of component ``index`` returned ``status`` (> warning) at ``time`` [s]."""

    def __init__(self, index: int, call: str, status: int, time: float):
        super().__init__(f"{call} failed with status {status}")
        self.index, self.call, self.status, self.time = index, call, status, time


def _fail(index: int, call: str, status: int, time: float) -> None:
    raise CallFailed(index, call, status, time)


class NotFinite(Exception):
    """Component ``index``'s call ``call`` returned an output that is not a finite number at ``time`` [s]."""

    def __init__(self, index: int, call: str, time: float):
        super().__init__(f"{call} returned a value that is not a finite number")
        self.index, self.call, self.time = index, call, time


def _not_finite(index: int, call: str, time: float) -> None:
    raise NotFinite(index, call, time)


class Calls:
    """One component's calls as the loop makes them: the instance handle and its raw get, set and step
    functions, the FMI version's argument forms (``fmi3``), and the names its errors give the calls."""

    def __init__(self, handle: Any, get: Callable, set_: Callable, step: Callable, fmi3: bool = False,
                 flags: Tuple = (), names: Tuple[str, str, str] = ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep"),
                 typed: Optional[Callable[[str], Tuple[Callable, Callable]]] = None):
        self.handle, self.get, self.set, self.step, self.fmi3, self.flags = handle, get, set_, step, fmi3, flags
        self.names = names
        self.typed = typed        # family (cosim/typed.py) -> its (get, set) in the raw calls' form


class Layout:
    """The row of a system: column offsets of every component's Real outputs, and the other columns."""

    def __init__(self, system: System):
        self.width = len(system.columns)
        self.outputs: Dict[int, Tuple[int, List[str]]] = {}
        index = {c.name: i for i, c in enumerate(system.components)}
        pos: Dict[Tuple[str, str], int] = {}
        for col_i, col in enumerate(system.columns):
            if col.kind == "output":
                pos[(col.component or "", col.variable or "")] = col_i
        for i, c in enumerate(system.components):
            names = c.output_names()
            found = [pos.get((c.name, n)) for n in names]
            if not names:
                continue
            cols = [x for x in found if x is not None]
            if len(cols) != len(found) or cols != list(range(cols[0], cols[0] + len(cols))):
                raise ValueError(f"the columns of {c.name}'s outputs must lie side by side in its order")
            self.outputs[i] = (cols[0], names)
        self.pos = pos
        self.index = index
        self.computed = [(i, col) for i, col in enumerate(system.columns) if col.kind in ("reference", "error")]


def _computed(w: "_Writer", system: System, layout: "Layout", t: str, depth: int) -> None:
    """The lines that compute the reference and error columns into ROW at time ``t``."""
    for col_i, col in layout.computed:
        if col.kind != "reference":
            continue
        q = col.index
        ref = system.outcome.references[q]
        if ref.source is not None:
            src = layout.pos[(ref.source.component, ref.source.variable)]
            w.value(f"RA{col_i}", _getter("ref.source.factor", q), system)
            w.value(f"RO{col_i}", _getter("ref.source.offset", q), system)
            w.line(depth, f"ROW[{col_i}] = RA{col_i} * ROW[{src}] + RO{col_i}")
            continue
        w.value(f"W{col_i}", _getter("ref.omega", q), system)
        w.line(depth, f"_c = cos(W{col_i} * {t})")
        w.value(f"RO{col_i}", _getter("ref.offset", q), system)
        w.value(f"RA{col_i}", _getter("ref.amp", q), system)
        w.line(depth, f"ROW[{col_i}] = RO{col_i} - RA{col_i} * _c")
    for col_i, col in layout.computed:
        if col.kind != "error":
            continue
        q = col.index
        sig = system.outcome.tracked[q]
        src = layout.pos[(sig.component, sig.variable)]
        ref_col = next(ci for ci, c in layout.computed if c.kind == "reference" and c.index == q)
        w.value(f"EA{col_i}", _getter("tracked.factor", q), system)
        w.value(f"EB{col_i}", _getter("tracked.offset", q), system)
        w.line(depth, f"ROW[{col_i}] = EA{col_i} * ROW[{src}] + EB{col_i} - ROW[{ref_col}]")


def _compiled(source: str, name: str) -> Any:
    fn = _CACHE.get(source)
    if fn is None:
        from math import cos, isfinite
        scope: Dict[str, Any] = {"cos": cos, "isfinite": isfinite}
        exec(compile(source, f"<{name}>", "exec"), scope)
        fn = scope[source.split("(", 1)[0].split()[-1]]
        _CACHE[source] = fn
    return fn


def computed_function(system: System) -> Optional[Callable[[float, Any], None]]:
    """``fill(t, row)``: the reference and error columns of ``system`` computed into ``row`` at ``t`` [s] (the
    same lines as the loop's), for an engine that records rows itself; None when there are none."""
    layout = Layout(system)
    if not layout.computed:
        return None
    w = _Writer()
    _computed(w, system, layout, "t", 1)
    names = sorted(k for k in w.binds if not k.startswith("_"))
    source = "\n".join(["def fill_(B, t, ROW):"] + [f"    {n} = B[{n!r}]" for n in names] + w.lines) + "\n"
    fn = _compiled(source, f"computed columns of {system.name}")
    binds = dict(w.binds)
    return lambda t, row: fn(binds, t, row)


def key(system: System) -> Tuple:
    """What the loop's code of ``system`` depends on beyond its schedule: its columns and references' kinds."""
    return (tuple((c.name, c.kind, c.component, c.variable, c.index) for c in system.columns),
            tuple(r.source is None for r in system.outcome.references),
            tuple((s.component, s.variable) for s in system.outcome.tracked),
            tuple((r.source.component, r.source.variable) for r in system.outcome.references if r.source is not None),
            tuple(k.identity for k in system.links))


def _expr(p: Point, i: int, N: Sequence[int], system_j: Dict[int, str], row_expr: str) -> str:
    """Component i's time at point p (its own grid point, else the point's row time)."""
    if i in p.owners:
        return f"(k * N{i} + {system_j[i]}) * H{i}"
    return row_expr


Getter = Callable[[System], Any]


def _getter(kind: str, q: int) -> Getter:
    """How a run's value is read from its system: ``kind`` of the component, link, reference or tracked signal ``q``."""
    def get(sy: System) -> Any:
        if kind == "step":
            return sy.period / sy.components[q].steps
        if kind == "delay":
            return sy.components[q].delay
        if kind in ("factor", "offset"):
            return getattr(sy.links[q], kind)
        if kind == "table":
            return dict(sy.links[q].table)
        if kind in ("ref.offset", "ref.amp", "ref.omega"):
            return getattr(sy.outcome.references[q], kind[4:])
        if kind in ("ref.source.factor", "ref.source.offset"):
            return getattr(sy.outcome.references[q].source, kind[11:])
        return getattr(sy.outcome.tracked[q], kind[8:])       # "tracked.factor", "tracked.offset"
    return get


class _Writer:
    def __init__(self) -> None:
        self.lines: List[str] = []
        self.binds: Dict[str, Any] = {}
        self.values: List[Tuple[str, Getter]] = []
        self._sets: Dict[Tuple, str] = {}
        self._tsets: Dict[Tuple, str] = {}

    def line(self, depth: int, text: str) -> None:
        self.lines.append("    " * depth + text)

    def bind(self, name: str, value: Any) -> str:
        self.binds[name] = value
        return name

    def value(self, name: str, get: "Getter", system: System) -> str:
        """A binding that is one of the system's values (a step, a link's factor): read again every run."""
        self.binds[name] = get(system)
        self.values.append((name, get))
        return name


def build(system: System, plan: Plan, calls: Sequence[Calls], layout: Layout, row: Any,
          vr_out: Sequence[Any], vr_in: Callable[[int, str], int], reads: Optional[typed.Reads] = None
          ) -> Tuple[Callable, Dict[str, Any], List[Tuple]]:
    """(loop function, its bindings, the bindings that are the system's values) for ``system`` on these
    instances; ``loop(B, n, P, push, progress, every, interrupted)`` runs n periods and returns None, or the
    time [s] at which ``push`` asked to stop.  A later system of the same shape (``plan.key``, the same
    columns) runs the same function with ``rebind``.  ``reads``: the components' outputs that are not Real
    values (cosim/typed.py), read after their Real outputs; the inputs of such families are set from them
    (a system of Real values only has none: its code is what it has always been)."""
    w = _Writer()
    comps = system.components
    N = [c.steps for c in comps]
    links = system.links
    index = layout.index
    for i, c in enumerate(calls):
        w.bind(f"C{i}", c.handle)
        w.bind(f"G{i}", c.get)
        w.bind(f"S{i}", c.set)
        w.bind(f"D{i}", c.step)
        w.bind(f"N{i}", N[i])
        w.value(f"H{i}", _getter("step", i), system)
        w.value(f"DL{i}", _getter("delay", i), system)
        if i in layout.outputs:
            off, names = layout.outputs[i]
            w.bind(f"VRO{i}", vr_out[i])
            w.bind(f"NO{i}", len(names))
            w.bind(f"BO{i}", (ctypes.c_double * len(names)).from_buffer(row, off * ctypes.sizeof(ctypes.c_double)))
        if c.fmi3:
            for name, flag in zip(("EV", "TE", "ER", "LT"), c.flags):
                w.bind(f"{name}{i}", flag)
    w.bind("ROW", row)
    w.bind("fail", _fail)
    w.bind("not_finite", _not_finite)
    groups = reads.groups if reads is not None else {}
    for i, gs in groups.items():
        for gi, g in enumerate(gs):
            w.bind(f"GT{i}_{gi}", _typed_call(calls[i], g.family, 0))
            w.bind(f"VT{i}_{gi}", g.vrs)
            w.bind(f"NT{i}_{gi}", len(g.names))
            w.bind(f"BT{i}_{gi}", g.buf)

    def call_get(i: int, t: str, depth: int) -> None:
        if i in layout.outputs:
            extra = f", NO{i}" if calls[i].fmi3 else ""
            w.line(depth, f"if (st := G{i}(C{i}, VRO{i}, NO{i}, BO{i}{extra})) > 1:")
            w.line(depth + 1, f"fail({i}, {calls[i].names[0]!r}, st, {t})")
            if not comps[i].ours:
                w.line(depth, f"if not all(map(isfinite, BO{i})):")
                w.line(depth + 1, f"not_finite({i}, {calls[i].names[0]!r}, {t})")
        for gi, g in enumerate(groups.get(i, ())):
            extra = f", NT{i}_{gi}" if calls[i].fmi3 else ""
            w.line(depth, f"if (st := GT{i}_{gi}(C{i}, VT{i}_{gi}, NT{i}_{gi}, BT{i}_{gi}{extra})) > 1:")
            w.line(depth + 1, f"fail({i}, {g.get!r}, st, {t})")
            for q, col in g.columns:
                w.line(depth, f"ROW[{col}] = BT{i}_{gi}[{q}]")

    def src_expr(src: str, var: str) -> Optional[str]:
        """The expression of output ``src.var`` as last read: its typed buffer's element, else its column."""
        at = reads.where.get((src, var)) if reads is not None else None
        if at is not None:
            return f"BT{at[0]}_{at[1]}[{at[2]}]"
        col = layout.pos.get((src, var))
        return None if col is None else f"ROW[{col}]"

    def dst_family(i: int, var: str) -> str:
        v = comps[i].info.variables.get(var)
        return "Real" if reads is None or v is None else typed.family(reads.versions[i], v)

    def call_set_typed(i: int, fam: str, lis: Tuple[int, ...], t: str, depth: int) -> None:
        """The inputs of family ``fam`` of component i set from their links (as the family takes them)."""
        key = (i, fam, lis)
        name = w._tsets.get(key)
        if name is None:
            name = w._tsets[key] = f"{len(w._tsets)}"
            vrs = [vr_in(i, links[li].dst_var) for li in lis]
            w.bind(f"VTS{name}", (ctypes.c_uint * len(vrs))(*vrs))
            w.bind(f"NTS{name}", len(vrs))
            w.bind(f"BTS{name}", (typed.ctype(reads.versions[i], fam) * len(vrs))())   # type: ignore[union-attr]
            w.bind(f"STS{name}", _typed_call(calls[i], fam, 1))
        for q, li in enumerate(lis):
            k = links[li]
            src = src_expr(k.src, k.src_var)
            if src is None:
                raise ValueError(f"link {k}: its source is neither read nor a column of the row")
            if k.table:            # a mapping table: a value it does not list passes as it is
                w.value(f"LTM{name}_{q}", _getter("table", li), system)
                x = f"({src} != 0)" if fam == "Boolean" else src
                w.line(depth, f"BTS{name}[{q}] = LTM{name}_{q}.get({x}, {x})")
            elif fam == "Boolean":
                w.line(depth, f"BTS{name}[{q}] = {src} != 0")
            elif not k.identity:
                w.value(f"LTA{name}_{q}", _getter("factor", li), system)
                w.value(f"LTB{name}_{q}", _getter("offset", li), system)
                w.line(depth, f"BTS{name}[{q}] = LTA{name}_{q} * {src} + LTB{name}_{q}")
            else:
                w.line(depth, f"BTS{name}[{q}] = {src}")
        extra = f", NTS{name}" if calls[i].fmi3 else ""
        w.line(depth, f"if (st := STS{name}(C{i}, VTS{name}, NTS{name}, BTS{name}{extra})) > 1:")
        setter = typed.function(reads.versions[i], "Set", fam)       # type: ignore[union-attr]
        w.line(depth + 1, f"fail({i}, {setter!r}, st, {t})")

    def var(expr: str, depth: int, memo: Dict[str, str]) -> str:
        """A local variable holding ``expr`` in this block (computed once)."""
        if expr not in memo:
            memo[expr] = f"t{len(memo)}"
            w.line(depth, f"{memo[expr]} = {expr}")
        return memo[expr]

    def call_step(i: int, ta: str, tb: str, depth: int, memo: Dict[str, str]) -> str:
        """Component i's step from ``ta`` to ``tb`` (expressions); returns the variable holding ``tb``."""
        a, b = var(ta, depth, memo), var(tb, depth, memo)
        extra = f", EV{i}, TE{i}, ER{i}, LT{i}" if calls[i].fmi3 else ""
        w.line(depth, f"if (st := D{i}(C{i}, {a}, {b} - {a}, 1{extra})) > 1:")
        w.line(depth + 1, f"fail({i}, {calls[i].names[2]!r}, st, {a})")
        return b

    def call_set(i: int, lis: Tuple[int, ...], t: str, depth: int) -> None:
        fams = [dst_family(i, links[li].dst_var) for li in lis]
        if any(f not in typed.REAL_FAMILIES for f in fams):
            for fam in dict.fromkeys(f for f in fams if f not in typed.REAL_FAMILIES):
                call_set_typed(i, fam, tuple(li for li, f in zip(lis, fams) if f == fam), t, depth)
            lis = tuple(li for li, f in zip(lis, fams) if f in typed.REAL_FAMILIES)
            if not lis:
                return
        key = (i, lis)
        name = w._sets.get(key)
        vrs = [vr_in(i, links[li].dst_var) for li in lis]
        srcs = [(index[links[li].src], links[li].src_var) for li in lis]
        cols = [layout.pos.get((links[li].src, links[li].src_var)) for li in lis]
        if name is None:
            name = f"{len(w._sets)}"
            w._sets[key] = name
            w.bind(f"VS{name}", (ctypes.c_uint * len(vrs))(*vrs))
            w.bind(f"NS{name}", len(vrs))
            known = [x for x in cols if x is not None]
            contiguous = (all(links[li].identity for li in lis) and len(known) == len(cols)
                          and len({s for s, _ in srcs}) == 1
                          and known == list(range(known[0], known[0] + len(known))))
            if contiguous:
                w.bind(f"BS{name}", (ctypes.c_double * len(vrs)).from_buffer(
                    row, known[0] * ctypes.sizeof(ctypes.c_double)))
                w.binds[f"_gather{name}"] = None
            else:
                w.bind(f"BS{name}", (ctypes.c_double * len(vrs))())
                gather = []
                for q, li in enumerate(lis):
                    k = links[li]
                    src = src_expr(k.src, k.src_var)
                    if src is None:
                        raise ValueError(f"link {links[li]}: its source is not a column of the row")
                    if k.identity:
                        gather.append(f"BS{name}[{q}] = {src}")
                    else:
                        w.value(f"LA{name}_{q}", _getter("factor", li), system)
                        w.value(f"LB{name}_{q}", _getter("offset", li), system)
                        gather.append(f"BS{name}[{q}] = LA{name}_{q} * {src} + LB{name}_{q}")
                w.binds[f"_gather{name}"] = gather
        for g in w.binds[f"_gather{name}"] or []:
            w.line(depth, g)
        extra = f", NS{name}" if calls[i].fmi3 else ""
        w.line(depth, f"if (st := S{i}(C{i}, VS{name}, NS{name}, BS{name}{extra})) > 1:")
        w.line(depth + 1, f"fail({i}, {calls[i].names[1]!r}, st, {t})")

    def computed(t: str, depth: int) -> None:
        _computed(w, system, layout, t, depth)

    def push(t: str, depth: int, final: bool = False) -> None:
        w.line(depth, "if intr[0]:")
        w.line(depth + 1, "raise KeyboardInterrupt")
        computed(t, depth)
        w.line(depth, f"if not push({t}, ROW):")
        w.line(depth + 1, f"return {t}")

    points = plan.points
    fastest = plan.fastest

    def row_expr(p: Point, jname: Dict[int, str]) -> str:
        if p.owners:
            i = min(p.owners, key=lambda x: (-N[x], x))
            return f"(k * N{i} + {jname[i]}) * H{i}"
        c = p.delay_of
        assert c is not None
        return f"(k * N{c} + {p.delay_j} + DL{c}) * H{c}"

    def emit_point(kp: int, depth: int, jvar: Optional[str] = None) -> None:
        """Point kp: its ends, its exchange, its row (``jvar``: inside a run, the loop variable is j)."""
        p = points[kp]
        jname = {i: jvar if jvar is not None else str(int(p.frac * N[i])) for i in p.owners}
        rt = row_expr(p, jname)
        w.line(depth, f"t = {rt}")
        memo = {rt: "t"}
        if kp > 0 and jvar is None:            # tp: the time of the point before (set after every point)
            prev = points[kp - 1]
            memo.setdefault(row_expr(prev, {x: str(int(prev.frac * N[x])) for x in prev.owners}), "tp")
        for i, start, read in p.ends:
            ps = points[start]
            if jvar is not None:
                ta = f"(k * N{i} + {jvar} - 1) * H{i}"
            else:
                sj = {x: str(int(ps.frac * N[x])) for x in ps.owners}
                ta = _expr(ps, i, N, sj, row_expr(ps, sj))
            tb = call_step(i, ta, _expr(p, i, N, jname, rt), depth, memo)
            if read:
                call_get(i, tb, depth)
        for i, lis in p.sets:
            call_set(i, lis, "t", depth)
            if i in p.rereads:
                call_get(i, "t", depth)
        push("t", depth)

    def run_signature(kp: int) -> Optional[Tuple]:
        """What point kp does, when it is a plain grid point of the fastest components that steps them from
        the point before (the plant's substeps); None otherwise."""
        p = points[kp]
        if kp == 0 or p.delay_of is not None or p.landers != p.owners or any(N[i] != fastest for i in p.owners):
            return None
        prev = points[kp - 1]
        if not all(i in prev.owners and start == kp - 1 for i, start, _ in p.ends):
            return None
        return (frozenset(p.owners), tuple((i, read) for i, _, read in p.ends),
                tuple(p.sets), frozenset(p.rereads))

    w.line(1, "for k in range(n):")
    kp = 0
    while kp < len(points):
        sig = run_signature(kp)
        stop = kp + 1
        if sig is not None:
            while stop < len(points) and run_signature(stop) == sig:
                stop += 1
        if stop - kp > 1:
            j0 = int(points[kp].frac * fastest)
            w.line(2, f"for j in range({j0}, {j0 + stop - kp}):")
            emit_point(kp, 3, jvar="j")
        else:
            emit_point(kp, 2)
        if stop < len(points):
            w.line(2, "tp = t")
        kp = stop
    # the period's end: every step that ends there (t: the time of the period's last point)
    last = points[-1]
    memo = {row_expr(last, {x: str(int(last.frac * N[x])) for x in last.owners}): "t"}
    for i, start, read in plan.end:
        ps = points[start]
        sj = {x: str(int(ps.frac * N[x])) for x in ps.owners}
        ta = _expr(ps, i, N, sj, row_expr(ps, sj))
        tb = call_step(i, ta, f"(k * N{i} + N{i}) * H{i}", 2, memo)
        if read:
            call_get(i, tb, 2)
    w.line(2, "if progress is not None and k % every == 0:")
    w.line(3, "progress(k * P)")
    # the final point at the stop time
    w.line(1, "t = n * P")
    for i, lis in plan.final_sets:
        call_set(i, lis, "t", 1)
        if i in plan.final_rereads:
            call_get(i, "t", 1)
    push("t", 1, final=True)
    w.line(1, "if progress is not None:")
    w.line(2, "progress(t)")
    w.line(1, "return None")
    names = sorted(k for k in w.binds if not k.startswith("_"))
    head = ["def loop(B, n, P, push, progress, every, intr):"]
    head += [f"    {name} = B[{name!r}]" for name in names]
    source = "\n".join(head + w.lines) + "\n"
    fn = _compiled(source, f"loop of {system.name}")
    binds = {k: v for k, v in w.binds.items() if not k.startswith("_")}
    binds["_source"] = source
    return fn, binds, w.values


def _typed_call(c: Calls, fam: str, which: int) -> Callable:
    """Component ``c``'s get (0) or set (1) function of family ``fam``."""
    if c.typed is None:
        raise ValueError(f"this component's calls have no {fam} functions")
    return c.typed(fam)[which]


def rebind(binds: Dict[str, Any], values: List[Tuple[str, Callable[[System], Any]]], system: System) -> None:
    """The bindings that are values (steps, delays, links' transforms, references) set from ``system``."""
    for name, get in values:
        binds[name] = get(system)
