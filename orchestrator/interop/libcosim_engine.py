"""libcosim (Open Simulation Platform) as a second FMI master for any system.

libcosimpy 0.0.6 wraps libcosim/libcosimc 0.11.2.  Its fixed-step algorithm steps every FMU from t_n to
t_(n+1) with the inputs it has, then passes each output on to the connected inputs: a Jacobi master.  With
our controller's computation_delay = false the torque computed from y(t_k) therefore reaches the plant at
t_(k+1), exactly like our Jacobi master and like computation_delay = true in any master (docs/model.md
section 5; controller/fmu.py).  The test suite (tests/interop/test_interop_libcosim.py) pins both facts.

Two ways to build the libcosim execution of a system (``wiring``):

* ``"ssp"`` (default): the system is exported as an SSP package (interop/ssp.py; its connections'
  transforms as ``ssc:LinearTransformation``) and loaded with ``CosimExecution.from_ssp_file``.  Its OSP
  annotations give each component its step (the plant Ts / plant_substeps, the controller Ts: libcosim's
  decimation), so every rate works;
* ``"package"`` (a system read from another tool's SSP package, interop/ssp_system.py): that package as
  libcosim reads it itself (its connections, bindings, steps), the values given on top of it (``--set``,
  system.toml [values]) as initial values; what libcosim cannot take from us (other links, steps) is
  refused (``package_refusal``);
* ``"manual"``: ``add_local_slave``, ``connect_real_variables`` and the ``*_initial_value`` calls.
  libcosimc 0.11 has no per-FMU step size in its C API, so this wiring runs systems whose components all
  step alike, and identity connections only.

Time in libcosim is an integer number of nanoseconds: every step (Ts / M with a fractional delay,
``ssp.fixed_substeps``) must be a whole number of nanoseconds (UserError otherwise, see ``ssp.timing``).

``LibcosimMaster`` has the interface ``runner.simulate`` uses (``run(system, sink, progress) -> RunInfo``,
``guids``, ``close``), so a libcosim run writes the same result folder as one of our master: the values
libcosim observed after initialisation and after every step are fed, row by row, in the system's columns,
to the same ``results.ResultSink``.  Rows are the fastest components' communication points; a slower
component's columns hold what it output at its last step.  FMU log messages go to libcosim's own log
(stderr, warnings and above); summary.json's fmu_log is empty.

libcosim 0.11 loads FMI 2.0 FMUs only (FMI 1.0 too from a package it reads itself), aborts the process on
Enumeration variables (they are left out of the package it runs: they keep their start values; a package
that writes one is refused), applies no mapping transformation (a package with one is refused), and aborts
it (std::terminate) when an FMU returns fmi2Fatal from fmi2ExitInitializationMode, i.e. refuses a parameter
value: every value is checked with the FMUs' own rules before libcosim sees it (a scenario's by
scenario.load, an SSP package's by ``check_package``).
"""
from __future__ import annotations

import ctypes
import dataclasses
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

from scara_cosim.cosim import loop as loop_mod
from scara_cosim.cosim.classify import Q_BOUND, S_BOUND
from scara_cosim.cosim.master import RunInfo, open_file
from scara_cosim.errors import UserError
from scara_cosim.interop import ssp
from scara_cosim.interop.libcosim_observer import Samples as _Samples, last_error as _last_error
from scara_cosim.interop.libcosim_package import PACKAGE_FMI, check_package as check_package, package_refusal
from scara_cosim.system import ours
from scara_cosim.system.model import System

WIRINGS = ("ssp", "manual", "package")
# Plant steps per libcosim call between reads of the observer.  Measured on thesis-fig13
# (2000 steps): 1 -> +37 % wall time, 8 -> +6 %, 64 and 1024 -> +1 % against one call.
# The sink sees the rows (and can stop a diverging run) only after the call, and a diverging
# plant gets expensive to integrate, so once a row of the last call came within NEAR of a
# divergence bound (classify.Q_BOUND, S_BOUND) the engine steps one plant step at a time: it
# then stops after the same step as the fmpy master (thesis-fig25: 5.2 s -> 0.6 s wall).
CHUNK = 16
NEAR = 0.1
_REAL, _INTEGER = 0, 1           # cosim_variable_type


def available() -> Optional[str]:
    """None when libcosimpy can be used here, else why not (one line)."""
    try:
        from libcosimpy._internal import libcosimc
        libcosimc()
    except Exception as exc:  # ImportError, OSError (no libcosimc for this platform)
        return f"libcosimpy is not usable here ({type(exc).__name__}: {exc}); install it with " \
               f"'pip install libcosimpy' (Linux x86_64 and Windows only)"
    return None


_LOG_LEVEL_SET = False


def _require() -> None:
    """UserError unless libcosimpy works; the first call sets libcosim's log level to warnings."""
    global _LOG_LEVEL_SET
    why = available()
    if why:
        raise UserError(why)
    if not _LOG_LEVEL_SET:
        set_log_level("warning")
        _LOG_LEVEL_SET = True


class _Version(ctypes.Structure):
    _fields_ = [("major", ctypes.c_int), ("minor", ctypes.c_int), ("patch", ctypes.c_int)]


def versions() -> Dict[str, str]:
    """libcosim's and libcosimpy's versions."""
    from importlib import metadata

    from libcosimpy._internal import libcosimc

    fn = libcosimc().cosim_libcosim_version
    fn.restype = _Version
    v = fn()
    try:
        py = metadata.version("libcosimpy")
    except metadata.PackageNotFoundError:
        py = "unknown"
    return {"libcosim": f"{v.major}.{v.minor}.{v.patch}", "libcosimpy": py}


def set_log_level(level: str = "warning") -> None:
    """libcosim's console log level (process-wide): trace, debug, info, warning, error, fatal."""
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    log_output_level(CosimLogLevel[level.upper()])



@dataclass
class Execution:
    """A libcosim execution of a system's components, ready to run."""

    execution: Any
    slaves: Dict[str, int]                           # component name -> slave index
    variables: Dict[str, Dict[str, int]]             # component name -> variable name -> value reference
    wiring: str
    keep: List[Any] = dataclasses.field(default_factory=list)   # objects that must outlive the execution

    def close(self) -> None:
        """Destroy the execution (frees the FMU instances and unloads them)."""
        self.keep.clear()
        self.execution = None


def _variables(execution: Any, index: int) -> Dict[str, int]:
    return {v.name.decode(): int(v.reference) for v in execution.slave_variables(index)}


def open_ssp(path: Path, names: Optional[List[str]] = None, step: Optional[int] = None) -> Execution:
    """A libcosim execution of an SSP package (its parameter values checked first: ``check_package``);
    ``names``: the components to find (default: plant and controller, and a disturbance if it has one);
    ``step``: the base step [ns] for a package that names no osp:FixedStepAlgorithm."""
    _require()
    from libcosimpy.CosimExecution import CosimExecution

    path = Path(path)
    if not path.exists():
        raise UserError(f"SSP package {path} does not exist")
    if path.is_file() and path.suffix.lower() == ".ssp":
        check_package(path)
    try:
        execution = (CosimExecution.from_ssp_file(str(path)) if step is None else
                     CosimExecution.from_ssp_file(str(path), step_size=int(step)))
    except AssertionError:
        raise UserError(f"libcosim cannot load the SSP package {path}: {_last_error()}") from None
    slaves, variables = {}, {}
    for name in names or ["plant", "controller", "disturbance"]:
        i = execution.slave_index_from_instance_name(name)
        if i is None:
            if names is None and name == "disturbance":
                continue
            raise UserError(f"SSP package {path} has no component named {name!r}")
        slaves[name], variables[name] = i, _variables(execution, i)
    return Execution(execution, slaves, variables, "ssp")


def wire_by_hand(system: System) -> Execution:
    """The libcosim execution of ``system`` built with add_local_slave, connect_real_variables and the
    initial values of every component's values: its components must all step alike (libcosimc 0.11 sets
    no per-FMU step size) and its connections copy values as they are."""
    _require()
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave

    t = ssp.timing(system)
    uneven = [c for c in system.components if t.every(c) != 1]
    if uneven:
        steps = " and ".join(f"{c.name} takes {c.steps} step{'s' if c.steps != 1 else ''} per period"
                             for c in uneven)
        raise UserError(f"{steps} and the fastest component {t.substeps}: the hand-wired libcosim system steps every "
                        f"FMU with one step (libcosimc 0.11 sets no per-FMU step size); use the SSP wiring, or "
                        f"experiment.plant_substeps = 1")
    transformed = [k for k in system.links if not k.identity]
    if transformed:
        k = transformed[0]
        raise UserError(f"connection {k.dst}.{k.dst_var} = {k.factor!r} * {k.src}.{k.src_var} + {k.offset!r}: the "
                        f"hand-wired libcosim system copies values as they are; use the SSP wiring")
    execution = CosimExecution.from_step_size(t.base_ns)
    keep: List[Any] = []
    slaves, variables = {}, {}
    for c in system.components:
        slave = CosimLocalSlave(str(c.fmu), c.name)
        keep.append(slave)
        i = execution.add_local_slave(slave)
        if i < 0:
            raise UserError(f"libcosim cannot load the FMU {c.fmu}: {_last_error()}")
        slaves[c.name], variables[c.name] = i, _variables(execution, i)
    ex = Execution(execution, slaves, variables, "manual", keep)
    for k in system.links:
        if execution.connect_real_variables(slaves[k.src], variables[k.src][k.src_var], slaves[k.dst],
                                            variables[k.dst][k.dst_var]) != 0:
            raise RuntimeError(f"libcosim: cannot connect {k.src}.{k.src_var} -> {k.dst}.{k.dst_var}: {_last_error()}")
    for c in system.components:
        for name, value in c.values.items():
            var = c.info.variables.get(name)
            if var is None:
                continue
            vr, i = variables[c.name][name], slaves[c.name]
            if var.type == "Real":
                ok = execution.real_initial_value(i, vr, float(value))
            elif var.type in ("Integer", "Enumeration"):
                ok = execution.integer_initial_value(i, vr, int(value))
            elif var.type == "Boolean":
                ok = execution.boolean_initial_value(i, vr, bool(value))
            else:
                continue
            if not ok:
                raise RuntimeError(f"libcosim: cannot set {c.name}.{name} = {value!r}: {_last_error()}")
    return ex


def from_package(system: System) -> Execution:
    """The libcosim execution of the package a system was read from, with the values given on top of it."""
    run = system.source
    why = package_refusal(system)
    if why:
        raise UserError(why)
    ex = open_ssp(Path(run.path), [c.name for c in system.components], run.libcosim_step())
    execution = ex.execution
    for comp, values in run.options.values.items():
        c = system.component(comp)
        for name, value in values.items():
            var, i = c.info.variables[name], ex.slaves[comp]
            vr = ex.variables[comp][name]
            ok = (execution.real_initial_value(i, vr, float(value)) if var.type == "Real" else
                  execution.integer_initial_value(i, vr, int(value)) if var.type in ("Integer", "Enumeration") else
                  execution.boolean_initial_value(i, vr, bool(value)) if var.type == "Boolean" else True)
            if not ok:
                raise RuntimeError(f"libcosim: cannot set {comp}.{name} = {value!r}: {_last_error()}")
    return ex


def record(ex: Execution, system: System, timing: ssp.Timing, sink: Callable[[float, Any], bool],
           progress: Optional[Callable[[float], None]] = None, chunk: int = CHUNK) -> RunInfo:
    """Run the execution to the stop time and feed ``sink(t, row)`` one row per step of the fastest
    components (t = n Ts / M, n = 0 .. N; the last row at n_samples Ts), the columns of ``system`` as
    libcosim observed them (a slower component's held between its steps).  Returns how the run ended."""
    execution = ex.execution
    n_steps = timing.n_steps
    h = system.period / timing.substeps
    stop = timing.n_samples * system.period
    buf = chunk + 2
    obs = _Samples(execution, buf)
    last = _last_values(execution)
    row = (ctypes.c_double * max(1, len(system.columns)))()
    for i, col in enumerate(system.columns):
        if col.kind == "constant":
            row[i] = col.value
    fill = loop_mod.computed_function(system)
    watched = []                         # (column, slave, vr, base steps per component step)
    for i, col in enumerate(system.columns):
        if col.kind == "output":
            comp = system.component(str(col.component))
            slave, vr = ex.slaves[comp.name], ex.variables[comp.name][str(col.variable)]
            obs.watch(slave, vr, _REAL)
            watched.append((i, slave, vr, timing.every(comp)))
    bufs = [(ctypes.c_double * buf)() for _ in watched]
    near_cols = _near_columns(system)
    state: Dict[str, Any] = {"next": 0, "near": 0.0}        # the next step to deliver, how near a bound

    def deliver(upto: int) -> Tuple[bool, float]:
        """Hand steps next .. upto to the sink: (True, t), or (False, t) when it asked to stop."""
        samples = obs    # noqa: F821 - deleted only by the finally below, after the last call of deliver
        t = state["next"] * h
        state["near"] = 0.0
        while state["next"] <= upto:
            first_row = state["next"]
            count = min(upto - first_row + 1, buf)
            firsts = []
            for (col, slave, vr, every), data in zip(watched, bufs):
                first = first_row - first_row % every
                need = (first_row + count - 1) // every - first // every + 1
                got = samples.reals(slave, vr, first, data)
                if got < need or samples.steps[0] != first:
                    raise RuntimeError(f"libcosim observer: {system.columns[col].name} samples from step {first} "
                                       f"missing (got {got} of {need})")
                firsts.append(first)
            for j in range(count):
                step = first_row + j
                for k, ((col, _, _, every), data) in enumerate(zip(watched, bufs)):
                    row[col] = data[step // every - firsts[k] // every]
                for col, bound in near_cols:
                    state["near"] = max(state["near"], abs(row[col]) / bound)
                t = stop if step == n_steps else step * h
                if fill is not None:
                    fill(t, row)
                if not sink(t, row):
                    state["next"] = step + 1
                    return False, t
            state["next"] += count
        return True, t

    done = 0
    every_p = max(1, n_steps // 200)
    try:
        while done < n_steps:
            k = min(chunk if state["near"] < NEAR else 1, n_steps - done)
            if not execution.step(k):
                msg = _last_error().strip()
                reached = min(int(execution.status().current_time) // timing.base_ns, n_steps)
                try:
                    go, t = deliver(reached)         # what was observed before the failure
                except RuntimeError:
                    go = True
                if not go:                           # the sink stopped the run (divergence) earlier
                    return RunInfo(False, "stopped", t, "", _n_deriv(last, ex, system), [])
                t_fail = reached * h
                return RunInfo(False, "fmu_error", t_fail, f"stepping failed after t = {t_fail:.6g} s: "
                               f"libcosim: {msg}", _n_deriv(last, ex, system), [], call="libcosim step")
            before, done = done, done + k
            go, t = deliver(done)
            if not go:
                return RunInfo(False, "stopped", t, "", _n_deriv(last, ex, system), [])
            if progress is not None and done // every_p != before // every_p:
                progress(done * h)
        return RunInfo(True, "completed", stop, "", _n_deriv(last, ex, system), [])
    finally:
        del obs, last    # the execution holds its own references to the observers


def _near_columns(system: System) -> List[Tuple[int, float]]:
    """(column, bound) of the signals a run stops at (the angles' Q_BOUND, s's S_BOUND): near one of them the
    engine steps one step at a time, to stop after the same step as our master."""
    out = []
    index = {(c.component, c.variable): i for i, c in enumerate(system.columns) if c.kind == "output"}
    for sig in system.outcome.tracked:
        if (sig.component, sig.variable) in index and sig.factor == 1.0:
            out.append((index[(sig.component, sig.variable)], Q_BOUND))
    for sig in system.outcome.sliding:
        if (sig.component, sig.variable) in index:
            out.append((index[(sig.component, sig.variable)], S_BOUND))
    return out


def _last_values(execution: Any) -> Any:
    from libcosimpy.CosimObserver import CosimObserver
    obs = CosimObserver.create_last_value()
    execution.add_observer(obs)
    return obs


def _n_deriv(last: Any, ex: Execution, system: System) -> int:
    for c in system.components:
        count = ours.counter(c.info.model_name) if c.ours else None
        if count is not None:
            try:
                return int(last.last_integer_values(ex.slaves[c.name], [ex.variables[c.name][count]])[0])
            except Exception:
                return 0
    return 0


def as_jacobi(sc: Any) -> Any:
    """A copy of the scenario ``sc`` with master.algorithm = "jacobi": what libcosim's fixed-step algorithm does."""
    if isinstance(sc, System):
        return dataclasses.replace(sc, algorithm="jacobi")
    return dataclasses.replace(sc, experiment=dict(sc.experiment), master={**sc.master, "algorithm": "jacobi"},
                               plant=dict(sc.plant), controller=dict(sc.controller), warnings=list(sc.warnings),
                               disturbance=None if sc.disturbance is None else dict(sc.disturbance))


def as_run(system: System, echo: Callable[[str], None]) -> System:
    """``system`` as libcosim runs it: Jacobi (a warning where Gauss-Seidel would pass a torque at once), on
    the fixed-step grid of a fractional delay (a note); scenario.toml records both."""
    ctrl = system.by_role("controller")
    plant = system.by_role("plant")
    feeds = ctrl is not None and plant is not None and ours.feeds_through(
        ctrl.info, ctrl.values, [k.src_var for k in system.links if k.dst == plant.name and k.src == ctrl.name])
    if system.algorithm != "jacobi" and feeds:
        echo(f"warning: master.algorithm = {system.algorithm!r}: libcosim's fixed-step master is Jacobi-style, so "
             f"with controller.computation_delay = false each torque reaches the plant one sample late (as with "
             f"master.algorithm = \"jacobi\"); scenario.toml records \"jacobi\"")
    fixed = ssp.fixed_step_system(system)
    if fixed is not system:
        M = ssp.fixed_substeps(system)
        d = next(c.delay for c in system.components if 0.0 < c.delay < 1.0)
        echo(f"note: controller.delay_fraction = {d!r}: libcosim steps every FMU Ts / {M} so that t_k + d Ts is a "
             f"communication point; the run is the scenario with experiment.plant_substeps = {M} "
             f"(recorded in scenario.toml)")
    out = as_jacobi(fixed)
    if out.source is not None and hasattr(out.source, "experiment"):         # a Scenario (not a package's run)
        out = dataclasses.replace(out, source=as_jacobi(out.source))
    return out


def enumerations(system: System) -> Dict[str, List[str]]:
    """component -> its Enumeration variables.  libcosim 0.11's SSP parser aborts the process on an Enumeration
    connector or parameter (it "does not know how to handle" the type), so the package it runs leaves them
    out: they keep the FMU's start values."""
    return {c.name: [n for n, v in c.info.variables.items() if v.type == "Enumeration"] for c in system.components}


def check(system: System) -> None:
    """UserError when libcosim cannot run ``system`` here: no libcosimpy, steps not in whole nanoseconds, an FMU
    that is not FMI 2.0, a column or link of a value that is not Real, an Enumeration parameter set away from its
    start value (see ``enumerations``)."""
    _require()
    ssp.timing(system)
    if hasattr(system.source, "libcosim_step"):     # a package, which libcosim reads and wires itself
        why = package_refusal(system)
        if why:
            raise UserError(why)
        return
    for c in system.components:
        problem = ssp.fmi2_problem(c.info.path, c.info.fmi_version, c.info.model_name, "libcosim 0.11")
        if problem:              # the refusal of LibcosimMaster (ssp.require_fmi2), before anything is opened
            raise UserError(problem)
    for what, comp, var in ([("column", col.component, col.variable) for col in system.columns
                              if col.kind == "output"]
                             + [("link", k.src, k.src_var) for k in system.links]):
        v = system.component(str(comp)).info.variables.get(str(var))
        if v is not None and (v.type != "Real" or v.raw not in ("", "Real", "Float64")):
            raise UserError(f"{comp}.{var} is {v.raw or v.type} (a {what} of the system): the libcosim engine "
                            f"records and links Real values only; run with --engine fmpy")
    for name, enums in enumerations(system).items():
        c = system.component(name)
        for var in enums:
            start = c.info.variables[var].start
            if var in c.values and c.values[var] != start:
                raise UserError(f"{name}.{var} = {c.values[var]!r}: libcosim 0.11 cannot set Enumeration "
                                f"parameters (its SSP parser aborts on them); leave it at the start value "
                                f"{start!r} of {c.info.path.name}, or run with --engine fmpy")


class LibcosimMaster:
    """Co-simulates a system's components with libcosim; the interface of our master that runner.simulate
    uses.  A fresh libcosim execution is made for every run."""

    def __init__(self, system: System, wiring: str = "ssp", echo: Optional[Callable[[str], None]] = None,
                 log_level: str = "warning"):
        _require()
        if wiring not in WIRINGS:
            raise UserError(f"libcosim wiring {wiring!r} is not one of {', '.join(WIRINGS)}")
        self.files = {c.name: open_file(c) for c in system.components}
        from_a_package = hasattr(system.source, "libcosim_step")
        if wiring == "package" and not from_a_package:
            raise UserError(f"libcosim wiring 'package' runs another tool's SSP package as libcosim reads it: "
                            f"{system.name} was not read from one (use 'ssp' or 'manual')")
        self.wiring = "package" if wiring == "ssp" and from_a_package else wiring
        for f in self.files.values():
            if self.wiring != "package" or f.model_description.fmiVersion not in PACKAGE_FMI:
                ssp.require_fmi2(f, "libcosim 0.11")
        self.echo = echo if echo is not None else (lambda line: print(line, file=sys.stderr))
        set_log_level(log_level)

    @property
    def guids(self) -> Dict[str, str]:
        """Component name -> GUID of its FMU."""
        return {name: f.guid for name, f in self.files.items()}

    def execution(self, system: System, workdir: Path) -> Execution:
        """The libcosim execution of ``system`` (its SSP package written into ``workdir``)."""
        if self.wiring == "manual":
            return wire_by_hand(system)
        if self.wiring == "package":
            return from_package(system)
        package = ssp.export(system, Path(workdir) / f"{system.name}.ssp", omit=enumerations(system))
        return open_ssp(package, [c.name for c in system.components])

    def run(self, system: System, sink: Callable[[float, Any], bool],
            progress: Optional[Callable[[float], None]] = None) -> RunInfo:
        """Co-simulate ``system``: ``sink(t, row)`` gets every communication point of its fastest components."""
        timing = ssp.timing(system)
        with tempfile.TemporaryDirectory(prefix="scara_libcosim_") as tmp:
            ex = self.execution(system, Path(tmp))
            try:
                return record(ex, system, timing, sink, progress)
            finally:
                ex.close()

    def summary_keys(self) -> Dict[str, Any]:
        """What summary.json says of this engine."""
        v = versions()
        from scara_cosim.cosim.summary import versions as ours_versions
        return {"engine": {"name": "libcosim", "wiring": self.wiring, **v}, "versions": {**ours_versions(), **v}}

    def close(self) -> None:
        pass

    def __enter__(self) -> "LibcosimMaster":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
