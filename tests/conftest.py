"""Shared fixtures: both FMUs built once per session, and fmpy instances of them.

``fmus`` builds ScaraPlant.fmu and DsmcController.fmu into a temporary folder
with ``fmutools.build.build_all`` and extracts each once.  ``instantiate``
makes fmpy ``FMU2Slave`` instances (loggingOn=True) whose log messages are
captured per instance, and frees them when the test ends; an instance that
returned fmi2Fatal is abandoned instead, never called again (fmu_lifetime).

Log capture: fmpy's native logger proxy formats the variadic message and calls
one Python callback (fmu_lifetime.proxied_callbacks); a single callback
structure is shared by every instance, and the messages are routed to the
instance by its (unique) instance name.
"""
from __future__ import annotations

import atexit
import ctypes
import itertools
import os
import shutil
import signal
import tempfile
from pathlib import Path
from typing import Any, Dict, List, NamedTuple, Tuple

import fmpy
import pytest

ROOT = Path(__file__).resolve().parent.parent

# matplotlib's font cache is shared by every process of the user: one written while another checkout's
# venv was being removed lists no matplotlib fonts, and every figure then logs "findfont: ... not
# found" on stderr, which the one-line-output tests see.  The suite and its children use a cache of
# their own (built once per session, in about a second).
if "MPLCONFIGDIR" not in os.environ:
    os.environ["MPLCONFIGDIR"] = tempfile.mkdtemp(prefix="scara-cosim-tests-mpl-")
    atexit.register(shutil.rmtree, os.environ["MPLCONFIGDIR"], True)

# A suite started as a background job of a non-interactive shell (`bash .ci/run &`, nohup, some CI
# runners) inherits SIGINT ignored, and so would every command the Ctrl-C tests start: they would
# wait for an interrupt that never arrives.  A Python handler here (reset to the default at exec)
# gives the children the ordinary SIGINT a user's terminal gives them.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


# Under `pytest --cov` a forked child (the process pool of a sweep, a study or reproduce) inherits
# coverage's tracer, and runs its FMU loops several times slower under it; a pool worker then leaves
# through os._exit, so what it traced is never saved.  It drops the tracer at birth: the same lines,
# untraced, and the same coverage (the lines the workers run are measured where the tests run them
# in-process).  Subprocesses (fork + exec) start clean anyway.
def _drop_inherited_tracer() -> None:
    import sys
    import threading
    sys.settrace(None)
    threading.settrace(None)  # type: ignore[arg-type]


os.register_at_fork(after_in_child=_drop_inherited_tracer)
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmu_lifetime import Watch, abandon, proxied_callbacks, retake_logger_proxy  # noqa: E402

import orch_helpers  # noqa: E402

try:
    from hypothesis import HealthCheck, settings
except ImportError:  # pragma: no cover - hypothesis is in the [test] extra
    pass
else:
    # no property test may depend on how fast the machine is: no per-example deadline (the
    # default is 200 ms) and no "generation too slow" health check (1 s), for every @settings
    # that does not say otherwise
    settings.register_profile("any-machine", deadline=None, suppress_health_check=[HealthCheck.too_slow])
    settings.load_profile("any-machine")

ROOT = Path(__file__).resolve().parent.parent

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4


class Message(NamedTuple):
    status: int
    category: str
    text: str


_ROUTES: Dict[str, List[Message]] = {}


def _logger(env, instance_name, status, category, message):
    name = instance_name.decode() if instance_name else ""
    msg = Message(int(status), category.decode() if category else "", message.decode() if message else "")
    _ROUTES.setdefault(name, []).append(msg)


# through fmpy's proxy (formatted), whose one logger pointer this shares with the foreign FMUs' tests;
# also the messages of instances made with fmpy's default callbacks, as ever
_CALLBACKS = proxied_callbacks(_logger, fallback=True)

_COUNTER = itertools.count()
_KEEP_LOADED: List[Any] = []


class BuiltFmu(NamedTuple):
    """One FMU of the session build: archive, GUID, parsed model description, extracted folder."""

    model: str
    path: Path
    guid: str
    md: Any                 # fmpy ModelDescription
    unzipdir: str
    variables: Dict[str, Any]   # name -> fmpy ScalarVariable


class Instance:
    """An fmpy FMU2Slave with access by variable name and the messages it logged."""

    def __init__(self, fmu: BuiltFmu, label: str) -> None:
        self.fmu = fmu
        self.name = f"{label}_{next(_COUNTER)}"
        self.messages: List[Message] = _ROUTES.setdefault(self.name, [])
        self.slave = FMU2Slave(guid=fmu.md.guid, unzipDirectory=fmu.unzipdir,
                               modelIdentifier=fmu.md.coSimulation.modelIdentifier,
                               instanceName=self.name)
        retake_logger_proxy()      # a run with a native FMU puts the product's dispatcher into the slot
        self.slave.instantiate(loggingOn=True, callbacks=_CALLBACKS)
        self.watch = Watch(self.slave)
        self.freed = False

    def vr(self, name: str) -> int:
        return self.fmu.variables[name].valueReference

    def set(self, **values: Any) -> None:
        """Set variables by name (Real, Integer or Boolean by the variable's type)."""
        groups: Dict[str, Tuple[List[int], List[Any]]] = {}
        for name, value in values.items():
            typ = self.fmu.variables[name].type
            refs, vals = groups.setdefault(typ, ([], []))
            refs.append(self.vr(name))
            vals.append(value)
        for typ, (refs, vals) in groups.items():
            getattr(self.slave, f"set{typ}")(refs, vals)

    def get(self, *names: str) -> List[Any]:
        """Values of the named variables, in order."""
        out = []
        for name in names:
            typ = self.fmu.variables[name].type
            out.append(getattr(self.slave, f"get{typ}")([self.vr(name)])[0])
        return out

    def get1(self, name: str) -> Any:
        return self.get(name)[0]

    def init(self, start_time: float = 0.0, **params: Any) -> None:
        """setupExperiment, enterInitializationMode, set ``params``, exitInitializationMode."""
        self.slave.setupExperiment(startTime=start_time)
        self.slave.enterInitializationMode()
        if params:
            self.set(**params)
        self.slave.exitInitializationMode()

    def step(self, t: float, h: float) -> None:
        self.slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    @property
    def fatal(self) -> bool:
        """True once a call returned fmi2Fatal (or the instance logged a fatal message)."""
        return self.watch.fatal or any(m.status == FATAL for m in self.messages)

    def free(self, terminate: bool = True) -> None:
        """Once: fmi2Terminate (unless told not to, or after fmi2Error) and fmi2FreeInstance.  After
        fmi2Fatal neither: FMI 2.0 allows no call at all, so the instance is abandoned (kept for good)."""
        if not self.freed:
            self.freed = True
            if self.fatal:
                abandon(self)
                return
            if terminate and not self.watch.error:
                try:
                    self.slave.terminate()
                except Exception:
                    pass
            self.slave.freeInstance()


def _vars(md) -> Dict[str, Any]:
    return {v.name: v for v in md.modelVariables}


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> Dict[str, BuiltFmu]:
    """Both FMUs built once into a temporary folder and extracted once: model -> BuiltFmu."""
    from scara_cosim.fmutools import pythonfmu_exit
    pythonfmu_exit.install()      # these instances bypass the master: release pythonfmu's state at exit
    built = orch_helpers.built(tmp_path_factory)        # the one build of the test process
    result = {}
    for b in built:
        md = fmpy.read_model_description(str(b.path))
        unzipdir = fmpy.extract(str(b.path), unzipdir=str(tmp_path_factory.mktemp(b.model)))
        result[b.model] = BuiltFmu(b.model, b.path, b.guid, md, unzipdir, _vars(md))
        # Keep each FMU's shared library loaded for the whole session: fmpy's freeInstance
        # unloads it (dlclose), and loading pythonfmu's library again into the same process
        # after it was unloaded crashes (segmentation fault on the next instantiate).
        lib = Path(unzipdir, "binaries", fmpy.platform, md.coSimulation.modelIdentifier + fmpy.sharedLibraryExtension)
        _KEEP_LOADED.append(ctypes.CDLL(str(lib)))
    return result


@pytest.fixture
def instantiate(fmus):
    """Factory: instantiate("ScaraPlant" | "DsmcController") -> Instance; all freed at teardown."""
    made: List[Instance] = []

    def make(model: str) -> Instance:
        inst = Instance(fmus[model], model)
        made.append(inst)
        return inst

    yield make
    for inst in reversed(made):
        inst.free()


def gauss_seidel(plant: Instance, ctrl: Instance, n: int, h: float, t0: float = 0.0,
                 record_ctrl=("tau1", "tau2", "s1", "s2", "e1", "e2", "q1_d", "q2_d"),
                 record_plant=("q1", "q2", "qd1", "qd2")):
    """n Gauss-Seidel steps (plant outputs -> controller inputs -> controller outputs -> plant inputs,
    then step both) at t = t0 + k h; one row per communication point k = 0..n-1: plant values
    read at t_k followed by controller values read at t_k (after its inputs were set)."""
    rows = []
    for k in range(n):
        t = t0 + k * h
        y = plant.get(*record_plant)
        ctrl.set(q1=y[0], q2=y[1], qd1=y[2], qd2=y[3])
        c = ctrl.get(*record_ctrl)
        tau = dict(zip(record_ctrl, c))
        plant.set(tau1=tau["tau1"], tau2=tau["tau2"])
        rows.append(tuple(y) + tuple(c))
        plant.step(t, h)
        ctrl.step(t, h)
    return rows


@pytest.fixture
def gs():
    """The Gauss-Seidel loop above, as a fixture (test modules do not import conftest)."""
    return gauss_seidel


class ReproduceRun(NamedTuple):
    """One ``scara_cosim.reproduce`` run: its table (the API's return), its folder, what it wrote on stderr."""

    table: Any
    folder: Path
    err: str


@pytest.fixture(scope="session")
def reproduce_run(tmp_path_factory) -> ReproduceRun:
    """The thesis table (15 runs of 8 s, their figures, the energy check) made once per test session,
    through the API with its progress bar on (stderr captured), for every test that checks a reproduce
    report; no test writes into its folder.  Under pytest-xdist the first worker to need it makes it in the
    session's shared temporary folder, under a lock, and the others read it there."""
    import contextlib
    import fcntl
    import io
    import os
    import pickle

    import scara_cosim

    def make(out: Path) -> ReproduceRun:
        err = io.StringIO()
        with contextlib.redirect_stderr(err):    # the project's FMUs (built when missing or stale), as the CLI
            table = scara_cosim.reproduce(out, stop_time=8.0, workers=2, progress=True)
        return ReproduceRun(table, out, err.getvalue())

    if "PYTEST_XDIST_WORKER" not in os.environ:
        return make(tmp_path_factory.mktemp("reproduce") / "report")
    shared = tmp_path_factory.getbasetemp().parent / "reproduce"       # this session's, for every worker
    shared.mkdir(exist_ok=True)
    with open(shared / "lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        made = shared / "run.pickle"
        if not made.exists():
            made.write_bytes(pickle.dumps(tuple(make(shared / "report"))))   # a tuple: this module's name is
        return ReproduceRun(*pickle.loads(made.read_bytes()))                # not importable under pytest
