"""A Model Exchange component behind the calls the master makes of a Co-Simulation one.

The master steps every component with ``get``, ``set`` and ``step`` (cosim/loop.py); for an FMI 3.0 Model
Exchange FMU (fmpy's FMU3Model) these are Python functions: between two communication points the inputs are
held and scipy's DOP853 (explicit Runge-Kutta 8(5,3), error control on every state) integrates
dx/dt = f(t, x, u) of the FMU (fmi3SetTime, fmi3SetContinuousStates, fmi3GetContinuousStateDerivatives)
with the component's tolerances (our plant's ``rtol`` and ``atol``); the solver restarts at every point.

Events: where the FMU has event indicators (our plant's Coulomb friction, plant.fc1 or fc2 > 0), they are
DOP853's terminal events (crossing from above): at each one, and before the first step after its inputs
changed, the component enters Event Mode, iterates fmi3UpdateDiscreteStates (the plant sets a rate that
reached zero to exactly zero and chooses the friction modes), reads the states back and restarts.

The outputs at a point are read before new inputs are set there (the master reads after the step), so
that our plant's qdd1, qdd2 are the accelerations under the torques held over the last interval, as the
Co-Simulation plant's.  ``n_deriv`` counts the derivative evaluations the solver asked for.
"""
from __future__ import annotations

import ctypes
import os
from typing import Any, Callable, Dict, List

from scara_cosim.cosim import loop as loop_mod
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
    """One Model Exchange instance with its messages collected; the master's instance interface."""

    def __init__(self, fmu: FmuFile, name: str, echo: Callable[[str], None]):
        from fmpy.fmi3 import FMU3Model

        self.fmu, self.name, self.echo = fmu, name, echo
        self.messages: List[str] = []
        self.state = FREED
        self.used = False
        self.failure = ""
        cwd = os.getcwd()
        try:
            self.m = FMU3Model(guid=fmu.guid, unzipDirectory=str(fmu.unzipdir),
                               modelIdentifier=fmu.model_description.modelExchange.modelIdentifier, instanceName=name)
            self.m.instantiate(loggingOn=True, logMessage=self._log)
        except Exception as exc:
            why = " ".join(self.messages) or " ".join(str(exc).split())
            raise UserError(f"FMU {fmu.path} cannot be loaded or instantiated: {why}; rebuild it with "
                            f"'scara-cosim build --fmi-version 3 --interface model-exchange'") from None
        finally:
            os.chdir(cwd)
        self.state = INSTANTIATED
        md = fmu.model_description
        self.nx = md.numberOfContinuousStates if hasattr(md, "numberOfContinuousStates") else 0
        self.nz = md.numberOfEventIndicators if hasattr(md, "numberOfEventIndicators") else 0
        self.rtol, self.atol = 1e-6, 1e-9
        self.with_events = self.nz > 0
        self.slave = self           # the master sets start values and reads through it (setReal, getReal)
        self.s = self.m             # ... and an FMI 3.0 one's typed setters (setFloat64, setInt32, ...)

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
        self.m.enterInitializationMode(tolerance=self.rtol, startTime=self.start, stopTime=self.stop)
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
        self.m.setFloat64(vrs, values)

    def getReal(self, vrs: List[int]) -> List[float]:
        return self.m.getFloat64(vrs)

    def setInteger(self, vrs: List[int], values: List[int]) -> None:
        self.m.setInt32(vrs, values)

    def setBoolean(self, vrs: List[int], values: List[bool]) -> None:
        self.m.setBoolean(vrs, values)

    def get_integer(self, vr: int) -> int:
        return int(self.m.getInt32([vr])[0])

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
            self.terminate()
            if self.alive:
                self.state = FREED
                try:
                    self.m.freeInstance()
                except Exception:
                    pass

    # -- the loop's calls -----------------------------------------------------------------------------
    def calls(self) -> loop_mod.Calls:
        """get, set and step with the raw calls' signature, each returning an FMI status."""
        from scipy.integrate import solve_ivp  # noqa: F401  (an engine that needs it says so before a run)
        return loop_mod.Calls(None, self._get, self._set, self._step,
                              names=("fmi3GetFloat64", "fmi3SetFloat64", f"{METHOD} integration"))

    def _get(self, _c: Any, vrs: Any, n: int, buf: Any) -> int:
        try:
            buf[:n] = self.m.getFloat64(list(vrs))
            return 0
        except Exception as exc:
            return int(getattr(exc, "status", 3))

    def _set(self, _c: Any, vrs: Any, n: int, buf: Any) -> int:
        try:
            self.m.setFloat64(list(vrs), list(buf[:n]))
            self.changed = True
            return 0
        except Exception as exc:
            return int(getattr(exc, "status", 3))

    def _step(self, _c: Any, t0: float, h: float, _flag: int) -> int:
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

    def _settle(self, first: bool = False) -> List[float]:
        """The event iteration (at the start, after an input change, at an event): the states after it."""
        p = self.m
        if not first:
            p.enterEventMode()
        while True:
            need, terminate, _, _, _, _ = p.updateDiscreteStates()
            if terminate:
                raise SolverError("the component asked to terminate")
            if not need:
                break
        p.enterContinuousTimeMode()
        p.getContinuousStates(self.xb, self.nx)
        return list(self.xb)

    def _rhs(self, tt: float, xs: Any) -> List[float]:
        p = self.m
        p.setTime(tt)
        self.xb[:] = xs
        p.setContinuousStates(self.xb, self.nx)
        p.getContinuousStateDerivatives(self.dxb, self.nx)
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

