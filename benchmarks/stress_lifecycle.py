"""Stress harness for FMU lifecycles: heap corruption, crashes at exit, reference-count drift.

Starts many short worker processes, up to --jobs at a time.  All of them share
one freshly built pair of FMUs and one fresh extraction cache, so the first
ones race to extract it.  Each worker runs --lifecycles lifecycles chosen at
random (seeded) from the list below, all in one process, and then exits.
With --exit mixed it exits with every instance freed or with instances still
alive, half and half.  The parent counts the runs, the lifecycles, and the
failures by signal or exit code, plus what they printed (glibc's heap
messages, valgrind's invalid accesses).

Lifecycles (both FMUs; ``--ops`` picks a subset):
  run            Master.run of 0.2 s of the scenario's system (the master is reused: fmi2Reset between runs)
  reset          instantiate, initialise, step, fmi2Reset, initialise, step, free
  refuse_set     a NaN input (refused in fmi2SetReal: fmi2Fatal), then free
  refuse_step    a doStep that raises inside the FMU (fmi2Fatal), then free
  refuse_init    a parameter refused at exitInitializationMode (fmi2Fatal), then free
  refuse_reset   a refusal, fmi2Reset, initialise and step again, then free
  refuse_many    3 to 5 refusals of different kinds on one instance, then free
  abandon        a refusal, and the instance is never freed (what the master does after fmi2Fatal)
  interrupt      a KeyboardInterrupt raised inside doStep (through sys.settrace), then free
  raw            fmpy's FMU2Slave used directly (no orchestrator code), then free
  simulate_fmu   fmpy.simulate_fmu of the plant for 0.1 s (another host)
  libcosim       a 0.2 s run with libcosim (a C++ host, which deletes its unpacked
                 copy of the FMUs while they stay loaded); a plain run instead
                 when libcosimpy is not installed
  second_build   build the FMUs again in this process, load that second set of
                 binaries from another cache beside the first, run one lifecycle
                 on each with both alive, keep or free them
  pyrefuse       a refusal raised in plain Python, with no pythonfmu binary
                 involved (the FMU class called directly, as at build time)
A gc.collect() comes after about every third lifecycle.

After each lifecycle the worker checks the reference counts of the two FMU
classes.  Each live instance accounts for two references: pythonfmu's pClass_
and the instance's own type pointer.  A count that is lower than the live
instances explain is an over-release, exit code 3.  A count that is higher is
a leak, which is reported but is not a failure.

Variants (``--variants``): plain; dev (python -X dev); pymalloc-debug
(PYTHONMALLOC=debug); malloc-check (MALLOC_CHECK_=3 with glibc's
libc_malloc_debug.so.0 preloaded, which glibc 2.34 and later need);
perturb (MALLOC_PERTURB_); tcache-off (GLIBC_TUNABLES=glibc.malloc.tcache_count=0);
valgrind (memcheck, PYTHONMALLOC=malloc; ``--valgrind-runs`` of them,
needs valgrind).  Every run gets its own PYTHONHASHSEED.

Amplifiers (``--amplify``).  They make an exit-time write into freed memory
show as SIGABRT every time instead of now and then.  Each is harmless to a
heap that is not corrupted:
  groom            before loading any FMU the worker leaves holes of 128 bytes
                   between live blocks (ctypes malloc/free), so that a small
                   block freed at exit stays a separate free chunk instead of
                   merging with its neighbours
  late-heap-probe  a small preloaded library (compiled with gcc or cc) that
                   makes ordinary malloc/free calls after all library
                   destructors have run, as some libraries' exit code does;
                   glibc checks its free lists then

    .venv/bin/python benchmarks/stress_lifecycle.py [--runs N] [--jobs J] [--lifecycles K]
        [--variants plain,dev,...] [--valgrind-runs N] [--amplify] [--ops a,b,...]
        [--exit mixed|freed|alive] [--src DIR] [--seed S] [--keep-logs DIR] [--quick]

--src DIR runs the workers on another checkout of the project, for example the
code before a fix (``git archive COMMIT | tar -x -C DIR``).  The FMUs are built
from that checkout.  The exit status is 0 when every run was clean, and 1
otherwise.  --quick is a small smoke run (2 variants, 2 runs each, 4
lifecycles): it shows that the harness works, and says nothing about rates.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

ROOT = Path(__file__).resolve().parent.parent
RESULT_TAG = "STRESS-RESULT "
ALL_OPS = ("run", "reset", "refuse_set", "refuse_step", "refuse_init", "refuse_reset", "refuse_many",
           "abandon", "interrupt", "raw", "simulate_fmu", "libcosim", "second_build", "pyrefuse")
VARIANTS = ("plain", "dev", "pymalloc-debug", "malloc-check", "perturb", "tcache-off")
MALLOC_DEBUG_LIB = "/usr/lib/x86_64-linux-gnu/libc_malloc_debug.so.0"
EXIT_REFCOUNT = 3
# What a crashed or corrupted run prints (glibc, CPython, valgrind).
SIGNATURES = (
    ("free(): corrupted unsorted chunks", r"free\(\): corrupted unsorted chunks"),
    ("malloc(): unsorted double linked list corrupted", r"malloc\(\): unsorted double linked list corrupted"),
    ("other glibc heap error",
     r"(?:free|malloc|realloc|corrupted|double free)[^\n]*(?:corrupt|invalid|double free)"),
    ("Fatal Python error", r"Fatal Python error"),
    ("Segmentation fault", r"Segmentation fault"),
)
VALGRIND_ERRORS = re.compile(r"^==\d+== (Invalid (?:read|write|free\(\))|Mismatched free|"
                             r"Source and destination overlap)", re.M)
# valgrind 3.19 on Debian 12 reports ld.so's strncmp in is_dst (reading an RPATH) as invalid: not ours.
_VALGRIND_SUPPRESSIONS = """
{
   ld.so is_dst strncmp over-read (glibc/valgrind false positive)
   Memcheck:Addr8
   fun:strncmp
   fun:is_dst
}
"""
_PROBE_C = r"""
#include <stdlib.h>
extern int __cxa_atexit(void (*fn)(void *), void *arg, void *dso);
static void *early;
/* Ordinary heap use after every library destructor has run: registered before the
   dynamic loader's own exit handler (_dl_fini), with no DSO, so it runs after it.
   It frees a block taken at start-up (too big for glibc's tcache, so it goes to the
   unsorted bin) and then allocates and frees blocks of common sizes. */
static void late_heap_use(void *unused) {
    static void *p[8192];
    (void)unused;
    free(early);
    for (int i = 0; i < 8192; i++) p[i] = malloc(128);
    for (int i = 0; i < 8192; i++) free(p[i]);
    for (int i = 0; i < 64; i++) p[i] = malloc(16 * (i + 1));
    for (int i = 0; i < 64; i++) free(p[i]);
}
__attribute__((constructor)) static void install(void) {
    early = malloc(4000);
    __cxa_atexit(late_heap_use, NULL, NULL);
}
"""


# ----------------------------------------------------------------------------- worker

def _groom_heap() -> None:
    """Leave 128-byte holes between live heap blocks (kept for the life of the process)."""
    import ctypes
    libc = ctypes.CDLL(None)
    libc.malloc.restype = ctypes.c_void_p
    libc.malloc.argtypes = [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    blocks = [libc.malloc(128) for _ in range(4000)]
    for p in blocks[::2]:
        libc.free(p)
    _groom_heap.kept = blocks[1::2]          # never freed


def _old_layout(src: Path) -> bool:
    """True for a checkout from before the scara_cosim package (orchestrator/, plant/, controller/ as top-level
    packages, imported through PYTHONPATH); False for today's layout, whose code is the installed scara_cosim."""
    return not (src / "orchestrator" / "cosim").is_dir()


def _module(name: str) -> Any:
    """Module ``name`` (today's dotted path below scara_cosim) from the layout the workers were started for."""
    import importlib
    if os.environ.get("STRESS_OLD_LAYOUT") == "1":
        old = {"cosim.master": "orchestrator.master", "cosim.scenario": "orchestrator.scenario",
               "fmutools.fmu_files": "orchestrator.fmu_files", "fmutools.build": "orchestrator.build",
               "interop.libcosim_engine": "orchestrator.libcosim_engine",
               "plant.variables": "plant.variables", "controller.variables": "controller.variables"}
        return importlib.import_module(old[name])
    return importlib.import_module("scara_cosim." + name)


def _scenario_module() -> Any:
    """The scenario module of the layout: system/scenario.py, else (before the one master) cosim/scenario.py."""
    try:
        return _module("system.scenario")
    except (ImportError, KeyError):
        return _module("cosim.scenario")


class _Worker:
    """The lifecycles of one worker process, and the reference-count books."""

    def __init__(self, args: argparse.Namespace) -> None:
        cv, pv = _module("controller.variables"), _module("plant.variables")
        fmu_files, master, scenario = _module("fmutools.fmu_files"), _module("cosim.master"), _scenario_module()

        self.args = args
        self.rng = random.Random(args.seed)
        self.master_mod = master
        self.fmu_files = fmu_files
        self.rows = {"ScaraPlant": pv.ROWS, "DsmcController": cv.ROWS}
        fmus = Path(args.fmus)
        self.files = {m: fmu_files.open_fmu(fmus / f"{m}.fmu", m, self.rows[m].keys()) for m in self.rows}
        self.scenario = scenario.load(None, sets=["experiment.stop_time=0.2"])
        self.system = None           # the one master's (system/ of the layout): the scenario's system, FMUs filled
        try:
            from_scenario = _module("system.from_scenario").from_scenario
        except (ImportError, KeyError):                  # a layout before the one master
            from_scenario = None
        if from_scenario is not None:
            self.system = from_scenario(self.scenario).with_fmus({m: f.path for m, f in self.files.items()})
        self.master = None           # one Master, reused (fmi2Reset between runs)
        self.kept: List[Any] = []    # instances left alive (second builds kept)
        self.abandoned: List[Any] = []
        self.live: Counter = Counter()   # model -> pythonfmu instances alive (not freed)
        self.base: Dict[int, int] = {}
        self.classes: List[Tuple[Any, str]] = []   # every FMU class seen, with its model
        self.extra: Counter = Counter()   # model -> Python instances beyond the live ones (leaked, negative)
        self.ops: Counter = Counter()
        self.fatal_seen: Counter = Counter()
        self.anomalies: List[Dict[str, Any]] = []
        self.leaks: List[Dict[str, Any]] = []
        self.second = None           # the second build's FmuFiles
        self.counter = 0

    # -- helpers -------------------------------------------------------------
    def _slave(self, model: str, files=None):
        self.counter += 1
        inst = self.master_mod._Slave((files or self.files)[model], f"{model}_{self.counter}", None)
        self.live[model] += 1
        return inst

    def _free(self, model: str, inst) -> None:
        inst.slave.freeInstance()
        if isinstance(getattr(type(inst), "alive", None), property):     # an instance that keeps its FMI state
            inst.state = getattr(sys.modules[type(inst).__module__], "FREED", "freed")
        else:
            inst.alive = False
        self.live[model] -= 1

    def _init(self, inst, **params) -> None:
        s = inst.slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        for name, value in params.items():
            s.setReal([inst.fmu.vr(name)], [float(value)])
        s.exitInitializationMode()

    def _steps(self, inst, n: int, h: float = 0.01) -> None:
        for k in range(n):
            inst.slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)

    def _expect_fatal(self, what: str, call) -> None:
        from fmpy.fmi1 import FMICallException
        try:
            call()
        except FMICallException as exc:
            if getattr(exc, "status", 4) != 4 and "fatal" not in str(exc).lower():
                raise RuntimeError(f"{what}: expected fmi2Fatal, got {exc}") from None
            self.fatal_seen[what] += 1
            return
        raise RuntimeError(f"{what}: the FMU did not refuse")

    def _refusals(self, model: str, inst) -> List[Tuple[str, Any]]:
        vr = inst.fmu.vr
        if model == "ScaraPlant":
            return [
                ("plant NaN input", lambda: inst.slave.setReal([vr("tau1")], [math.nan])),
                ("plant fixed parameter", lambda: inst.slave.setReal([vr("J1")], [1.0])),
                ("plant wrong value reference", lambda: inst.slave.getReal([99999])),
                ("plant doStep exception", lambda: (inst.slave.setReal([vr("tau1")], [1.0]),
                                                    inst.slave.doStep(0.0, 1e300))),
            ]
        return [
            ("controller NaN input", lambda: inst.slave.setReal([vr("q1")], [math.nan])),
            ("controller fixed parameter", lambda: inst.slave.setReal([vr("lambda")], [3.0])),
            ("controller wrong value reference", lambda: inst.slave.getReal([12345])),
        ]

    def _fmu_classes(self) -> Dict[str, Any]:
        """The FMU classes now in sys.modules (a build in this process replaces them), by model."""
        found = {}
        for name, mod in list(sys.modules.items()):
            if name.startswith(("scara_plant_fmu_", "scara_controller_fmu_")):
                for model in self.rows:
                    cls = getattr(mod, model, None)
                    if isinstance(cls, type):
                        found[model] = cls
        return found

    def check_books(self, op: str) -> None:
        """Compare the reference counts with the instances that are alive.

        Every Python instance of an FMU class holds its class once, and so
        does pythonfmu's pClass_ for each live instance.  A build in this
        process replaces the modules in sys.modules, so every class ever
        seen is checked.  An over-release shows as fewer class references
        than 2 per instance, or as fewer Python instances than this worker
        has alive, which means one was freed while still in use."""
        import gc
        gc.collect()
        for model, cls in self._fmu_classes().items():
            if all(c is not cls for c, _ in self.classes):
                self.classes.append((cls, model))
        n_py: Counter = Counter()
        index = {id(c): c for c, _ in self.classes}
        for obj in gc.get_objects():
            c = index.get(id(type(obj)))
            if c is not None and type(obj) is c:
                n_py[id(c)] += 1
        per_model: Counter = Counter()
        for cls, model in self.classes:
            per_model[model] += n_py[id(cls)]
            spare = sys.getrefcount(cls) - 2 * n_py[id(cls)]
            if id(cls) not in self.base:
                self.base[id(cls)] = spare
                continue
            delta = spare - self.base[id(cls)]
            if delta:
                (self.anomalies if delta < 0 else self.leaks).append(
                    {"op": op, "model": model, "what": "class references", "delta": delta})
                self.base[id(cls)] = spare
        for model in self.rows:
            missing = self.live[model] - per_model[model]
            if missing > 0:
                self.anomalies.append({"op": op, "model": model, "what": "instances freed while alive",
                                       "delta": -missing})
                self.live[model] -= missing           # report each one once
            elif missing < self.extra[model]:
                self.leaks.append({"op": op, "model": model, "what": "instances kept alive",
                                   "delta": self.extra[model] - missing})
                self.extra[model] = missing

    # -- lifecycles ----------------------------------------------------------
    def op_run(self) -> None:
        if self.master is None or self.rng.random() < 0.2:
            if self.master is not None:
                self.master.close()
                self.live.subtract({"ScaraPlant": 1, "DsmcController": 1})
            if self.system is not None:
                self.master = self.master_mod.Master(self.system, echo=lambda line: None)
            else:
                self.master = self.master_mod.Master(self.files["ScaraPlant"].path,
                                                     self.files["DsmcController"].path, echo=lambda line: None)
            self.live.update({"ScaraPlant": 1, "DsmcController": 1})
        if self.system is not None:
            info = self.master.run(self.system, lambda t, row: True)
        else:
            info = self.master.run(self.scenario, lambda t, y, u: True)
        if not info.completed:
            raise RuntimeError(f"run did not complete: {info.message}")

    def op_reset(self) -> None:
        for model in self._models():
            inst = self._slave(model)
            self._init(inst)
            self._steps(inst, 3)
            inst.slave.reset()
            self._init(inst)
            self._steps(inst, 3)
            inst.slave.terminate()
            self._free(model, inst)

    def _models(self) -> List[str]:
        return self.rng.sample(list(self.rows), k=self.rng.choice((1, 2)))

    def _one_refusal(self, model: str, inst) -> None:
        what, call = self.rng.choice(self._refusals(model, inst))
        self._expect_fatal(what, call)

    def op_refuse_set(self) -> None:
        for model in self._models():
            inst = self._slave(model)
            self._init(inst)
            name = "tau2" if model == "ScaraPlant" else "qd1"
            self._expect_fatal(f"{model} NaN input",
                               lambda inst=inst, name=name: inst.slave.setReal([inst.fmu.vr(name)], [math.nan]))
            self._free(model, inst)

    def op_refuse_step(self) -> None:
        inst = self._slave("ScaraPlant")
        self._init(inst, tau1=1.0)
        self._expect_fatal("plant doStep exception", lambda: inst.slave.doStep(0.0, 1e300))
        self._free("ScaraPlant", inst)

    def op_refuse_init(self) -> None:
        for model in self._models():
            inst = self._slave(model)
            s = inst.slave
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            bad = ("J1", -1.0) if model == "ScaraPlant" else ("alpha", 2.0)
            s.setReal([inst.fmu.vr(bad[0])], [bad[1]])
            self._expect_fatal(f"{model} parameter at exitInitializationMode", s.exitInitializationMode)
            self._free(model, inst)

    def op_refuse_reset(self) -> None:
        for model in self._models():
            inst = self._slave(model)
            self._init(inst)
            self._one_refusal(model, inst)
            inst.slave.reset()
            self._init(inst)
            self._steps(inst, 3)
            self._free(model, inst)

    def op_refuse_many(self) -> None:
        for model in self._models():
            inst = self._slave(model)
            self._init(inst)
            for _ in range(self.rng.randint(3, 5)):
                self._one_refusal(model, inst)
            self._free(model, inst)

    def op_abandon(self) -> None:
        model = self.rng.choice(list(self.rows))
        inst = self._slave(model)
        self._init(inst)
        self._one_refusal(model, inst)
        self.abandoned.append((model, inst))      # never freed, like master._Slave.abandon

    def op_interrupt(self) -> None:
        inst = self._slave("ScaraPlant")
        self._init(inst)

        # The interrupt is raised at the first statement of the plant's do_step body (a line event),
        # not at its call event: the FMU's do_step guards its own body (the FMU-call speed-up removed the wrapper
        # frame), and an exception before any of its bytecode ran is outside every entry point.
        def in_body(frame, event, arg):
            if event == "line" and frame.f_lineno >= frame.f_code.co_firstlineno + 2:
                sys.settrace(None)
                frame.f_trace = None
                raise KeyboardInterrupt("stress harness: interrupt inside doStep")
            return in_body

        def tracer(frame, event, arg):
            code = frame.f_code
            if event == "call" and code.co_name == "do_step" and "scara_plant_fmu_" in code.co_filename:
                return in_body
            return None

        sys.settrace(tracer)
        try:
            self._expect_fatal("plant KeyboardInterrupt in doStep", lambda: inst.slave.doStep(0.0, 0.01))
        finally:
            sys.settrace(None)
        self._free("ScaraPlant", inst)

    def op_raw(self) -> None:
        from fmpy.fmi2 import FMU2Slave
        for model in self._models():
            f = self.files[model]
            self.counter += 1
            s = FMU2Slave(guid=f.guid, unzipDirectory=str(f.unzipdir),
                          modelIdentifier=f.model_description.coSimulation.modelIdentifier,
                          instanceName=f"raw_{self.counter}")
            s.instantiate()
            self.live[model] += 1
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.exitInitializationMode()
            for k in range(3):
                s.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
            s.terminate()
            s.freeInstance()
            self.live[model] -= 1

    def op_simulate_fmu(self) -> None:
        from fmpy import simulate_fmu
        f = self.files["ScaraPlant"]
        res = simulate_fmu(str(f.unzipdir), validate=False, stop_time=0.1, step_size=0.01,
                           fmi_type="CoSimulation", output=["q1"])
        if len(res) < 2:
            raise RuntimeError("simulate_fmu returned no rows")

    def op_libcosim(self) -> None:
        libcosim_engine = _module("interop.libcosim_engine")
        if libcosim_engine.available() is not None:
            self.ops["libcosim unavailable: run instead"] += 1
            return self.op_run()
        if self.system is not None:
            system = libcosim_engine.as_jacobi(self.system)
            m = libcosim_engine.LibcosimMaster(system, echo=lambda line: None)
            info = m.run(system, lambda t, row: True)
        else:
            m = libcosim_engine.LibcosimMaster(self.files["ScaraPlant"].path, self.files["DsmcController"].path,
                                               echo=lambda line: None)
            info = m.run(libcosim_engine.as_jacobi(self.scenario), lambda t, y, u: True)
        m.close()
        if not info.completed:
            raise RuntimeError(f"libcosim run did not complete: {info.message}")

    def op_second_build(self) -> None:
        build = _module("fmutools.build")
        if self.second is None:
            tmp = Path(tempfile.mkdtemp(prefix="stress-build2-"))
            build.build_all(tmp / "fmus")
            old = os.environ.get("SCARA_COSIM_CACHE")
            os.environ["SCARA_COSIM_CACHE"] = str(tmp / "cache")   # a second copy of the binaries
            try:
                self.second = {m: self.fmu_files.open_fmu(tmp / "fmus" / f"{m}.fmu", m, self.rows[m].keys())
                               for m in self.rows}
            finally:
                if old is None:
                    os.environ.pop("SCARA_COSIM_CACHE", None)
                else:
                    os.environ["SCARA_COSIM_CACHE"] = old
        pair = []
        for model in self.rows:
            for files in (self.files, self.second):
                inst = self._slave(model, files)
                self._init(inst)
                self._steps(inst, 2)
                pair.append((model, inst))
        if self.rng.random() < 0.5:
            self.kept.extend(pair)
        else:
            for model, inst in pair:
                inst.slave.terminate()
                self._free(model, inst)

    def op_pyrefuse(self) -> None:
        cls = self._fmu_classes().get("ScaraPlant")
        if cls is None:                   # load the FMU class first
            inst = self._slave("ScaraPlant")
            self._free("ScaraPlant", inst)
            cls = self._fmu_classes()["ScaraPlant"]
        slave = cls(instance_name="build-time")
        vr = next(vr for vr, v in slave.vars.items() if v.name == "tau1")
        try:
            slave.set_real([vr], [math.nan])
        except ValueError:
            self.fatal_seen["plain-Python refusal"] += 1
        else:
            raise RuntimeError("plain-Python refusal: nothing was refused")

    # -- the whole worker ----------------------------------------------------
    def run(self) -> int:
        import gc
        ops = self.args.ops
        for _ in range(self.args.lifecycles):
            op = self.rng.choice(ops)
            getattr(self, f"op_{op}")()
            self.ops[op] += 1
            if self.rng.random() < 0.33:
                gc.collect()
            self.check_books(op)
        exit_style = self.args.exit
        if exit_style == "mixed":
            exit_style = self.rng.choice(("freed", "alive"))
        if exit_style == "freed":
            if self.master is not None:
                self.master.close()
                self.live.subtract({"ScaraPlant": 1, "DsmcController": 1})
                self.master = None
            for model, inst in self.kept:
                inst.slave.terminate()
                self._free(model, inst)
            self.kept.clear()
            self.check_books("exit")
        result = {"lifecycles": sum(self.ops.values()), "ops": dict(self.ops), "exit": exit_style,
                  "fatal": sum(self.fatal_seen.values()), "anomalies": self.anomalies,
                  "leaks": self.leaks, "abandoned": len(self.abandoned)}
        print(RESULT_TAG + json.dumps(result), flush=True)
        if self.args.inject == "abort":
            os.abort()
        return EXIT_REFCOUNT if self.anomalies else 0


def worker_main(args: argparse.Namespace) -> int:
    if args.groom:
        _groom_heap()
    return _Worker(args).run()


# ----------------------------------------------------------------------------- parent

def _compile_probe(where: Path) -> Path:
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise SystemExit("stress_lifecycle: --amplify needs a C compiler (gcc or cc) for the late-heap probe")
    src = where / "late_heap_probe.c"
    src.write_text(_PROBE_C)
    lib = where / "late_heap_probe.so"
    subprocess.run([cc, "-shared", "-fPIC", "-O1", "-o", str(lib), str(src)], check=True)
    return lib


def _layout_env(src: Path) -> Dict[str, str]:
    """The environment that makes a worker import the code of checkout ``src``."""
    if _old_layout(src):
        return dict(os.environ, PYTHONPATH=str(src), STRESS_OLD_LAYOUT="1")
    if src != ROOT:
        raise SystemExit(f"stress_lifecycle: --src {src} has today's layout; its code is what is installed, "
                         "so run the harness from that checkout's own venv instead")
    env = dict(os.environ, STRESS_OLD_LAYOUT="0")
    env.pop("PYTHONPATH", None)
    return env


def _build_fmus(src: Path, out: Path) -> None:
    module = "orchestrator.build" if _old_layout(src) else "scara_cosim.fmutools.build"
    code = (f"import sys; from pathlib import Path; from {module} import build_all; "
            "build_all(Path(sys.argv[1]))")
    env = _layout_env(src)
    proc = subprocess.run([sys.executable, "-c", code, str(out)], cwd=str(src), env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"stress_lifecycle: building the FMUs from {src} failed:\n{proc.stderr[-2000:]}")


def _classify(rc: int, text: str, result: Optional[Dict[str, Any]]) -> str:
    if rc == 0 and result is not None:
        return "ok"
    if rc < 0:
        try:
            return signal.Signals(-rc).name
        except ValueError:
            return f"signal {-rc}"
    if rc == EXIT_REFCOUNT and result is not None:
        return "refcount over-release (exit 3)"
    if rc == 0:
        return "exit 0 without a result"
    return f"exit {rc}"


def _signatures(text: str) -> List[str]:
    found = []
    for label, pattern in SIGNATURES:
        if re.search(pattern, text):
            found.append(label)
            if label.startswith(("free():", "malloc():")):
                break                   # the specific glibc message, not also "other glibc heap error"
    return found


def _valgrind_errors(log: str) -> List[str]:
    """One label per invalid access valgrind reported: the kind, the first frames, and what was freed where."""
    out = []
    for m in VALGRIND_ERRORS.finditer(log):
        block = log[m.end(): m.end() + 4000]
        lines = [re.sub(r"^==\d+==\s?", "", t) for t in block.splitlines()[1:]]
        body = []
        for t in lines:
            if not t.strip() or VALGRIND_ERRORS.match("==0== " + t.strip()):
                break
            body.append(t.strip())
        frames = [re.sub(r"^(?:at|by) 0x[0-9A-F]+: ", "", t).split(" (")[0] for t in body[:3]
                  if t.startswith(("at ", "by "))]
        label = f"{m.group(1)} in {' <- '.join(frames)}"
        addr = next((t for t in body if t.startswith("Address ")), "")
        freed = re.search(r"inside a block of size (\d+) free'd", addr)
        if freed:
            i = body.index(addr)
            by = [re.sub(r"^(?:at|by) 0x[0-9A-F]+: ", "", t).split(" (")[0] for t in body[i + 1:i + 4]
                  if t.startswith(("at ", "by "))]
            label += f"; the {freed.group(1)}-byte block was freed in {' <- '.join(by)}"
        out.append(label)
    return out


def _run_one(job: Dict[str, Any]) -> Dict[str, Any]:
    t0 = time.monotonic()
    try:
        proc = subprocess.run(job["cmd"], env=job["env"], cwd=job["cwd"], capture_output=True, text=True,
                              errors="replace", timeout=job["timeout"])
        rc, text = proc.returncode, proc.stdout + proc.stderr
    except subprocess.TimeoutExpired as exc:
        rc = "timeout"
        text = "".join(x.decode("utf-8", "replace") if isinstance(x, bytes) else (x or "")
                       for x in (exc.stdout, exc.stderr))
    result = None
    for line in text.splitlines():
        if line.startswith(RESULT_TAG):
            result = json.loads(line[len(RESULT_TAG):])
    outcome = "timeout (hang)" if rc == "timeout" else _classify(rc, text, result)
    vg = []
    if job.get("vglog"):
        logs = sorted(Path(job["vglog"]).parent.glob(Path(job["vglog"]).name.replace("%p", "*")))
        vg = [e for p in logs for e in _valgrind_errors(p.read_text(errors="replace"))]
        if vg and outcome == "ok":
            outcome = "valgrind: invalid memory access"
    return {"job": job, "rc": rc, "outcome": outcome, "signatures": _signatures(text), "valgrind": vg,
            "result": result, "text": text, "seconds": time.monotonic() - t0}


def _variant_env(variant: str, rng: random.Random, probe: Optional[Path]) -> Tuple[Dict[str, str], List[str]]:
    env: Dict[str, str] = {}
    preload: List[str] = []
    pre: List[str] = []
    if variant == "dev":
        pre = ["-X", "dev"]
    elif variant == "pymalloc-debug":
        env["PYTHONMALLOC"] = "debug"
    elif variant == "malloc-check":
        env["MALLOC_CHECK_"] = "3"
        if os.path.exists(MALLOC_DEBUG_LIB):
            preload.append(MALLOC_DEBUG_LIB)
    elif variant == "perturb":
        env["MALLOC_PERTURB_"] = str(rng.randint(1, 255))
    elif variant == "tcache-off":
        env["GLIBC_TUNABLES"] = "glibc.malloc.tcache_count=0"
    elif variant == "valgrind":
        env["PYTHONMALLOC"] = "malloc"
    elif variant != "plain":
        raise SystemExit(f"stress_lifecycle: unknown variant {variant!r}; allowed: "
                         f"{', '.join(VARIANTS + ('valgrind',))}")
    if probe is not None:
        preload.append(str(probe))
    if preload:
        env["LD_PRELOAD"] = " ".join(preload)
    return env, pre


def _parse(argv: Optional[List[str]]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=50, help="worker processes per variant (default 50)")
    p.add_argument("--jobs", type=int, default=2, help="workers at a time (default 2)")
    p.add_argument("--lifecycles", type=int, default=20, help="lifecycles per worker (default 20)")
    p.add_argument("--variants", default=",".join(VARIANTS),
                   help=f"comma-separated, from {', '.join(VARIANTS)} (default: all)")
    p.add_argument("--valgrind-runs", type=int, default=0, help="also this many runs under valgrind memcheck")
    p.add_argument("--amplify", action="store_true", help="groom the heap and preload the late-heap probe")
    p.add_argument("--ops", default=",".join(ALL_OPS), help="lifecycles to choose from (default: all)")
    p.add_argument("--exit", choices=("mixed", "freed", "alive"), default="mixed",
                   help="how workers end: everything freed, instances alive, or either (default)")
    p.add_argument("--src", type=Path, default=ROOT, help="project checkout to test (default: this one)")
    p.add_argument("--seed", type=int, default=None, help="seed of the whole run (default: random)")
    p.add_argument("--keep-logs", type=Path, default=None, help="write every failing run's output here")
    p.add_argument("--quick", action="store_true", help="a small smoke run (for the test suite)")
    p.add_argument("--timeout", type=float, default=600.0,
                   help="seconds after which a worker counts as hung (default 600)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON too")
    # internal: the worker process
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--fmus", help=argparse.SUPPRESS)
    p.add_argument("--groom", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--inject", choices=("abort",), default=None,
                   help="make every worker abort at the end (checks that failures are counted)")
    args = p.parse_args(argv)
    args.ops = [o.strip() for o in args.ops.split(",") if o.strip()]
    bad = [o for o in args.ops if o not in ALL_OPS]
    if bad or not args.ops:
        p.error(f"--ops: unknown lifecycle {', '.join(bad) or '(none given)'}; allowed: {', '.join(ALL_OPS)}")
    unknown = [v for v in args.variants.split(",") if v.strip() and v.strip() not in VARIANTS]
    if unknown:
        p.error(f"--variants: unknown variant {', '.join(unknown)}; allowed: {', '.join(VARIANTS)} "
                f"(valgrind: --valgrind-runs N)")
    for name in ("runs", "jobs", "lifecycles"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.valgrind_runs < 0:
        p.error(f"--valgrind-runs must be >= 0, got {args.valgrind_runs}")
    if args.quick:
        args.runs, args.lifecycles = 2, 4
        if args.variants == ",".join(VARIANTS):
            args.variants = "plain,perturb"
    return args


def main(argv: Optional[List[str]] = None) -> int:
    args = _parse(argv)
    if args.worker:
        return worker_main(args)
    seed = args.seed if args.seed is not None else random.randrange(1 << 30)
    rng = random.Random(seed)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    src = args.src.resolve()
    if args.valgrind_runs and shutil.which("valgrind") is None:
        raise SystemExit("stress_lifecycle: --valgrind-runs needs valgrind (apt-get install valgrind)")
    tmp = Path(tempfile.mkdtemp(prefix="stress-lifecycle-"))
    try:
        fmus = tmp / "fmus"
        _build_fmus(src, fmus)
        cache = tmp / "cache"            # one extraction cache shared by every worker, empty at the start
        probe = _compile_probe(tmp) if args.amplify else None
        supp = tmp / "valgrind.supp"
        supp.write_text(_VALGRIND_SUPPRESSIONS)
        jobs = []
        plan = [(v, args.runs) for v in variants]
        if args.valgrind_runs:
            plan.append(("valgrind", args.valgrind_runs))
        for variant, n in plan:
            for i in range(n):
                env_extra, pre = _variant_env(variant, rng, probe)
                wseed = rng.randrange(1 << 30)
                env = dict(_layout_env(src), SCARA_COSIM_CACHE=str(cache),
                           PYTHONHASHSEED=str(rng.randrange(1 << 31)), **env_extra)
                for k in ("PYTHONMALLOC", "MALLOC_CHECK_", "MALLOC_PERTURB_", "GLIBC_TUNABLES", "LD_PRELOAD"):
                    if k not in env_extra:
                        env.pop(k, None)
                cmd = [sys.executable, *pre, str(Path(__file__).resolve()), "--worker", "--fmus", str(fmus),
                       "--seed", str(wseed), "--lifecycles", str(args.lifecycles), "--exit", args.exit,
                       "--ops", ",".join(args.ops)]
                if args.amplify:
                    cmd.append("--groom")
                if args.inject:
                    cmd += ["--inject", args.inject]
                vglog = None
                if variant == "valgrind":
                    vglog = str(tmp / f"vg-{variant}-{i}-%p.log")
                    cmd = ["valgrind", "--tool=memcheck", "--error-limit=no", "--num-callers=24",
                           f"--suppressions={supp}", f"--log-file={vglog}"] + cmd
                wd = tmp / f"w-{variant}-{i}"
                wd.mkdir()
                jobs.append({"variant": variant, "index": i, "cmd": cmd, "env": env, "cwd": str(wd),
                             "vglog": vglog, "timeout": args.timeout,
                             "hashseed": env["PYTHONHASHSEED"], "extra": env_extra})
        rng.shuffle(jobs)                # variants interleaved, so they share the machine alike
        print(f"stress_lifecycle: {len(jobs)} runs x {args.lifecycles} lifecycles, {args.jobs} at a time, "
              f"seed {seed}, code from {src}{', amplified' if args.amplify else ''}", flush=True)
        done: List[Dict[str, Any]] = []
        t0 = time.monotonic()
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            for k, res in enumerate(pool.map(_run_one, jobs), 1):
                done.append(res)
                if res["outcome"] != "ok":
                    print(f"  run {k}: {res['job']['variant']} -> {res['outcome']} "
                          f"{'; '.join(res['signatures'] + res['valgrind'][:2])}", flush=True)
                elif k % max(1, len(jobs) // 10) == 0:
                    print(f"  {k}/{len(jobs)} runs, {time.monotonic() - t0:.0f} s", flush=True)
        return _report(done, args, seed, time.monotonic() - t0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _report(done: List[Dict[str, Any]], args: argparse.Namespace, seed: int, seconds: float) -> int:
    by_variant: Dict[str, Counter] = {}
    sigs: Counter = Counter()
    vg: Counter = Counter()
    lifecycles = 0
    leaks: Counter = Counter()
    ops: Counter = Counter()
    for res in done:
        v = res["job"]["variant"]
        by_variant.setdefault(v, Counter())[res["outcome"]] += 1
        sigs.update(res["signatures"])
        vg.update(res["valgrind"])
        if res["result"]:
            lifecycles += res["result"]["lifecycles"]
            ops.update(res["result"]["ops"])
            for leak in res["result"]["leaks"]:
                leaks[f"{leak['op']} ({leak['model']} {leak['what']}) +{leak['delta']}"] += 1
    failed = sum(1 for r in done if r["outcome"] != "ok")
    print(f"\nruns {len(done)}, lifecycles {lifecycles}, failed runs {failed}  ({seconds:.0f} s, seed {seed})")
    print(f"{'variant':<16}{'runs':>6}{'ok':>6}  failures")
    for v, c in sorted(by_variant.items()):
        fails = ", ".join(f"{k}: {n}" for k, n in c.most_common() if k != "ok") or "-"
        print(f"{v:<16}{sum(c.values()):>6}{c['ok']:>6}  {fails}")
    print("lifecycles run: " + ", ".join(f"{k} {n}" for k, n in sorted(ops.items())))
    if sigs:
        print("messages: " + "; ".join(f"{k} x{n}" for k, n in sigs.most_common()))
    if vg:
        print("valgrind:")
        for k, n in vg.most_common(8):
            print(f"  x{n} {k}")
    if leaks:
        print("reference leaks (not failures): " + "; ".join(f"{k} x{n}" for k, n in leaks.most_common(6)))
    if args.keep_logs and failed:
        args.keep_logs.mkdir(parents=True, exist_ok=True)
        for n, res in enumerate(r for r in done if r["outcome"] != "ok"):
            job = res["job"]
            (args.keep_logs / f"fail-{n:04d}-{job['variant']}.log").write_text(
                f"command: {' '.join(job['cmd'])}\nenv: {job['extra']} PYTHONHASHSEED={job['hashseed']}\n"
                f"rc: {res['rc']}  outcome: {res['outcome']}\n\n{res['text'][-20000:]}")
        print(f"failing runs' output in {args.keep_logs}")
    if args.json:
        print(json.dumps({"runs": len(done), "lifecycles": lifecycles, "failed": failed, "seed": seed,
                          "by_variant": {v: dict(c) for v, c in by_variant.items()},
                          "messages": dict(sigs), "valgrind": dict(vg), "ops": dict(ops)}))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
