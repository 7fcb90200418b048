"""A Model Exchange component behind the calls the master makes of a Co-Simulation one.

The master steps every component with ``get``, ``set`` and ``step`` (cosim/loop.py); for a Model Exchange FMU
(FMI 3.0: fmpy's FMU3Model; FMI 2.0: FMU2Model) these are Python functions: between two communication points
the inputs are held and scipy's DOP853 (explicit Runge-Kutta 8(5,3), error control on every state)
integrates dx/dt = f(t, x, u) of the FMU (set time, set the states, get the derivatives) with the
component's tolerances: our plant's ``rtol`` and ``atol``; another FMU's rtol = its DefaultExperiment
tolerance (default 1e-6) and atol = rtol / 1000 (1e-9).  The solver restarts at every point.

Initialisation ends in Event Mode (FMI 2.0 and 3.0 alike): the event iteration (fmi2NewDiscreteStates,
fmi3UpdateDiscreteStates, until no new discrete states are needed; the FMU asking to terminate fails the
step), then Continuous-Time Mode, the states read back and the next time event (nextEventTime) kept.

Events of our plant (its Coulomb friction, plant.fc1 or fc2 > 0): its event indicators are DOP853's
terminal events (crossing from above): at each one, and before the first step after its inputs changed,
the component enters Event Mode and iterates (the plant sets a rate that reached zero to exactly zero and
chooses the friction modes), reads the states back and restarts.

Events of any other FMU, as FMI 2.0 and 3.0 define them:

* a **state event**: an event indicator z changes its domain, z > 0 to z <= 0 or back, over an accepted
  step; the point is found by bisection on the step's dense output down to adjacent floating-point times,
  and the event is taken at the first time at which the domain has changed (so the FMU sees the crossing);
* a **time event**: the integration stops exactly at the nextEventTime the FMU gave (between communication
  points, or at one), where the event iteration runs;
* a **step event**: fmi2CompletedIntegratorStep (fmi3) after every accepted step asks for Event Mode.

Inputs: a continuous Real input is set in Continuous-Time Mode; setting a discrete one (variability
discrete, or an Integer, Boolean or Enumeration input) enters Event Mode first, as FMI requires, and the
event iteration runs before the next step.  With event indicators, the event iteration also runs after an
input change.

The outputs at a point are read before new inputs are set there (the master reads after the step), so
that our plant's qdd1, qdd2 are the accelerations under the torques held over the last interval, as the
Co-Simulation plant's.
"""
from __future__ import annotations

import ctypes
import os
from typing import Any, Callable, Dict, List, Optional, Tuple

from scara_cosim.cosim import formatted_log, loop as loop_mod
from scara_cosim.cosim.instance import ABANDONED, ERROR, FREED, INITIALISING, INSTANTIATED, STEPPING, TERMINATED
from scara_cosim.errors import UserError
from scara_cosim.fmutools.fmu_files import FmuFile

METHOD = "DOP853"                   # scipy.integrate.solve_ivp's method
MAX_EVENTS = 1000                   # events in one communication step: beyond, the step fails
_STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL"]
_ABANDONED: List["MeComponent"] = []


class SolverError(RuntimeError):
    """The solver could not integrate the component over one interval."""


class MeComponent:
    """One Model Exchange instance with its messages collected; the master's instance interface.

    ``ours``: our plant (its events as they have always been integrated); ``formatted``: a native FMI 2.0
    FMU's printf messages formatted by fmpy's proxy (cosim/formatted_log.py; the caller holds ``acquire``)."""

    def __init__(self, fmu: FmuFile, name: str, echo: Callable[[str], None], formatted: bool = False,
                 ours: bool = False):
        from fmpy.fmi2 import FMU2Model
        from fmpy.fmi3 import FMU3Model

        self.fmu, self.name, self.echo, self.ours = fmu, name, echo, ours
        self.messages: List[str] = []
        self.state = FREED
        self.used = False
        self.failure = ""
        md = fmu.model_description
        self.fmi3 = str(md.fmiVersion).startswith("3.")
        cwd = os.getcwd()
        try:
            kind = FMU3Model if self.fmi3 else FMU2Model
            self.m = kind(guid=fmu.guid, unzipDirectory=str(fmu.unzipdir),
                          modelIdentifier=md.modelExchange.modelIdentifier, instanceName=name)
            if self.fmi3:
                self.m.instantiate(loggingOn=True, logMessage=self._log)
            else:
                self._callbacks = self._fmi2_callbacks(formatted)
                self.m.instantiate(loggingOn=True, callbacks=self._callbacks)
        except Exception as exc:
            why = " ".join(self.messages) or " ".join(str(exc).split())
            hint = ("; rebuild it with 'scara-cosim build --fmi-version 3 --interface model-exchange'" if ours
                    else "")
            raise UserError(f"FMU {fmu.path} cannot be loaded or instantiated: {why}{hint}") from None
        finally:
            os.chdir(cwd)
        self.state = INSTANTIATED
        self.nx = md.numberOfContinuousStates if hasattr(md, "numberOfContinuousStates") else 0
        self.nz = md.numberOfEventIndicators if hasattr(md, "numberOfEventIndicators") else 0
        self.rtol, self.atol = 1e-6, 1e-9
        tol = md.defaultExperiment.tolerance if md.defaultExperiment is not None else None
        if not ours and tol is not None and float(tol) > 0:
            self.rtol, self.atol = float(tol), float(tol) * 1e-3
        self.with_events = self.nz > 0
        self.next_time: Optional[float] = None        # the FMU's next time event [s]
        self.event_mode = False
        self.discrete = {int(v.valueReference) for v in md.modelVariables if v.causality == "input"
                         and (v.variability == "discrete" or v.type not in ("Real", "Float64", "Float32"))}
        self.slave = self           # the master sets start values and reads through it (setReal, getReal)
        self.s = self.m             # ... and an FMI 3.0 one's typed setters (setFloat64, setInt32, ...)

    def _fmi2_callbacks(self, formatted: bool) -> Any:
        from fmpy.fmi1 import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        if formatted:
            cb, self._env_key = formatted_log.callbacks(self._log2)
            return cb
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._log2)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        return cb

    def _log2(self, env: Any, instance: Any, status: int, category: Any, message: Any) -> None:
        self._log(env, status, category, message)

    def _log(self, env: Any, status: int, category: Any, message: Any) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        line = f"[{self.name} {_STATUS[status] if 0 <= status < len(_STATUS) else status}] {text}"
        self.messages.append(line)
        if status != 0:
            self.echo(line)

    @property
    def alive(self) -> bool:
        return self.state not in (FREED, ABANDONED)

    # -- the instance interface (cosim/instance.py's names) ---------------------------------------------
    def call(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            status = getattr(exc, "status", None)
            if isinstance(status, int):
                self.failed(status)
            raise

    def failed(self, status: int) -> None:
        if status >= 4:
            self.abandon()
        elif status == 3 and self.alive:
            self.state = ERROR

    def abandon(self) -> None:
        """After fmi3Fatal: never called again, never freed (pythonfmu3 has released its objects)."""
        if self.alive:
            self.state = ABANDONED
            _ABANDONED.append(self)

    def setup(self, start: float, stop: float) -> None:
        self.start, self.stop = start, stop

    def configure(self, values: Dict[str, Any], events: bool) -> None:
        """The solver's tolerances from the component's values (our plant's rtol, atol), and whether its event
        indicators are watched."""
        if "rtol" in values and "atol" in values:
            self.rtol, self.atol = float(values["rtol"]), float(values["atol"])
        self.with_events = events

    def enter(self) -> None:
        if self.fmi3:
            self.m.enterInitializationMode(tolerance=self.rtol, startTime=self.start, stopTime=self.stop)
        else:
            self.m.setupExperiment(tolerance=self.rtol, startTime=self.start, stopTime=self.stop)
            self.m.enterInitializationMode()
        self.state = INITIALISING

    def initialised(self) -> None:
        self.m.exitInitializationMode()
        self.state = STEPPING
        n = self.nx
        self.xb, self.dxb = (ctypes.c_double * n)(), (ctypes.c_double * n)()
        self.zb = (ctypes.c_double * max(1, self.nz))()
        self.events = [self._indicator(i) for i in range(self.nz)] if self.with_events else None
        self.changed = False
        self.x = self._settle(first=True)

    def setReal(self, vrs: List[int], values: List[float]) -> None:
        (self.m.setFloat64 if self.fmi3 else self.m.setReal)(vrs, values)

    def getReal(self, vrs: List[int]) -> List[float]:
        return (self.m.getFloat64 if self.fmi3 else self.m.getReal)(vrs)

    def setInteger(self, vrs: List[int], values: List[int]) -> None:
        (self.m.setInt32 if self.fmi3 else self.m.setInteger)(vrs, values)

    def setBoolean(self, vrs: List[int], values: List[bool]) -> None:
        self.m.setBoolean(vrs, values)

    def setString(self, vrs: List[int], values: List[str]) -> None:
        self.m.setString(vrs, values)

    def get_integer(self, vr: int) -> int:
        return int((self.m.getInt32 if self.fmi3 else self.m.getInteger)([vr])[0])

    def terminate(self) -> None:
        if self.state == STEPPING:
            try:
                self.m.terminate()
                self.state = TERMINATED
            except Exception as exc:
                self.failed(getattr(exc, "status", 3))

    def reset(self) -> None:
        raise RuntimeError("a Model Exchange component is instantiated anew for every run")

    def close(self) -> None:
        if self.alive:
            if hasattr(self, "_env_key"):
                formatted_log.retake()     # its last messages (terminate, free) reach it
            self.terminate()
            if self.alive:
                self.state = FREED
                try:
                    self.m.freeInstance()
                except Exception:
                    pass
        formatted_log.forget(getattr(self, "_env_key", -1))

    # -- the loop's calls -----------------------------------------------------------------------------
    def calls(self) -> loop_mod.Calls:
        """get, set and step with the raw calls' signature, each returning an FMI status."""
        from scipy.integrate import solve_ivp  # noqa: F401  (an engine that needs it says so before a run)
        names = ("fmi3GetFloat64", "fmi3SetFloat64") if self.fmi3 else ("fmi2GetReal", "fmi2SetReal")
        return loop_mod.Calls(None, self._get, self._set, self._step, names=names + (f"{METHOD} integration",),
                              typed=self._typed)

    def _get(self, _c: Any, vrs: Any, n: int, buf: Any) -> int:
        try:
            buf[:n] = self.getReal(list(vrs))
            return 0
        except Exception as exc:
            return int(getattr(exc, "status", 3))

    def _set(self, _c: Any, vrs: Any, n: int, buf: Any) -> int:
        try:
            if not self.ours:
                self._before_set(vrs, n)
            self.setReal(list(vrs), list(buf[:n]))
            self.changed = True
            return 0
        except Exception as exc:
            return int(getattr(exc, "status", 3))

    def _before_set(self, vrs: Any, n: int) -> None:
        """Event Mode entered first when a discrete input is about to be set (FMI 2.0 and 3.0 require it)."""
        if not self.event_mode and any(int(vrs[q]) in self.discrete for q in range(n)):
            self.m.enterEventMode()
            self.event_mode = True

    def _typed(self, fam: str) -> Tuple[Callable, Callable]:
        """(get, set) of family ``fam`` (cosim/typed.py) in the raw calls' form, each returning an FMI status."""
        getter = getattr(self.m, f"get{fam}")
        setter = getattr(self.m, f"set{fam}")

        def get(_c: Any, vrs: Any, n: int, buf: Any) -> int:
            try:
                buf[:n] = getter(list(vrs))
                return 0
            except Exception as exc:
                return int(getattr(exc, "status", 3))

        def set_(_c: Any, vrs: Any, n: int, buf: Any) -> int:
            try:
                self._before_set(vrs, n)
                setter(list(vrs), list(buf[:n]))
                self.changed = True
                return 0
            except Exception as exc:
                return int(getattr(exc, "status", 3))
        return get, set_

    def _step(self, _c: Any, t0: float, h: float, _flag: int) -> int:
        if not self.ours:
            return self._step_any(t0, h)
        from scipy.integrate import solve_ivp
        try:
            if self.changed and self.events is not None:
                self.x = self._settle()          # the inputs changed: the event iteration first
            self.changed = False
            t1 = t0 + h
            x, ta = self.x, t0
            for _ in range(MAX_EVENTS):
                sol = solve_ivp(self._rhs, (ta, t1), x, method=METHOD, rtol=self.rtol, atol=self.atol,
                                events=self.events)
                if sol.status < 0:
                    raise SolverError(f"{METHOD} from t = {ta!r} s to {t1!r} s: {sol.message}")
                x, ta = [float(v) for v in sol.y[:, -1]], float(sol.t[-1])
                if sol.status == 0:
                    break
                self._rhs(ta, x)                          # an event at ta
                x = self._settle()
                if ta >= t1:
                    break
            else:
                raise SolverError(f"more than {MAX_EVENTS} events between t = {t0!r} s and {t1!r} s")
            self._rhs(t1, x)                              # the state at t1 (and the time) set last
            self.m.completedIntegratorStep()
            self.x = x
            return 0
        except SolverError as exc:
            self.failure = str(exc)
            self.messages.append(f"[{self.name} ERROR] {exc}")
            return 3
        except Exception as exc:
            status = getattr(exc, "status", None)
            if isinstance(status, int):
                return status
            raise

    # -- any other FMU: state, time and step events as FMI defines them -------------------------------------
    def _step_any(self, t0: float, h: float) -> int:
        try:
            t1, t, x = t0 + h, t0, self.x
            if self.event_mode or (self.changed and self.events is not None):
                x = self._settle()               # a discrete input was set, or the inputs changed
            self.changed = False
            for _ in range(MAX_EVENTS):
                te = self.next_time
                if te is not None and te <= t:   # a time event, now
                    self._set_tx(t, x)
                    x = self._settle()
                    continue
                if t >= t1:
                    break
                t, x, event = self._integrate(t, x, t1 if te is None or te > t1 else te)
                if event:
                    x = self._settle()
            else:
                raise SolverError(f"more than {MAX_EVENTS} events between t = {t0!r} s and {t1!r} s")
            self.x = x
            return 0
        except SolverError as exc:
            self.failure = str(exc)
            self.messages.append(f"[{self.name} ERROR] {exc}")
            return 3
        except Exception as exc:
            status = getattr(exc, "status", None)
            if isinstance(status, int):
                return status
            raise

    def _set_tx(self, t: float, x: Any) -> None:
        self.m.setTime(t)
        if self.nx:
            self.xb[:] = x
            self.m.setContinuousStates(self.xb, self.nx)

    def _domains(self, t: float, x: Any) -> Tuple[bool, ...]:
        """Each event indicator's domain at (t, x): z > 0 (True) or z <= 0."""
        self._set_tx(t, x)
        self.m.getEventIndicators(self.zb, self.nz)
        return tuple(z > 0.0 for z in self.zb[:self.nz])

    def _integrate(self, t: float, x: List[float], end: float) -> Tuple[float, List[float], bool]:
        """From (t, x) towards ``end`` [s]: (time, states, whether an event is due there), the FMU left at
        that time and those states.  Stops at the first state event (the first time its domain has changed)
        or step event."""
        from scipy.integrate import DOP853
        watch = self.events is not None
        if not self.nx:                          # no states: only time moves
            before = self._domains(t, x) if watch else ()
            self._set_tx(end, x)
            enter, terminate = self.m.completedIntegratorStep()
            if terminate:
                raise SolverError(f"the component asked to terminate at t = {end!r} s")
            return end, x, bool(enter) or (watch and self._domains(end, x) != before)
        solver = DOP853(self._rhs, t, x, end, rtol=self.rtol, atol=self.atol)
        before = self._domains(t, x) if watch else ()
        while True:
            message = solver.step()
            if solver.status == "failed":
                raise SolverError(f"{METHOD} from t = {t!r} s to {end!r} s: {message}")
            ta, tb, y = float(solver.t_old), float(solver.t), [float(v) for v in solver.y]
            if watch and self._domains(tb, y) != before:
                dense = solver.dense_output()
                lo, hi = ta, tb                  # domains as before at lo, changed at hi
                while True:
                    mid = 0.5 * (lo + hi)
                    if mid <= lo or mid >= hi:
                        break
                    if self._domains(mid, [float(v) for v in dense(mid)]) != before:
                        hi = mid
                    else:
                        lo = mid
                xe = [float(v) for v in dense(hi)] if hi < tb else y
                self._set_tx(hi, xe)
                return hi, xe, True
            self._set_tx(tb, y)
            enter, terminate = self.m.completedIntegratorStep()
            if terminate:
                raise SolverError(f"the component asked to terminate at t = {tb!r} s")
            if enter:
                return tb, y, True
            if solver.status == "finished":
                return tb, y, False

    def _settle(self, first: bool = False) -> List[float]:
        """The event iteration (at the start, after an input change, at an event): the states after it, and
        the next time event kept."""
        p = self.m
        if not first and not self.event_mode:
            p.enterEventMode()
        update = p.updateDiscreteStates if self.fmi3 else p.newDiscreteStates
        for _ in range(MAX_EVENTS):
            need, terminate, _, _, defined, when = update()
            if terminate:
                raise SolverError("the component asked to terminate")
            if not need:
                break
        else:
            raise SolverError(f"the event iteration did not settle in {MAX_EVENTS} iterations")
        self.next_time = float(when) if defined else None
        p.enterContinuousTimeMode()
        self.event_mode = False
        if self.nx:
            p.getContinuousStates(self.xb, self.nx)
        return list(self.xb)[:self.nx]

    def _rhs(self, tt: float, xs: Any) -> List[float]:
        p = self.m
        p.setTime(tt)
        self.xb[:] = xs
        p.setContinuousStates(self.xb, self.nx)
        if self.fmi3:
            p.getContinuousStateDerivatives(self.dxb, self.nx)
        else:
            p.getDerivatives(self.dxb, self.nx)
        return list(self.dxb)

    def _indicator(self, i: int) -> Callable[[float, List[float]], float]:
        """Event indicator ``i`` at (t, x) as a terminal DOP853 event, crossing from above."""
        def g(tt: float, xs: Any) -> float:
            p = self.m
            p.setTime(tt)
            self.xb[:] = xs
            p.setContinuousStates(self.xb, self.nx)
            p.getEventIndicators(self.zb, self.nz)
            return float(self.zb[i])
        g.terminal = True             # type: ignore[attr-defined]
        g.direction = -1              # type: ignore[attr-defined]
        return g

