"""The ``model-exchange`` engine: the Model Exchange plant integrated by a solver of the master's own.

The continuous arm under the sampled controller, as FMI importers with their own solvers build
it: ScaraPlant.fmu is the FMI 3.0 Model Exchange FMU (``build --fmi-version 3 --interface
model-exchange``, fmpy's FMU3Model), DsmcController.fmu (and TorqueDisturbance.fmu) Co-Simulation
FMUs stepped as ``master.py`` steps them, Gauss-Seidel or Jacobi, at the same communication points
t_n = n h, h = Ts / plant_substeps.  Between two points the plant's inputs are held and scipy's
DOP853 (explicit Runge-Kutta 8(5,3), error control on every state) integrates
dx/dt = f(t, x, u) of the FMU (fmi3SetTime, fmi3SetContinuousStates,
fmi3GetContinuousStateDerivatives) with the scenario's plant.rtol and plant.atol as its
tolerances; the solver restarts at every point, where the inputs jump.  The plant's outputs at
t_n are read before new inputs are set, so that qdd1, qdd2 are, as the Co-Simulation plant's,
the accelerations under the torques held over the last interval.

With Coulomb friction (plant.fc1 or fc2 > 0) the plant's two event indicators are DOP853's
terminal events (crossing from above): at each one, and after every change of the inputs, the
master enters Event Mode, iterates fmi3UpdateDiscreteStates (the plant sets a rate that reached
zero to exactly zero and chooses the friction modes), reads the states back and restarts.

Refused before a run (``check``): what the Model Exchange plant refuses (the Euler integrator)
and a computation delay that is a fraction of Ts.  ``n_deriv`` counts the derivative evaluations
the solver asked for.
"""
from __future__ import annotations

import ctypes
import os
import sys
from pathlib import Path
from types import FunctionType
from typing import Any, Callable, Dict, List, Optional, Tuple

from scara_cosim.controller import variables as controller_vars
from scara_cosim.cosim.instance import _Slave
from scara_cosim.cosim.interrupts import _SIGINT, deferred_interrupts
from scara_cosim.cosim.master import (
    CTRL_IN,
    CTRL_OUT,
    DIST_OUT,
    PLANT_DIST_IN,
    PLANT_IN,
    PLANT_OUT,
    RunInfo,
    _checked,
    _failed,
)
from scara_cosim.cosim.scenario import Scenario
from scara_cosim.disturbance import variables as dist_vars
from scara_cosim.errors import UserError
from scara_cosim.fmi_runtime import spec
from scara_cosim.fmutools.fmu_files import FmuFile, default_paths, open_fmu
from scara_cosim.plant import model_exchange, variables as plant_vars

ENGINE = "model-exchange"
METHOD = "DOP853"                   # scipy.integrate.solve_ivp's method
MAX_EVENTS = 1000                   # friction events in one communication step: beyond, the run fails
_STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL"]


_ABANDONED: List["_MePlant"] = []     # plant instances that reported fmi3Fatal (see _MePlant.abandon)


class SolverError(RuntimeError):
    """The master's solver could not integrate the plant over one interval."""


def check(sc: Scenario) -> None:
    """UserError (one line) when this engine cannot run ``sc``."""
    why = model_exchange.refusal(sc.plant)
    if why is not None:
        raise UserError(f"engine {ENGINE!r}: {why}")
    d = controller_vars.delay_fraction(sc.controller)
    if 0.0 < d < 1.0:
        raise UserError(f"engine {ENGINE!r}: controller.delay_fraction = {d!r}: a delay that is a fraction of Ts "
                        f"is not supported here; allowed: 0, or computation_delay = true (the engine 'fmpy' runs it)")


def open_master(fmu_dir: Optional[Path], quiet: bool, echo: Callable[[str], None],
                with_disturbance: bool) -> "MeMaster":
    """The engine on the FMUs of ``fmu_dir`` (default: the Model Exchange set, built when missing or stale)."""
    from scara_cosim.fmutools import build, build_me

    try:
        folder = build_me.ensure_fmus(fmu_dir, quiet)
    except build.BuildError as exc:
        raise UserError(str(exc)) from None
    paths = default_paths(folder)
    return MeMaster(paths["ScaraPlant"], paths["DsmcController"], echo=echo,
                    disturbance_fmu=paths["TorqueDisturbance"] if with_disturbance else None)


class _MePlant:
    """The Model Exchange plant instance (fmpy FMU3Model) with its messages collected."""

    def __init__(self, fmu: FmuFile, echo: Callable[[str], None]):
        from fmpy.fmi3 import FMU3Model

        self.fmu, self.echo, self.alive = fmu, echo, False
        self.messages: List[str] = []
        cwd = os.getcwd()
        try:
            self.m = FMU3Model(guid=fmu.guid, unzipDirectory=str(fmu.unzipdir),
                               modelIdentifier=fmu.model_description.modelExchange.modelIdentifier,
                               instanceName="plant")
            self.m.instantiate(loggingOn=True, logMessage=self._log)
        except Exception as exc:
            why = " ".join(self.messages) or " ".join(str(exc).split())
            raise UserError(f"FMU {fmu.path} cannot be loaded or instantiated: {why}; rebuild it with "
                            f"'scara-cosim build --fmi-version 3 --interface model-exchange'") from None
        finally:
            os.chdir(cwd)
        self.alive = True

    def _log(self, env, status, category, message) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        line = f"[plant {_STATUS[status] if 0 <= status < len(_STATUS) else status}] {text}"
        self.messages.append(line)
        if status != 0:
            self.echo(line)

    def abandon(self) -> None:
        """After fmi3Fatal: never call the instance again, never free it (as ``master._Slave.abandon``:
        pythonfmu3, too, has released the instance's Python objects when it reported the error)."""
        if self.alive:
            self.alive = False
            _ABANDONED.append(self)

    def close(self) -> None:
        if self.alive:
            self.alive = False
            for call in (self.m.terminate, self.m.freeInstance):
                try:
                    call()
                except Exception:
                    pass


class MeMaster:
    """The engine: ``run(sc, sink, progress) -> RunInfo``, ``guids``, ``close()`` (as ``master.Master``)."""

    def __init__(self, plant_fmu: Path, controller_fmu: Path, echo: Optional[Callable[[str], None]] = None,
                 disturbance_fmu: Optional[Path] = None):
        self.echo = echo if echo is not None else (lambda line: print(line, file=sys.stderr))
        self.plant_file = open_fmu(plant_fmu, "ScaraPlant", plant_vars.ROWS.keys(), model_exchange=True)
        self.ctrl_file = open_fmu(controller_fmu, "DsmcController", controller_vars.ROWS.keys())
        self.dist_file = (None if disturbance_fmu is None else
                          open_fmu(disturbance_fmu, "TorqueDisturbance", dist_vars.ROWS.keys()))
        self.plant: Optional[_MePlant] = None
        self.ctrl: Optional[_Slave] = None
        self.dist: Optional[_Slave] = None
        self.used = False
        try:
            self.plant = _MePlant(self.plant_file, self.echo)
            self.ctrl = _Slave(self.ctrl_file, "controller", self.echo)
            if self.dist_file is not None:
                self.dist = _Slave(self.dist_file, "disturbance", self.echo)
        except BaseException:
            self.close()
            raise
        both = (ctypes.c_double * (len(PLANT_OUT) + len(CTRL_OUT) + len(DIST_OUT)))()
        self.y = (ctypes.c_double * len(PLANT_OUT)).from_buffer(both)
        self.u = (ctypes.c_double * (len(CTRL_OUT) + len(DIST_OUT))).from_buffer(both, ctypes.sizeof(self.y))
        self._with_dist = False

    @property
    def guids(self) -> Dict[str, str]:
        """The FMUs' GUIDs (FMI 3.0: instantiation tokens) of the last run."""
        out = {"ScaraPlant": self.plant_file.guid, "DsmcController": self.ctrl_file.guid}
        if self.dist_file is not None and self._with_dist:
            out["TorqueDisturbance"] = self.dist_file.guid
        return out

    def close(self) -> None:
        """Terminate and free the instances."""
        for inst in (self.plant, self.ctrl, self.dist):
            if inst is not None:
                inst.close()
        self.plant = self.ctrl = self.dist = None

    def __enter__(self) -> "MeMaster":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self, sc: Scenario, sink: Callable[..., bool],
            progress: Optional[Callable[[float], None]] = None) -> RunInfo:
        """Co-simulate ``sc`` once (an instance runs one scenario); ``sink(t, y, u)`` gets every
        communication point and returns False to stop; ``progress(t)`` about 200 times."""
        check(sc)
        if self.used or self.plant is None or self.ctrl is None:
            raise RuntimeError("a MeMaster runs one scenario: open another")
        if sc.disturbance is not None and self.dist is None:
            raise UserError(f"scenario {sc.name} has a [disturbance] section, but the engine was given no "
                            f"TorqueDisturbance FMU")
        self.used = True
        self._with_dist = sc.disturbance is not None
        with deferred_interrupts():
            try:
                return self._run(sc, sink, progress)
            except KeyboardInterrupt:
                self.close()
                raise

    def _run(self, sc: Scenario, sink, progress) -> RunInfo:
        from fmpy.fmi1 import FMICallException

        plant, ctrl = self.plant, self.ctrl
        assert plant is not None and ctrl is not None            # checked by run
        dist = self.dist if self._with_dist else None
        self._where = ("initialisation", 0.0)
        try:
            return self._loop(sc, plant, ctrl, dist, sink, progress)
        except (FMICallException, SolverError) as exc:
            lines = [m for inst in (plant, ctrl, dist) if inst is not None for m in inst.messages
                     if not m.split("]")[0].endswith(("OK", "WARNING"))]
            phase, t = self._where
            msg = f"{phase} failed at t = {t:.6g} s: {exc} {lines[-1] if lines else '(no message from the FMUs)'}"
            info = self._ended(False, "fmu_error", t, msg)
            for inst in (plant, ctrl, dist):     # after fmi3Fatal an instance is never called again
                if inst is not None and any(" FATAL]" in line for line in inst.messages):
                    inst.abandon()
            return info

    def _loop(self, sc: Scenario, plant: _MePlant, ctrl: _Slave, dist: Optional[_Slave], sink, progress) -> RunInfo:
        from scipy.integrate import solve_ivp

        p, Ts = plant.m, sc.Ts
        m = sc.experiment["plant_substeps"]
        n_samples = int(round(sc.experiment["stop_time"] / Ts))
        stop, h = n_samples * Ts, Ts / m
        rtol, atol = sc.plant["rtol"], sc.plant["atol"]
        vr = self.plant_file.vr
        vpo, vpi, vpd = ([vr(n) for n in names] for names in (PLANT_OUT, PLANT_IN, PLANT_DIST_IN))
        vci, vco = ([self.ctrl_file.vr(n) for n in names] for names in (CTRL_IN, CTRL_OUT))
        y, u = self.y, self.u
        nco = len(CTRL_OUT)
        for i in range(len(DIST_OUT)):
            u[nco + i] = 0.0
        cs: List[Tuple[_Slave, Dict[str, Any], Any]] = [(ctrl, sc.controller, controller_vars.TABLE)]
        if dist is not None and sc.disturbance is not None:
            cs.insert(0, (dist, sc.disturbance, dist_vars.TABLE))
        for inst, values, table in cs:
            inst.used = True
            inst.setup(0.0, stop)
            inst.set_start_values(values, table)
            inst.enter()
            inst.initialised()
        reals = [(vr(n), float(v)) for n, v in sc.plant.items() if plant_vars.ROWS[n].type == spec.REAL]
        ints = [(vr(n), int(v)) for n, v in sc.plant.items() if plant_vars.ROWS[n].type == spec.INTEGER]
        p.setFloat64([v for v, _ in reals], [x for _, x in reals])
        p.setInt32([v for v, _ in ints], [x for _, x in ints])
        p.enterInitializationMode(tolerance=rtol, startTime=0.0, stopTime=stop)
        if dist is not None:
            u[nco:] = dist.slave.getReal(list(self.dist_file.vr(n) for n in DIST_OUT))   # type: ignore[union-attr]
            p.setFloat64(vpd, list(u[nco:]))
        p.exitInitializationMode()
        n = len(model_exchange.STATES)
        xb, dxb = (ctypes.c_double * n)(), (ctypes.c_double * n)()
        coulomb = sc.plant["fc1"] > 0.0 or sc.plant["fc2"] > 0.0

        def settle(first: bool = False) -> List[float]:
            """The event iteration (at the start, after an input change, at a friction event): the states after it."""
            if not first:
                p.enterEventMode()
            while True:
                need, terminate, _, _, _, _ = p.updateDiscreteStates()
                if terminate:
                    raise SolverError("the plant asked to terminate")
                if not need:
                    break
            p.enterContinuousTimeMode()
            p.getContinuousStates(xb, n)
            return list(xb)

        x = settle(first=True)

        def rhs(tt: float, xs) -> List[float]:
            p.setTime(tt)
            xb[:] = xs
            p.setContinuousStates(xb, n)
            p.getContinuousStateDerivatives(dxb, n)
            return list(dxb)

        events = [self._indicator(p, xb, i) for i in range(len(model_exchange.INDICATORS))] if coulomb else None

        y[:] = p.getFloat64(vpo)
        step_c, cc = _checked(ctrl.slave, "fmi2DoStep"), ctrl.slave.component
        step_d = None if dist is None else _checked(dist.slave, "fmi2DoStep")
        vdo = None if dist is None else [self.dist_file.vr(nm) for nm in DIST_OUT]    # type: ignore[union-attr]
        jacobi = sc.master["algorithm"] == "jacobi"
        every = max(1, n_samples // 200)
        push = sink.__call__ if isinstance(vars(type(sink)).get("__call__"), FunctionType) else sink
        interrupted = _SIGINT
        for k in range(n_samples):
            t = k * Ts
            if jacobi:
                u[:nco] = ctrl.slave.getReal(vco)
                ctrl.slave.setReal(vci, list(y[:len(CTRL_IN)]))
            else:
                ctrl.slave.setReal(vci, list(y[:len(CTRL_IN)]))
                u[:nco] = ctrl.slave.getReal(vco)
            p.setFloat64(vpi, list(u[:len(PLANT_IN)]))
            if coulomb:
                x = settle()
            for j in range(m):
                tj, t1 = (k * m + j) * h, (k * m + j + 1) * h
                if interrupted[0]:
                    raise KeyboardInterrupt
                if not push(tj, y, u):
                    return self._ended(False, "stopped", tj, "")
                self._where = ("stepping", tj)
                ta = tj
                for _ in range(MAX_EVENTS):
                    sol = solve_ivp(rhs, (ta, t1), x, method=METHOD, rtol=rtol, atol=atol, events=events)
                    if sol.status < 0:
                        raise SolverError(f"{METHOD} from t = {ta!r} s to {t1!r} s: {sol.message}")
                    x, ta = [float(v) for v in sol.y[:, -1]], float(sol.t[-1])
                    if sol.status == 0:
                        break
                    self._where = ("stepping", ta)
                    rhs(ta, x)                           # a friction event at ta
                    x = settle()
                    if ta >= t1:
                        break
                else:
                    raise SolverError(f"more than {MAX_EVENTS} friction events between t = {tj!r} s and {t1!r} s")
                rhs(t1, x)                               # the state at t1 (and the time) set last
                p.completedIntegratorStep()
                y[:] = p.getFloat64(vpo)
                if dist is not None and step_d is not None:
                    if (st := step_d(dist.slave.component, tj, t1 - tj, 1)) > 1:
                        _failed("fmi2DoStep", st)
                    u[nco:] = dist.slave.getReal(vdo)
                    p.setFloat64(vpd, list(u[nco:]))
                    if coulomb and j + 1 < m:
                        x = settle()     # the disturbance's new torques within the sample
            if (st := step_c(cc, t, (k + 1) * Ts - t, 1)) > 1:
                _failed("fmi2DoStep", st)

            if progress is not None and k % every == 0:
                progress(t)
        if jacobi:
            u[:nco] = ctrl.slave.getReal(vco)
        else:
            ctrl.slave.setReal(vci, list(y[:len(CTRL_IN)]))
            u[:nco] = ctrl.slave.getReal(vco)
        if not push(stop, y, u):
            return self._ended(False, "stopped", stop, "")
        if progress is not None:
            progress(stop)
        return self._ended(True, "completed", stop, "")

    @staticmethod
    def _indicator(p, xb, i: int) -> Callable[[float, List[float]], float]:
        """Event indicator ``i`` of the plant at (t, x) as a terminal DOP853 event, crossing from above."""
        nz = len(model_exchange.INDICATORS)
        zb = (ctypes.c_double * nz)()

        def g(tt: float, xs) -> float:
            p.setTime(tt)
            xb[:] = xs
            p.setContinuousStates(xb, len(xb))
            p.getEventIndicators(zb, nz)
            return zb[i]
        g.terminal = True             # type: ignore[attr-defined]
        g.direction = -1              # type: ignore[attr-defined]
        return g

    def _ended(self, completed: bool, reason: str, t: float, message: str) -> RunInfo:
        n_deriv = 0
        log: List[str] = []
        if self.plant is not None and self.plant.alive:
            try:
                n_deriv = self.plant.m.getInt32([self.plant_file.vr("n_deriv")])[0]
            except Exception:
                pass
        for inst in (self.plant, self.ctrl, self.dist if self._with_dist else None):
            if inst is not None:
                log += inst.messages
        return RunInfo(completed, reason, t, message, n_deriv, log)

