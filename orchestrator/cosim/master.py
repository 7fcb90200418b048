"""The master: any system of Co-Simulation components (FMI 1.0, 2.0 and 3.0; an FMI 2.0 or 3.0 Model
Exchange one integrated behind the same calls), Gauss-Seidel or Jacobi, each component at its own rate,
delays on the grid; Real values and, by family (cosim/typed.py), Integer, Boolean and Enumeration ones.

``Master(system)`` opens and instantiates every component's FMU (so that an FMU that cannot be loaded is
refused before anything is written); ``run(system, sink, progress)`` co-simulates a system of the same
components (values, timing and algorithm may differ: a sweep reuses the instances, reset in between)
and hands every communication point's row to ``sink(t, row)``, which returns False to stop.

Initialisation, in the step order (for the arm: disturbance, plant, controller): fmi2SetupExperiment,
the component's values, fmi2EnterInitializationMode, the inputs from components initialised before it,
fmi2ExitInitializationMode, its outputs read (FMI 1.0: the values and inputs set, then
fmiInitializeSlave).  Then the period's schedule (cosim/plan.py), as code
(cosim/loop.py), over every period, and the final point at the stop time.

A failing call (status above warning) ends the run with one line naming the component, the call, the
time and the component's last message; an instance that reported fmi2Fatal is never called again.
Ctrl-C: between FMU calls only (cosim/interrupts.py).
"""
from __future__ import annotations

import ctypes
import functools
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from types import FunctionType
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, cast

from scara_cosim.cosim import formatted_log, loop as loop_mod, plan as plan_mod, typed
from scara_cosim.cosim.instance import STEPPING, _one_line, _Slave, fresh
from scara_cosim.cosim.interrupts import _SIGINT, deferred_interrupts
from scara_cosim.errors import UserError
from scara_cosim.fmutools import gil_calls
from scara_cosim.fmutools.fmu_files import FmuFile, open_fmu, open_foreign
from scara_cosim.system import ours
from scara_cosim.system.model import Component, System

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]


@dataclass
class RunInfo:
    """How a run ended."""

    completed: bool                   # reached stop_time
    stop_reason: str                  # "completed" | "stopped" (the sink asked) | "fmu_error"
    t_end: float                      # last communication point reached [s]
    message: str = ""
    n_deriv: int = 0                  # our plant's derivative evaluations (0 for another plant)
    log: List[str] = field(default_factory=list)
    component: Optional[str] = None   # the failing component, call and status of an fmu_error
    call: Optional[str] = None
    status: Optional[str] = None


def open_file(c: Component) -> FmuFile:
    """The FMU file of component ``c``, read and extracted (ours checked to be our model)."""
    if c.fmu is None:
        raise ValueError(f"component {c.name}: no FMU file (System.with_fmus fills in ours)")
    if c.ours:
        return open_fmu(Path(c.fmu), c.info.model_name, ours.table(c.info.model_name).ROWS.keys(),
                        model_exchange=c.interface == "me")
    return open_foreign(Path(c.fmu), c.name, c.interface)


def _raw(slave: Any, name: str) -> Callable:
    """fmpy's raw ctypes function ``name`` of an instance, called with the GIL held (fmutools/gil_calls.py)."""
    return gil_calls.holding_gil(slave._functions[name])


def calls_of(inst: _Slave) -> loop_mod.Calls:
    """The raw calls of a Co-Simulation instance as the loop makes them (those of its values that are not Real
    by family: cosim/typed.py)."""
    s = inst.slave
    version = inst.fmu.model_description.fmiVersion

    def typed_of(target: Any) -> Callable[[str], Tuple[Callable, Callable]]:
        def pair(fam: str) -> Tuple[Callable, Callable]:
            return (_raw(target, typed.function(version, "Get", fam)),
                    _raw(target, typed.function(version, "Set", fam)))
        return pair

    if version.startswith("3."):
        f3 = s.s
        from fmpy.fmi3 import fmi3Boolean, fmi3Float64
        flags = (fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64())
        inst._flags = flags            # alive as long as the instance: fmi3DoStep writes into them
        return loop_mod.Calls(f3.component, _raw(f3, "fmi3GetFloat64"), _raw(f3, "fmi3SetFloat64"),
                              _raw(f3, "fmi3DoStep"), fmi3=True, flags=tuple(ctypes.byref(x) for x in flags),
                              names=("fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep"), typed=typed_of(f3))
    if version == "1.0":
        return loop_mod.Calls(s.component, _raw(s, "fmiGetReal"), _raw(s, "fmiSetReal"), _raw(s, "fmiDoStep"),
                              names=("fmiGetReal", "fmiSetReal", "fmiDoStep"), typed=typed_of(s))
    return loop_mod.Calls(s.component, _raw(s, "fmi2GetReal"), _raw(s, "fmi2SetReal"), _raw(s, "fmi2DoStep"),
                          typed=typed_of(s))


class Master:
    """Co-simulates the components of a system; reusable for many runs of systems of the same components."""

    def __init__(self, system: System, echo: Optional[Callable[[str], None]] = None):
        self.echo = echo if echo is not None else (lambda line: print(line, file=sys.stderr))
        self.components = {c.name: c for c in system.components}
        self.files: Dict[str, FmuFile] = {}
        self.inst: Dict[str, Any] = {}
        self._active: Tuple[str, ...] = ()
        self._formatting = False
        self._loops: Dict[Tuple, Any] = {}       # shape of a system -> its compiled loop, bindings, row (``_Run``)
        try:
            for c in system.components:
                self.files[c.name] = open_file(c)
            native = {c.name: not c.info.pythonfmu and self.files[c.name].model_description.fmiVersion in ("1.0", "2.0")
                      for c in system.components}
            self._formatting = any(native.values()) and formatted_log.acquire()
            self.formatted = {name: n and self._formatting for name, n in native.items()}
            with deferred_interrupts():
                for c in system.components:
                    self.inst[c.name] = self._make(c.name)
        except BaseException:
            self.close()
            raise

    def _make(self, name: str) -> Any:
        c = self.components[name]
        if c.interface == "me":
            from scara_cosim.cosim.me_component import MeComponent
            return MeComponent(self.files[name], name, self.echo, formatted=self.formatted[name], ours=c.ours)
        return _Slave(self.files[name], name, self.echo, formatted=self.formatted[name])

    @property
    def guids(self) -> Dict[str, str]:
        """Component name -> GUID (FMI 3.0: instantiation token) of the FMUs of the last run."""
        return {name: self.files[name].guid for name in (self._active or tuple(self.files))}

    def close(self) -> None:
        """Terminate and free the instances."""
        for name, inst in list(self.inst.items()):
            if inst is not None:
                inst.close()
            self.inst[name] = None
        if self._formatting:
            self._formatting = False
            formatted_log.release()

    def __enter__(self) -> "Master":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- one run -----------------------------------------------------------
    def run(self, system: System, sink: Callable[[float, Any], bool],
            progress: Optional[Callable[[float], None]] = None) -> RunInfo:
        """Co-simulate ``system``; ``sink(t, row)`` gets every communication point's row (the columns of
        ``system.columns``, a ctypes array reused from point to point) and returns False to stop;
        ``progress(t)`` about 200 times.  Ctrl-C raises KeyboardInterrupt between FMU calls."""
        missing = [c.name for c in system.components if c.name not in self.files]
        if missing:
            raise UserError(f"{system.name} needs the components {', '.join(missing)}, which the master was not "
                            f"given")
        if self._formatting:               # another fmpy user may have taken the proxy's slot since
            formatted_log.retake()
        with deferred_interrupts():
            try:
                names = tuple(c.name for c in system.components)
                for name in names:
                    self.inst[name] = fresh(self.inst.get(name), functools.partial(self._make, name))
                self._active = names
                return _Run(self, system).go(sink, progress)
            except KeyboardInterrupt:
                self.close()
                raise


class _Run:
    """One run: the instances, the row, the loop."""

    def __init__(self, m: Master, system: System):
        self.m, self.system = m, system
        self.names = [c.name for c in system.components]
        self.inst = [m.inst[n] for n in self.names]
        self.files = [m.files[n] for n in self.names]
        self.t = 0.0
        self.where: Tuple[Optional[int], str] = (None, "initialisation")

    def go(self, sink: Callable[[float, Any], bool], progress: Optional[Callable[[float], None]]) -> RunInfo:
        system = self.system
        n = system.n_periods
        P = system.period
        stop = n * P
        for inst in self.inst:
            inst.used = True
        try:
            plan = plan_mod.make(system)
            shape = (plan_mod.key(system), loop_mod.key(system), tuple(id(inst) for inst in self.inst))
            cached = self.m._loops.get(shape)
            if cached is None:
                layout = loop_mod.Layout(system)
                row = (ctypes.c_double * max(1, layout.width))()
                vr_out = [(ctypes.c_uint * len(layout.outputs[i][1]))(*(self.files[i].vr(v)
                                                                        for v in layout.outputs[i][1]))
                          if i in layout.outputs else None for i in range(len(self.inst))]
                versions = [str(f.model_description.fmiVersion) for f in self.files]
                reads = typed.Reads(system, versions, lambda i, var: self.files[i].vr(var), layout.pos)
                calls = [inst.calls() if hasattr(inst, "calls") else calls_of(inst) for inst in self.inst]
                # the instances kept: their ids stay theirs
                cached = [layout, row, vr_out, None, tuple(self.inst), calls, reads]
                self.m._loops = {k: v for k, v in self.m._loops.items() if k[2] == shape[2]}    # the instances' only
                self.m._loops[shape] = cached
            layout, row, vr_out = cached[:3]
            calls, reads = cached[5], cached[6]
            for i, col in enumerate(system.columns):
                row[i] = col.value if col.kind == "constant" else 0.0
            self._initialise(plan, layout, row, vr_out, stop, calls, reads)
            if cached[3] is None:
                cached[3] = loop_mod.build(system, plan, calls, layout, row, vr_out,
                                           lambda i, var: self.files[i].vr(var), reads)
            fn, binds, values = cached[3]
            loop_mod.rebind(binds, values, system)
            # a sink object's own __call__, bound: calling the object itself goes through its type's slot
            push = cast(Any, sink).__call__ if isinstance(vars(type(sink)).get("__call__"), FunctionType) else sink
            every = max(1, n // 200)
            stopped = fn(binds, n, P, push, progress, every, _SIGINT)
            if stopped is not None:
                return self._ended(False, "stopped", stopped, "")
            return self._ended(True, "completed", stop, "")
        except loop_mod.CallFailed as exc:
            return self._failed(exc.index, exc.call, exc.status, exc.time)
        except loop_mod.NotFinite as exc:
            return self._not_finite(exc.index, exc.call, exc.time, layout, row)
        except _InitFailed as exc:
            return self._failed(exc.index, exc.call, exc.status, 0.0)

    def _initialise(self, plan: plan_mod.Plan, layout: loop_mod.Layout, row: Any, vr_out: Sequence[Any],
                    stop: float, calls: Sequence[loop_mod.Calls], reads: typed.Reads) -> None:
        system = self.system
        index = {name: i for i, name in enumerate(self.names)}
        links = system.links
        for name in system.step_order():
            i = index[name]
            inst, comp, f = self.inst[i], system.components[i], self.files[i]
            self._call(i, "setupExperiment", inst.setup, 0.0, stop)
            if comp.interface == "me":
                inst.configure(comp.values, ours.watches_events(ours.recognise(comp.info) if comp.ours else None,
                                                                comp.values, inst.nz > 0))
            self._starts(i, comp)
            self._call(i, "enterInitializationMode", inst.enter)
            lis = plan.init_sets.get(i, ())
            fams = [typed.family(reads.versions[i], comp.info.variables[links[li].dst_var])
                    if links[li].dst_var in comp.info.variables else "Real" for li in lis]
            real = [li for li, fam in zip(lis, fams) if fam in typed.REAL_FAMILIES]
            if real:
                vrs = [f.vr(links[li].dst_var) for li in real]
                vals = [self._source(reads, row, layout, links[li]) for li in real]
                self._call(i, _name(f, "SetReal"), inst.slave.setReal, vrs, vals)
            for fam in dict.fromkeys(x for x in fams if x not in typed.REAL_FAMILIES):
                group = [li for li, x in zip(lis, fams) if x == fam]
                values = [typed.convert(self._source(reads, row, layout, links[li], False), fam, links[li].factor,
                                        links[li].offset, links[li]) for li in group]
                vrs_t = (ctypes.c_uint * len(group))(*(f.vr(links[li].dst_var) for li in group))
                buf = (typed.ctype(reads.versions[i], fam) * len(group))(*values)
                self._raw(i, calls[i], fam, 1, vrs_t, buf)
            self._call(i, "fmiInitializeSlave" if reads.versions[i] == "1.0" else "exitInitializationMode",
                       inst.initialised)
            if i in layout.outputs:
                off, outs = layout.outputs[i]
                call = _name(f, "GetReal")
                vals = self._call(i, call, inst.slave.getReal, list(vr_out[i]))
                for q, v in enumerate(vals):
                    row[off + q] = v
                if not comp.ours and not all(map(math.isfinite, vals)):     # as the loop checks them
                    raise loop_mod.NotFinite(i, call, 0.0)
            for g in reads.groups.get(i, ()):
                self._raw(i, calls[i], g.family, 0, g.vrs, g.buf)
            reads.copy(i, row)

    @staticmethod
    def _source(reads: typed.Reads, row: Any, layout: loop_mod.Layout, k: Any, transform: bool = True) -> Any:
        """The value link ``k`` takes from its source (through its transform unless ``transform`` is False)."""
        v = typed.source_value(reads, row, layout.pos, k.src, k.src_var)
        if v is None:
            raise ValueError(f"link {k}: its source is neither read nor a column of the row")
        return k.factor * v + k.offset if transform and not k.identity else v

    def _raw(self, i: int, c: loop_mod.Calls, fam: str, which: int, vrs: Any, buf: Any) -> None:
        """A typed get (0) or set (1) of component i during initialisation (a failing status: _InitFailed)."""
        assert c.typed is not None
        fn = c.typed(fam)[which]
        args = (c.handle, vrs, len(vrs), buf) + ((len(vrs),) if c.fmi3 else ())
        status = self.inst[i].call(fn, *args)
        if isinstance(status, int) and status > 1:
            raise _InitFailed(i, typed.function(self.files[i].model_description.fmiVersion,
                                                "Set" if which else "Get", fam), status)

    def _call(self, i: int, call: str, fn: Callable, *args: Any) -> Any:
        try:
            return self.inst[i].call(fn, *args)
        except Exception as exc:
            status = getattr(exc, "status", None)
            if isinstance(status, int):
                raise _InitFailed(i, call, status) from None
            raise

    def _starts(self, i: int, comp: Component) -> None:
        """The component's values, each by its variable's type (an enumeration as an integer)."""
        inst, f = self.inst[i], self.files[i]
        fmi3 = f.model_description.fmiVersion.startswith("3.")
        by: Dict[str, List[Tuple[int, Any]]] = {}
        for name, value in comp.values.items():
            var = f.variables.get(name)          # the type as the FMU's own model description declares it
            if var is None:
                continue
            if fmi3:
                kind = "Int64" if var.type == "Enumeration" else var.type
            else:
                kind = "Integer" if var.type == "Enumeration" else var.type
            conv = {"Real": float, "Float64": float, "Float32": float, "Boolean": bool}.get(kind, int)
            by.setdefault(kind, []).append((f.vr(name), value if kind == "String" else conv(value)))
        target = inst.slave.s if fmi3 else inst.slave
        for kind, pairs in by.items():
            setter = getattr(target, f"set{kind}", None)
            if setter is None:
                raise UserError(f"{comp.name}: values of type {kind} cannot be set here")
            self._call(i, f"{_name(f, 'Set' + kind)} (start values)", setter, [v for v, _ in pairs],
                       [x for _, x in pairs])

    def _failed(self, i: int, call: str, status: int, t: float) -> RunInfo:
        inst = self.inst[i]
        inst.failed(status)
        for other in self.inst:
            if other is not None and any(" FATAL]" in x for x in other.messages):
                other.abandon()
        own = [x for x in inst.messages if not x.split("]")[0].endswith(("OK",))]
        tail = f": {_one_line(own[-1])}" if own else " (the FMU logged no message)"
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        name = self.names[i]
        msg = f"{name} {call} failed at t = {t:.6g} s ({label}){tail}"
        info = self._ended(False, "fmu_error", t, msg)
        info.component, info.call, info.status = name, call, label
        return info

    def _not_finite(self, i: int, call: str, t: float, layout: loop_mod.Layout, row: Any) -> RunInfo:
        """The run stopped at an output of component i that is not a finite number (its first such one named)."""
        off, outs = layout.outputs[i]
        q = next((q for q in range(len(outs)) if not math.isfinite(row[off + q])), 0)
        name = self.names[i]
        msg = f"{name} {call} at t = {t:.6g} s returned {outs[q]} = {row[off + q]!r}: not a finite number"
        info = self._ended(False, "fmu_error", t, msg)
        info.component, info.call, info.status = name, call, "not finite"
        return info

    def _ended(self, completed: bool, reason: str, t: float, message: str) -> RunInfo:
        n_deriv = 0
        for i, c in enumerate(self.system.components):
            inst, count = self.inst[i], ours.counter(c.info.model_name) if c.ours else None
            if count is not None and inst.state == STEPPING:
                try:
                    n_deriv = inst.get_integer(self.files[i].vr(count))
                except Exception:
                    pass
        for inst in self.inst:
            inst.terminate()            # once, where the instance's state allows it
        log = [x for inst in self.inst for x in inst.messages]
        return RunInfo(completed, reason, t, message, n_deriv, log)


class _InitFailed(Exception):
    def __init__(self, index: int, call: str, status: int):
        super().__init__(call)
        self.index, self.call, self.status = index, call, status


def _name(f: FmuFile, what: str) -> str:
    """The FMI function's name in the FMU's version (fmiGetReal, fmi2GetReal, fmi3GetFloat64, ...)."""
    if f.model_description.fmiVersion.startswith("3."):
        return "fmi3" + {"GetReal": "GetFloat64", "SetReal": "SetFloat64"}.get(what, what)
    return ("fmi" if f.model_description.fmiVersion == "1.0" else "fmi2") + what
