"""This project's own models described as any FMU is (fmutools/foreign.py ``FmuInfo``), from the variable
tables that also write their model descriptions, and recognised in a model description read from a file.

Whether a component is ours follows from what its model description says (its model name, the tool that
generated it, and our table's variables), never from how its path was given.  Our models declare what
their built model descriptions leave unsaid: the plant's and the disturbance's outputs depend on no input
at the same instant (they change only by a step), the controller's may (direct feedthrough).
"""
from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import Any, Dict, List, Optional

from scara_cosim.fmutools import build
from scara_cosim.fmutools.foreign import FmuInfo, Unit, Var

MODELS = ("ScaraPlant", "DsmcController", "TorqueDisturbance")
AUTHOR = "scara-cosim"            # the author our build writes into every model description
ROLE_MODEL = {"plant": "ScaraPlant", "controller": "DsmcController", "disturbance": "TorqueDisturbance"}
_FEEDTHROUGH = {"ScaraPlant": False, "DsmcController": True, "TorqueDisturbance": False}


def table(model: str) -> ModuleType:
    """The variable table module of our ``model`` (plant/, controller/ or disturbance/ variables.py)."""
    from scara_cosim.controller import variables as controller_vars
    from scara_cosim.disturbance import variables as dist_vars
    from scara_cosim.plant import variables as plant_vars
    return {"ScaraPlant": plant_vars, "DsmcController": controller_vars, "TorqueDisturbance": dist_vars}[model]


_DESCRIBED: Dict[str, FmuInfo] = {}


def describe(model: str, path: Optional[Path] = None) -> FmuInfo:
    """Our ``model`` described from its variable table (what its built model description says)."""
    if model not in _DESCRIBED:
        variables: Dict[str, Var] = {}
        for i, row in enumerate(table(model).TABLE):
            exps = build._UNITS.get(row.unit)
            unit = (Unit(row.unit, tuple(exps.get(n, 0) for n in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")))
                    if exps is not None else None)
            variables[row.name] = Var(row.name, i, row.type, row.causality, "fixed", row.start, None, None, unit,
                                      raw=row.type)
        depends: Optional[List[str]] = None if _FEEDTHROUGH[model] else []
        feed: Dict[str, Optional[List[str]]] = {n: depends for n, v in variables.items() if v.causality == "output"}
        _DESCRIBED[model] = FmuInfo(Path(f"{model}.fmu"), "", "2.0", model, "", "scara-cosim", variables, None, feed,
                                    pythonfmu=True, author=AUTHOR)
    info = _DESCRIBED[model]
    if path is None:
        return info
    from dataclasses import replace
    return replace(info, path=Path(path))


def recognise(info: FmuInfo) -> Optional[str]:
    """The name of our model that the model description ``info`` describes, else None: its model name is one
    of ours, its author is this project (as our build writes it), and it has every variable of our table."""
    if info.model_name not in MODELS or AUTHOR not in (info.author, info.generation_tool):
        return None
    rows = table(info.model_name).ROWS
    if any(name not in info.variables for name in rows):
        return None
    return info.model_name


def counter(model: str) -> Optional[str]:
    """The Integer output that counts our model's derivative evaluations (summary.json), if it has one."""
    return "n_deriv" if model == "ScaraPlant" else None


def watches_events(model: Optional[str], values: Dict[str, Any], has_indicators: bool) -> bool:
    """Whether a Model Exchange host must watch the FMU's event indicators: our plant's matter only with Coulomb
    friction (fc1 or fc2 > 0); any other FMU's whenever it has some."""
    if model == "ScaraPlant":
        return has_indicators and (values.get("fc1", 0.0) > 0.0 or values.get("fc2", 0.0) > 0.0)
    return has_indicators


def feeds_through(info: FmuInfo, values: Dict[str, Any], outputs: List[str]) -> bool:
    """Whether one of ``outputs`` follows the inputs set at the same instant: our controller's do unless it
    delays its samples (computation_delay, delay_fraction); any other FMU's as its ModelStructure says."""
    if recognise(info) == "DsmcController" or (info.model_name == "DsmcController" and info.author == AUTHOR):
        from scara_cosim.controller import variables as controller_vars
        return controller_vars.delay_fraction(values) == 0.0
    return bool(outputs) and info.direct_feedthrough(outputs, info.names("input"))
