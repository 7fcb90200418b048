"""Scenario files: one typed, validated object from TOML and ``--set`` to the FMUs' start values.

A scenario file has four sections, and an optional fifth:

    [experiment]  name, stop_time [s], plant_substeps (plant steps per controller sample),
                  description, thesis (what the thesis reports; text)
    [master]      algorithm = "gauss-seidel" (default) | "jacobi"
    [plant]       any ScaraPlant parameter by its FMI name      (plant/variables.py)
    [controller]  any DsmcController parameter by its FMI name  (controller/variables.py)
    [disturbance] any TorqueDisturbance parameter by its FMI name (disturbance/variables.py);
                  kind also by name ("none", "step", "sine", "noise").  With this section the
                  third FMU drives the plant's tau_dist1, tau_dist2; without it the system is
                  the two FMUs alone (``Scenario.disturbance`` is None).

Defaults come from the FMUs' own variable tables; nothing here repeats them.
Every problem is a ``UserError`` (``ScenarioError`` in the Python API) with one
line naming the key, the value and what is allowed, raised before any FMU is
touched.  The shipped scenarios are package data (``scara_cosim/scenarios/``),
found through ``importlib.resources``.
"""
from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Tuple, Union, cast

from scara_cosim.controller import variables as controller_vars
from scara_cosim.disturbance import variables as dist_vars
from scara_cosim.errors import UserError
from scara_cosim.fmi_runtime import spec
from scara_cosim.plant import variables as plant_vars

DEFAULT_NAME = "default"
DEFAULT_SCENARIO = "thesis-fig13"   # what `run` uses when no scenario is given
ALGORITHMS = ("gauss-seidel", "jacobi")
MAX_STEPS = 1e9   # plant communication steps of one run (2000 s at Ts = 1 ms is 2e6)

# experiment and master keys: name -> (type, default, allowed text)
EXPERIMENT_KEYS: Dict[str, Tuple[type, Any, str]] = {
    "name": (str, DEFAULT_NAME, "a name of letters, digits, '-', '_' or '.'"),
    "stop_time": (float, 20.0, "(0, inf) s"),
    "plant_substeps": (int, 1, "an integer >= 1"),
    "description": (str, "", "any text"),
    "thesis": (str, "", "any text"),
    "thesis_outcome": (str, "", 'empty, or what the thesis reports as an outcome: "converged", '
                                '"chattering" or "diverged"'),
}
MASTER_KEYS: Dict[str, Tuple[type, Any, str]] = {
    "algorithm": (str, "gauss-seidel", " or ".join(f'"{a}"' for a in ALGORITHMS)),
}
FMU_TABLES = {"plant": plant_vars, "controller": controller_vars, "disturbance": dist_vars}
SECTIONS = ("experiment", "master", "plant", "controller", "disturbance", "connections", "reference")
OPTIONAL_SECTIONS = ("disturbance", "connections", "reference")   # absent: None, and not in scenario.toml


@dataclass
class Scenario:
    """A fully resolved scenario: every value that a run uses, defaults included."""

    experiment: Dict[str, Any] = field(default_factory=dict)
    master: Dict[str, Any] = field(default_factory=dict)
    plant: Dict[str, Any] = field(default_factory=dict)
    controller: Dict[str, Any] = field(default_factory=dict)
    disturbance: Optional[Dict[str, Any]] = None    # None: no TorqueDisturbance FMU
    warnings: List[str] = field(default_factory=list)
    notes: List[str] = field(default_factory=list)     # what a run should say once ("note: ...")
    source: Optional[str] = None    # file it came from, if any
    # a loop with a foreign FMU (cosim/foreign_scenario.py): [connections], [reference], and per role
    # the FMU's description (fmutools/foreign.py FmuInfo); empty for our own two FMUs
    connections: Optional[Dict[str, str]] = None
    reference: Optional[Dict[str, float]] = None
    foreign: Dict[str, Any] = field(default_factory=dict)
    wiring: Any = None              # cosim/wiring.py Wiring, with a foreign FMU
    fmu_dir: Optional[str] = None   # the FMUs of our own models to run (an SSP package's), else the default
    Ts_source: str = "controller.Ts"

    @property
    def name(self) -> str:
        return cast(str, self.experiment["name"])

    @property
    def Ts(self) -> float:
        """Controller sampling period [s]."""
        if "controller" in self.foreign:
            return cast(float, self.controller["sample_period"])
        return cast(float, self.controller["Ts"])

    @property
    def is_foreign(self) -> bool:
        """True when the plant or the controller is an FMU this project did not build."""
        return bool(self.foreign)

    def as_dict(self) -> Dict[str, Dict[str, Any]]:
        """The sections as plain dicts (what scenario.toml holds); [disturbance] only when present."""
        out = {"experiment": dict(self.experiment), "master": dict(self.master),
               "plant": dict(self.plant), "controller": dict(self.controller)}
        if self.disturbance is not None:
            out["disturbance"] = dict(self.disturbance)
        for role, info in self.foreign.items():
            out[role] = {"fmu": str(info.path), "fmu_sha256": info.sha256, **out[role]}
            if role == "controller" and self.Ts_source != "controller.sample_period":
                del out[role]["sample_period"]     # from its parameter or DefaultExperiment again
        if self.connections is not None:
            out["connections"] = dict(self.connections)
        if self.reference is not None:
            out["reference"] = dict(self.reference)
        return out

    def to_toml(self) -> str:
        """TOML text of every value used; loading it gives the same scenario."""
        import tomli_w
        return tomli_w.dumps(self.as_dict())


def _did_you_mean(word: str, options: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _allowed_keys(section: str) -> List[str]:
    if section == "experiment":
        return list(EXPERIMENT_KEYS)
    if section == "master":
        return list(MASTER_KEYS)
    return [v.name for v in FMU_TABLES[section].TABLE if v.causality == spec.PARAMETER]


def _refuse_huge_int(section: str, key: str, value: Any, allowed: str) -> None:
    """An integer too large for a double (TOML allows any size) is refused like a non-finite number."""
    if isinstance(value, int) and not isinstance(value, bool):
        try:
            float(value)
        except OverflowError:
            digits = int(value.bit_length() * 0.30103) + 1
            raise UserError(f"{section}.{key} = an integer of about {digits} digits is not a finite number"
                            + (f" (allowed: {allowed})" if allowed else "")) from None


def _coerce_simple(section: str, key: str, value: Any, kind: type, allowed: str) -> Any:
    _refuse_huge_int(section, key, value, allowed)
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
        raise UserError(f"disturbance.kind = {value!r} is not a profile{_did_you_mean(value, names)}; "
                        f"allowed: {allowed}")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value not in names.values():
        raise UserError(f"disturbance.kind = {value!r} is not a profile; allowed: {allowed}")
    return int(value)


def _coerce_fmu(section: str, key: str, value: Any) -> Any:
    if section == "disturbance" and key == "kind":
        return _coerce_kind(value)
    if section == "controller" and key == "law" and isinstance(value, str):   # the law also by its name
        names = controller_vars.LAWS
        if value not in names:
            raise UserError(f"controller.law = {value!r} is not one of {', '.join(map(str, range(len(names))))} or "
                            f"{', '.join(repr(n) for n in names)}{_did_you_mean(value, names)}")
        value = names.index(value)
    row = FMU_TABLES[section].ROWS[key]
    _refuse_huge_int(section, key, value, row.range)
    msg = spec.problem(section, row, value)
    if msg:
        raise UserError(msg)
    if row.type == spec.REAL:
        return float(value)
    if row.type == spec.INTEGER:
        return int(value)
    return value


def resolve(data: Dict[str, Any], source: Optional[str] = None) -> Scenario:
    """Validate raw section dicts (as parsed from TOML) and fill in every default.

    A ``fmu`` key in [plant] or [controller] puts a foreign FMU in that role (a relative path is
    relative to the scenario file): its section is checked against the FMU's model description
    (cosim/foreign_scenario.py)."""
    if not isinstance(data, dict):
        raise UserError("a scenario must be a table of sections")
    if any(isinstance(data.get(r), dict) and "fmu" in data[r] for r in ("plant", "controller")) or any(
            s in data for s in ("connections", "reference")):
        from scara_cosim.cosim import foreign_scenario
        return foreign_scenario.resolve(data, source)
    for section in data:
        if section not in SECTIONS:
            raise UserError(f"unknown section [{section}]{_did_you_mean(section, SECTIONS)}; "
                            f"allowed: {', '.join(SECTIONS)}")
        if not isinstance(data[section], dict):
            raise UserError(f"[{section}] must be a table of key = value lines")
    sc = Scenario(source=source)
    for section in SECTIONS:
        if section in OPTIONAL_SECTIONS and section not in data or section in ("connections", "reference"):
            continue
        given = data.get(section, {})
        allowed = _allowed_keys(section)
        for key in given:
            if key not in allowed:
                raise UserError(f"unknown key {section}.{key}{_did_you_mean(key, allowed)}; "
                                f"allowed in [{section}]: {', '.join(allowed)}")
        if section in ("experiment", "master"):
            keys = EXPERIMENT_KEYS if section == "experiment" else MASTER_KEYS
            out = {}
            for key, (kind, default, text) in keys.items():
                out[key] = _coerce_simple(section, key, given[key], kind, text) if key in given else default
            setattr(sc, section, out)
        else:
            out = spec.defaults(FMU_TABLES[section].TABLE)
            for key, value in given.items():
                out[key] = _coerce_fmu(section, key, value)
            setattr(sc, section, out)
    _check_experiment(sc)
    for section in ("plant", "controller", "disturbance"):
        values = getattr(sc, section)
        if values is None:
            continue
        errors, warnings = FMU_TABLES[section].validate(values)
        if errors:
            raise UserError(errors[0])
        sc.warnings.extend(warnings)
    if sc.disturbance is not None:
        _check_disturbance(sc)
    return sc


def _check_disturbance(sc: Scenario) -> None:
    """Warn when the noise's bandwidth is above what the plant's communication grid resolves."""
    d = cast(Dict[str, Any], sc.disturbance)      # called for a scenario with a disturbance
    h = sc.Ts / sc.experiment["plant_substeps"]
    if d["kind"] == dist_vars.KIND_NAMES["noise"] and d["bandwidth"] > 0.5 / h:
        sc.warnings.append(f"disturbance.bandwidth = {d['bandwidth']!r} Hz is above the Nyquist frequency "
                           f"{0.5 / h:g} Hz of the plant's communication step {h:g} s: the noise is "
                           f"held over each step, so the plant sees it band-limited by the step")
    if d["kind"] == dist_vars.KIND_NAMES["sine"] and d["frequency"] > 0.5 / h:
        sc.warnings.append(f"disturbance.frequency = {d['frequency']!r} Hz is above the Nyquist frequency "
                           f"{0.5 / h:g} Hz of the plant's communication step {h:g} s (the sine is aliased)")


def _check_experiment(sc: Scenario) -> None:
    ex, ma = sc.experiment, sc.master
    name = ex["name"]
    if not name or not all(c.isalnum() or c in "-_." for c in name) or name.startswith("."):
        raise UserError(f"experiment.name = {name!r} must be {EXPERIMENT_KEYS['name'][2]}")
    if not (math.isfinite(ex["stop_time"]) and ex["stop_time"] > 0):
        raise UserError(f"experiment.stop_time = {ex['stop_time']!r} is outside (0, inf) s")
    if ex["thesis_outcome"] not in ("", "converged", "chattering", "diverged"):
        raise UserError(f"experiment.thesis_outcome = {ex['thesis_outcome']!r} must be "
                        f"{EXPERIMENT_KEYS['thesis_outcome'][2]}")
    if ex["plant_substeps"] < 1:
        raise UserError(f"experiment.plant_substeps = {ex['plant_substeps']!r} must be an integer >= 1")
    if ma["algorithm"] not in ALGORITHMS:
        raise UserError(f"master.algorithm = {ma['algorithm']!r} is not one of "
                        f"{MASTER_KEYS['algorithm'][2]}{_did_you_mean(ma['algorithm'], ALGORITHMS)}")
    Ts, what = sc.Ts, sc.Ts_source
    if ex["stop_time"] < Ts:
        raise UserError(f"experiment.stop_time = {ex['stop_time']!r} is shorter than one sample "
                        f"({what} = {Ts!r} s)")
    n = ex["stop_time"] / Ts
    if not math.isfinite(n):
        raise UserError(f"experiment.stop_time = {ex['stop_time']!r} is not a finite number of samples "
                        f"of {what} = {Ts!r} s")
    steps = n * ex["plant_substeps"]
    if steps > MAX_STEPS:
        raise UserError(f"experiment.stop_time / controller.Ts * experiment.plant_substeps = {steps:.3g} "
                        f"plant steps is more than {MAX_STEPS:.0e}: make Ts larger or the run shorter")
    if abs(n - round(n)) > 1e-6 * max(1.0, n):
        near = sorted({float(f"{k * Ts:.12g}") for k in (max(1, math.floor(n)), math.ceil(n))})
        raise UserError(f"experiment.stop_time = {ex['stop_time']!r} is not a whole number of samples "
                        f"of {what} = {Ts!r} s; the nearest that are: {' or '.join(map(repr, near))} s")


def whole_samples(stop_time: float, Ts: float) -> float:
    """``stop_time`` [s] rounded up to a whole number (at least one) of samples of ``Ts`` [s]."""
    return max(1, math.ceil(stop_time / Ts - 1e-9)) * Ts


def parse_set(text: str) -> Tuple[str, str, Any]:
    """``SECTION.KEY=VALUE`` -> (section, key, value); VALUE is read as TOML, else as text."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise UserError(f"--set {text!r} must look like SECTION.KEY=VALUE, e.g. controller.lambda=10")
    lhs, raw = text.split("=", 1)
    section, key = (x.strip() for x in lhs.split(".", 1))
    if len(key) > 1 and key[0] == key[-1] == '"':      # a quoted key, as TOML writes "controller.q1"
        key = key[1:-1]
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except ValueError:      # TOMLDecodeError, or an integer of more than 4300 digits
        value = raw
    return section, key, value


def _shipped() -> Dict[str, Any]:
    """The shipped scenarios by name: resources (files) of the package's scenarios/ folder."""
    folder = resources.files("scara_cosim").joinpath("scenarios")
    return {f.name[:-len(".toml")]: f for f in folder.iterdir() if f.name.endswith(".toml") and f.is_file()}


def find(name_or_path: Optional[str]) -> Union[Path, Any]:
    """The scenario file for a shipped name or a path (None: the default, thesis-fig13).

    A path is returned as a Path; a shipped scenario as its package resource."""
    if name_or_path is None:
        name_or_path = DEFAULT_SCENARIO
    path = Path(name_or_path)
    if path.suffix.lower() == ".ssp":
        raise UserError(f"{name_or_path} is an SSP package, not a scenario file: run, simulate and sweep take it "
                        f"as it is (scara-cosim run {name_or_path})")
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise UserError(f"scenario file {name_or_path} "
                            f"{'is not a file' if path.exists() else 'does not exist'}")
        return path
    shipped = _shipped()
    if name_or_path in shipped:
        return shipped[name_or_path]
    names = sorted(shipped)
    raise UserError(f"no scenario named {name_or_path!r}{_did_you_mean(name_or_path, names)}; "
                    f"shipped: {', '.join(names)} (or give a path to a .toml file)")


def _table(data: Dict[str, Any], section: str) -> Dict[str, Any]:
    """The section's table, created if absent; a section that is not a table is refused."""
    table = data.setdefault(section, {})
    if not isinstance(table, dict):
        raise UserError(f"[{section}] must be a table of key = value lines")
    return table


def available() -> List[str]:
    """Names of the shipped scenarios."""
    return sorted(_shipped())


def load(name_or_path: Optional[str] = None, sets: Iterable[str] = (),
         overrides: Optional[Mapping[str, Any]] = None, plant_fmu: Optional[Union[str, Path]] = None,
         controller_fmu: Optional[Union[str, Path]] = None) -> Scenario:
    """Read a scenario (name, path, or None for thesis-fig13), apply overrides, validate.

    ``sets`` are ``--set`` texts (``"controller.lambda=10"``, the value read as TOML);
    ``overrides`` the same as a dict of values (``{"controller.lambda": 10}``), applied after
    them.  Both are checked exactly alike.  ``plant_fmu``, ``controller_fmu``: a foreign FMU in that
    role (``fmu`` in the section; a relative path is relative to the working folder)."""
    path = find(name_or_path)
    data: Dict[str, Any] = {}
    if path is not None:
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise UserError(f"cannot read scenario file {path}: {exc}") from None
        try:
            data = tomllib.loads(text)
        except ValueError as exc:      # TOMLDecodeError, or an integer of more than 4300 digits
            raise UserError(f"scenario file {path} is not valid TOML: {exc}") from None
        if not data:
            raise UserError(f"scenario file {path} is empty; it needs at least one of the sections "
                            f"{', '.join('[' + s + ']' for s in SECTIONS)}")
    notes: List[str] = []
    if plant_fmu is not None or controller_fmu is not None:
        from scara_cosim.cosim import foreign_scenario
        given: Dict[str, Any] = {}
        apply_overrides(given, sets, overrides)         # what the caller sets, to see what it decides
        notes = foreign_scenario.replace_roles(data, plant_fmu, controller_fmu, given)
    apply_overrides(data, sets, overrides)
    if path is not None and "name" not in _table(data, "experiment"):
        _table(data, "experiment")["name"] = path.name[:-len(".toml")] if path.name.endswith(".toml") else path.stem
    sc = resolve(data, source=str(path) if path else None)
    sc.notes[:0] = notes
    return sc


def apply_overrides(data: Dict[str, Any], sets: Iterable[str] = (),
                    overrides: Optional[Mapping[str, Any]] = None) -> None:
    """Put ``--set`` texts, then a dict of overrides, into raw sections (``resolve`` checks them)."""
    for text in sets:
        _override(data, *parse_set(text), f"--set {text!r}")
    for name, value in (overrides or {}).items():
        if not isinstance(name, str) or "." not in name:
            raise UserError(f"override {name!r} must be named SECTION.KEY, e.g. 'controller.lambda'")
        section, key = (x.strip() for x in name.split(".", 1))
        _override(data, section, key, value, f"override {name!r}")


def expected_rows(sc: Scenario) -> int:
    """Rows of a complete run of ``sc``: one per plant communication point, t = 0 and stop_time included."""
    return int(round(sc.experiment["stop_time"] / sc.Ts)) * int(sc.experiment["plant_substeps"]) + 1


def _override(data: Dict[str, Any], section: str, key: str, value: Any, what: str) -> None:
    """Put one override into the raw sections (checked with everything else by ``resolve``)."""
    if section not in SECTIONS:
        raise UserError(f"{what}: unknown section {section!r}{_did_you_mean(section, SECTIONS)}; "
                        f"allowed: {', '.join(SECTIONS)}")
    _table(data, section)[key] = value
