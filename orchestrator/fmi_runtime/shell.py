"""What the two FMU classes share: their variables registered from a ``spec`` table.

Parameters are ``fixed`` (set before initialisation; a later set is refused),
inputs are checked to be finite when set, outputs are read through a getter
the FMU class supplies.  pythonfmu turns an exception raised here into
fmi2Fatal with the exception's message logged; see README, "Status codes".
Standard library and pythonfmu only (bundled into both FMUs).
"""
from __future__ import annotations

import ctypes
import math
from typing import Any, Callable, Dict, Iterable, List, NoReturn, Sequence, Tuple

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real

from scara_cosim.fmi_runtime import spec

_KINDS = {spec.REAL: Real, spec.INTEGER: Integer, spec.BOOLEAN: Boolean}


class State:
    """Parameter and input values of one FMU instance, and whether it is initialised."""

    def __init__(self, table: Sequence[spec.Variable]) -> None:
        self.table = table      # the variables, in the order register() registers them
        self.params: Dict[str, Any] = {v.name: v.start for v in table if v.causality == spec.PARAMETER}
        names = [v.name for v in table if v.causality == spec.INPUT]
        # input values as one flat list, in table order; ``slot[name]`` is a name's index in it
        self.u: list = [float(v.start) for v in table if v.causality == spec.INPUT]
        self.slot: Dict[str, int] = {n: i for i, n in enumerate(names)}
        self.initialized = False
        self.input_sets = 0     # how many input values have been set so far
        self.slave: Any = None  # the FMU object the variables belong to (set by register)


class Refusal(ValueError):
    """A value or call the FMU refuses (raised by ``refuse``)."""


def refuse(state: State, message: str) -> NoReturn:
    """Raise Refusal(message): pythonfmu returns fmi2Fatal and logs the message.

    pythonfmu 0.7's C++ wrapper, when it catches the exception, releases its
    references to the slave object, the slave's class and its log queue, and
    releases them again when the instance is freed or reset: one release too
    many, which frees live objects and crashes the host process later (at the
    next fmi2Instantiate, or in the interpreter's garbage collection).  One
    extra reference count on each of the three, taken for every refusal,
    balances that.  It must be a bare count (Py_IncRef), not a reference kept
    in a container: a visible reference is itself counted by the garbage
    collector and would not make up for the missing one.
    """
    slave = state.slave
    if slave is not None and hasattr(ctypes, "pythonapi"):
        for obj in (type(slave), slave, getattr(slave, "log_queue", None)):
            if obj is not None:
                ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))
    raise Refusal(message)


ENTRY_POINTS = ("setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "do_step",
                "terminate", "get_real", "set_real", "get_integer", "set_integer", "get_boolean",
                "set_boolean", "get_string", "set_string")


def guard_entry_points(cls: type) -> type:
    """Route every exception out of an FMI entry point of ``cls`` through ``refuse``.

    Whatever goes wrong inside the FMU (a wrong value reference, a bug, a
    KeyboardInterrupt or SystemExit raised inside an FMU call) then reaches the
    host as fmi2Fatal with one logged message naming the error, and with
    pythonfmu's extra releases balanced, so the host survives freeing the
    instance.  Every exception that leaves an entry point passes through
    ``refuse`` exactly once.
    """
    for name in ENTRY_POINTS:
        method = getattr(cls, name)
        if getattr(method, "guarded", False):     # catches and refuses itself (a fast path)
            continue

        def call(self: Any, *args: Any, _method: Callable[..., Any] = method, _name: str = name) -> Any:
            try:
                return _method(self, *args)
            except BaseException as exc:    # KeyboardInterrupt too: pythonfmu over-releases for any
                refuse_exception(self.state, _name, exc)
        call.__name__ = name
        call.__doc__ = method.__doc__
        setattr(cls, name, call)
    return cls


def register(slave: Any, table: Iterable[spec.Variable], section: str, state: State,
             output: Callable[[str], Any]) -> None:
    """Register every row of ``table`` as an FMI variable of ``slave``."""
    state.slave = slave
    for var in table:
        kind = _KINDS[var.type]
        if var.causality == spec.PARAMETER:
            slave.register_variable(kind(
                var.name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.exact, description=var.description,
                getter=_param_getter(state, var.name), setter=_param_setter(state, section, var)))
        elif var.causality == spec.INPUT:
            slave.register_variable(kind(
                var.name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=var.description,
                getter=_input_getter(state, var.name), setter=_input_setter(state, section, var)))
        else:
            variability = Fmi2Variability.continuous if var.type == spec.REAL else Fmi2Variability.discrete
            slave.register_variable(kind(
                var.name, causality=Fmi2Causality.output, variability=variability,
                description=var.description, getter=_output_getter(output, var.name)))


def _param_getter(state: State, name: str) -> Callable[[], Any]:
    return lambda: state.params[name]


def _param_setter(state: State, section: str, var: spec.Variable) -> Callable[[Any], None]:
    def setter(value: Any) -> None:
        if state.initialized:
            refuse(state, f"{section}.{var.name} is a fixed parameter: set it before initialisation")
        state.params[var.name] = value
    return setter


def _input_getter(state: State, name: str) -> Callable[[], float]:
    i = state.slot[name]
    return lambda: state.u[i]


def _input_setter(state: State, section: str, var: spec.Variable) -> Callable[[float], None]:
    i = state.slot[var.name]

    def setter(value: float) -> None:
        if not math.isfinite(value):
            refuse(state, f"{section} input {var.name} = {value!r} is not finite "
                          f"(allowed: any finite number, {var.unit or '1'})")
        state.u[i] = value
        state.input_sets += 1
    return setter


def _output_getter(output: Callable[[str], Any], name: str) -> Callable[[], Any]:
    return lambda: output(name)


# Fast fmi2GetReal/fmi2SetReal.  pythonfmu's own get_real/set_real look up and
# type-check every variable on every call, and the guard of guard_entry_points adds
# a call frame; these go straight from the value reference to a slot of a flat list
# and catch their own exceptions.  Anything the fast path does not handle (a
# parameter, an input read back, a wrong type or reference, a value that is not
# finite, a call before initialisation) goes to the slow path, which behaves as
# before (the same refusals, the same messages).
# An FMU class uses them as ``get_real = shell.get_real`` (pythonfmu's binary
# finds the class only as ``class Name(Fmi2Slave):``, so no mixin base class),
# calls ``index_variables(self, outputs)`` after registering its variables and keeps
# ``self._out`` (the Real outputs' values, in the order of ``outputs``) current, or
# None while the outputs must come from their getters.

def index_variables(slave: Any, outputs: Sequence[str] = ()) -> None:
    """Build the value-reference tables used by get_real/set_real; ``outputs``: the names of
    the Real outputs in the order of ``slave._out``."""
    slave._real_get = {vr: v.getter for vr, v in slave.vars.items() if isinstance(v, Real)}
    slave._real_set = {vr: v.setter for vr, v in slave.vars.items()
                       if isinstance(v, Real) and v.setter is not None}
    # the tables below depend only on the variables (registered from the state's table, in its
    # order): built once per class (fmi2Reset re-runs the constructor before every run of a sweep)
    key = (tuple(outputs), slave.state.table, len(slave.vars))
    cache = type(slave).__dict__.get("_vr_tables")
    if cache is None or cache[0] != key:
        cache = (key, _vr_tables(slave, outputs))
        type.__setattr__(type(slave), "_vr_tables", cache)
    slave._out_vr, slave._in_vr, slave._out_vrs, slave._in_spans = cache[1]
    slave._last_set = (None, 0, slave.state.u, 0, 0, slave.state)
    if not hasattr(slave, "_out"):
        slave._out = None


def _vr_tables(slave: Any, outputs: Sequence[str]) -> Tuple[list, list, list, dict]:
    """(vr -> index into slave._out or None, vr -> index into state.u or None, the Real outputs'
    vrs in order, runs of consecutive input vrs -> (first slot, last slot + 1)); never changed after."""
    n = max(slave.vars) + 1 if slave.vars else 0
    out_pos = {name: i for i, name in enumerate(outputs)}
    slot = slave.state.slot
    out_vr: list = [None] * n       # vr -> index into slave._out (Real outputs), else None
    in_vr: list = [None] * n        # vr -> index into state.u (Real inputs), else None
    for vr, v in slave.vars.items():
        if isinstance(v, Real):
            if v.name in out_pos:
                out_vr[vr] = out_pos[v.name]
            elif v.name in slot and v.causality == Fmi2Causality.input:
                in_vr[vr] = slot[v.name]
    # the common requests: every Real output in order (served whole), and runs of consecutive
    # inputs (set as one slice)
    vr_of = {v.name: vr for vr, v in slave.vars.items()}
    out_vrs = [vr_of[name] for name in outputs]
    ins = sorted((vr, in_vr[vr]) for vr in range(n) if in_vr[vr] is not None)
    spans = {}
    for a in range(len(ins)):
        for b in range(a, len(ins)):
            run = ins[a:b + 1]
            if all(run[i + 1][0] == run[i][0] + 1 and run[i + 1][1] == run[i][1] + 1
                   for i in range(len(run) - 1)):
                spans[tuple(vr for vr, _ in run)] = (run[0][1], run[-1][1] + 1)
    return out_vr, in_vr, out_vrs, spans


def get_real_slow(slave: Any, vrs: Sequence[int]) -> Any:
    g = slave._real_get
    try:
        return [g[vr]() for vr in vrs]
    except KeyError:
        return Fmi2Slave.get_real(slave, vrs)    # raises pythonfmu's own error


def set_real_slow(slave: Any, vrs: Sequence[int], values: Sequence[float]) -> Any:
    s = slave._real_set
    if not all(vr in s for vr in vrs):
        return Fmi2Slave.set_real(slave, vrs, values)
    for vr, value in zip(vrs, values):
        s[vr](value)


def refuse_exception(state: State, name: str, exc: BaseException) -> NoReturn:
    """Raise the Refusal that guard_entry_points makes of ``exc`` raised in entry point ``name``."""
    if isinstance(exc, Refusal):
        raise exc
    if isinstance(exc, KeyError):
        refuse(state, f"{name}: unknown value reference or name {exc}")
    refuse(state, f"{name}: {type(exc).__name__}: {exc}")


def guarded_call(slave: Any, name: str, fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(slave, *args)`` with the refusals of guard_entry_points."""
    try:
        return fn(slave, *args)
    except BaseException as exc:    # KeyboardInterrupt too (see guard_entry_points)
        refuse_exception(slave.state, name, exc)


def get_real(slave: Any, vrs: Sequence[int]) -> Any:
    """fmi2GetReal: the Real values at the value references ``vrs``."""
    try:
        out = slave._out
        if vrs == slave._out_vrs and out is not None:
            return [*out]
        pos = slave._out_vr
        return [out[pos[vr]] for vr in vrs]
    except Exception:                   # not an output, not a reference, not initialised
        return guarded_call(slave, "get_real", get_real_slow, vrs)
    except BaseException as exc:    # KeyboardInterrupt too: balanced, never retried
        refuse_exception(slave.state, "get_real", exc)


get_real.guarded = True      # type: ignore[attr-defined]


_isfinite = math.isfinite


def set_real(slave: Any, vrs: Sequence[int], values: Sequence[float]) -> Any:
    """fmi2SetReal: set the Real variables at ``vrs`` (inputs are checked to be finite)."""
    try:
        # the last request of a run of inputs: (vrs, len(vrs), state.u, first slot, last slot + 1, state)
        last = slave._last_set
        if vrs == last[0] and len(values) == last[1] and _isfinite(sum(values)):  # a finite sum: all finite
            last[2][last[3]:last[4]] = values
            last[5].input_sets += 1
            return
        state = slave.state
        span = slave._in_spans.get(tuple(vrs))
        if span is not None and len(values) == len(vrs) and math.isfinite(sum(values)):
            slave._last_set = (list(vrs), len(vrs), state.u, span[0], span[1], state)
            state.u[span[0]:span[1]] = values
            state.input_sets += 1
            return
        u, pos, finite = state.u, slave._in_vr, math.isfinite
        for vr, x in zip(vrs, values):
            i = pos[vr]
            if i is None or not finite(x):
                raise TypeError
            u[i] = x
    except Exception:                   # not an input, not a reference, not finite: as before
        return guarded_call(slave, "set_real", set_real_slow, vrs, values)
    except BaseException as exc:    # KeyboardInterrupt too: balanced, never retried
        refuse_exception(slave.state, "set_real", exc)
    state.input_sets += 1


set_real.guarded = True      # type: ignore[attr-defined]


def check_parameters(section: str, state: State,
                     validate: Callable[[Dict[str, Any]], Tuple[List[str], List[str]]]) -> List[str]:
    """Raise ValueError naming every bad parameter value; return the warnings to log."""
    errors, warnings = validate(state.params)
    if errors:
        refuse(state, "; ".join(errors))
    return warnings
