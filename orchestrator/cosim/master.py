"""The master algorithm: the plant and controller FMUs co-simulated with fmpy's FMU2Slave (FMI 3.0 FMUs
through ``fmi3_slave.Fmu3Slave``, detected from the model description).

One controller sample k covers [t_k, t_(k+1)), t_k = k Ts; the plant takes
``plant_substeps`` communication steps of Ts / plant_substeps inside it.  Every
communication point is computed from its index (n * h), never summed.

* Gauss-Seidel (default): at t_k, plant outputs -> controller inputs ->
  controller outputs -> plant inputs, then step the plant (all substeps) and
  the controller.  A direct-feedthrough controller's torque is applied at once.
* Jacobi: at t_k, read every output of the last step, then set every input,
  then step both.  The controller's outputs are read before it sees y(t_k).

The hot loop uses fmpy's fmi2GetReal/fmi2SetReal with preallocated ctypes
arrays (the plant's first four outputs are the controller's inputs; the
controller's first two outputs are the plant's torques: they share memory).

A scenario with a ``[disturbance]`` section adds the TorqueDisturbance FMU: it
steps with the plant (every communication point), and its outputs d1, d2 at t_n
are set as the plant's tau_dist1, tau_dist2 before the plant steps from t_n.  It
has no inputs, so Gauss-Seidel and Jacobi give the plant the same d(t_n).  The
sink's ``u`` holds CTRL_OUT then DIST_OUT (zeros without a disturbance, whose
plant inputs are then never set: the two FMUs run exactly as without it).

An FMU call that fails (Discard, Error, Fatal) stops the run with the FMU's
logged message and the time reached; such a run is never reported complete.

Ctrl-C: while the FMUs are called, SIGINT only sets a flag (``deferred_interrupts``);
the loop looks at it before every plant step and raises KeyboardInterrupt there,
between FMU calls.  pythonfmu runs the FMUs' Python code in this interpreter, so a
KeyboardInterrupt raised wherever the main thread happens to be lands, most of the
time, inside an FMU call, where pythonfmu catches it and reports fmi2Fatal: the run
ended as a failed co-simulation instead of an interrupted one.
"""
from __future__ import annotations

import ctypes
import functools
import sys
from dataclasses import dataclass, field
from pathlib import Path
from types import FunctionType
from typing import Callable, Dict, List, Optional, cast

from scara_cosim.controller import variables as controller_vars
from scara_cosim.cosim import fractional
from scara_cosim.cosim.instance import _ABANDONED as _ABANDONED, STEPPING, _Slave, fresh
from scara_cosim.cosim.interrupts import (
    _SIGINT,
    deferred_interrupts as deferred_interrupts,
    interrupt_pending as interrupt_pending,
    note_sigint as note_sigint,
)
from scara_cosim.cosim.scenario import Scenario
from scara_cosim.disturbance import variables as dist_vars
from scara_cosim.errors import UserError
from scara_cosim.fmutools import gil_calls
from scara_cosim.fmutools.fmu_files import FmuFile, default_paths, open_fmu
from scara_cosim.plant import variables as plant_vars

# what the master moves each step, in this order
PLANT_OUT = ("q1", "q2", "qd1", "qd2", "qdd1", "qdd2", "E_kin", "E_pot", "E_total", "x_tip", "y_tip")
CTRL_IN = ("q1", "q2", "qd1", "qd2")          # = PLANT_OUT[:4]
CTRL_OUT = ("tau1", "tau2", "s1", "s2", "e1", "e2", "q1_d", "q2_d")
PLANT_IN = ("tau1", "tau2")                    # = CTRL_OUT[:2]
DIST_OUT = ("d1", "d2")                        # TorqueDisturbance outputs (0 without one)
PLANT_DIST_IN = ("tau_dist1", "tau_dist2")     # the plant inputs they drive
COLUMNS = ("time",) + PLANT_OUT + CTRL_OUT + DIST_OUT

class FmuError(RuntimeError):
    """An FMU call failed; the message holds the FMU's own log and the time reached."""

    def __init__(self, message: str, time: float):
        super().__init__(message)
        self.time = time


@dataclass
class RunInfo:
    """How a run ended."""

    completed: bool                   # reached stop_time
    stop_reason: str                  # "completed" | "stopped" (the sink asked) | "fmu_error"
    t_end: float                      # last communication point reached [s]
    message: str = ""
    n_deriv: int = 0                  # plant derivative evaluations
    log: List[str] = field(default_factory=list)


def _checked(slave, name: str) -> Callable:
    """fmpy's raw ctypes function ``name`` (no per-call logging wrapper), called with the GIL held
    (fmutools/gil_calls.py); it returns the status, which the caller checks (``_failed`` above warning)."""
    raw = getattr(slave, "_functions", {}).get(name)
    if raw is None:                      # another fmpy layout: its own checked wrapper
        return getattr(slave, name)
    return gil_calls.holding_gil(raw)


def _failed(name: str, status: int, who: Optional[_Slave] = None):
    """Raise fmpy's FMICallException for a call of ``who`` that returned ``status`` (> fmi2Warning);
    ``who`` is left in the state that status reports (``_Slave.failed``) and named by ``exc.who``."""
    from fmpy.fmi1 import FMICallException
    exc = FMICallException(function=name, status=status)
    if who is not None:
        exc.who = who                  # type: ignore[attr-defined]
        who.failed(status)
    raise exc


def _array(n: int):
    return (ctypes.c_double * n)()


def _vrs(fmu: FmuFile, names) -> ctypes.Array:
    return (ctypes.c_uint * len(names))(*(fmu.vr(n) for n in names))


class Master:
    """Co-simulates ScaraPlant and DsmcController; reusable for many runs (reset in between)."""

    def __init__(self, plant_fmu: Optional[Path] = None, controller_fmu: Optional[Path] = None,
                 echo: Optional[Callable[[str], None]] = None, disturbance_fmu: Optional[Path] = None):
        """``disturbance_fmu``: the TorqueDisturbance FMU, needed only by scenarios with a
        ``[disturbance]`` section (opened and instantiated only when given)."""
        paths = default_paths()
        self.plant_file = open_fmu(plant_fmu or paths["ScaraPlant"], "ScaraPlant",
                                   plant_vars.ROWS.keys())
        self.ctrl_file = open_fmu(controller_fmu or paths["DsmcController"], "DsmcController",
                                  controller_vars.ROWS.keys())
        self.dist_file = (None if disturbance_fmu is None else
                          open_fmu(disturbance_fmu, "TorqueDisturbance", dist_vars.ROWS.keys()))
        self.echo = echo if echo is not None else (lambda line: print(line, file=sys.stderr))
        self.plant: Optional[_Slave] = None
        self.ctrl: Optional[_Slave] = None
        self.dist: Optional[_Slave] = None
        self._active: tuple = ()           # the instances the current run uses
        # preallocated exchange buffers
        # y and u (controller outputs, then the disturbance's) side by side: a sink copies a row in one go
        both = _array(len(PLANT_OUT) + len(CTRL_OUT) + len(DIST_OUT))
        self.y = (ctypes.c_double * len(PLANT_OUT)).from_buffer(both)
        self.u = (ctypes.c_double * (len(CTRL_OUT) + len(DIST_OUT))).from_buffer(both, ctypes.sizeof(self.y))
        self.u_dist = (ctypes.c_double * len(DIST_OUT)).from_buffer(
            both, ctypes.sizeof(self.y) + len(CTRL_OUT) * ctypes.sizeof(ctypes.c_double))
        self.y_ctrl = (ctypes.c_double * len(CTRL_IN)).from_buffer(self.y)
        self.u_plant = (ctypes.c_double * len(PLANT_IN)).from_buffer(self.u)
        self.vr_plant_out = _vrs(self.plant_file, PLANT_OUT)
        self.vr_plant_in = _vrs(self.plant_file, PLANT_IN)
        self.vr_ctrl_in = _vrs(self.ctrl_file, CTRL_IN)
        self.vr_ctrl_out = _vrs(self.ctrl_file, CTRL_OUT)
        self.vr_nderiv = (ctypes.c_uint * 1)(self.plant_file.vr("n_deriv"))
        self.vr_plant_dist = _vrs(self.plant_file, PLANT_DIST_IN)
        self.vr_dist_out = None if self.dist_file is None else _vrs(self.dist_file, DIST_OUT)
        # instantiate now, so that an FMU that cannot be loaded is refused before a run writes anything
        with deferred_interrupts():
            try:
                self._fresh_instances()
            except BaseException:
                self.close()
                raise

    @property
    def guids(self) -> Dict[str, str]:
        """GUIDs of the FMUs of the last run (the disturbance's only if that run had one)."""
        out = {"ScaraPlant": self.plant_file.guid, "DsmcController": self.ctrl_file.guid}
        if self.dist_file is not None and self.dist is not None and self.dist in self._active:
            out["TorqueDisturbance"] = self.dist_file.guid
        return out

    def _instances(self):
        return (self.plant, self.ctrl, self.dist)

    # -- lifecycle ---------------------------------------------------------
    def _fresh_instances(self, with_dist: bool = True) -> None:
        """Instantiate the FMUs, or reset the live ones that a run has used (fmi2Reset) for the
        next run; the disturbance's only ``with_dist`` (a run without one leaves it untouched)."""
        todo = [("plant", self.plant_file, "plant"), ("ctrl", self.ctrl_file, "controller")]
        if self.dist_file is not None and with_dist:
            todo.append(("dist", self.dist_file, "disturbance"))
        for attr, fmu_file, name in todo:
            setattr(self, attr, fresh(getattr(self, attr), functools.partial(_Slave, fmu_file, name, self.echo)))

    def close(self) -> None:
        """Terminate and free the instances."""
        for inst in self._instances():
            if inst is not None:
                inst.close()
        self.plant = self.ctrl = self.dist = None

    def __enter__(self) -> "Master":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- one run -----------------------------------------------------------
    def run(self, sc: Scenario, sink: Callable[[float, ctypes.Array, ctypes.Array], bool],
            progress: Optional[Callable[[float], None]] = None) -> RunInfo:
        """Co-simulate ``sc``; ``sink(t, y, u)`` gets every plant communication point and returns
        False to stop (e.g. divergence).  ``progress(t)`` is called about 200 times per run.
        Ctrl-C raises KeyboardInterrupt between FMU calls (``deferred_interrupts``)."""
        with deferred_interrupts():
            try:
                self._fresh_instances(sc.disturbance is not None)
                return self._run(sc, cast(_Slave, self.plant), cast(_Slave, self.ctrl), sink, progress)
            except KeyboardInterrupt:
                # without a deferring handler (not the main thread) the FMUs may be mid-call
                self.close()
                raise

    def _run(self, sc, plant: _Slave, ctrl: _Slave, sink, progress) -> RunInfo:
        Ts = sc.Ts
        m = sc.experiment["plant_substeps"]
        n_samples = int(round(sc.experiment["stop_time"] / Ts))
        stop = n_samples * Ts
        h = Ts / m
        t = 0.0
        phase = "initialisation"
        dist = None
        if sc.disturbance is not None:
            if self.dist is None:
                raise UserError(f"scenario {sc.name} has a [disturbance] section, but the master was "
                                f"given no TorqueDisturbance FMU")
            dist = self.dist
        self._active = (plant, ctrl) + ((dist,) if dist is not None else ())
        for inst in self._active:
            inst.used = True                 # reset before the next run that needs it
        try:
            fmus = [(plant, sc.plant, plant_vars.TABLE), (ctrl, sc.controller, controller_vars.TABLE)]
            if dist is not None:     # first: the plant starts with d(0) at its inputs (as libcosim does)
                fmus.insert(0, (dist, sc.disturbance, dist_vars.TABLE))
            for inst, values, table in fmus:
                inst.setup(0.0, stop)
                inst.set_start_values(values, table)
                inst.enter()
                if inst is plant and dist is not None:
                    inst.call(inst.slave.setReal, list(self.vr_plant_dist), list(self.u_dist))
                inst.initialised()
                if inst is dist:
                    assert self.vr_dist_out is not None          # set with the disturbance FMU
                    self.u_dist[:] = inst.call(inst.slave.getReal, list(self.vr_dist_out))
            phase = "stepping"
            get_p, set_p, step_p = (_checked(plant.slave, f) for f in ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep"))
            get_c, set_c, step_c = (_checked(ctrl.slave, f) for f in ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep"))
            cp, cc = plant.slave.component, ctrl.slave.component
            y, u, y_c, u_p = self.y, self.u, self.y_ctrl, self.u_plant
            vpo, vpi, vci, vco = self.vr_plant_out, self.vr_plant_in, self.vr_ctrl_in, self.vr_ctrl_out
            npo, nco = len(PLANT_OUT), len(CTRL_OUT)
            jacobi = sc.master["algorithm"] == "jacobi"
            d = controller_vars.delay_fraction(sc.controller)
            frac = 0.0 < d < 1.0
            every = max(1, n_samples // 200)
            one = m == 1 and dist is None and not frac     # one plant step per sample (the loop below, j = 0)
            # a sink object's own __call__, bound: calling the object itself goes through its type's slot
            push = sink.__call__ if isinstance(vars(type(sink)).get("__call__"), FunctionType) else sink
            interrupted = _SIGINT
            GET, SET, STEP = "fmi2GetReal", "fmi2SetReal", "fmi2DoStep"
            for i in range(len(DIST_OUT)):
                u[nco + i] = 0.0
            if dist is not None:
                get_d, step_d = (_checked(dist.slave, f) for f in ("fmi2GetReal", "fmi2DoStep"))
                cd, vdo, vpd, u_d = dist.slave.component, self.vr_dist_out, self.vr_plant_dist, self.u_dist
                if (st := get_d(cd, vdo, 2, u_d)) > 1:
                    _failed(GET, st, dist)
                if (st := set_p(cp, vpd, 2, u_d)) > 1:
                    _failed(SET, st, plant)
            if (st := get_p(cp, vpo, npo, y)) > 1:
                _failed(GET, st, plant)
            if frac:
                who = {"p": plant, "c": ctrl, "d": dist}
                io = fractional.Io(step_p, get_p, set_p, cp, vpo, npo, vpi, u_p, y, u, step_c, get_c, cc, vco, nco,
                                   (step_d, get_d, cd, vdo, vpd, u_d) if dist is not None else None,
                                   lambda name, st, w: _failed(name, st, who[w]))
            for k in range(n_samples):
                t = k * Ts
                if jacobi:
                    if (st := get_c(cc, vco, nco, u)) > 1:          # outputs of the last step first
                        _failed(GET, st, ctrl)
                    if (st := set_c(cc, vci, 4, y_c)) > 1:
                        _failed(SET, st, ctrl)
                else:
                    if (st := set_c(cc, vci, 4, y_c)) > 1:
                        _failed(SET, st, ctrl)
                    if (st := get_c(cc, vco, nco, u)) > 1:
                        _failed(GET, st, ctrl)
                if (st := set_p(cp, vpi, 2, u_p)) > 1:
                    _failed(SET, st, plant)
                if one:             # h = Ts / 1 = Ts exactly: the times and steps of the loop below
                    if interrupted[0]:
                        raise KeyboardInterrupt
                    if not push(t, y, u):
                        return self._ended(False, "stopped", t, "")
                    dt = (k + 1) * Ts - t
                    if (st := step_p(cp, t, dt, 1)) > 1:
                        _failed(STEP, st, plant)
                    if (st := get_p(cp, vpo, npo, y)) > 1:
                        _failed(GET, st, plant)
                    if (st := step_c(cc, t, dt, 1)) > 1:
                        _failed(STEP, st, ctrl)
                elif frac:          # the torque of sample k starts to act at t_k + d Ts
                    t_stop = fractional.sample(k, Ts, m, d, sink, io, interrupted)
                    if t_stop is not None:
                        return self._ended(False, "stopped", t_stop, "")
                else:
                    for j in range(m):
                        n = k * m + j
                        tj = n * h
                        if interrupted[0]:
                            raise KeyboardInterrupt
                        if not push(tj, y, u):
                            return self._ended(False, "stopped", tj, "")
                        if (st := step_p(cp, tj, (n + 1) * h - tj, 1)) > 1:
                            _failed(STEP, st, plant)
                        if dist is not None:
                            if (st := step_d(cd, tj, (n + 1) * h - tj, 1)) > 1:
                                _failed(STEP, st, dist)
                            if (st := get_d(cd, vdo, 2, u_d)) > 1:
                                _failed(GET, st, dist)
                            if (st := set_p(cp, vpd, 2, u_d)) > 1:
                                _failed(SET, st, plant)
                        if (st := get_p(cp, vpo, npo, y)) > 1:
                            _failed(GET, st, plant)
                    if (st := step_c(cc, t, (k + 1) * Ts - t, 1)) > 1:
                        _failed(STEP, st, ctrl)
                if progress is not None and k % every == 0:
                    progress(t)
            t = stop
            # the final point: the controller's sample at stop_time as the master would use it
            if jacobi:
                if (st := get_c(cc, vco, nco, u)) > 1:
                    _failed(GET, st, ctrl)
            else:
                if (st := set_c(cc, vci, 4, y_c)) > 1:
                    _failed(SET, st, ctrl)
                if (st := get_c(cc, vco, nco, u)) > 1:
                    _failed(GET, st, ctrl)
            if not push(stop, y, u):
                return self._ended(False, "stopped", stop, "")
            if progress is not None:
                progress(stop)
            return self._ended(True, "completed", stop, "")
        except Exception as exc:
            from fmpy.fmi1 import FMICallException
            if not isinstance(exc, FMICallException):
                raise
            which = self._culprit(plant, ctrl, dist)
            msg = f"{phase} failed at t = {t:.6g} s: {exc} {which}"
            if "fatal" in str(exc).lower():
                for inst in (plant, ctrl) + ((dist,) if dist is not None else ()):
                    if any(" FATAL]" in m for m in inst.messages):
                        inst.abandon()
                    else:
                        inst.close()
            return self._ended(False, "fmu_error", t, msg)

    def _culprit(self, plant: _Slave, ctrl: _Slave, dist: Optional[_Slave] = None) -> str:
        lines = [m for inst in (plant, ctrl, dist) if inst is not None for m in inst.messages
                 if not m.split("]")[0].endswith(("OK", "WARNING"))]
        return lines[-1] if lines else "(no message from the FMUs)"

    def _ended(self, completed: bool, reason: str, t: float, message: str) -> RunInfo:
        n_deriv = 0
        if self.plant is not None and self.plant.state == STEPPING:
            try:
                n_deriv = self.plant.slave.getInteger(list(self.vr_nderiv))[0]
            except Exception:
                pass
        active = [inst for inst in self._active if inst is not None]
        for inst in active:
            inst.terminate()            # once, where the instance's state allows it
        log = [m for inst in active for m in inst.messages]
        return RunInfo(completed, reason, t, message, n_deriv, log)
