"""libcosim (Open Simulation Platform) as a second FMI master for the same two FMUs.

libcosimpy 0.0.6 wraps libcosim/libcosimc 0.11.2.  Its fixed-step algorithm
steps every FMU from t_n to t_(n+1) with the inputs it has, then passes each
output on to the connected inputs: a Jacobi master.  With the controller's
computation_delay = false the torque computed from y(t_k) therefore reaches
the plant at t_(k+1), exactly like our Jacobi master and like
computation_delay = true in any master (docs/model.md section 5; controller/fmu.py).
The test suite (tests/interop/test_libcosim.py) pins both facts.

Two ways to build the libcosim system:

* ``wiring="ssp"`` (default): the scenario is exported as an SSP package
  (orchestrator/interop/ssp.py) and loaded with ``CosimExecution.from_ssp_file``.
  Its OSP annotations give the plant the step Ts / plant_substeps and the
  controller the step Ts (libcosim's decimation), so plant_substeps works.
* ``wiring="manual"``: ``add_local_slave``, ``connect_real_variables`` and
  the ``*_initial_value`` calls.  libcosimc 0.11 has no per-FMU step size in
  its C API, so this wiring runs plant_substeps = 1 only (UserError otherwise),
  or a fractional delay 0 < d < 1, where every FMU, the controller too, steps Ts / M
  (``ssp.fixed_substeps``; the run is ``ssp.fixed_step_scenario``: plant_substeps = M).

Time in libcosim is an integer number of nanoseconds: Ts / plant_substeps (Ts / M) must
be a whole number of nanoseconds (UserError otherwise, see ``ssp.timing``).

``LibcosimMaster`` has the interface ``runner.simulate`` uses (``run(sc,
sink, progress) -> RunInfo``, ``guids``, ``close``), so a libcosim run writes
the same result folder as an fmpy run: the values libcosim observed after
initialisation and after every step are fed, row by row, to the same
``results.ResultSink``.  Rows are the plant's communication points; the
controller columns hold the controller outputs that libcosim passed to the
plant at that point (what our Jacobi master records).  FMU log messages go to
libcosim's own log (stderr, warnings and above); summary.json's fmu_log is
empty.

libcosim 0.11.2 aborts the process (std::terminate) when an FMU returns
fmi2Fatal from fmi2ExitInitializationMode, i.e. refuses a parameter value:
every value is checked with the FMUs' own rules before libcosim sees it (the
scenario's by scenario.load, an SSP package's by ``check_package``).
"""
from __future__ import annotations

import ctypes
import dataclasses
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Optional, cast

from scara_cosim.controller import variables as controller_vars
from scara_cosim.cosim.classify import Q_BOUND, S_BOUND
from scara_cosim.cosim.master import CTRL_OUT, DIST_OUT, PLANT_OUT, RunInfo
from scara_cosim.cosim.scenario import Scenario
from scara_cosim.disturbance import variables as dist_vars
from scara_cosim.errors import UserError
from scara_cosim.fmi_runtime import spec
from scara_cosim.fmutools.fmu_files import default_paths, open_fmu
from scara_cosim.interop import ssp
from scara_cosim.interop.libcosim_observer import Samples as _Samples, last_error as _last_error
from scara_cosim.plant import variables as plant_vars

if TYPE_CHECKING:
    from scara_cosim.cosim.columns import ColumnStore

WIRINGS = ("ssp", "manual")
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
class System:
    """A libcosim execution holding the plant and the controller, ready to run."""

    execution: Any
    plant: int                          # slave indices
    controller: int
    plant_vr: Dict[str, int]            # variable name -> value reference, as libcosim reports them
    controller_vr: Dict[str, int]
    wiring: str
    keep: List[Any] = dataclasses.field(default_factory=list)   # objects that must outlive the execution
    disturbance: Optional[int] = None   # slave index of the TorqueDisturbance, if the system has one
    disturbance_vr: Dict[str, int] = dataclasses.field(default_factory=dict)

    def close(self) -> None:
        """Destroy the execution (frees the FMU instances and unloads them)."""
        self.keep.clear()
        self.execution = None


def _variables(execution, index: int) -> Dict[str, int]:
    return {v.name.decode(): int(v.reference) for v in execution.slave_variables(index)}


def check_package(path: Path) -> None:
    """UserError unless the parameter values in the SSP package at ``path`` are ones our FMUs accept.

    libcosim 0.11.2 runs fmi2ExitInitializationMode on a worker thread without catching
    the error: an FMU that refuses its parameters there (fmi2Fatal) makes libcosim call
    std::terminate, which aborts the whole process.  Checking the values first (the FMUs'
    own checks, from plant/variables.py and controller/variables.py) keeps that from
    happening for a package whose .ssd was edited by hand."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf:
            text = zf.read(ssp.SSD_NAME)
    except (zipfile.BadZipFile, KeyError, OSError) as exc:
        raise UserError(f"SSP package {path} is not an SSP archive with a {ssp.SSD_NAME} ({exc})") from None
    try:
        params = ssp.read_parameters(text)
    except Exception as exc:  # lxml.etree.XMLSyntaxError
        raise UserError(f"SSP package {path}: {ssp.SSD_NAME} is not valid XML ({exc})") from None
    tables = ((ssp.PLANT, plant_vars), (ssp.CONTROLLER, controller_vars), (ssp.DISTURBANCE, dist_vars))
    for comp, table in tables:
        if comp == ssp.DISTURBANCE and comp not in params:
            continue
        values = spec.defaults(table.TABLE)
        for name, (kind, text_value) in params.get(comp, {}).items():
            row = table.ROWS.get(name)
            if row is None or row.causality != spec.PARAMETER:
                raise UserError(f"SSP package {path}: {comp} has no parameter {name!r}")
            try:
                value = (float(text_value) if kind == "Real" else int(text_value) if kind == "Integer"
                         else {"true": True, "1": True, "false": False, "0": False}[text_value.strip()])
            except (ValueError, KeyError):
                raise UserError(f"SSP package {path}: {comp}.{name} = {text_value!r} is not a {kind} value") from None
            msg = spec.problem(comp, row, value)
            if msg:
                raise UserError(f"SSP package {path}: {msg}")
            values[name] = value
        errors, _ = table.validate(values)
        if errors:
            raise UserError(f"SSP package {path}: {errors[0]}")


def open_ssp(path: Path) -> System:
    """A libcosim execution of an SSP package written by ``scara-cosim export-ssp`` (or any
    package with components named "plant" and "controller"); its parameter values are
    checked first (``check_package``)."""
    _require()
    from libcosimpy.CosimExecution import CosimExecution

    path = Path(path)
    if not path.is_file():
        raise UserError(f"SSP package {path} does not exist")
    check_package(path)
    try:
        execution = CosimExecution.from_ssp_file(str(path))
    except AssertionError:
        raise UserError(f"libcosim cannot load the SSP package {path}: {_last_error()}") from None
    idx = {}
    for name in (ssp.PLANT, ssp.CONTROLLER):
        i = execution.slave_index_from_instance_name(name)
        if i is None:
            raise UserError(f"SSP package {path} has no component named {name!r}")
        idx[name] = i
    sysm = System(execution, idx[ssp.PLANT], idx[ssp.CONTROLLER], _variables(execution, idx[ssp.PLANT]),
                  _variables(execution, idx[ssp.CONTROLLER]), "ssp")
    i = execution.slave_index_from_instance_name(ssp.DISTURBANCE)
    if i is not None:
        sysm.disturbance, sysm.disturbance_vr = i, _variables(execution, i)
    return sysm


def wire_by_hand(plant_fmu: Path, controller_fmu: Path, sc: Scenario,
                 disturbance_fmu: Optional[Path] = None) -> System:
    """The same system as the SSP package, built with add_local_slave, connect_real_variables
    and the start values of every scenario parameter (plant_substeps = 1 only); with the
    TorqueDisturbance FMU ``disturbance_fmu`` when ``sc`` has a [disturbance] section."""
    _require()
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave

    t = ssp.timing(sc)
    if t.controller_ns != t.base_ns:          # the controller would have to step less often than the plant
        raise UserError(f"experiment.plant_substeps = {sc.experiment['plant_substeps']}: the hand-wired "
                        f"libcosim system steps both FMUs with one step (libcosimc 0.11 sets no per-FMU "
                        f"step size); use the SSP wiring, or plant_substeps = 1")
    execution = CosimExecution.from_step_size(t.base_ns)
    keep: List[Any] = []
    idx = {}
    fmus = [(ssp.PLANT, plant_fmu), (ssp.CONTROLLER, controller_fmu)]
    if sc.disturbance is not None:
        if disturbance_fmu is None:
            raise UserError(f"scenario {sc.name} has a [disturbance] section, but no TorqueDisturbance FMU was given")
        fmus.append((ssp.DISTURBANCE, disturbance_fmu))
    for name, path in fmus:
        slave = CosimLocalSlave(str(path), name)
        keep.append(slave)
        i = execution.add_local_slave(slave)
        if i < 0:
            raise UserError(f"libcosim cannot load the FMU {path}: {_last_error()}")
        idx[name] = i
    sysm = System(execution, idx[ssp.PLANT], idx[ssp.CONTROLLER], _variables(execution, idx[ssp.PLANT]),
                  _variables(execution, idx[ssp.CONTROLLER]), "manual", keep)
    if sc.disturbance is not None:
        sysm.disturbance = idx[ssp.DISTURBANCE]
        sysm.disturbance_vr = _variables(execution, sysm.disturbance)
    vrs = {ssp.PLANT: sysm.plant_vr, ssp.CONTROLLER: sysm.controller_vr, ssp.DISTURBANCE: sysm.disturbance_vr}
    for a, ca, b, cb in ssp.connections(sc):
        if execution.connect_real_variables(idx[a], vrs[a][ca], idx[b], vrs[b][cb]) != 0:
            raise RuntimeError(f"libcosim: cannot connect {a}.{ca} -> {b}.{cb}: {_last_error()}")
    for comp, values, table in ((ssp.PLANT, sc.plant, plant_vars.TABLE),
                                (ssp.CONTROLLER, sc.controller, controller_vars.TABLE),
                                (ssp.DISTURBANCE, sc.disturbance or {}, dist_vars.TABLE)):
        rows = spec.by_name(table)
        for name, value in values.items():
            kind, vr = rows[name].type, vrs[comp][name]
            if kind == spec.REAL:
                ok = execution.real_initial_value(idx[comp], vr, float(value))
            elif kind == spec.INTEGER:
                ok = execution.integer_initial_value(idx[comp], vr, int(value))
            else:
                ok = execution.boolean_initial_value(idx[comp], vr, bool(value))
            if not ok:
                raise RuntimeError(f"libcosim: cannot set {comp}.{name} = {value!r}: {_last_error()}")
    return sysm


def record(system: System, timing: ssp.Timing, Ts: float,
           sink: Callable[[float, ctypes.Array, ctypes.Array], bool],
           progress: Optional[Callable[[float], None]] = None, chunk: int = CHUNK) -> RunInfo:
    """Run ``system`` to the stop time and feed ``sink(t, y, u)`` one row per plant communication
    point (t = n Ts / plant_substeps, n = 0 .. N; the last row at n_samples Ts), with
    y = PLANT_OUT and u = CTRL_OUT values as libcosim observed them (the controller's held
    between its steps).  Returns how the run ended."""
    ex = system.execution
    m, n_steps = timing.controller_every, timing.n_steps
    h = Ts / timing.substeps
    stop = timing.n_samples * Ts
    buf = chunk + 2
    obs = _Samples(ex, buf)
    last = _last_values(ex)
    pvr = [system.plant_vr[n] for n in PLANT_OUT]
    cvr = [system.controller_vr[n] for n in CTRL_OUT]
    for vr in pvr:
        obs.watch(system.plant, vr, _REAL)
    for vr in cvr:
        obs.watch(system.controller, vr, _REAL)
    dist = cast(int, system.disturbance)     # read only for dvr's variables, which exist only with one
    dvr = [] if system.disturbance is None else [system.disturbance_vr[n] for n in DIST_OUT]
    for vr in dvr:
        obs.watch(dist, vr, _REAL)
    y = (ctypes.c_double * len(PLANT_OUT))()
    u = (ctypes.c_double * (len(CTRL_OUT) + len(DIST_OUT)))()
    pcols = [(ctypes.c_double * buf)() for _ in pvr]
    ccols = [(ctypes.c_double * buf)() for _ in cvr]
    dcols = [(ctypes.c_double * buf)() for _ in dvr]
    row = 0                          # next step number to hand to the sink
    near = 0.0                       # largest |q| / Q_BOUND, |s| / S_BOUND of the rows last delivered

    def deliver(upto: int):
        """Hand steps row .. upto to the sink: (True, t) or (False, t) when it asked to stop."""
        nonlocal row, near
        samples = obs    # noqa: F821 - deleted only by the finally below, after the last call of deliver
        near = 0.0
        t = row * h
        while row <= upto:
            count = min(upto - row + 1, buf)
            for vr, col in zip(pvr, pcols):
                n = samples.reals(system.plant, vr, row, col)
                if n < count or samples.steps[0] != row:
                    raise RuntimeError(f"libcosim observer: plant samples of steps {row}..{row + count - 1} "
                                       f"missing (got {n})")
            for vr, col in zip(dvr, dcols):    # the disturbance steps with the plant
                n = samples.reals(dist, vr, row, col)
                if n < count or samples.steps[0] != row:
                    raise RuntimeError(f"libcosim observer: disturbance samples of steps {row}..{row + count - 1} "
                                       f"missing (got {n})")
            first = row - row % m          # the controller steps (and is observed) every m plant steps
            need = (row + count - 1) // m - first // m + 1
            for vr, col in zip(cvr, ccols):
                n = samples.reals(system.controller, vr, first, col)
                if n < need or samples.steps[0] != first:
                    raise RuntimeError(f"libcosim observer: controller samples from step {first} "
                                       f"missing (got {n} of {need})")
            near = max(near, max(abs(v) for v in pcols[0][:count]) / Q_BOUND,
                       max(abs(v) for v in pcols[1][:count]) / Q_BOUND,
                       max(abs(v) for v in ccols[2][:need]) / S_BOUND,
                       max(abs(v) for v in ccols[3][:need]) / S_BOUND)
            for j in range(count):
                step = row + j
                c = step // m - first // m
                for i, col in enumerate(pcols):
                    y[i] = col[j]
                for i, col in enumerate(ccols):
                    u[i] = col[c]
                for i, col in enumerate(dcols):
                    u[len(CTRL_OUT) + i] = col[j]
                t = stop if step == n_steps else step * h
                if not sink(t, y, u):
                    row = step + 1
                    return False, t
            row += count
        return True, t

    done = 0                         # steps libcosim has taken
    every = max(1, n_steps // 200)
    try:
        while done < n_steps:
            k = min(chunk if near < NEAR else 1, n_steps - done)
            if not ex.step(k):
                msg = _last_error().strip()
                reached = min(int(ex.status().current_time) // timing.base_ns, n_steps)
                try:
                    go, t = deliver(reached)         # what was observed before the failure
                except RuntimeError:
                    go = True
                if not go:                           # the sink stopped the run (divergence) earlier
                    return RunInfo(False, "stopped", t, "", _n_deriv(last, system), [])
                t_fail = reached * h
                return RunInfo(False, "fmu_error", t_fail, f"stepping failed after t = {t_fail:.6g} s: "
                               f"libcosim: {msg}", _n_deriv(last, system), [])
            before, done = done, done + k
            go, t = deliver(done)
            if not go:
                return RunInfo(False, "stopped", t, "", _n_deriv(last, system), [])
            if progress is not None and done // every != before // every:
                progress(done * h)
        return RunInfo(True, "completed", stop, "", _n_deriv(last, system), [])
    finally:
        del obs, last    # the execution holds its own references to the observers


def _last_values(execution):
    from libcosimpy.CosimObserver import CosimObserver
    obs = CosimObserver.create_last_value()
    execution.add_observer(obs)
    return obs


def _n_deriv(last, system: System) -> int:
    try:
        return int(last.last_integer_values(system.plant, [system.plant_vr["n_deriv"]])[0])
    except Exception:
        return 0


def as_jacobi(sc: Scenario) -> Scenario:
    """A copy of ``sc`` with master.algorithm = "jacobi": what libcosim's fixed-step algorithm does."""
    return dataclasses.replace(sc, experiment=dict(sc.experiment), master={**sc.master, "algorithm": "jacobi"},
                               plant=dict(sc.plant), controller=dict(sc.controller), warnings=list(sc.warnings),
                               disturbance=None if sc.disturbance is None else dict(sc.disturbance))


class LibcosimMaster:
    """Co-simulates ScaraPlant and DsmcController with libcosim; the interface of master.Master
    that runner.simulate uses.  A fresh libcosim execution is made for every run."""

    def __init__(self, plant_fmu: Optional[Path] = None, controller_fmu: Optional[Path] = None,
                 wiring: str = "ssp", echo: Optional[Callable[[str], None]] = None,
                 log_level: str = "warning", disturbance_fmu: Optional[Path] = None):
        _require()
        if wiring not in WIRINGS:
            raise UserError(f"libcosim wiring {wiring!r} is not one of {', '.join(WIRINGS)}")
        paths = default_paths()
        self.plant_path = Path(plant_fmu or paths["ScaraPlant"])
        self.ctrl_path = Path(controller_fmu or paths["DsmcController"])
        self.plant_file = open_fmu(self.plant_path, "ScaraPlant", plant_vars.ROWS.keys())
        self.ctrl_file = open_fmu(self.ctrl_path, "DsmcController", controller_vars.ROWS.keys())
        for f in (self.plant_file, self.ctrl_file):
            ssp.require_fmi2(f, "libcosim 0.11")
        self.dist_path = Path(disturbance_fmu or (self.ctrl_path.parent / "TorqueDisturbance.fmu"))
        self.wiring = wiring
        self.echo = echo if echo is not None else (lambda line: print(line, file=sys.stderr))
        set_log_level(log_level)

    @property
    def guids(self) -> Dict[str, str]:
        return {"ScaraPlant": self.plant_file.guid, "DsmcController": self.ctrl_file.guid}

    def system(self, sc: Scenario, workdir: Path) -> System:
        """The libcosim system for ``sc`` (the SSP package is written into ``workdir``)."""
        if self.wiring == "manual":
            return wire_by_hand(self.plant_path, self.ctrl_path, sc, self.dist_path)
        package = ssp.export(sc, Path(workdir) / f"{sc.name}.ssp",
                             {"ScaraPlant": self.plant_path, "DsmcController": self.ctrl_path,
                              "TorqueDisturbance": self.dist_path})
        return open_ssp(package)

    def run(self, sc: Scenario, sink: Callable[[float, ctypes.Array, ctypes.Array], bool],
            progress: Optional[Callable[[float], None]] = None) -> RunInfo:
        """Co-simulate ``sc``: ``sink(t, y, u)`` gets every plant communication point."""
        timing = ssp.timing(sc)
        with tempfile.TemporaryDirectory(prefix="scara_libcosim_") as tmp:
            system = self.system(sc, Path(tmp))
            try:
                return record(system, timing, sc.Ts, sink, progress)
            finally:
                system.close()

    def close(self) -> None:
        pass

    def __enter__(self) -> "LibcosimMaster":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def check(sc: Scenario) -> None:
    """UserError when libcosim cannot run ``sc`` here (no libcosimpy, steps not in whole nanoseconds)."""
    _require()
    ssp.timing(sc)


def simulate(sc: Scenario, folder: Optional[Path], plant_fmu: Path, controller_fmu: Path,
             echo: Callable[[str], None], progress_bar: bool = False, wiring: str = "ssp",
             disturbance_fmu: Optional[Path] = None, store: Optional["ColumnStore"] = None) -> Dict[str, Any]:
    """``runner.simulate`` through libcosim: the same result folder, plus ``engine`` in summary.json
    (``store``: every row also kept in memory).

    The scenario is run (and written to scenario.toml) with master.algorithm = "jacobi", which is
    what libcosim does; a scenario asking for Gauss-Seidel with computation_delay = false gets a
    warning, because there the two differ (the torque arrives one sample later)."""
    from scara_cosim.cosim import results, runner

    check(sc)                            # refuse before anything is written
    from scara_cosim.controller import variables as controller_vars
    if sc.master["algorithm"] != "jacobi" and controller_vars.delay_fraction(sc.controller) == 0.0:
        echo(f"warning: master.algorithm = {sc.master['algorithm']!r}: libcosim's fixed-step master is "
             f"Jacobi-style, so with controller.computation_delay = false each torque reaches the plant "
             f"one sample late (as with master.algorithm = \"jacobi\"); scenario.toml records \"jacobi\"")
    run_sc = as_jacobi(ssp.fixed_step_scenario(sc))
    if run_sc.experiment["plant_substeps"] != sc.experiment["plant_substeps"]:
        echo(f"note: controller.delay_fraction = {sc.controller['delay_fraction']!r}: libcosim steps every FMU "
             f"Ts / {run_sc.experiment['plant_substeps']} so that t_k + d Ts is a communication point; the run is "
             f"the scenario with experiment.plant_substeps = {run_sc.experiment['plant_substeps']} "
             f"(recorded in scenario.toml)")
    with LibcosimMaster(plant_fmu, controller_fmu, wiring=wiring, echo=echo,
                        disturbance_fmu=disturbance_fmu) as master:
        summary = runner.simulate(run_sc, folder, master, progress_bar=progress_bar, store=store)
    summary["engine"] = {"name": "libcosim", "wiring": wiring, **versions()}
    summary["versions"] = {**summary.get("versions", {}), **versions()}
    if folder is not None:
        results.write_json(Path(folder) / results.SUMMARY, summary)
    return summary
