"""A component section of a scenario ([plant], [controller], [disturbance]): its values, checked against what
describes the component, and where its FMU is.

Without ``fmu`` the section is our own model's (its variable table: plant/, controller/, disturbance/
variables.py) and its values are checked against that table.  With ``fmu = PATH`` (relative to the scenario
file) the section names an FMU: when its model description says it is one of our models (system/ours.py),
it is ours, from that file, and checked as ours; any other FMU's section holds its parameters, each checked
against its model description (``foreign.coerce``), with the FMU's own start values as the defaults, and
optionally ``fmu_sha256`` (written into scenario.toml: a different file is warned about).  The controller
section of another tool's FMU may also hold:

    sample_period            Ts [s]: the controller is stepped exactly at t_k = k Ts
    sample_period_parameter  the name of the FMU's parameter that holds its period: with
                             sample_period it is set to it, without it Ts is its value

Without either, Ts is the FMU's DefaultExperiment stepSize; the scenario records which source gave it
(``Scenario.Ts_source``).  ``[reference]`` (offset1, amp1, offset2, amp2, omega) is the reference the
outcome of another tool's controller is judged against; its defaults are our controller's reference.
"""
from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any, Dict, Iterable, List, Optional, Tuple

from scara_cosim.controller import variables as controller_vars
from scara_cosim.disturbance import variables as dist_vars
from scara_cosim.errors import UserError
from scara_cosim.fmi_runtime import spec
from scara_cosim.fmutools import foreign
from scara_cosim.fmutools.foreign import FmuInfo
from scara_cosim.plant import variables as plant_vars
from scara_cosim.system import ours

RESERVED = ("fmu", "fmu_sha256")
PERIOD_KEYS = ("sample_period", "sample_period_parameter")
# [reference] key -> our controller's parameter that holds its default
REFERENCE_KEYS = {"offset1": "ref_offset1", "amp1": "ref_amp1", "offset2": "ref_offset2", "amp2": "ref_amp2",
                  "omega": "ref_omega"}
OURS = ours.ROLE_MODEL
FMU_TABLES = {"plant": plant_vars, "controller": controller_vars, "disturbance": dist_vars}


def did_you_mean(word: str, options: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def allowed_keys(section: str) -> List[str]:
    """The parameters of our model in ``section`` (plant, controller, disturbance)."""
    return [v.name for v in FMU_TABLES[section].TABLE if v.causality == spec.PARAMETER]


def refuse_huge_int(section: str, key: str, value: Any, allowed: str) -> None:
    """An integer too large for a double (TOML allows any size) is refused like a non-finite number."""
    if isinstance(value, int) and not isinstance(value, bool):
        try:
            float(value)
        except OverflowError:
            digits = int(value.bit_length() * 0.30103) + 1
            raise UserError(f"{section}.{key} = an integer of about {digits} digits is not a finite number"
                            + (f" (allowed: {allowed})" if allowed else "")) from None


def coerce_simple(section: str, key: str, value: Any, kind: type, allowed: str) -> Any:
    """``value`` as ``kind`` (str, int, float); UserError naming ``allowed`` otherwise."""
    refuse_huge_int(section, key, value, allowed)
    where = f"{section}.{key} = {value!r}"
    if kind is str:
        if not isinstance(value, str):
            raise UserError(f"{where} must be text: {allowed}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UserError(f"{where} must be {'an integer' if kind is int else 'a number'}: {allowed}")
    if kind is int:
        if isinstance(value, float) and not value.is_integer():
            raise UserError(f"{where} must be {allowed}")
        return int(value)
    return float(value)


def _coerce_kind(value: Any) -> int:
    """disturbance.kind by number or by name -> its number."""
    names = dist_vars.KIND_NAMES
    allowed = ", ".join(f'{n} or "{name}"' for name, n in names.items())
    if isinstance(value, str):
        if value.strip().lower() in names:
            return names[value.strip().lower()]
        raise UserError(f"disturbance.kind = {value!r} is not a profile{did_you_mean(value, names)}; "
                        f"allowed: {allowed}")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value not in names.values():
        raise UserError(f"disturbance.kind = {value!r} is not a profile; allowed: {allowed}")
    return int(value)


def coerce_ours(section: str, key: str, value: Any) -> Any:
    """A value of our model's parameter ``section.key``, checked against its table row."""
    if section == "disturbance" and key == "kind":
        return _coerce_kind(value)
    if section == "controller" and key == "law" and isinstance(value, str):   # the law also by its name
        names = controller_vars.LAWS
        if value not in names:
            raise UserError(f"controller.law = {value!r} is not one of {', '.join(map(str, range(len(names))))} or "
                            f"{', '.join(repr(n) for n in names)}{did_you_mean(value, names)}")
        value = names.index(value)
    row = FMU_TABLES[section].ROWS[key]
    refuse_huge_int(section, key, value, row.range)
    msg = spec.problem(section, row, value)
    if msg:
        raise UserError(msg)
    if row.type == spec.REAL:
        return float(value)
    if row.type == spec.INTEGER:
        return int(value)
    return value


def ours_values(role: str, given: Dict[str, Any], warnings: List[str]) -> Dict[str, Any]:
    """Every parameter of our model in ``role``: its table's defaults with ``given`` applied, checked."""
    allowed = allowed_keys(role)
    for key in given:
        if key not in allowed:
            raise UserError(f"unknown key {role}.{key}{did_you_mean(key, allowed)}; "
                            f"allowed in [{role}]: {', '.join(allowed)}")
    out = spec.defaults(FMU_TABLES[role].TABLE)
    for key, value in given.items():
        out[key] = coerce_ours(role, key, value)
    errors, warns = FMU_TABLES[role].validate(out)
    if errors:
        raise UserError(errors[0])
    warnings.extend(warns)
    return out


def fmu_path(text: Any, role: str, source: Optional[str]) -> Path:
    """The FMU path of ``[role] fmu``: relative to the scenario file (else the working folder)."""
    if not isinstance(text, str) or not text:
        raise UserError(f"{role}.fmu = {text!r} must be the path of an .fmu file")
    path = Path(text).expanduser()
    if not path.is_absolute():
        base = Path(source).resolve().parent if source else Path.cwd()
        path = base / path
    return path


def describe(role: str, given: Dict[str, Any], source: Optional[str]) -> Tuple[FmuInfo, bool]:
    """(the description of the FMU the section names, whether it is our model for that role)."""
    info = foreign.describe(fmu_path(given["fmu"], role, source), role)
    return info, ours.recognise(info) == OURS.get(role)


def check_sha(info: FmuInfo, role: str, given: Dict[str, Any], warnings: List[str]) -> None:
    """A warning when ``fmu_sha256`` names another file than the one found."""
    want = given.get("fmu_sha256")
    if want is not None and want != info.sha256:
        warnings.append(f"{role}.fmu {info.path} is not the file this scenario was written with "
                        f"(SHA-256 {info.sha256[:12]}..., the scenario says {str(want)[:12]}...)")


def foreign_values(info: FmuInfo, role: str, given: Dict[str, Any], warnings: List[str]) -> Dict[str, Any]:
    """The parameters of another tool's FMU: its start values with ``given`` applied, each checked."""
    values: Dict[str, Any] = {}
    for name, var in info.variables.items():
        if var.causality == "parameter" and var.variability != "constant" and var.start is not None:
            values[name] = var.start
    for key, value in given.items():
        if key in RESERVED or (role == "controller" and key in PERIOD_KEYS):
            continue
        values[key] = foreign.coerce(info, role, key, value)
    check_sha(info, role, given, warnings)
    return values


def period(info: FmuInfo, given: Dict[str, Any], values: Dict[str, Any]) -> Tuple[float, str]:
    """(Ts, source) of another tool's controller; the named parameter is set to Ts when both are given."""
    param = given.get("sample_period_parameter")
    if param is not None:
        var = info.variables.get(param) if isinstance(param, str) else None
        if var is None or var.causality != "parameter" or var.type != "Real":
            reals = [n for n, v in info.variables.items() if v.causality == "parameter" and v.type == "Real"]
            raise UserError(f"controller.sample_period_parameter = {param!r} is not a Real parameter of "
                            f"{info.path.name}{foreign.did_you_mean(str(param), reals)}; its Real parameters: "
                            f"{', '.join(reals) or 'none'}")
    if "sample_period" in given:
        Ts = coerce_simple("controller", "sample_period", given["sample_period"], float, "(0, inf) s")
        if not (math.isfinite(Ts) and Ts > 0):
            raise UserError(f"controller.sample_period = {given['sample_period']!r} is outside (0, inf) s")
        if param is not None:
            if param in given and values[param] != Ts:
                raise UserError(f"controller.{param} = {values[param]!r} and controller.sample_period = {Ts!r} "
                                f"disagree: sample_period_parameter = {param!r} sets one from the other; give one")
            values[param] = foreign.coerce(info, "controller", param, Ts)
        return Ts, "controller.sample_period"
    if param is not None:
        Ts = values.get(param)
        if Ts is None or not (math.isfinite(Ts) and Ts > 0):
            raise UserError(f"controller.{param} = {Ts!r} (the sample period parameter) must be a number > 0 s")
        return float(Ts), f"controller.{param} (sample_period_parameter)"
    if info.default_step is not None:
        return info.default_step, f"the DefaultExperiment stepSize of {info.path.name}"
    raise UserError(f"the controller FMU {info.path.name} declares no DefaultExperiment stepSize: give "
                    f"[controller] sample_period = Ts, or sample_period_parameter = the name of its period parameter")


def period_like(info: FmuInfo, values: Dict[str, Any], Ts: float) -> List[str]:
    """Warnings for parameters in seconds that differ from Ts: perhaps the controller's own period,
    which it would then sample by while the master steps it at Ts."""
    out = []
    for name, var in info.variables.items():
        v = values.get(name)
        if (var.causality == "parameter" and var.type == "Real" and var.unit is not None and var.unit.name == "s"
                and isinstance(v, float) and v > 0 and not math.isclose(v, Ts, rel_tol=1e-12)):
            out.append(f"controller.{name} = {v!r} s differs from the sample period {Ts!r} s: if it is the "
                       f"controller's own period, name it with controller.sample_period_parameter = \"{name}\" "
                       f"(then it is set to Ts)")
    return out


def reference(given: Optional[Dict[str, Any]], foreign_ctrl: bool) -> Optional[Dict[str, float]]:
    """[reference] of another tool's controller (our controller's reference by default); None for ours."""
    if given is None:
        return ({k: controller_vars.ROWS[r].start for k, r in REFERENCE_KEYS.items()} if foreign_ctrl else None)
    if not foreign_ctrl:
        raise UserError("[reference] is for a foreign controller; the reference of ours is controller.ref_offset1, "
                        "ref_amp1, ref_offset2, ref_amp2, ref_omega")
    out = {}
    for key in given:
        if key not in REFERENCE_KEYS:
            raise UserError(f"unknown key reference.{key}{did_you_mean(key, list(REFERENCE_KEYS))}; "
                            f"allowed in [reference]: {', '.join(REFERENCE_KEYS)}")
    for key, row in REFERENCE_KEYS.items():
        value = given.get(key, controller_vars.ROWS[row].start)
        value = coerce_simple("reference", key, value, float, "any finite number")
        if not math.isfinite(value):
            raise UserError(f"reference.{key} = {value!r} is not a finite number")
        out[key] = value
    return out


def replace_roles(data: Dict[str, Any], plant_fmu: Any, controller_fmu: Any,
                  given: Optional[Dict[str, Any]] = None) -> List[str]:
    """Put the FMUs given by path (``--plant-fmu``, ``--controller-fmu``; relative to the working folder)
    into the raw sections ``data`` of a scenario file.  An FMU of our own model keeps the section's values
    (it is our model, from that file).  For another tool's FMU, a section written for our own FMU (no
    ``fmu``) holds our FMU's parameters, which the other one does not have: they are dropped, except our
    controller's Ts (the other controller's sample_period) and reference (its [reference]).
    ``given``: the caller's own overrides by section; where they decide the sample period
    (controller.sample_period or sample_period_parameter), the file's Ts is not used.
    Returns the notes that say so."""
    decided = {"sample_period", "sample_period_parameter"} & set((given or {}).get("controller", {}))
    notes = []
    for role, path in (("plant", plant_fmu), ("controller", controller_fmu)):
        if path is None:
            continue
        table = data.get(role)
        table = dict(table) if isinstance(table, dict) else {}
        resolved = str(Path(str(path)).resolve())
        info = foreign.describe(Path(resolved), role)
        new: Dict[str, Any] = {}
        if ours.recognise(info) == OURS[role]:        # our own model, given by path: the section stays ours
            new = {k: v for k, v in table.items() if k not in RESERVED}
            new["fmu"] = resolved
            data[role] = new
            continue
        if table and "fmu" not in table:
            kept = []
            if role == "controller":
                if "Ts" in table and not decided:
                    new["sample_period"] = table["Ts"]
                    kept.append(f"Ts = {table['Ts']!r} s as its sample_period")
                ref = {k: table[r] for k, r in REFERENCE_KEYS.items() if r in table}
                if ref and "reference" not in data:
                    data["reference"] = ref
                    kept.append("ref_* as its [reference]")
            dropped = [k for k in table if not (role == "controller" and (k == "Ts" or k.startswith("ref_")))]
            if dropped:
                notes.append(f"the scenario's [{role}] values {', '.join(dropped)} are {OURS[role]}'s and are not "
                             f"applied to {Path(str(path)).name}" + (f" (kept: {'; '.join(kept)})" if kept else ""))
        elif table:
            new = {k: v for k, v in table.items() if k not in RESERVED}
        new["fmu"] = resolved
        data[role] = new
    return notes


STEP_KEY = "step"        # [components.NAME] step = its communication step [s] (default: the plant's)
OUTCOME_KEYS = ("rule", "tracked", "reference", "commands", "bound")
RULES = ("tracking", "sliding", "none")


def component(name: str, given: Any, source: Optional[str], warnings: List[str]
              ) -> Tuple[FmuInfo, Dict[str, Any], Optional[float]]:
    """(the FMU's description, its values, its step [s] or None) of the section [components.NAME]."""
    if not isinstance(given, dict):
        raise UserError(f"[components.{name}] must be a table of key = value lines")
    if not name or not all(ch.isalnum() or ch in "_-" for ch in name) or name in FMU_TABLES or name in (
            "experiment", "master", "connections", "reference", "components", "outcome"):
        raise UserError(f"[components.{name}]: a component's name is letters, digits, '_' or '-', and not one of "
                        f"plant, controller, disturbance or a section's name")
    if "fmu" not in given:
        raise UserError(f"[components.{name}] needs fmu = PATH (the FMU of that component)")
    info, _ = describe(name, given, source)
    model = ours.recognise(info)
    rest = {k: v for k, v in given.items() if k != STEP_KEY}
    if model is not None:
        role = next(r for r, m in OURS.items() if m == model)
        check_sha(info, name, given, warnings)
        values = ours_values(role, {k: v for k, v in rest.items() if k not in RESERVED}, warnings)
    else:
        values = foreign_values(info, name, rest, warnings)
    step = None
    if STEP_KEY in given:
        step = coerce_simple(name, STEP_KEY, given[STEP_KEY], float, "(0, inf) s")
        if not (math.isfinite(step) and step > 0):
            raise UserError(f"{name}.{STEP_KEY} = {given[STEP_KEY]!r} is outside (0, inf) s")
    return info, values, step


def _signal_name(text: Any, key: str, infos: Dict[str, FmuInfo]) -> str:
    names = list(infos)
    if not isinstance(text, str) or "." not in text or text.split(".", 1)[0] not in infos:
        raise UserError(f"outcome.{key}: {text!r} must be COMPONENT.OUTPUT with COMPONENT one of {', '.join(names)}")
    comp, var = text.split(".", 1)
    v = infos[comp].variables.get(var)
    if v is None or v.causality != "output" or v.type != "Real":
        outs = [n for n, x in infos[comp].variables.items() if x.causality == "output" and x.type == "Real"]
        raise UserError(f"outcome.{key}: {text!r} is not a Real output of {comp}{did_you_mean(var, outs)}; its "
                        f"Real outputs: {', '.join(outs) or 'none'}")
    return text


def outcome(given: Any, infos: Dict[str, FmuInfo]) -> Dict[str, Any]:
    """[outcome]: what the loop's outcome is judged on, checked against the components' outputs.

    rule       "tracking" (default), "sliding" (our controller's s) or "none" (completed or failed only);
    tracked    the signals that must follow their references, ["COMPONENT.OUTPUT", ...] (their SI units);
    reference  one per tracked signal: a number (a set point), "COMPONENT.OUTPUT" (a signal), or
               {offset = O, amp = A, omega = W} (O - A cos(W t)); default: [reference]'s cosines;
    commands   the outputs whose switching is judged (default: what the controller drives the plant with);
    bound      the divergence bound on |tracked| (default 50, the joint angles' bound in rad)."""
    if not isinstance(given, dict):
        raise UserError("[outcome] must be a table of key = value lines")
    for key in given:
        if key not in OUTCOME_KEYS:
            raise UserError(f"unknown key outcome.{key}{did_you_mean(key, OUTCOME_KEYS)}; allowed in [outcome]: "
                            f"{', '.join(OUTCOME_KEYS)}")
    out: Dict[str, Any] = {"rule": given.get("rule", "tracking")}
    if out["rule"] not in RULES:
        raise UserError(f"outcome.rule = {out['rule']!r} is not one of {', '.join(RULES)}"
                        f"{did_you_mean(str(out['rule']), RULES)}")
    for key in ("tracked", "commands"):
        if key in given:
            vals = given[key] if isinstance(given[key], list) else [given[key]]
            out[key] = [_signal_name(v, key, infos) for v in vals]
    if "reference" in given:
        refs = given["reference"] if isinstance(given["reference"], list) else [given["reference"]]
        if len(refs) != len(out.get("tracked", [])):
            n = len(out.get("tracked", []))
            raise UserError(f"outcome.reference has {len(refs)} entries and outcome.tracked {n}: give one "
                            f"reference per tracked signal")
        checked: List[Any] = []
        for r in refs:
            if isinstance(r, str):
                checked.append(_signal_name(r, "reference", infos))
            elif isinstance(r, dict):
                extra = set(r) - {"offset", "amp", "omega"}
                if extra:
                    raise UserError(f"outcome.reference {r!r}: unknown keys {', '.join(sorted(extra))}; allowed: "
                                    f"offset, amp, omega")
                checked.append({k: coerce_simple("outcome.reference", k, r.get(k, 0.0), float, "a finite number")
                                for k in ("offset", "amp", "omega")})
            else:
                checked.append(coerce_simple("outcome", "reference", r, float, "a number, COMPONENT.OUTPUT or "
                                             "{offset, amp, omega}"))
        out["reference"] = checked
    if "bound" in given:
        b = coerce_simple("outcome", "bound", given["bound"], float, "(0, inf)")
        if not (math.isfinite(b) and b > 0):
            raise UserError(f"outcome.bound = {given['bound']!r} is outside (0, inf)")
        out["bound"] = b
    return out
