"""summary.json of a run, and what else the result folder says of its system (scenario.toml).

Every summary says how the run ended (outcome, complete, stop_reason, message, t_end, t_diverged, rows),
what it cost (wall time, real-time factor), the algorithm, the FMUs' GUIDs, the versions and the FMUs'
last messages, and the figures its outcome was judged on (cosim/judge.py).  Our arm's (``System.record``
"arm") adds its plant's derivative evaluations, integrator and the computation delay, as it always has;
any other loop's adds its components (model, FMI version, file, SHA-256, tool, GUID), its connections with
their transforms, the period and where it came from, and when a command takes effect (sample semantics).
"""
from __future__ import annotations

import functools
import platform
from importlib import metadata
from typing import Any, Dict, Optional, Tuple, Union

from scara_cosim.cosim import decide, results
from scara_cosim.cosim.master import RunInfo
from scara_cosim.system.model import System


def versions() -> Dict[str, str]:
    """Versions of Python and of the packages a result depends on."""
    return dict(_versions())


@functools.lru_cache(maxsize=1)
def _versions() -> Tuple[Tuple[str, str], ...]:
    """Read once per process: importlib.metadata parses every package's METADATA file (about 1 ms)."""
    out = {"python": platform.python_version()}
    for pkg in ("scara-cosim", "fmpy", "pythonfmu", "numpy"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "unknown"
    return tuple(out.items())


def scenario_toml(system: System) -> str:
    """scenario.toml: the scenario the system was read from, every value used (re-run it with ``run``)."""
    source = system.source
    to_toml = getattr(source, "to_toml", None)
    if to_toml is None:
        raise ValueError(f"{system.name}: no scenario to write (the system was not read from one)")
    return str(to_toml())


def nonfinite(system: System, info: RunInfo, where: Tuple[float, str, float]) -> RunInfo:
    """A run the sink stopped at a value that is not a finite number, as the failure of its component."""
    t, column, value = where
    col = next((c for c in system.columns if c.name == column), None)
    comp = col.component if col is not None and col.component else column
    var = col.variable if col is not None and col.variable else column
    version = system.component(col.component).info.fmi_version if col is not None and col.component else "2.0"
    call = "fmi3GetFloat64" if version.startswith("3.") else "fmiGetReal" if version == "1.0" else "fmi2GetReal"
    msg = f"{comp} {call} at t = {t:.6g} s returned {var} = {value!r}: not a finite number"
    return RunInfo(False, "fmu_error", t, msg, info.n_deriv, info.log, comp, call, "not finite")


def summary(system: System, master: Any, sink: results.ResultSink, info: Optional[RunInfo], wall: float,
            interrupted: bool = False, early_stop: Union[bool, float] = False) -> Dict[str, Any]:
    """summary.json of a run of ``system`` (``info`` None: interrupted); ``early_stop``: the run had early
    decisions (its ``early_stop`` entry: ``decided_by`` a rule of cosim/decide.py, "bound" (a divergence
    bound), "tail" (the stop time reached: the tail test), or null (failed or interrupted))."""
    fig = sink.judge.figures(sink.t_diverged is not None)
    decision = sink.decision
    if interrupted or info is None:
        outcome, complete, reason, t_end, message = None, False, "interrupted", sink.t_last, "interrupted by the user"
    elif info.stop_reason == "fmu_error":
        outcome, complete, reason, t_end, message = None, False, "fmu_error", info.t_end, info.message
    else:
        diverged = sink.t_diverged is not None
        outcome, complete = fig["outcome"], True
        reason = "diverged" if diverged else "decided" if decision is not None else "completed"
        t_end, message = info.t_end, ""
    simulated = t_end if t_end else 0.0
    out: Dict[str, Any] = {
        "format_version": results.FORMAT_VERSION,
        "scenario": system.name,
        "outcome": outcome,
        "complete": complete,
        "stop_reason": reason,
        "message": message,
        "stop_time": system.stop_time,
        "t_end": t_end,
        "t_diverged": sink.t_diverged,
        "rows": sink.rows,
        "wall_time_s": wall,
        "real_time_factor": simulated / wall if wall > 0 else None,
        "algorithm": system.algorithm,
        "fmu_guids": master.guids,
        "versions": versions(),
        "fmu_log": (info.log[-20:] if info else []),
    }
    out.update({k: v for k, v in fig.items() if k != "outcome"})
    if early_stop:
        out["early_stop"] = _early(reason, decision, sink.early)
    extra = getattr(master, "summary_keys", None)      # what an engine says of itself (libcosim)
    if extra is not None:
        out.update(extra())
    if system.record == "arm":
        out.pop("outcome_rule", None)
        out["fmu_guids"] = {c.info.model_name: out["fmu_guids"][c.name] for c in system.components
                            if c.name in out["fmu_guids"]}
        plant, ctrl = system.component("plant"), system.component("controller")
        out["plant_derivative_evaluations"] = info.n_deriv if info else None
        out["computation_delay"] = ctrl.values["computation_delay"]
        out["plant_integrator"] = plant.values["integrator"]
        return out
    if info is not None and info.stop_reason == "fmu_error" and info.component is not None:
        out["failure"] = {"component": info.component, "call": info.call, "status": info.status, "time": info.t_end}
    out.update(_loop(system, master))
    more = getattr(system.source, "summary_keys", None)     # what the system was read from says (a package)
    if more is not None:
        out.update(more())
    return out


def _early(reason: str, decision: Any, watched: bool) -> Dict[str, Any]:
    """summary.json's ``early_stop``: by which rule the run ended and when (cosim/decide.py)."""
    out = decide.as_dict(decision)
    if reason == "diverged":
        out["decided_by"] = "bound"
    elif reason in ("fmu_error", "interrupted"):
        out["decided_by"] = None
    out["watched"] = watched          # False: the system's outcome rule has nothing to decide ("none")
    return out


def _loop(system: System, master: Any) -> Dict[str, Any]:
    """What a summary says of a loop's components, connections and timing."""
    guids = master.guids
    files = getattr(master, "files", {})
    components = {}
    for c in system.components:
        f = files.get(c.name)
        version = str(f.model_description.fmiVersion) if f is not None else c.info.fmi_version
        components[c.name] = {"foreign": not c.ours, "model_name": c.info.model_name, "fmi_version": version,
                              "path": str(c.info.path) if not c.ours else None,
                              "sha256": c.info.sha256 if not c.ours else None,
                              "generation_tool": c.info.generation_tool, "guid": guids.get(c.name)}
    out: Dict[str, Any] = {
        "sample_period": system.period,
        "sample_period_source": system.period_source,
        "connections": {f"{k.dst}.{k.dst_var}": f"{k.src}.{k.src_var}" + (
            f" * {k.factor:.17g} + {k.offset:.17g}" if (k.factor, k.offset) != (1.0, 0.0) else "") + (
            " mapped " + ", ".join(f"{_value(a)} -> {_value(b)}" for a, b in k.table) if k.table else "")
            for k in system.links},
        "components": components,
    }
    ctrl = system.by_role("controller")
    plant = system.by_role("plant")
    if ctrl is not None and plant is not None:
        into = [k.src_var for k in system.links if k.dst == plant.name and k.src == ctrl.name]
        ins = ctrl.info.names("input")
        feed = ctrl.info.direct_feedthrough(into, ins) if into else False
        out["sample_semantics"] = ("direct feedthrough: the torque computed from y(t_k) acts from t_k" if feed else
                                   "no direct feedthrough: the torque of y(t_k) acts from t_(k+1)")
    return out


def _value(x: Any) -> str:
    """A mapping table's value as the summary shows it (a Boolean as true or false)."""
    return str(x).lower() if isinstance(x, bool) else str(x)
