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
    [connections], [reference]  with an FMU of another tool (system/sections.py, system/wiring.py).

``fmu = PATH`` in [plant] or [controller] names the FMU of that role: one of our models (its model
description says so) is ours from that file, any other FMU is checked against its model description
(system/sections.py).

Defaults come from the FMUs' own variable tables; nothing here repeats them.
Every problem is a ``UserError`` (``ScenarioError`` in the Python API) with one
line naming the key, the value and what is allowed, raised before any FMU is
touched.  The shipped scenarios are package data (``scara_cosim/scenarios/``),
found through ``importlib.resources``.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Tuple, Union, cast

from scara_cosim.disturbance import variables as dist_vars
from scara_cosim.errors import UserError
from scara_cosim.system import ours, sections, wiring
from scara_cosim.system.sections import coerce_simple as _coerce_simple, did_you_mean as _did_you_mean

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
SECTIONS = ("experiment", "master", "plant", "controller", "disturbance", "connections", "reference", "components",
            "outcome")
# absent: not in scenario.toml
OPTIONAL_SECTIONS = ("disturbance", "connections", "reference", "components", "outcome")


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
    # [connections], [reference], and per role the description of an FMU of another tool (fmutools/foreign.py
    # FmuInfo); empty for our own FMUs
    connections: Optional[Dict[str, str]] = None
    reference: Optional[Dict[str, float]] = None
    foreign: Dict[str, Any] = field(default_factory=dict)
    fmus: Dict[str, Any] = field(default_factory=dict)     # role -> FmuInfo of our model given by its file
    # [components.NAME]: more components (a sensor, a second controller): name -> their values, and the step of
    # each [s] (``step``); their FMUs' descriptions are in ``fmus`` (ours) or ``foreign``
    components: Dict[str, Dict[str, Any]] = field(default_factory=dict)
    steps: Dict[str, float] = field(default_factory=dict)
    outcome: Optional[Dict[str, Any]] = None                # [outcome], checked (system/sections.py outcome)
    wiring: Any = None              # system/wiring.py Wiring: the links, the angles and torques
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
        for role, info in {**self.fmus, **self.foreign}.items():
            if role not in out:
                continue               # a component of [components.NAME]: below
            out[role] = {"fmu": str(info.path), "fmu_sha256": info.sha256, **out[role]}
            if role in self.foreign and role == "controller" and self.Ts_source != "controller.sample_period":
                del out[role]["sample_period"]     # from its parameter or DefaultExperiment again
        if self.connections is not None:
            out["connections"] = dict(self.connections)
        if self.reference is not None:
            out["reference"] = dict(self.reference)
        if self.components:
            out["components"] = {}
            for name, values in self.components.items():
                info = self.fmus.get(name) or self.foreign[name]
                out["components"][name] = {"fmu": str(info.path), "fmu_sha256": info.sha256, **values}
                if name in self.steps:
                    out["components"][name]["step"] = self.steps[name]
        if self.outcome is not None:
            out["outcome"] = dict(self.outcome)
        return out

    def to_toml(self) -> str:
        """TOML text of every value used; loading it gives the same scenario."""
        import tomli_w
        return tomli_w.dumps(self.as_dict())


def _allowed_keys(section: str) -> List[str]:
    if section == "experiment":
        return list(EXPERIMENT_KEYS)
    if section == "master":
        return list(MASTER_KEYS)
    return sections.allowed_keys(section)


def resolve(data: Dict[str, Any], source: Optional[str] = None) -> Scenario:
    """Validate raw section dicts (as parsed from TOML) and fill in every default.

    A ``fmu`` key in [plant] or [controller] names that role's FMU (a relative path is relative to the
    scenario file): our model's is checked as ours, another tool's against its model description
    (system/sections.py)."""
    if not isinstance(data, dict):
        raise UserError("a scenario must be a table of sections")
    for section in data:
        if section not in SECTIONS:
            raise UserError(f"unknown section [{section}]{_did_you_mean(section, SECTIONS)}; "
                            f"allowed: {', '.join(SECTIONS)}")
        if not isinstance(data[section], dict):
            raise UserError(f"[{section}] must be a table of key = value lines")
    sc = Scenario(source=source)
    for section, keys in (("experiment", EXPERIMENT_KEYS), ("master", MASTER_KEYS)):
        given = data.get(section, {})
        for key in given:
            if key not in keys:
                raise UserError(f"unknown key {section}.{key}{_did_you_mean(key, list(keys))}; "
                                f"allowed in [{section}]: {', '.join(keys)}")
        setattr(sc, section, {k: _coerce_simple(section, k, given[k], kind, text) if k in given else default
                              for k, (kind, default, text) in keys.items()})
    infos: Dict[str, Any] = {}
    for role in ("plant", "controller"):
        given = dict(data.get(role, {}))
        if "fmu" in given:
            info, is_ours = sections.describe(role, given, source)
            if is_ours:
                sections.check_sha(info, role, given, sc.warnings)
                sc.fmus[role] = info
                values = sections.ours_values(role, {k: v for k, v in given.items()
                                                     if k not in sections.RESERVED}, sc.warnings)
                infos[role] = ours.describe(info.model_name, info.path)
            else:
                sc.foreign[role] = info
                values = sections.foreign_values(info, role, given, sc.warnings)
                if role == "controller":
                    Ts, sc.Ts_source = sections.period(info, given, values)
                    values["sample_period"] = Ts
                    if "sample_period_parameter" in given:
                        values["sample_period_parameter"] = given["sample_period_parameter"]
                    else:
                        sc.warnings.extend(sections.period_like(info, values, Ts))
                infos[role] = info
        else:
            for key in ("fmu_sha256",) + sections.PERIOD_KEYS:
                if key in given:
                    raise UserError(f"{role}.{key} is for a foreign FMU ({role}.fmu = PATH); our "
                                    f"{sections.OURS[role]} FMU "
                                    f"{'has controller.Ts' if role == 'controller' else 'has none'}")
            values = sections.ours_values(role, given, sc.warnings)
            infos[role] = ours.describe(sections.OURS[role])
        setattr(sc, role, values)
    if "disturbance" in data:
        sc.disturbance = sections.ours_values("disturbance", data["disturbance"], sc.warnings)
        infos["disturbance"] = ours.describe("TorqueDisturbance")
    for name, given in data.get("components", {}).items():
        info, values, step = sections.component(name, given, source, sc.warnings)
        (sc.fmus if info.model_name in ours.MODELS and ours.recognise(info) else sc.foreign)[name] = info
        infos[name] = ours.describe(info.model_name, info.path) if name in sc.fmus else info
        sc.components[name] = values
        if step is not None:
            sc.steps[name] = step
    if "outcome" in data:
        sc.outcome = sections.outcome(data["outcome"], infos)
    table = data.get("connections")
    if table is not None:
        for key, value in table.items():
            if not isinstance(value, (str, dict)):
                raise UserError(f"connections.{key} = {value!r} must be text: the output that drives the "
                                f"input, ROLE.NAME, e.g. \"plant.q1\" (or {{from = ROLE.NAME, factor = F, "
                                f"offset = O}})")
        sc.connections = dict(table)
    if (table is not None or "reference" in data) and not (sc.foreign or sc.fmus):    # fmus: ours named by file
        raise UserError("[connections] and [reference] are for a loop with a foreign FMU ([plant] fmu = PATH "
                        "or [controller] fmu = PATH); our two FMUs are connected by name")
    sc.reference = sections.reference(data.get("reference"), "controller" in sc.foreign)
    _check_experiment(sc)
    if sc.disturbance is not None:
        _check_disturbance(sc)
    given = sc.outcome or {}       # the joint angles judge the outcome unless it names its signals, or none
    angles = not given.get("tracked") and given.get("rule") != "none"
    sc.wiring = wiring.wire(infos, sc.connections or {}, angles=angles)
    if sc.connections:             # inputs left open keep their start values: said once
        driven = {(k.dst, k.dst_var) for k in sc.wiring.links}
        for name, info in infos.items():
            for var in info.names("input"):
                if (name, var) not in driven and not (name == "plant" and var.startswith("tau_dist")):
                    sc.notes.append(f"{name}.{var} is connected to nothing: it keeps its start value "
                                    f"{info.variables[var].start!r}")
    if "controller" in sc.foreign and not sc.wiring.feedthrough:
        sc.notes.append(f"the controller FMU {sc.foreign['controller'].path.name} declares no direct "
                        f"feedthrough: the torque of y(t_k) acts from t_(k+1) (one sample of delay)")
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
        given: Dict[str, Any] = {}
        apply_overrides(given, sets, overrides)         # what the caller sets, to see what it decides
        notes = sections.replace_roles(data, plant_fmu, controller_fmu, given)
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
    """Put one override into the raw sections (checked with everything else by ``resolve``); a component of
    [components.NAME] is set by its name (``sensor.resolution=...``)."""
    extra = data.get("components")
    if section not in SECTIONS and isinstance(extra, dict) and isinstance(extra.get(section), dict):
        extra[section][key] = value
        return
    if section not in SECTIONS:
        raise UserError(f"{what}: unknown section {section!r}{_did_you_mean(section, SECTIONS)}; "
                        f"allowed: {', '.join(SECTIONS)}")
    _table(data, section)[key] = value
