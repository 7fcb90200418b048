"""What a user adds to an SSP package: ``system.toml`` beside it (or given), ``--set`` and ``--role``.

A system file (every key optional)::

    package = "crane.ssp"          # the package, relative to this file (a file beside the package needs none)
    stop_time = 10.0               # [s]; default: the DefaultExperiment's stopTime, else 1 s
    start_time = 0.0               # only 0: run a package whose startTime is not 0 from t = 0
    sample_period = 0.01           # [s] the controller's step (needs roles.controller)
    sample_period_parameter = "Ts" # or: the controller's parameter that holds its sample period (its step)
    step_size = 0.01               # [s] the base step, as an osp:FixedStepAlgorithm baseStepSize (libcosim's
                                   # step_size): every component's step that steps.NAME does not give
    algorithm = "jacobi"           # or "gauss-seidel" (default: the package's, else jacobi)

    [roles]                        # the sampled-data loop: which component is which
    controller = "CraneController"
    plant = "KnuckleBoomCrane"
    disturbances = []

    [steps]                        # a component's communication step [s]
    KnuckleBoomCrane = 0.001

    [values]                       # values set before initialisation: "COMPONENT.VARIABLE" = value
    "KnuckleBoomCrane.mt0_init" = 69.0

    [connections]                  # links added or replacing the package's: "dst.input" = "src.output"
    "CraneController.Act_Limits[1]" = { from = "KnuckleBoomCrane.Act_Limits[1]", factor = 1.0, offset = 0.0 }

    [outcome]                      # as a scenario's [outcome]: rule, tracked, reference, commands, bound

``--set`` takes the same: ``experiment.stop_time=10``, ``experiment.step_size=0.01``,
``master.algorithm=gauss-seidel``, ``steps.NAME=0.001``, ``COMPONENT.VARIABLE=value`` (a component by its
name, or by its role: ``controller.step=0.02`` is the controller's step, ``controller.k=2`` its parameter k).
``--role controller=NAME`` gives a role.  A file with only a ``[roles]`` table of ``plant_step`` is the older roles
file of our arm's packages (``ssp_roles``).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from scara_cosim.errors import UserError

TOP_KEYS = ("package", "stop_time", "start_time", "step_size", "sample_period", "sample_period_parameter", "algorithm",
            "roles", "steps", "values", "connections", "outcome")
ROLE_KEYS = ("controller", "plant", "disturbances", "sample_period")
ALGORITHMS = ("jacobi", "gauss-seidel")


@dataclass
class Options:
    """Everything given on top of the package."""

    file: Optional[Path] = None
    stop_time: Optional[float] = None
    start_time: Optional[float] = None
    step_size: Optional[float] = None           # [s] the base step given (osp:FixedStepAlgorithm baseStepSize's)
    step_size_source: str = ""
    sample_period: Optional[float] = None
    sample_period_parameter: Optional[str] = None
    algorithm: Optional[str] = None
    whole_stop: bool = False            # round the stop time up to whole periods (a sweep's cells)
    roles: Dict[str, str] = field(default_factory=dict)         # role -> component
    disturbances: List[str] = field(default_factory=list)
    steps: Dict[str, float] = field(default_factory=dict)
    steps_source: Dict[str, str] = field(default_factory=dict)
    values: Dict[str, Dict[str, Any]] = field(default_factory=dict)    # component -> variable -> value
    connections: Dict[Tuple[str, str], Tuple[str, str, float, float]] = field(default_factory=dict)
    outcome: Optional[Dict[str, Any]] = None
    sets: List[str] = field(default_factory=list)
    warnings: List[str] = field(default_factory=list)


def beside(package: Path) -> Path:
    """The system file looked for beside a package: ``system.ssp`` -> ``system.toml`` (a folder: its
    ``system.toml`` inside, a .ssd: the .toml of the same name)."""
    p = Path(package)
    return p / "system.toml" if p.is_dir() else p.with_suffix(".toml")


def _seconds(where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not v > 0:
        raise UserError(f"{where} = {v!r} must be a number of seconds > 0")
    return float(v)


def _split(text: str, comps: Sequence[str], where: str) -> Tuple[str, str]:
    """COMPONENT.VARIABLE with the longest component name that fits (names may hold dots)."""
    hit = max((c for c in comps if text.startswith(c + ".")), key=len, default=None)
    if hit is None:
        raise UserError(f"{where}: {text!r} must be COMPONENT.NAME with COMPONENT one of {', '.join(comps)}")
    return hit, text[len(hit) + 1:]


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except ValueError:
        return text


def is_system_file(path: Path) -> bool:
    """True when ``path`` is a TOML file of system-file keys only (a scenario file beside a package is not)."""
    if not Path(path).is_file():
        return False
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return True                       # read_file says what is wrong with it
    return not set(data) - set(TOP_KEYS)


def read_file(path: Path) -> Dict[str, Any]:
    """The tables of a system file; UserError for a file that is not one."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:            # UnicodeDecodeError, TOMLDecodeError, too many digits
        raise UserError(f"{path}: cannot read the system file ({exc})") from None
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise UserError(f"{path}: unknown key {unknown[0]!r} (a system file takes {', '.join(TOP_KEYS)})")
    return data


def read(package: Path, system_file: Optional[Path], sets: Sequence[str], overrides: Optional[Mapping[str, Any]],
         roles: Sequence[str], comps: Sequence[str]) -> Options:
    """The options for the package at ``package`` with components ``comps`` (module docstring)."""
    f = Path(system_file) if system_file is not None else beside(package)
    data = read_file(f) if (system_file is not None or is_system_file(f)) else {}
    o = Options(file=f if data or system_file is not None else None)
    w = str(f)
    for key in ("stop_time", "sample_period", "step_size"):
        if key in data:
            setattr(o, key, _seconds(f"{w}: {key}", data[key]))
    if o.step_size is not None:
        o.step_size_source = f"step_size in {f.name}"
    if "start_time" in data:
        if data["start_time"] != 0:
            raise UserError(f"{w}: start_time = {data['start_time']!r}: the master starts at t = 0 (only 0)")
        o.start_time = 0.0
    if "algorithm" in data:
        o.algorithm = _algorithm(f"{w}: algorithm", data["algorithm"])
    if "sample_period_parameter" in data:
        if not isinstance(data["sample_period_parameter"], str):
            raise UserError(f"{w}: sample_period_parameter must be the name of the controller's parameter")
        o.sample_period_parameter = data["sample_period_parameter"]
    table = data.get("roles", {})
    if not isinstance(table, dict):
        raise UserError(f"{w}: [roles] must be a table")
    for k, v in table.items():
        if k not in ROLE_KEYS:
            raise UserError(f"{w}: unknown key roles.{k} (allowed: {', '.join(ROLE_KEYS)})")
        if k == "sample_period":              # where the roles file of our arm's packages has it
            o.sample_period = _seconds(f"{w}: roles.sample_period", v)
        elif k == "disturbances":
            if not isinstance(v, list) or not all(x in comps for x in v):
                raise UserError(f"{w}: roles.disturbances must list components of the package ({', '.join(comps)})")
            o.disturbances = list(v)
        else:
            _role(o, k, v, comps, f"{w}: roles.{k}")
    for text in roles:
        role, _, comp = text.partition("=")
        if role.strip() not in ("controller", "plant"):
            raise UserError(f"--role {text!r}: ROLE=COMPONENT with ROLE controller or plant")
        _role(o, role.strip(), comp.strip(), comps, f"--role {text}")
    for name, v in _table(data, "steps", w).items():
        if name not in comps:
            raise UserError(f"{w}: steps.{name}: no component {name!r} (components: {', '.join(comps)})")
        o.steps[name] = _seconds(f"{w}: steps.{name}", v)
        o.steps_source[name] = f"steps in {f.name}"
    for text, v in _table(data, "values", w).items():
        comp, var = _split(text, comps, f"{w}: [values]")
        o.values.setdefault(comp, {})[var] = v
    for dst, v in _table(data, "connections", w).items():
        d = _split(dst, comps, f"{w}: [connections]")
        src, fo = (v, (1.0, 0.0)) if isinstance(v, str) else (
            v.get("from") if isinstance(v, dict) else None, (v.get("factor", 1.0), v.get("offset", 0.0))
            if isinstance(v, dict) else (1.0, 0.0))
        if not isinstance(src, str) or (isinstance(v, dict) and set(v) - {"from", "factor", "offset"}):
            raise UserError(f"{w}: connections.{dst} must be \"COMPONENT.OUTPUT\" or {{ from = ..., factor = ..., "
                            f"offset = ... }}")
        s = _split(src, comps, f"{w}: connections.{dst}")
        o.connections[d] = (s[0], s[1], float(fo[0]), float(fo[1]))
    if "outcome" in data:
        o.outcome = dict(data["outcome"]) if isinstance(data["outcome"], dict) else data["outcome"]
    texts = list(sets) + [f"{k}={v!r}" if isinstance(v, str) else f"{k}={str(v).lower() if isinstance(v, bool) else v}"
                          for k, v in (overrides or {}).items()]
    for text in texts:
        _set(o, text, comps)
    o.sets = list(texts)
    for key in ("sample_period", "sample_period_parameter"):
        if getattr(o, key) is not None and "controller" not in o.roles:
            raise UserError(f"{key} is the controller's step: give roles.controller in {w} (or --role "
                            f"controller=NAME)")
    return o


def _table(data: Dict[str, Any], key: str, w: str) -> Dict[str, Any]:
    t = data.get(key, {})
    if not isinstance(t, dict):
        raise UserError(f"{w}: [{key}] must be a table")
    return t


def _role(o: Options, role: str, comp: Any, comps: Sequence[str], where: str) -> None:
    if comp not in comps:
        raise UserError(f"{where} = {comp!r} is no component of the package (components: {', '.join(comps)})")
    o.roles[role] = comp


def _algorithm(where: str, v: Any) -> str:
    if v not in ALGORITHMS:
        raise UserError(f"{where} = {v!r} is not one of {', '.join(ALGORITHMS)}")
    return str(v)


def _set(o: Options, text: str, comps: Sequence[str]) -> None:
    key, eq, raw = text.partition("=")
    key = key.strip()
    if not eq or not key:
        raise UserError(f"--set {text!r} must be SECTION.KEY=VALUE")
    value = _parse_value(raw.strip())
    where = f"--set {text}"
    if key == "experiment.stop_time":
        o.stop_time = _seconds(where, value)
    elif key == "experiment.step_size":
        o.step_size, o.step_size_source = _seconds(where, value), "--set experiment.step_size"
    elif key == "master.algorithm":
        o.algorithm = _algorithm(where, value)
    elif key == "sample_period":
        o.sample_period = _seconds(where, value)
    elif key.startswith("steps."):
        name = key[len("steps."):]
        if name not in comps:
            raise UserError(f"{where}: no component {name!r} (components: {', '.join(comps)})")
        o.steps[name], o.steps_source[name] = _seconds(where, value), "--set"
    else:
        role, _, rest = key.partition(".")
        if role in o.roles and rest and not any(key.startswith(c + ".") for c in comps):
            comp, var = o.roles[role], rest
        else:
            comp, var = _split(key, comps, where)
        if var == "step":
            o.steps[comp], o.steps_source[comp] = _seconds(where, value), "--set"
        else:
            o.values.setdefault(comp, {})[var] = value


def coerce(info: Any, comp: str, var: str, value: Any) -> Any:
    """A value given for ``comp.var`` checked against its FMU (parameters, and start values of inputs)."""
    from scara_cosim.fmutools import foreign
    v = info.variables.get(var)
    if v is not None and v.causality == "input":
        if v.type == "Real" and not isinstance(value, bool) and isinstance(value, (int, float)):
            return float(value)
        if v.type in ("Integer", "Enumeration") and isinstance(value, int) and not isinstance(value, bool):
            return value
        if v.type == "Boolean" and isinstance(value, bool):
            return value
        raise UserError(f"{comp}.{var} = {value!r} is not a {v.type} (the start value of an input of {comp})")
    return foreign.coerce(info, comp, var, value)


def outcome(o: Options, comps: List[Any]) -> Tuple[Any, Tuple[Any, ...]]:
    """(the Outcome, the reference and error columns it adds) of the options' [outcome] (none: "none")."""
    from scara_cosim.fmutools.foreign import to_si
    from scara_cosim.system import sections
    from scara_cosim.system.model import Column, Outcome, Reference, Signal
    if o.outcome is None:
        return Outcome("none"), ()
    infos = {c.name: c.info for c in comps}
    given = sections.outcome(o.outcome, infos)
    rule = given["rule"]
    if rule == "sliding":
        raise UserError("outcome.rule = 'sliding' needs our controller's sliding variables: a package of other "
                        "tools' FMUs is judged with rule = 'tracking' (or 'none')")

    def sig(text: str) -> Any:
        comp, var = text.split(".", 1) if text.split(".", 1)[0] in infos else _split(text, list(infos), "outcome")
        a, b = to_si(infos[comp].variables[var].unit)
        return Signal(comp, var, a, b)
    tracked = tuple(sig(t) for t in given.get("tracked", []))
    commands = tuple(sig(t) for t in given.get("commands", []))
    bound = float(given.get("bound", Outcome.bound))
    if rule == "none":
        return Outcome("none", tracked=tracked, commands=commands, bound=bound), ()
    if not tracked:
        raise UserError("outcome.tracked: name the signals to track, [\"COMPONENT.OUTPUT\", ...]")
    if "reference" not in given:
        raise UserError("outcome.reference: give one reference per tracked signal (a number, \"COMPONENT.OUTPUT\" "
                        "or {offset, amp, omega})")
    refs = []
    for r in given["reference"]:
        if isinstance(r, str):
            refs.append(Reference(0.0, 0.0, 0.0, sig(r)))
        elif isinstance(r, dict):
            refs.append(Reference(r["offset"], r["amp"], r["omega"]))
        else:
            refs.append(Reference(float(r), 0.0, 0.0))
    cols = []
    for q, s in enumerate(tracked):
        u = infos[s.component].variables[s.variable].unit
        cols.append(Column(f"{s.component}.{s.variable}_ref", "reference", None, None, u.name if u else "", index=q))
    for q, s in enumerate(tracked):
        u = infos[s.component].variables[s.variable].unit
        cols.append(Column(f"{s.component}.{s.variable}_error", "error", None, None, u.name if u else "", index=q))
    omega = max((abs(r.omega) for r in refs), default=0.0)
    return Outcome("tracking", tracked=tracked, references=tuple(refs), commands=commands, omega=omega,
                   bound=bound), tuple(cols)


def to_toml(package: Path, o: Options) -> str:
    """A system file that runs the package as ``o`` says (scenario.toml of a package's run)."""
    import tomli_w
    data: Dict[str, Any] = {"package": str(Path(package).resolve())}
    for key in ("stop_time", "start_time", "step_size", "sample_period", "sample_period_parameter", "algorithm"):
        if getattr(o, key) is not None:
            data[key] = getattr(o, key)
    if o.roles or o.disturbances:
        data["roles"] = {**o.roles, **({"disturbances": o.disturbances} if o.disturbances else {})}
    if o.steps:
        data["steps"] = dict(o.steps)
    values = {f"{c}.{k}": v for c, vs in o.values.items() for k, v in vs.items()}
    if values:
        data["values"] = values
    if o.connections:
        data["connections"] = {f"{d}.{dv}": {"from": f"{s}.{sv}", "factor": f, "offset": off}
                               for (d, dv), (s, sv, f, off) in o.connections.items()}
    if o.outcome is not None:
        data["outcome"] = o.outcome
    return "# the system of an SSP package as run; run it again with: scara-cosim run scenario.toml\n" + \
        tomli_w.dumps(data)
