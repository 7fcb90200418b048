"""A sweep's grid: its axes, its cells, and the rules a sweep request must meet.

``plan`` checks a whole request (one or two --grid axes, --log, --set against
--setup, the number of cells, the grid's corners against the scenario) before
any FMU is touched; every problem is one ``UserError`` line.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from scara_cosim.cosim import setups
from scara_cosim.errors import UserError
from scara_cosim.fmi_runtime import spec
from scara_cosim.system import scenario, sections

MAX_COUNT = 100_000          # points per axis
MAX_CELLS = 1_000_000        # cells per sweep


@dataclass(frozen=True)
class Axis:
    """One swept parameter: ``section.key`` over ``values``."""

    section: str
    key: str
    values: Tuple[float, ...]
    log: bool = False

    @property
    def name(self) -> str:
        return f"{self.section}.{self.key}"

    def as_dict(self) -> Dict[str, Any]:
        return {"name": self.name, "values": list(self.values), "log": self.log}


def parse_grid(text: str, log_names: Iterable[str] = (), base: Optional[scenario.Scenario] = None) -> Axis:
    """``controller.Ts=0.005:0.2:40`` -> Axis (start:stop:count, both ends included).

    With ``base`` a loop with a foreign FMU, that FMU's parameters are checked against its model
    description (Real, Integer and Boolean parameters; a foreign controller's sample_period too)."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise UserError(f"--grid {text!r} must look like SECTION.KEY=START:STOP:COUNT, "
                        f"e.g. controller.Ts=0.005:0.2:40")
    lhs, rhs = text.split("=", 1)
    section, key = (x.strip() for x in lhs.split(".", 1))
    extra = tuple(base.components) if base is not None else ()
    if section not in ("plant", "controller", "disturbance") + extra:
        names = ["plant", "controller", "disturbance", *extra]
        raise UserError(f"--grid {text!r}: only {', '.join(names[:-1])} and {names[-1]} parameters can be swept, "
                        f"not [{section}]")
    if base is not None and section in base.foreign:
        return _foreign_axis(text, section, key, rhs, log_names, base)
    if section in extra:           # our model in [components.NAME]: the table of its model
        from scara_cosim.system import ours
        model = base.fmus[section].model_name if base is not None else ""
        section = next(r for r, m in ours.ROLE_MODEL.items() if m == model)
        axis = parse_grid(f"{section}.{key}={rhs}", [f"{section}.{key}" for n in log_names
                                                     if n == f"{lhs.split('.', 1)[0]}.{key}"])
        return Axis(lhs.split(".", 1)[0].strip(), key, axis.values, axis.log)
    allowed = [v.name for v in sections.FMU_TABLES[section].TABLE if v.causality == "parameter"]
    if key not in allowed:
        raise UserError(f"--grid {text!r}: unknown key {section}.{key}"
                        f"{sections.did_you_mean(key, allowed)}; allowed: {', '.join(allowed)}")
    row = sections.FMU_TABLES[section].ROWS[key]
    if row.type != "Real":
        raise UserError(f"--grid {text!r}: {section}.{key} is {row.type}; only Real parameters can be swept")
    start, stop, count = _range(text, rhs)
    log = f"{section}.{key}" in set(log_names)
    if log and (start <= 0 or stop <= 0):
        raise UserError(f"--log {section}.{key}: a log grid needs START and STOP > 0 (got {start}, {stop})")
    values = np.geomspace(start, stop, count) if log else np.linspace(start, stop, count)
    for v in (values[0], values[-1]):
        msg = spec.problem(section, row, float(v))
        if msg:
            raise UserError(f"--grid {text!r}: {msg}")
    return Axis(section, key, tuple(float(v) for v in values), log)


def _range(text: str, rhs: str) -> Tuple[float, float, int]:
    """(START, STOP, COUNT) of the --grid ``text``'s range ``rhs``, checked."""
    parts = rhs.split(":")
    try:
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
        if len(parts) != 3:
            raise ValueError
    except (ValueError, IndexError):
        raise UserError(f"--grid {text!r}: the range must be START:STOP:COUNT with numbers and an "
                        f"integer COUNT, e.g. 0.005:0.2:40") from None
    if count > MAX_COUNT:
        raise UserError(f"--grid {text!r}: COUNT = {count} is more than {MAX_COUNT} points per axis")
    if not (math.isfinite(start) and math.isfinite(stop)) or count < 1:
        raise UserError(f"--grid {text!r}: START and STOP must be finite and COUNT >= 1")
    return start, stop, count


def _foreign_axis(text: str, section: str, key: str, rhs: str, log_names: Iterable[str],
                  base: scenario.Scenario) -> Axis:
    """An axis over a parameter of a foreign FMU (its model description's type, min and max)."""
    from scara_cosim.fmutools import foreign
    info = base.foreign[section]
    start, stop, count = _range(text, rhs)
    log = f"{section}.{key}" in set(log_names)
    if log and (start <= 0 or stop <= 0):
        raise UserError(f"--log {section}.{key}: a log grid needs START and STOP > 0 (got {start}, {stop})")
    values = np.geomspace(start, stop, count) if log else np.linspace(start, stop, count)
    if section == "controller" and key == "sample_period":
        for v in (values[0], values[-1]):
            if not v > 0:
                raise UserError(f"--grid {text!r}: controller.sample_period = {v!r} must be > 0 s")
        return Axis(section, key, tuple(float(v) for v in values), log)
    var = info.variables.get(key)
    kind = var.type if var is not None else None
    if kind in ("Integer", "Enumeration", "Boolean"):
        if log:
            raise UserError(f"--log {section}.{key}: {key} is {kind}; a log grid is for Real parameters")
        if any(abs(v - round(v)) > 1e-9 for v in values):
            raise UserError(f"--grid {text!r}: {section}.{key} is {kind}, but START:STOP:COUNT gives values "
                            f"that are not whole numbers ({', '.join(f'{v:g}' for v in values[:4])}...)")
        values = np.round(values)
    for v in (values[0], values[-1]):
        x: Any = bool(v) if kind == "Boolean" else int(v) if kind in ("Integer", "Enumeration") else float(v)
        if kind == "Boolean" and v not in (0, 1):
            raise UserError(f"--grid {text!r}: {section}.{key} is Boolean: sweep it as 0:1:2 (false, true)")
        foreign.coerce(info, section, key, x)     # name, causality, type, min and max: one line each
    if kind not in ("Real", "Integer", "Enumeration", "Boolean"):
        raise UserError(f"--grid {text!r}: {section}.{key} is {kind}; only Real, Integer and Boolean "
                        f"parameters can be swept")
    return Axis(section, key, tuple(float(v) for v in values), log)


def make_cells(axes: Sequence[Axis]) -> List[Dict[str, Any]]:
    """Cartesian product of the axes: [{"id": i, "values": {"controller.Ts": ..., ...}}, ...]."""
    cells = []
    grids = np.meshgrid(*[np.array(a.values) for a in axes], indexing="ij")
    flat = [g.ravel() for g in grids]
    for i in range(flat[0].size):
        cells.append({"id": i, "values": {a.name: float(f[i]) for a, f in zip(axes, flat)}})
    return cells


def cell_data(base: Dict[str, Dict[str, Any]], values: Dict[str, float]) -> Dict[str, Dict[str, Any]]:
    """The scenario sections of one cell: the base with the cell's values; stop_time rounded up to whole samples."""
    data = copy.deepcopy(base)
    extra = data.get("components", {})
    for name, v in values.items():
        section, key = name.split(".", 1)
        if section in extra:            # a component of [components.NAME]
            extra[section][key] = _typed(extra[section], key, v) if "fmu" in extra[section] else v
        else:
            data.setdefault(section, {})[key] = v
    ctrl = data["controller"]
    if "fmu" in ctrl:                      # a foreign controller: Ts is its sample_period
        param = ctrl.get("sample_period_parameter")
        if param is not None and f"controller.{param}" in values:
            ctrl["sample_period"] = float(values[f"controller.{param}"])
        elif param is not None and "controller.sample_period" in values:
            ctrl[param] = ctrl["sample_period"]
        for name, v in values.items():     # Integer and Boolean axes: their type back
            section, key = name.split(".", 1)
            if section in data and isinstance(data[section].get(key), float) and "fmu" in data[section]:
                data[section][key] = _typed(data[section], key, v)
    if "fmu" not in ctrl:
        Ts = ctrl["Ts"]
    elif "sample_period" in ctrl:
        Ts = ctrl["sample_period"]
    elif ctrl.get("sample_period_parameter") in ctrl:
        Ts = ctrl[ctrl["sample_period_parameter"]]
    else:                                  # the FMU's DefaultExperiment stepSize (checked when loaded)
        from pathlib import Path

        from scara_cosim.fmutools import foreign
        Ts = foreign.describe(Path(ctrl["fmu"]), "controller").default_step or 0.0
    data["experiment"]["stop_time"] = scenario.whole_samples(data["experiment"]["stop_time"], Ts)
    return data


def _typed(section: Dict[str, Any], key: str, v: float) -> Any:
    """An axis value for a foreign FMU's parameter as its model description types it."""
    from pathlib import Path

    from scara_cosim.fmutools import foreign
    var = foreign.describe(Path(section["fmu"])).variables.get(key)
    if var is not None and var.type == "Boolean":
        return bool(round(v))
    if var is not None and var.type in ("Integer", "Enumeration"):
        return int(round(v))
    return v


def _load(name: Optional[str], sets: List[str], overrides: Optional[Mapping[str, Any]],
          fmus: Optional[Mapping[str, Any]]) -> scenario.Scenario:
    """The base scenario: a shipped name, a .toml file, or an SSP package (its FMUs in ``fmu_dir``)."""
    from scara_cosim.interop import ssp_scenario
    if ssp_scenario.is_package(name):
        if fmus:
            raise UserError("an SSP package brings its own FMUs: swap one in the package, or sweep a scenario "
                            "with --plant-fmu/--controller-fmu")
        from pathlib import Path
        return ssp_scenario.load(Path(str(name)), sets, overrides)[0]
    return scenario.load(name, sets, overrides, **(fmus or {}))


def check_workers(workers: int) -> None:
    """UserError unless ``workers`` is a number of local worker processes (0: all cores)."""
    if workers < 0:
        raise UserError(f"--workers {workers} must be >= 1 (or 0: all cores)")


def plan(grids: Sequence[str], log_names: Sequence[str], name: Optional[str], sets: Sequence[str],
         setup: str, workers: int = 0, overrides: Optional[Mapping[str, Any]] = None,
         fmus: Optional[Mapping[str, Any]] = None) -> Tuple[List[Axis], scenario.Scenario]:
    """(axes, base scenario) of a sweep request, every rule checked (UserError otherwise).

    ``grids``: one or two ``SECTION.KEY=START:STOP:COUNT``; ``log_names``: the axes spaced
    logarithmically; ``name``: the base scenario (None: thesis-fig13); ``sets``: --set
    overrides and ``overrides`` a dict of them (the API's), which may not contradict the
    ``setup``'s own; ``workers``: local processes; ``fmus``: ``{"plant_fmu": PATH, "controller_fmu":
    PATH}``, foreign FMUs in those roles (as ``scenario.load``)."""
    if not 1 <= len(grids) <= 2:
        raise UserError(f"give one or two --grid SECTION.KEY=START:STOP:COUNT (got {len(grids)})")
    check_workers(workers)
    probe = _load(name, list(sets), overrides, fmus)
    # a setup sets our FMUs' values: those of a role that a foreign FMU fills are not set
    setup_sets = [s for s in setups.overrides(setup) if s.split(".", 1)[0] not in probe.foreign]
    axes = [parse_grid(g, log_names, probe) for g in grids]
    if len({a.name for a in axes}) != len(axes):
        raise UserError("the two --grid parameters must differ")
    unknown = set(log_names) - {a.name for a in axes}
    if unknown:
        raise UserError(f"--log {', '.join(sorted(unknown))}: not a swept parameter")
    fixed = dict(s.split("=", 1) for s in setup_sets)
    for text in sets:
        key, _, value = (x.strip() for x in text.partition("="))
        if key in fixed and scenario.parse_set(text)[2] != scenario.parse_set(f"{key}={fixed[key]}")[2]:
            raise UserError(f"--set {text} conflicts with --setup {setup}, which sets {key}={fixed[key]}; "
                            f"choose the setup that has it ({', '.join(setups.NAMES)})")
    for key, value in (overrides or {}).items():
        if key in fixed and value != scenario.parse_set(f"{key}={fixed[key]}")[2]:
            raise UserError(f"override {key!r} = {value!r} conflicts with setup {setup!r}, which sets "
                            f"{key}={fixed[key]}; choose the setup that has it ({', '.join(setups.NAMES)})")
    n_cells = 1
    for a in axes:
        n_cells *= len(a.values)
    if n_cells > MAX_CELLS:
        raise UserError(f"the grid has {n_cells:.3g} cells, more than {MAX_CELLS}: use fewer points")
    base = _load(name, list(sets) + setup_sets, overrides, fmus)
    # the grid's corners against the scenario, before any FMU is touched
    for cell in (make_cells(axes)[0], make_cells(axes)[-1]):
        scenario.resolve(cell_data(base.as_dict(), cell["values"]))
    return axes, base


def free_folder(folder: Path) -> Path:
    """``folder`` itself if it does not exist, else the first of ``folder-2``, ``folder-3``, ... that does not."""
    folder = Path(folder)
    candidate, n = folder, 2
    while candidate.exists():
        candidate, n = folder.with_name(f"{folder.name}-{n}"), n + 1
    return candidate


def check_folder(folder: Path, meta: str, resume: bool) -> None:
    """UserError (one line, with a remedy that works) unless ``folder`` may take the sweep whose sweep.json
    would be ``meta`` (sorted JSON): with ``resume``, the same sweep's folder."""
    import json
    if (folder / "summary.json").is_file():
        raise UserError(f"{folder} holds a run's result (summary.json), not a sweep: give the sweep "
                        f"another folder, e.g. --out {free_folder(folder)}")
    try:
        old: Optional[str] = json.dumps(json.loads((folder / "sweep.json").read_text()), sort_keys=True)
    except (OSError, ValueError):
        old = None
    same, free = old == meta, free_folder(folder)
    if not resume and same:
        raise UserError(f"{folder} already holds this sweep: add --resume to complete it, or give "
                        f"another folder to run it again, e.g. --out {free}")
    if not same:
        what = "a sweep with another grid, setup or scenario" if old else "an unreadable sweep.json"
        raise UserError(f"{folder} holds {what}: give this sweep another folder, e.g. --out {free}"
                        + (" (--resume completes only the same sweep)" if resume else ""))
