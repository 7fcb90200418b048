"""An SSP package as a scenario: ``scara-cosim run system.ssp``, ``simulate("system.ssp")``, ``sweep`` over it.

``ssp_import.read`` checks the package and gives its components, connections, parameter bindings,
units, DefaultExperiment and roles (one sampled controller, one plant, optional disturbance sources:
``ssp_roles``).  Here that becomes the scenario our masters run:

* the components' FMUs are extracted once into the cache (keyed by the package's SHA-256);
* a component of our own model (ScaraPlant, DsmcController, TorqueDisturbance) is ours: its section
  holds our table's defaults with the package's bindings, checked as any scenario's, and its FMU is
  the package's (the folder handed to the engine as ``--fmus``).  With our connections and only our
  models, the package runs exactly as the scenario that exported it: the same rows, outcome and
  summary, bit for bit;
* any other component is a foreign FMU (docs/foreign.md): ``fmu`` = its extracted file, its bindings
  as values, the package's connections as ``[connections]`` with their factors and offsets (the
  units the SSD declares and its ``ssc:LinearTransformation``);
* experiment: the SSD's name, DefaultExperiment stopTime (startTime must be 0), plant_substeps =
  Ts / the plant's step.  ``--set COMPONENT.NAME=VALUE`` sets a package parameter by its component's
  name (or by role: plant, controller, disturbance).
"""
from __future__ import annotations

import hashlib
import math
import os
import shutil
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Tuple

from scara_cosim.errors import UserError
from scara_cosim.interop import ssp_import
from scara_cosim.system import scenario
from scara_cosim.system.scenario import Scenario

OURS = {"ScaraPlant": "plant", "DsmcController": "controller", "TorqueDisturbance": "disturbance"}
MODEL_OF_ROLE = {v: k for k, v in OURS.items()}
# our export's connections (start component, connector, end component, connector), by role
_STANDARD = {("plant", n, "controller", n) for n in ("q1", "q2", "qd1", "qd2")} | {
    ("controller", n, "plant", n) for n in ("tau1", "tau2")}
_STANDARD_DIST = {("disturbance", "d1", "plant", "tau_dist1"), ("disturbance", "d2", "plant", "tau_dist2")}


def is_package(name_or_path: Any) -> bool:
    """True when ``name_or_path`` names an SSP package (a path ending in .ssp)."""
    return isinstance(name_or_path, (str, os.PathLike)) and str(name_or_path).lower().endswith(".ssp")


def _work(path: Path) -> Path:
    from scara_cosim.fmutools.locations import cache_dir
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return cache_dir() / "ssp" / h.hexdigest()[:20]


def _sets_by_role(sets: Iterable[str], role_of: Mapping[str, str]) -> List[str]:
    """``--set`` texts with a component's name in place of SECTION turned into its role."""
    out = []
    for text in sets:
        section, key, _ = scenario.parse_set(text)
        if section in role_of and section not in scenario.SECTIONS:
            text = f"{role_of[section]}.{text.split('.', 1)[1]}"
        out.append(text)
    return out


def load(path: Path, sets: Iterable[str] = (), overrides: Optional[Mapping[str, Any]] = None,
         roles_file: Optional[Path] = None) -> Tuple[Scenario, Path]:
    """(the scenario of the SSP package at ``path``, the folder with its components of our own models
    under our file names, to be the engine's ``--fmus``).  UserError (one line) for a bad package or
    a bad ``--set``; nothing is written but the cache's copy of the package's FMUs."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"SSP package {path} {'is not a file' if path.exists() else 'does not exist'}")
    ssp_import.read(path, None, roles_file)            # the whole package checked before anything is extracted
    work = _work(path)
    desc = ssp_import.read(path, work / "files", roles_file)
    r = desc.roles
    role_of = {r.controller: "controller", r.plant: "plant"}
    if len(r.disturbances) > 1:
        raise UserError(f"{path}: {len(r.disturbances)} disturbance sources ({', '.join(r.disturbances)}): "
                        f"{ssp_import.SUPPORTED}; this version runs at most one")
    for d in r.disturbances:
        if desc.components[d].model_name != "TorqueDisturbance":
            raise UserError(f"{path}: the disturbance source {d} is a {desc.components[d].model_name!r} FMU: "
                            f"disturbance sources other than TorqueDisturbance are not supported yet")
        role_of[d] = "disturbance"
    if desc.start_time != 0.0:
        raise UserError(f"{path}: DefaultExperiment startTime = {desc.start_time!r} s: runs start at t = 0")
    comps = {role: desc.components[name] for name, role in role_of.items()}
    ours = {role for role, c in comps.items() if c.model_name == MODEL_OF_ROLE[role]}
    conns = {(role_of[c.start[0]], c.start[1], role_of[c.end[0]], c.end[1]): c for c in desc.connections}
    standard = _STANDARD | (_STANDARD_DIST if "disturbance" in comps else set())
    plain = ours == set(comps) and set(conns) == standard and all(c.identity for c in conns.values())
    data: Dict[str, Any] = {"experiment": _experiment(desc, path)}
    algorithm = _algorithm(path)
    if algorithm is not None:
        data["master"] = {"algorithm": algorithm}
    # our models stay ours (the package's FMU files, run from fmu_dir); rewired (not plain), our plant and
    # controller are named by their files (fmu = PATH, still ours), which lets [connections] rewire them
    generic = {role for role in comps if role not in ours}
    by_file = set() if plain else {"plant", "controller"} & ours
    for role, comp in comps.items():
        values: Dict[str, Any] = dict(desc.parameters(comp.name))
        if role in generic:
            data[role] = {"fmu": str(comp.fmu), **values}
            if role == "controller" and "Ts" not in values:
                data[role]["sample_period"] = r.sample_period
            elif role == "controller":
                data[role]["sample_period_parameter"] = "Ts"
        elif role in by_file:
            data[role] = {"fmu": str(comp.fmu), **values}
        else:
            data[role] = values
    if "disturbance" not in comps:
        data.pop("disturbance", None)
    if not plain:
        data["connections"] = {f"{d_role}.{d}": ({"from": f"{s_role}.{s}", "factor": c.factor, "offset": c.offset}
                                                 if not c.identity else f"{s_role}.{s}")
                               for (s_role, s, d_role, d), c in conns.items()}
    scenario.apply_overrides(data, _sets_by_role(sets, role_of), overrides)
    sc = scenario.resolve(data, source=str(path))
    if not math.isclose(sc.Ts, r.sample_period, rel_tol=1e-9) and "controller" in ours and not any(
            s.startswith(("controller.Ts", f"{r.controller}.Ts")) for s in sets):
        raise UserError(f"{path}: the controller's Ts binding {sc.Ts!r} s and the package's sample period "
                        f"{r.sample_period!r} s ({r.source}) disagree")
    fmus = work / "ours"
    fmus.mkdir(parents=True, exist_ok=True)
    for role in ours:
        target = fmus / f"{MODEL_OF_ROLE[role]}.fmu"
        if not target.is_file():
            tmp = target.with_name(target.name + f".{os.getpid()}.part")
            shutil.copyfile(str(comps[role].fmu), tmp)
            os.replace(tmp, target)
    if "plant" not in ours or "controller" not in ours:       # the engine still wants both of ours there
        from scara_cosim.fmutools import build
        from scara_cosim.fmutools.fmu_files import default_paths
        built = default_paths(build.ensure_fmus(None, True))
        for role in ("plant", "controller"):
            target = fmus / f"{MODEL_OF_ROLE[role]}.fmu"
            if role not in ours and not target.is_file():
                shutil.copyfile(str(built[MODEL_OF_ROLE[role]]), target)
    sc.fmu_dir = str(fmus)
    return sc, fmus


def _algorithm(path: Path) -> Optional[str]:
    """Our master's algorithm as our export annotates it (``ssp.MASTER_ANNOTATION``), or None."""
    import zipfile

    from lxml import etree

    from scara_cosim.interop import ssp
    with zipfile.ZipFile(path) as zf:
        root = etree.fromstring(zf.read(ssp_import.SSD_NAME), etree.XMLParser(resolve_entities=False))
    el = root.find(f".//{{{ssp.MASTER_NS}}}Master")
    return None if el is None else str(el.get("algorithm"))


def _experiment(desc: ssp_import.SystemDescription, path: Path) -> Dict[str, Any]:
    name = "".join(c if c.isalnum() or c in "-_." else "-" for c in (desc.name or path.stem)).lstrip(".") or "ssp"
    out: Dict[str, Any] = {"name": name, "description": f"SSP package {path.name}"}
    if desc.stop_time is not None:
        out["stop_time"] = desc.stop_time
    r = desc.roles
    m = r.sample_period / r.plant_step
    if abs(m - round(m)) > 1e-9 * max(1.0, m) or round(m) < 1:
        raise UserError(f"{path}: the plant's step {r.plant_step!r} s does not divide the sample period "
                        f"{r.sample_period!r} s into whole steps")
    out["plant_substeps"] = int(round(m))
    return out
