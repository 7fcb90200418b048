"""Result folders never collide silently (docs/guide/run.md, "Where results go").

* A run's default folder names what differs: ``results/<scenario>`` for our own FMUs with the engine
  fmpy, then ``-<engine>`` for another engine, ``-controller-<FMU>`` / ``-plant-<FMU>`` for a foreign FMU
  in that role and ``-ssp`` for an SSP package: a run with ``--controller-fmu``, a run of the
  scenario's SSP export and a plain run of the same scenario write three folders.
* A folder that holds another kind of result (a run of another kind, a sweep, a study, the thesis'
  table) is refused in one line that names ``--out`` and a free folder to give it; the same run again
  replaces its own folder, as before.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, Optional

from scara_cosim.errors import ScenarioError
from scara_cosim.system.scenario import Scenario

KIND_KEY = "run_kind"          # in summary.json: what the folder is the result of (absent: ``plain_kind``)
# a file that marks a folder as another command's result -> what it holds
OTHER_RESULTS = {"sweep.json": "a sweep (sweep.json)", "table.json": "the thesis' table (table.json, reproduce)",
                 "band.json": "a band study (band.json)", "chattering.json": "a chattering study (chattering.json)",
                 "encoder.json": "an encoder study (encoder.json)", "delay.json": "a delay study (delay.json)",
                 "estimators.json": "an estimator study (estimators.json)", "chart.json": "a chart (chart.json)"}


def run_kind(sc: Any, engine: str) -> Dict[str, Any]:
    """What a run's folder is the result of: the scenario, the engine, a foreign FMU per role, an SSP package.

    ``sc`` is a ``Scenario`` or the ``System`` of another tool's SSP package (which is always "ssp")."""
    if not isinstance(sc, Scenario):
        return {"scenario": sc.name, "engine": engine, "controller": None, "plant": None, "ssp": True}
    foreign = {role: sc.foreign[role].path.name if role in sc.foreign else None for role in ("controller", "plant")}
    return {"scenario": sc.name, "engine": engine, **foreign,
            "ssp": bool(sc.source and str(sc.source).lower().endswith(".ssp"))}


def plain_kind(name: str) -> Dict[str, Any]:
    """The kind of a run of scenario ``name`` with our FMUs through our master: what a summary.json without
    ``run_kind`` is the result of."""
    return {"scenario": name, "engine": "fmpy", "controller": None, "plant": None, "ssp": False}


def default_run_folder(sc: Any, engine: str) -> Path:
    """``results/<scenario>[-<engine>][-controller-<FMU>][-plant-<FMU>][-ssp]``."""
    k = run_kind(sc, engine)
    name = str(sc.name) + ("" if engine == "fmpy" else f"-{engine}")
    for role in ("controller", "plant"):
        if k[role]:
            name += f"-{role}-{Path(k[role]).stem}"
    return Path("results") / (name + ("-ssp" if k["ssp"] else ""))


def describe(kind: Dict[str, Any]) -> str:
    """``thesis-fig13 with the controller PdController.fmu, engine libcosim`` and the like."""
    parts = [f"the {role} {kind[role]}" for role in ("controller", "plant") if kind.get(role)]
    if kind.get("ssp"):
        parts.append("from an SSP package")
    if kind.get("engine", "fmpy") != "fmpy":
        parts.append(f"engine {kind['engine']}")
    return f"{kind.get('scenario')}" + (f" ({', '.join(parts)})" if parts else "")


def other_result(folder: Path) -> Optional[str]:
    """What another command left in ``folder`` (a sweep, a study, the thesis' table), or None."""
    for marker, what in OTHER_RESULTS.items():
        if (Path(folder) / marker).is_file():
            return what
    return None


def check_run_folder(folder: Path, kind: Dict[str, Any]) -> None:
    """ScenarioError (one line, nothing written) when ``folder`` holds a result of another kind than ``kind``."""
    from scara_cosim.studies import grid
    folder = Path(folder)
    if not folder.is_dir():
        return
    held = other_result(folder)
    if held is None:
        try:
            summary = json.loads((folder / "summary.json").read_text())
            old = summary.get(KIND_KEY) or plain_kind(summary["scenario"])
        except (OSError, ValueError, AttributeError, KeyError, TypeError):
            old = None
        if old is None or old == kind:
            return
        held = f"the run of {describe(old)}"
    raise ScenarioError(f"{folder} holds {held}: this run of {describe(kind)} would replace it; "
                        f"give another folder with --out (out=), e.g. --out {grid.free_folder(folder)}")
