"""One FMU instance as the masters hold it: fmpy's FMU2Slave (or an FMI 3.0 one behind the same calls)
instantiated with logging on, its messages collected, abandoned rather than freed after fmi2Fatal.

The instance knows its FMI state (``state``): instantiated, initialising, stepping, terminated, error or
abandoned (after fmi2Fatal), and ``terminate``, ``reset`` and ``close`` make only the calls that FMI 2.0
(and 3.0) allow from it: fmi2Terminate only while stepping (once), fmi2Reset and fmi2FreeInstance from any
state but abandoned, nothing at all after fmi2Fatal.  A call that fails with fmi2Error leaves the instance
in the error state (``failed``), from which only a reset or freeing it is allowed.

A native FMI 1.0 or 2.0 FMU of another tool logs printf formats with variadic arguments, which ctypes
cannot pass to Python: such an instance (``formatted``) logs through fmpy's C logger proxy, which
formats the message (cosim/formatted_log.py).

An FMI 1.0 Co-Simulation FMU (cosim/fmi1_slave.py) goes through the same states: fmiInstantiateSlave
(instantiated), its values set (initialising: FMI 1.0 has no initialisation mode), fmiInitializeSlave
(stepping), fmiTerminateSlave, fmiResetSlave, fmiFreeSlaveInstance; nothing after fmiFatal.
"""
from __future__ import annotations

import os
from typing import Any, Callable, Dict, List, Optional, Tuple

from scara_cosim.cosim import formatted_log
from scara_cosim.errors import UserError
from scara_cosim.fmi_runtime import spec
from scara_cosim.fmutools import pythonfmu_exit
from scara_cosim.fmutools.fmu_files import FmuFile

_STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


_ABANDONED: List["_Slave"] = []     # instances that reported fmi2Fatal (see _Slave.abandon)

# the FMI states of an instance (the standard's state machine, as far as a master needs it)
INSTANTIATED = "instantiated"     # after fmi2Instantiate or fmi2Reset
INITIALISING = "initialising"     # between fmi2EnterInitializationMode and fmi2ExitInitializationMode
STEPPING = "stepping"             # initialised: stepComplete, or stepFailed after a discarded step
TERMINATED = "terminated"         # after fmi2Terminate
ERROR = "error"                   # a call returned fmi2Error: only fmi2Reset or fmi2FreeInstance
ABANDONED = "abandoned"           # a call returned fmi2Fatal: no call at all, ever
FREED = "freed"                   # after fmi2FreeInstance



class _Slave:
    """One FMU instance with logging on and its messages collected.

    ``formatted``: the FMU's messages are printf formats with arguments (a native FMI 2.0 FMU of
    another tool), formatted by fmpy's C logger proxy; pythonfmu passes each message as the format
    string itself, with no arguments, so ours are taken as they are (a '%' in them stays a '%')."""

    def __init__(self, fmu: FmuFile, name: str, echo: Optional[Callable[[str], None]], formatted: bool = False):
        from fmpy.fmi1 import calloc, free
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        self.fmu, self.name = fmu, name
        self.echo = None          # what fmi2Instantiate logs goes into the error below, if it fails
        self.messages: List[str] = []
        self.state = FREED        # until fmi2Instantiate succeeds
        self.used = False         # initialised by a run since it was instantiated or reset
        self._flags: Tuple[Any, ...] = ()   # FMI 3.0: what fmi3DoStep writes into (cosim/master.py calls_of)
        cwd = os.getcwd()
        fmi3 = fmu.model_description.fmiVersion.startswith("3.")
        fmi1 = fmu.model_description.fmiVersion == "1.0"
        if fmi3:       # an FMI 3.0 FMU behind the same calls (cosim/fmi3_slave.py)
            from scara_cosim.cosim.fmi3_slave import Fmu3Slave as FMU2Slave
        elif fmi1:     # an FMI 1.0 one (cosim/fmi1_slave.py)
            from scara_cosim.cosim.fmi1_slave import Fmu1Slave as FMU2Slave
        try:
            self.slave = FMU2Slave(guid=fmu.guid, unzipDirectory=str(fmu.unzipdir),
                                   modelIdentifier=fmu.model_description.coSimulation.modelIdentifier,
                                   instanceName=name)
        except Exception as exc:         # fmpy: the shared library is missing or cannot be loaded
            raise UserError(f"FMU {fmu.path} cannot be loaded: {_one_line(str(exc))}; "
                            f"rebuild it with 'scara-cosim build'") from None
        finally:
            os.chdir(cwd)                # fmpy 0.3 leaves the binary's folder as the cwd when loading fails
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        if fmi1:
            cb = _fmi1_callbacks(self._log, formatted)
        elif formatted and not fmi3:          # the caller holds formatted_log.acquire()
            cb, self._env_key = formatted_log.callbacks(self._log)
        # No fmpy.logging.addLoggerProxy here: that proxy keeps ONE process-wide Python
        # logger (the last one added), so every FMU's messages would reach the last
        # instance created (wrongly labelled), and once that instance is freed the
        # proxy calls a freed callback (a crash).  pythonfmu passes each message as
        # the format string itself with no arguments, so it arrives verbatim here.
        self._callbacks = cb      # keep alive as long as the instance
        try:
            if fmi3:
                self.slave.instantiate(loggingOn=True, logger=self._log)
            else:
                self.slave.instantiate(loggingOn=True, callbacks=cb)
            if fmi1 and formatted:
                self._env_key = formatted_log.bind_fmi1(self.slave.component, self._log)
        except Exception as exc:         # fmi2Instantiate returned NULL (e.g. the FMU class fails to import)
            why = " ".join(_one_line(m) for m in self.messages) or str(exc)
            raise UserError(f"FMU {fmu.path} cannot be instantiated: {why}; "
                            f"rebuild it with 'scara-cosim build'") from None
        finally:
            if fmi1 and formatted:
                formatted_log.unpend()
            # pythonfmu 0.7 writes into freed memory at process exit unless its PyState
            # is released now (it can abort the process: see orchestrator/fmutools/pythonfmu_exit.py)
            pythonfmu_exit.release_state(self.slave.dll)
        self.state = INSTANTIATED
        self.echo = echo

    @property
    def alive(self) -> bool:
        """Instantiated and neither freed nor abandoned: the instance may still be called."""
        return self.state not in (FREED, ABANDONED)

    def call(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """``fn(*args, **kwargs)``, one of this instance's fmpy calls; a failing call's FMICallException
        names this instance (``exc.who``) and leaves the state it reported (``failed``)."""
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            status = getattr(exc, "status", None)
            if isinstance(status, int):
                exc.who = self           # type: ignore[attr-defined]
                self.failed(status)
            raise

    def setup(self, start: float, stop: float) -> None:
        """fmi2SetupExperiment(start, stop) [s]."""
        self.call(self.slave.setupExperiment, startTime=start, stopTime=stop)

    def enter(self) -> None:
        """fmi2EnterInitializationMode."""
        self.call(self.slave.enterInitializationMode)
        self.state = INITIALISING

    def initialised(self) -> None:
        """fmi2ExitInitializationMode: the instance steps from now on."""
        self.call(self.slave.exitInitializationMode)
        self.state = STEPPING

    def get_integer(self, vr: int) -> int:
        """The value of the Integer variable ``vr`` (FMI 3.0: Int32)."""
        return int(self.call(self.slave.getInteger, [vr])[0])

    def failed(self, status: int) -> None:
        """A call of this instance returned ``status`` (2 discard, 3 error, 4 fatal): the state it is in now.
        A discarded step leaves it stepping (stepFailed, which may be terminated)."""
        if status >= 4:
            self.abandon()
        elif status == 3 and self.alive:
            self.state = ERROR

    def terminate(self) -> None:
        """fmi2Terminate, once, and only while stepping (a failing terminate leaves the error state)."""
        if self.state != STEPPING:
            return
        try:
            self.slave.terminate()
            self.state = TERMINATED
        except Exception as exc:
            self.failed(getattr(exc, "status", 3))

    def reset(self) -> None:
        """fmi2Reset (allowed from every state but abandoned and freed); raises when it fails."""
        if not self.alive:
            raise RuntimeError(f"{self.name}: fmi2Reset of an instance that is {self.state}")
        self.slave.reset()
        self.state = INSTANTIATED

    def _log(self, env, instance, status, category, message) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        line = f"[{self.name} {label}] {text}"
        self.messages.append(line)
        if self.echo is not None and status != 0:
            self.echo(line)

    def last_message(self) -> str:
        return self.messages[-1] if self.messages else "(the FMU logged no message)"

    def set_start_values(self, values: Dict[str, Any], table) -> None:
        rows = spec.by_name(table)
        reals: List[Tuple[int, float]] = []
        ints: List[Tuple[int, int]] = []
        bools: List[Tuple[int, bool]] = []
        for name, value in values.items():
            kind = rows[name].type
            (reals if kind == spec.REAL else ints if kind == spec.INTEGER else bools).append(
                (self.fmu.vr(name), value))
        if reals:
            self.call(self.slave.setReal, [v for v, _ in reals], [float(x) for _, x in reals])
        if ints:
            self.call(self.slave.setInteger, [v for v, _ in ints], [int(x) for _, x in ints])
        if bools:
            self.call(self.slave.setBoolean, [v for v, _ in bools], [bool(x) for _, x in bools])

    def abandon(self) -> None:
        """After fmi2Fatal: never call the instance again (FMI 2.0 allows no further call;
        pythonfmu has already released the instance's Python objects when it reported the
        fatal error, and its fmi2FreeInstance releases them a second time, corrupting the
        interpreter's heap).  The instance is kept referenced, never freed."""
        if self.alive:
            self.state = ABANDONED
            _ABANDONED.append(self)

    def close(self) -> None:
        """fmi2Terminate where the state allows it, then fmi2FreeInstance; nothing after fmi2Fatal."""
        if self.alive:
            if hasattr(self, "_env_key"):
                formatted_log.retake()     # its last messages (terminate, free) reach it
            self.terminate()
            if self.alive:                 # a failing terminate may have reported fmi2Fatal
                self.state = FREED
                try:
                    self.slave.freeInstance()
                except Exception:
                    pass
        # the instance can no longer log: its messages go nowhere now
        formatted_log.forget(getattr(self, "_env_key", -1))


def _fmi1_callbacks(log: Callable[..., None], formatted: bool) -> Any:
    """FMI 1.0's callbacks: the logger (FMI 1.0's takes the instance where FMI 2.0's takes the environment: the
    same C prototype), memory, no stepFinished (the master steps synchronously).  ``formatted``: through fmpy's
    formatting proxy (cosim/formatted_log.py; the caller holds ``acquire``)."""
    if formatted:
        return formatted_log.callbacks_fmi1(log)
    from fmpy.fmi1 import (
        calloc,
        fmi1CallbackAllocateMemoryTYPE,
        fmi1CallbackFreeMemoryTYPE,
        fmi1CallbackFunctions,
        fmi1CallbackLoggerTYPE,
        free,
    )
    cb = fmi1CallbackFunctions()
    cb.logger = fmi1CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi1CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi1CallbackFreeMemoryTYPE(free)
    cb.stepFinished = None
    return cb


def _one_line(text: str) -> str:
    return " ".join(text.split())




def fresh(inst: Optional["_Slave"], make: Callable[[], "_Slave"]) -> "_Slave":
    """``inst`` ready for a run: as it is when no run has used it, reset (fmi2Reset) when one has, and
    ``make()`` (instantiated anew) when there is none, it is gone, or the reset failed."""
    if inst is not None and inst.alive:
        if not inst.used:
            return inst
        try:
            inst.reset()
            inst.messages.clear()
            inst.used = False
            return inst
        except Exception as exc:
            inst.failed(getattr(exc, "status", 3))
            inst.close()
    return make()
