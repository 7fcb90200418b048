"""The master for a loop with a foreign FMU: any FMI 2.0 or 3.0 Co-Simulation plant or controller.

The same sample semantics as ``master.py``: sample k covers [t_k, t_(k+1)), t_k = k Ts, the plant
takes ``plant_substeps`` steps of Ts / plant_substeps inside it, every time computed from its
index.  Gauss-Seidel: at t_k plant outputs -> controller inputs, then the controller's outputs
-> plant inputs, then both step; Jacobi: the controller's outputs are read before it sees
y(t_k).  Whether the torque of y(t_k) acts at once is the controller's own: an FMU with direct
feedthrough computes its outputs from the inputs just set; one without holds the outputs of its
last step, so the torque of y(t_k) acts from t_(k+1).

Values move along ``cosim/wiring.py`` links (by name, or ``[connections]``), each converted
between the two ends' declared units.  Every call's status is checked: a failing call, an
exception inside an FMU (pythonfmu reports it as fmi2Fatal) or a non-finite output stops the
run with one line naming the component, the call and the time; the rows so far are kept.
"""
from __future__ import annotations

import functools
import math
import sys
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, cast

from scara_cosim.cosim import formatted_log, wiring as wiring_mod
from scara_cosim.cosim.instance import _one_line, _Slave, fresh
from scara_cosim.cosim.interrupts import _SIGINT, deferred_interrupts
from scara_cosim.cosim.master import RunInfo
from scara_cosim.cosim.scenario import Scenario
from scara_cosim.errors import UserError
from scara_cosim.fmutools import build
from scara_cosim.fmutools.fmu_files import FmuFile, open_foreign

ROLE_MODEL = {"plant": "ScaraPlant", "controller": "DsmcController", "disturbance": "TorqueDisturbance"}
NAMES = {"plant": "plant", "controller": "controller", "disturbance": "disturbance"}


class StepFailed(RuntimeError):
    """A call of one component failed: the message names the component, the call and the time."""

    def __init__(self, message: str, time: float, fatal: bool):
        super().__init__(message)
        self.time, self.fatal = time, fatal


def columns(sc: Scenario) -> Tuple[List[Tuple[str, str, str]], List[str]]:
    """The result columns of ``sc`` after time: (role, variable, column name) of every Real output of
    every FMU (prefixed ``role.`` where two FMUs share a name), and the reference columns that the
    master adds for a foreign controller (q1_d, q2_d, e1, e2; prefixed ``reference.`` on a clash)."""
    infos = describe(sc)
    outs = [(role, v.name) for role, info in infos.items() for v in info.variables.values()
            if v.causality == "output" and v.type == "Real" and v.raw in ("", "Real", "Float64")]
    count: Dict[str, int] = {}
    for _, name in outs:
        count[name] = count.get(name, 0) + 1
    cols = [(role, name, f"{role}.{name}" if count[name] > 1 else name) for role, name in outs]
    taken = {c for _, _, c in cols}
    extra = [] if "controller" not in sc.foreign else [
        n if n not in taken else f"reference.{n}" for n in ("q1_d", "q2_d", "e1", "e2")]
    return cols, extra


def describe(sc: Scenario) -> Dict[str, Any]:
    """role -> FmuInfo of the loop's FMUs (ours described from their variable tables)."""
    out: Dict[str, Any] = {}
    for role in ("plant", "controller", "disturbance"):
        if role == "disturbance" and sc.disturbance is None:
            continue
        out[role] = sc.foreign.get(role) or wiring_mod.ours(ROLE_MODEL[role])
    return out


class ForeignMaster:
    """Co-simulates a loop in which the plant or the controller (or both) is a foreign FMU.

    ``fmus``: role -> FMU path (our own FMUs where the role is ours).  Reusable for many runs of
    scenarios with the same FMUs (instances are reset in between)."""

    def __init__(self, fmus: Dict[str, Path], echo: Optional[Callable[[str], None]] = None):
        self.files: Dict[str, FmuFile] = {}
        for role, path in fmus.items():
            self.files[role] = open_foreign(Path(path), NAMES[role])
        self.echo = echo if echo is not None else (lambda line: print(line, file=sys.stderr))
        self.inst: Dict[str, Optional[_Slave]] = {role: None for role in self.files}
        self._active: Tuple[str, ...] = ()
        # a native FMI 2.0 FMU's messages are printf formats with arguments (cosim/formatted_log.py)
        native = {role: not (f.unzipdir / "resources" / "slavemodule.txt").is_file()
                  and not f.model_description.fmiVersion.startswith("3.") for role, f in self.files.items()}
        self._formatting = any(native.values()) and formatted_log.acquire()
        self.formatted = {role: n and self._formatting for role, n in native.items()}
        with deferred_interrupts():
            try:
                for role in self.files:
                    self.inst[role] = self._slave(role)
            except BaseException:
                self.close()
                raise

    @property
    def guids(self) -> Dict[str, str]:
        """role -> GUID (FMI 3.0: instantiation token) of the FMUs of the last run."""
        return {role: self.files[role].guid for role in (self._active or tuple(self.files))}

    def close(self) -> None:
        """Terminate and free the instances."""
        for role, inst in self.inst.items():
            if inst is not None:
                inst.close()
            self.inst[role] = None
        if self._formatting:
            self._formatting = False
            formatted_log.release()

    def __enter__(self) -> "ForeignMaster":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _slave(self, role: str) -> _Slave:
        return _Slave(self.files[role], NAMES[role], self.echo, formatted=self.formatted[role])

    def _fresh(self, roles: Sequence[str]) -> None:
        for role in roles:
            self.inst[role] = fresh(self.inst.get(role), functools.partial(self._slave, role))

    # -- one run -----------------------------------------------------------
    def run(self, sc: Scenario, sink: Callable[[float, Sequence[float]], bool],
            progress: Optional[Callable[[float], None]] = None) -> RunInfo:
        """Co-simulate ``sc``; ``sink(t, row)`` gets every plant communication point (the row in the
        order of ``columns(sc)``) and returns False to stop.  Ctrl-C raises KeyboardInterrupt between
        FMU calls."""
        roles = ("plant", "controller") + (("disturbance",) if sc.disturbance is not None else ())
        missing = [r for r in roles if r not in self.files]
        if missing:
            raise UserError(f"scenario {sc.name} needs the {', '.join(missing)} FMU, which the master was not given")
        if self._formatting:               # another fmpy user may have taken the proxy's slot since
            formatted_log.retake()
        with deferred_interrupts():
            try:
                self._fresh(roles)
                self._active = roles
                return _Run(self, sc, roles, sink, progress).go()
            except KeyboardInterrupt:
                self.close()
                raise


class _Run:
    """One run's state: the instances, value references, links and the row being filled."""

    def __init__(self, m: ForeignMaster, sc: Scenario, roles: Tuple[str, ...], sink, progress):
        self.m, self.sc, self.sink, self.progress = m, sc, sink, progress
        self.inst: Dict[str, _Slave] = {r: cast(_Slave, m.inst[r]) for r in roles}   # all fresh (run)
        self.files = m.files
        self.t = 0.0
        self.call = "initialisation"
        self.role = roles[0]
        cols, extra = columns(sc)
        self.out_vrs: Dict[str, List[int]] = {r: [] for r in roles}
        self.out_slot: Dict[str, List[int]] = {r: [] for r in roles}
        for i, (role, name, _) in enumerate(cols):
            self.out_vrs[role].append(self.files[role].vr(name))
            self.out_slot[role].append(i)
        self.n_cols = len(cols)
        self.row = [0.0] * (len(cols) + len(extra))
        self.values: Dict[str, Dict[str, float]] = {r: {} for r in roles}     # latest outputs by name
        self.names = {r: [name for role, name, _ in cols if role == r] for r in roles}
        links = sc.wiring.links
        self.links = {(dst, src): [(self.files[dst].vr(k.dst), k.src, k.a, k.b) for k in links
                                   if k.dst_role == dst and k.src_role == src]
                      for dst in roles for src in roles if dst != src}
        ref = sc.reference
        self.ref = ref
        self.angles = sc.wiring.angles

    # -- calls, each checked -------------------------------------------------
    def _do(self, role: str, call: str, fn: Callable, *args: Any) -> Any:
        self.role, self.call = role, call
        try:
            return fn(*args)
        except Exception as exc:
            from fmpy.fmi1 import FMICallException
            if isinstance(exc, FMICallException):
                self.inst[role].failed(exc.status)
                status = str(exc).split("returned with status ")[-1].strip(".") if "status" in str(exc) else str(exc)
                raise StepFailed(self._msg(role, call, status), self.t, "fatal" in str(exc).lower()) from None
            raise

    def _msg(self, role: str, call: str, what: str) -> str:
        inst = self.inst[role]
        own = [x for x in (inst.messages if inst is not None else []) if not x.split("]")[0].endswith(("OK",))]
        tail = f": {_one_line(own[-1])}" if own else " (the FMU logged no message)"
        return f"{NAMES[role]} {call} failed at t = {self.t:.6g} s ({what}){tail}"

    def _read(self, role: str) -> None:
        vrs = self.out_vrs[role]
        if not vrs:
            return
        vals = self._do(role, _fn(self.files[role], "GetReal"), self.inst[role].slave.getReal, vrs)
        row, out = self.row, self.values[role]
        for slot, name, v in zip(self.out_slot[role], self.names[role], vals):
            if not math.isfinite(v):
                raise StepFailed(f"{NAMES[role]} {_fn(self.files[role], 'GetReal')} at t = {self.t:.6g} s returned "
                                 f"{name} = {v!r}: not a finite number", self.t, False)
            row[slot] = v
            out[name] = v

    def _push(self, dst: str, src: str) -> None:
        links = self.links.get((dst, src))
        if not links:
            return
        vals = self.values[src]
        self._do(dst, _fn(self.files[dst], "SetReal"), self.inst[dst].slave.setReal,
                 [vr for vr, _, _, _ in links], [a * vals[name] + b for _, name, a, b in links])

    def _step(self, role: str, t: float, h: float) -> None:
        self._do(role, _fn(self.files[role], "DoStep"), self.inst[role].slave.doStep, t, h)

    def _emit(self, t: float) -> bool:
        if self.ref is not None:
            self.row[self.n_cols:] = reference_columns(self.ref, self.angles, self.values["plant"], t)
        return bool(self.sink(t, self.row))

    # -- the run ---------------------------------------------------------------
    def go(self) -> RunInfo:
        sc = self.sc
        Ts = sc.Ts
        m = sc.experiment["plant_substeps"]
        n_samples = int(round(sc.experiment["stop_time"] / Ts))
        stop = n_samples * Ts
        h = Ts / m
        for inst in self.inst.values():
            inst.used = True
        try:
            self._initialise(stop)
            jacobi = sc.master["algorithm"] == "jacobi"
            dist = "disturbance" in self.inst
            every = max(1, n_samples // 200)
            for k in range(n_samples):
                self.t = t = k * Ts
                self._sample(jacobi)
                for j in range(m):
                    n = k * m + j
                    self.t = tj = n * h
                    if _SIGINT[0]:
                        raise KeyboardInterrupt
                    if not self._emit(tj):
                        return self._ended(False, "stopped", tj, "")
                    self._step("plant", tj, (n + 1) * h - tj)
                    if dist:
                        self._step("disturbance", tj, (n + 1) * h - tj)
                        self._read("disturbance")
                        self._push("plant", "disturbance")
                    self.t = (n + 1) * h
                    self._read("plant")
                self.t = t
                self._step("controller", t, (k + 1) * Ts - t)
                if self.progress is not None and k % every == 0:
                    self.progress(t)
            self.t = stop
            self._sample(jacobi)
            if not self._emit(stop):
                return self._ended(False, "stopped", stop, "")
            if self.progress is not None:
                self.progress(stop)
            return self._ended(True, "completed", stop, "")
        except StepFailed as exc:
            for role, inst in self.inst.items():
                if inst is None:
                    continue
                if exc.fatal and role == self.role or any(" FATAL]" in x for x in inst.messages):
                    inst.abandon()
            return self._ended(False, "fmu_error", exc.time, str(exc))

    def _sample(self, jacobi: bool) -> None:
        """The exchange at a sample instant: controller inputs from the plant, plant inputs from it."""
        if jacobi:
            self._read("controller")
            self._push("controller", "plant")
        else:
            self._push("controller", "plant")
            self._read("controller")
        self._push("plant", "controller")

    def _initialise(self, stop: float) -> None:
        sc = self.sc
        order = (["disturbance"] if "disturbance" in self.inst else []) + ["plant", "controller"]
        for role in order:
            inst = self.inst[role]
            self._do(role, "setupExperiment", functools.partial(inst.setup, 0.0, stop))
            self._starts(role, getattr(sc, role))
            self._do(role, "enterInitializationMode", inst.enter)
            if role == "plant" and "disturbance" in self.inst:
                self._push("plant", "disturbance")
            self._do(role, "exitInitializationMode", inst.initialised)
            self._read(role)

    def _starts(self, role: str, values: Dict[str, Any]) -> None:
        info = self.sc.foreign.get(role) or wiring_mod.ours(ROLE_MODEL[role])
        fmi3 = self.files[role].model_description.fmiVersion.startswith("3.")
        by: Dict[str, List[Tuple[int, Any]]] = {}
        for name, value in values.items():
            var = info.variables.get(name)
            if var is None or var.causality != "parameter":
                continue           # sample_period, sample_period_parameter: the master's, not the FMU's
            if fmi3:               # fmpy's FMU3Slave: one setter per type (an Enumeration is an Int64)
                kind = "Int64" if var.raw == "Enumeration" else var.raw
            else:
                kind = "Integer" if var.type == "Enumeration" else var.type
            by.setdefault(kind, []).append((self.files[role].vr(name), value))
        slave = self.inst[role].slave
        target = slave.s if fmi3 else slave
        for kind, pairs in by.items():
            setter = getattr(target, f"set{kind}", None)
            if setter is None:
                raise StepFailed(f"{NAMES[role]}: parameters of type {kind} cannot be set here", 0.0, False)
            self._do(role, f"{_fn(self.files[role], 'Set' + kind)} (start values)", setter,
                     [v for v, _ in pairs], [x for _, x in pairs])

    def _ended(self, completed: bool, reason: str, t: float, message: str) -> RunInfo:
        for inst in self.inst.values():
            if inst is not None:
                inst.terminate()        # once, where the instance's state allows it
        log = [x for inst in self.inst.values() if inst is not None for x in inst.messages]
        return RunInfo(completed, reason, t, message, 0, log)


def reference_columns(ref: Dict[str, float], angles: Sequence[Tuple[str, float, float]],
                      plant: Dict[str, float], t: float) -> List[float]:
    """(q1_d, q2_d, e1, e2) [rad] at t [s]: the scenario's reference q_d,i = offset_i - amp_i cos(omega t)
    and the error of the plant's angles (``angles``: output name and its map to rad)."""
    c = math.cos(ref["omega"] * t)
    qd1, qd2 = ref["offset1"] - ref["amp1"] * c, ref["offset2"] - ref["amp2"] * c
    (p1, a1, b1), (p2, a2, b2) = angles
    return [qd1, qd2, a1 * plant[p1] + b1 - qd1, a2 * plant[p2] + b2 - qd2]


def _fn(f: FmuFile, what: str) -> str:
    return ("fmi3" + {"GetReal": "GetFloat64", "SetReal": "SetFloat64"}.get(what, what)
            if f.model_description.fmiVersion.startswith("3.") else "fmi2" + what)


def fmu_paths(sc: Scenario, fmu_dir: Optional[Path] = None, quiet: bool = True) -> Dict[str, Path]:
    """role -> FMU path of ``sc``'s loop: the foreign ones as the scenario gives them, ours from
    ``fmu_dir`` (built when missing or stale)."""
    out: Dict[str, Path] = {role: info.path for role, info in sc.foreign.items()}
    ours = [r for r in ("plant", "controller") if r not in out]
    if sc.disturbance is not None:
        ours.append("disturbance")
    if ours:
        from scara_cosim.fmutools.fmu_files import default_paths
        paths = default_paths(build.ensure_fmus(fmu_dir, quiet))
        for role in ours:
            out[role] = paths[ROLE_MODEL[role]]
    return {r: out[r] for r in ("plant", "controller", "disturbance") if r in out}
