"""FMU faults through fmpy directly: every wrong call gets a non-OK status and a logged message,
and the host process survives it.

For each fault: a fresh instance, the sequence up to the wrong call (which must raise
fmpy's FMICallException with the status of FAULTS), the messages it logged, then the
instance is freed, or, after fmi2Fatal, abandoned (FMI 2.0 allows no further call, not
even fmi2FreeInstance), and a fresh plant and controller run ten Gauss-Seidel steps that must
equal, bit for bit, the same steps run before any fault.  All in this process; the last
test runs this whole module again in a fresh interpreter, so a heap corruption that
would only crash the process later is caught as a failure.

The status each fault gives, and why, is the table in docs/reliability.md.
"""
from __future__ import annotations

import gc
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Callable, Dict, List, NamedTuple

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmu_lifetime import abandon, abandoned

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
P, C = "ScaraPlant", "DsmcController"
MEASURED = dict(q1=0.1, q2=0.2, qd1=0.0, qd2=0.0)


def init(inst, **params):
    inst.init(**params)


class Fault(NamedTuple):
    model: str
    name: str
    run: Callable            # run(inst): the sequence, ending with the wrong call
    status: int              # what the wrong call returns
    words: List[str]         # what the logged message says


FAULTS = [
    # non-finite inputs: refused by the input's setter (an exception: fmi2Fatal)
    Fault(P, "NaN input", lambda i: (init(i), i.set(tau1=math.nan)), FATAL, ["tau1 = nan is not finite"]),
    Fault(P, "+inf input", lambda i: (init(i), i.set(tau2=math.inf)), FATAL, ["tau2 = inf is not finite"]),
    Fault(P, "-inf disturbance", lambda i: (init(i), i.set(tau_dist1=-math.inf)), FATAL,
          ["tau_dist1 = -inf is not finite"]),
    Fault(C, "NaN measurement", lambda i: (init(i), i.set(q1=math.nan)), FATAL, ["q1 = nan is not finite"]),
    Fault(C, "-inf rate", lambda i: (init(i), i.set(qd2=-math.inf)), FATAL, ["qd2 = -inf is not finite"]),
    # ... also inside a request of several inputs (after a request of the same inputs went through)
    Fault(P, "NaN as the second of two torques", lambda i: (init(i), i.set(tau1=1.0, tau2=2.0),
                                                           i.set(tau1=1.0, tau2=math.nan)), FATAL,
          ["tau2 = nan is not finite"]),
    Fault(C, "inf among four measurements", lambda i: (init(i), i.set(q1=0.1, q2=0.2, qd1=0.0, qd2=0.0),
                                                       i.set(q1=0.1, q2=math.inf, qd1=0.0, qd2=0.0)), FATAL,
          ["q2 = inf is not finite"]),
    # steps: a False from do_step is fmi2Discard, the reason logged with status Error
    Fault(P, "zero step", lambda i: (init(i), i.step(0.0, 0.0)), DISCARD, ["step size 0.0 s must be > 0"]),
    Fault(P, "negative step", lambda i: (init(i), i.step(0.0, -0.01)), DISCARD, ["step size -0.01 s must be > 0"]),
    Fault(P, "NaN step", lambda i: (init(i), i.step(0.0, math.nan)), DISCARD, ["step size nan s must be > 0"]),
    Fault(P, "step from the wrong time", lambda i: (init(i), i.step(0.5, 0.01)), DISCARD,
          ["doStep at t = 0.5 s, but the plant is at t = 0.0 s"]),
    Fault(P, "step of 1e300 s under a torque", lambda i: (init(i), i.set(tau1=1.0), i.step(0.0, 1e300)), FATAL,
          ["do_step", "ValueError"]),
    Fault(P, "step of 1000 s under a torque", lambda i: (init(i), i.set(tau1=10.0), i.step(0.0, 1000.0)), DISCARD,
          ["failed: more than 100000 integrator steps"]),
    Fault(C, "zero step", lambda i: (init(i), i.step(0.0, 0.0)), DISCARD, ["step size 0.0 s must be > 0"]),
    Fault(C, "negative step", lambda i: (init(i), i.step(0.0, -0.01)), DISCARD, ["step size -0.01 s must be > 0"]),
    Fault(C, "step crossing a sample instant", lambda i: (init(i), i.set(**MEASURED), i.step(0.0, 0.015)),
          DISCARD, ["crosses the sample instant 0.01 s", "Ts = 0.01 s"]),
    Fault(C, "step from the wrong time", lambda i: (init(i), i.step(0.02, 0.01)), DISCARD,
          ["doStep at t = 0.02 s, but the controller is at t = 0.0 s"]),
    # variables: a wrong value reference, a wrong type, an output set (exceptions: fmi2Fatal)
    Fault(P, "set an output", lambda i: (init(i), i.slave.setReal([i.vr("q1")], [1.0])), FATAL, ["set_real"]),
    Fault(C, "set an output", lambda i: (init(i), i.slave.setReal([i.vr("tau1")], [1.0])), FATAL, ["set_real"]),
    Fault(P, "getReal of a wrong value reference", lambda i: (init(i), i.slave.getReal([99999])), FATAL,
          ["get_real: unknown value reference or name 99999"]),
    Fault(P, "setReal of a wrong value reference", lambda i: (init(i), i.slave.setReal([99999], [1.0])), FATAL,
          ["set_real: unknown value reference or name 99999"]),
    Fault(C, "getReal of a wrong value reference", lambda i: (init(i), i.slave.getReal([12345])), FATAL,
          ["get_real: unknown value reference or name 12345"]),
    Fault(P, "getInteger of a wrong value reference", lambda i: (init(i), i.slave.getInteger([99999])), FATAL,
          ["get_integer: unknown value reference or name 99999"]),
    Fault(P, "getReal of an Integer", lambda i: (init(i), i.slave.getReal([i.vr("n_deriv")])), FATAL,
          ["is not of type Real"]),
    Fault(P, "getInteger of a Real", lambda i: (init(i), i.slave.getInteger([i.vr("q1")])), FATAL,
          ["is not of type Integer"]),
    Fault(C, "getReal of a Boolean", lambda i: (init(i), i.slave.getReal([i.vr("computation_delay")])), FATAL,
          ["is not of type Real"]),
    Fault(C, "setBoolean of a Real", lambda i: (init(i), i.slave.setBoolean([i.vr("Ts")], [True])), FATAL,
          ["is not of type Boolean"]),
    # calls out of order
    Fault(P, "doStep before initialisation", lambda i: i.step(0.0, 0.01), FATAL, ["do_step"]),
    Fault(C, "doStep before initialisation", lambda i: i.step(0.0, 0.01), FATAL, ["do_step"]),
    Fault(P, "setReal of a parameter after initialisation", lambda i: (init(i), i.set(J1=3.0)), FATAL,
          ["plant.J1 is a fixed parameter: set it before initialisation"]),
    Fault(P, "setInteger of a parameter after initialisation", lambda i: (init(i), i.set(integrator=1)), FATAL,
          ["plant.integrator is a fixed parameter"]),
    Fault(C, "setReal of a parameter after initialisation", lambda i: (init(i), i.set(Ts=0.02)), FATAL,
          ["controller.Ts is a fixed parameter"]),
    Fault(C, "setBoolean of a parameter after initialisation",
          lambda i: (init(i), i.set(computation_delay=True)), FATAL,
          ["controller.computation_delay is a fixed parameter"]),
    Fault(C, "parameter refused at exitInitializationMode", lambda i: init(i, alpha=2.0), FATAL,
          ["controller.alpha = 2.0 is outside (0, 2)"]),
]
IDS = [f"{'plant' if f.model == P else 'controller'}-{f.name.replace(' ', '_')}" for f in FAULTS]

_REFERENCE: Dict[str, list] = {}


def healthy(instantiate, gs) -> list:
    """Ten Gauss-Seidel steps of a fresh plant and controller, both freed afterwards."""
    plant, ctrl = instantiate(P), instantiate(C)
    init(plant)
    init(ctrl)
    rows = gs(plant, ctrl, 10, 0.01)
    assert not plant.messages and not ctrl.messages
    plant.free()
    ctrl.free()
    return rows


@pytest.fixture
def reference(instantiate, gs):
    if "rows" not in _REFERENCE:
        _REFERENCE["rows"] = healthy(instantiate, gs)
    return _REFERENCE["rows"]


@pytest.mark.parametrize("fault", FAULTS, ids=IDS)
def test_fault_gives_a_non_ok_status_a_message_and_the_host_survives(fault, instantiate, gs, reference):
    inst = instantiate(fault.model)
    with pytest.raises(FMICallException) as info:
        fault.run(inst)
    assert info.value.status == fault.status, (info.value.status, inst.messages)
    assert len(inst.messages) == 1, inst.messages          # one message: the reason
    msg = inst.messages[0]
    assert msg.status == (FATAL if fault.status == FATAL else ERROR), msg
    for w in fault.words:
        assert w in msg.text, (w, msg.text)
    if fault.status == DISCARD:
        # nothing was committed: the instance goes on as if the wrong call had not been made
        if fault.model == P:
            inst.step(0.0, 0.01)
            fresh = instantiate(P)
            init(fresh)
            fresh.set(**dict(zip(("tau1", "tau2"), inst.get("tau1", "tau2"))))
            fresh.step(0.0, 0.01)
            assert inst.get("q1", "q2", "qd1", "qd2") == fresh.get("q1", "q2", "qd1", "qd2")
            fresh.free()
        else:
            inst.set(**MEASURED)
            inst.step(0.0, 0.01)
            assert math.isfinite(inst.get1("tau1"))
    inst.free()
    assert (inst in abandoned()) == (fault.status == FATAL)    # after fmi2Fatal: never called again
    assert healthy(instantiate, gs) == reference


def test_messages_need_logging_on(fmus, instantiate, gs, reference):
    """pythonfmu forwards the FMU's messages only when the instance was made with loggingOn:
    without it the status is the same and nothing reaches the logger."""
    from fmpy.fmi2 import (
        calloc,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
        free,
    )
    got: List[str] = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: got.append(message))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cases = ((P, lambda s: s.doStep(0.0, -1.0), DISCARD),
             (P, lambda s: s.getReal([99999]), FATAL),
             (C, lambda s: s.setReal([fmus[C].variables["q1"].valueReference], [math.nan]), FATAL))
    for logging_on in (True, False):        # True: the same logger does receive the message
        for k, (model, run, status) in enumerate(cases):
            md = fmus[model].md
            slave = FMU2Slave(guid=md.guid, unzipDirectory=fmus[model].unzipdir, modelIdentifier=model,
                              instanceName=f"log{logging_on}{k}")
            slave.instantiate(loggingOn=logging_on, callbacks=cb)
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            del got[:]
            with pytest.raises(FMICallException) as info:
                run(slave)
            assert info.value.status == status
            assert len(got) == (1 if logging_on else 0), got
            if status == FATAL:
                abandon(slave)                  # FMI 2.0 allows no call after fmi2Fatal, not even a free
            else:
                slave.terminate()
                slave.freeInstance()
    assert healthy(instantiate, gs) == reference


@pytest.mark.xfail(strict=True, reason=(
    "accepted, not refused: pythonfmu keeps no FMI state machine and the FMU classes do not check "
    "this one, so a second fmi2ExitInitializationMode after stepping re-initialises the plant's state "
    "(reported; plant/fmu.py)"))
def test_exit_initialization_mode_after_stepping_is_refused(instantiate):
    plant = instantiate(P)
    init(plant)
    plant.set(tau1=5.0)
    plant.step(0.0, 0.1)
    with pytest.raises(FMICallException):
        plant.slave.exitInitializationMode()


def test_all_faults_in_one_fresh_process(tmp_path):
    """This module again in a fresh interpreter: every fault, free or abandon, re-instantiate, then
    garbage collection and interpreter exit, without a crash (pythonfmu's extra releases after an
    exception would show here as a segmentation fault)."""
    if os.environ.get("SCARA_FAULTS_CHILD"):
        pytest.skip("already the child process")
    env = dict(os.environ, SCARA_FAULTS_CHILD="1")
    # -n 0: in this one interpreter (not in pytest-xdist's workers, which addopts asks for)
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "0", "-p", "no:cacheprovider",
                           str(Path(__file__)), "-k", "not one_fresh_process", "--basetemp", str(tmp_path / "child")],
                          capture_output=True, text=True, timeout=300, env=env, cwd=Path(__file__).parents[2])
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert f"{len(FAULTS) + 2} passed, 1 deselected, 1 xfailed" in proc.stdout, proc.stdout[-1000:]


def test_garbage_collection_after_all_faults(instantiate, gs, reference):
    gc.collect()
    assert healthy(instantiate, gs) == reference
    gc.collect()
