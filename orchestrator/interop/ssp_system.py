"""Any SSP package read into a ``System`` (``load``): ``scara-cosim run PKG.ssp`` (or a package folder,
or a ``.ssd`` file) of packages written by any tool.

What the package gives (``ssp_flat``): the components (a nested one named by its path, "sub.comp"),
the links (flattened through the system connectors, with their transformations and unit conversions),
the values of its parameter bindings, and the FMUs' start values for every input nothing drives.  On
top of it, from ``system.toml`` beside the package (or the file given, ``ssp_options``) and ``--set``:
roles, extra connections, the sample period, the outcome, values, steps, the algorithm.

* **Steps**, each component's, first found wins: ``steps.NAME`` (system.toml or --set); for the
  controller role, ``sample_period``; its ``osp:StepSizeHint`` (as libcosim reads it: a whole number,
  at least 1, of the base step when there is one); the base step: ``step_size`` given (system.toml or
  ``--set experiment.step_size``), else the ``osp:FixedStepAlgorithm baseStepSize``;
  OMSimulator's ``oms:FixedStepMaster stepSize``; its FMU's DefaultExperiment ``stepSize``.  The
  summary's ``package.steps`` says which for each.  The period is the shortest common multiple.
* **Algorithm**: this project's own annotation (our export's), else ``algorithm`` given, else Jacobi:
  the order of the components does not matter, and it is what libcosim's fixed-step algorithm (the
  ``osp:FixedStepAlgorithm`` such packages name) does, so that the two agree.
* **Stop time**: ``stop_time`` given, else the DefaultExperiment's stopTime, else 1 s (as fmpy's
  ``simulate_ssp``), said in a note.  A package's startTime other than 0 is refused: the master starts
  at t = 0 (``start_time = 0`` in system.toml runs it from 0 anyway).
* **Results**: every component's Real outputs, ``component.variable``; the outcome "none" (completed,
  or failed naming the component, call and time) unless ``[outcome]`` names tracked signals.

* **Components** run as their FMUs are: FMI 1.0, 2.0 and 3.0 Co-Simulation; an FMI 2.0 or 3.0 Model
  Exchange FMU (``implementation="ModelExchange"``, or "any" and it has no Co-Simulation interface) is
  integrated by the master (cosim/me_component.py).
* **Links** carry Real, Integer, Boolean and Enumeration values; a mapping transformation (Integer,
  Boolean, Enumeration) is the link's table, applied at every exchange (a value it does not list passes
  as it is).

What the master cannot run is refused in one line naming it, with the remedy (``refusal``): an FMI 1.0
Model Exchange FMU, an interface the FMU does not have, a component without a binary for this platform,
a mapping table on Real values or naming an item its enumeration does not have.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from scara_cosim.errors import UserError
from scara_cosim.interop import ssp_flat, ssp_options
from scara_cosim.interop.ssp_source import Source
from scara_cosim.system.model import Column, Component, Link, System, default_order, link_problem

RUN_FMI = ("1.0", "2.0", "3.0")       # the FMI versions of Co-Simulation FMUs the master runs
ME_FMI = ("2.0", "3.0")               # the FMI versions of Model Exchange FMUs it integrates
DEFAULT_STOP = 1.0


@dataclass
class PackageRun:
    """What a System read from a package was read from (``System.source``): scenario.toml and summary.json
    say it."""

    path: Path
    options: ssp_options.Options
    steps: Dict[str, Tuple[float, str]]            # component -> (step [s], where it came from)
    version: str
    name: str
    kind: str
    members: Dict[str, str] = field(default_factory=dict)      # component -> its FMU in the package
    base_step: Optional[float] = None                           # osp:FixedStepAlgorithm baseStepSize [s]
    enumerations: Tuple[str, ...] = ()                          # its Enumeration connectors and values

    def to_toml(self) -> str:
        """A system file that runs the same system again (``scara-cosim run scenario.toml``)."""
        return ssp_options.to_toml(self.path, self.options)

    def libcosim_step(self) -> Optional[int]:
        """The base step [ns] libcosim needs for this package: the step_size given, else None when it names its
        own (osp:FixedStepAlgorithm), else the shortest of the components' steps."""
        if self.options.step_size is not None:
            return _ns(self.options.step_size)
        if self.base_step is not None:
            return None
        return int(round(min(h for h, _ in self.steps.values()) * 1e9))

    def summary_keys(self) -> Dict[str, Any]:
        return {"package": {"path": str(self.path), "ssp_version": self.version, "read_as": self.kind,
                            "members": self.members,
                            "steps": {n: {"step": h, "source": s} for n, (h, s) in self.steps.items()}}}


def is_package(path: Any) -> bool:
    """True when ``path`` names an SSP package: a .ssp or .ssd path, or a folder holding SystemStructure.ssd."""
    if not isinstance(path, (str, os.PathLike)):
        return False
    p = Path(path)
    return p.suffix.lower() in (".ssp", ".ssd") or (p.is_dir() and (p / "SystemStructure.ssd").is_file())


def has_our_models(path: Path) -> bool:
    """True when the package holds one of this project's models (our arm's package: ``ssp_scenario``)."""
    from scara_cosim.interop import ssp_scenario
    try:
        with Source(path) as src:
            if src.kind != "archive":
                return False
            flat = ssp_flat.read(src)
    except UserError:
        return False
    return any(c.md.modelName in ssp_scenario.OURS for c in flat.components.values())


def _step_of(flat: ssp_flat.Flat, c: ssp_flat.Comp, opts: ssp_options.Options, role: Optional[str],
             values: Dict[str, Any], info: Any) -> Tuple[Optional[float], str]:
    if c.name in opts.steps:
        return opts.steps[c.name], opts.steps_source.get(c.name, "system.toml")
    if role == "controller" and opts.sample_period is not None:
        return opts.sample_period, "sample_period"
    name = opts.sample_period_parameter
    if role == "controller" and name is not None:
        var = info.variables.get(name)
        if var is None or var.type != "Real" or var.causality != "parameter":
            raise UserError(f"sample_period_parameter = {name!r}: not a Real parameter of the controller {c.name}")
        value = values.get(name, var.start)
        if value is None or not float(value) > 0:
            raise UserError(f"sample_period_parameter = {name!r}: {c.name}.{name} = {value!r} is not a period > 0")
        return float(value), f"controller parameter {name}"
    base, named = ((opts.step_size, opts.step_size_source) if opts.step_size is not None else
                   (flat.base_step, "osp:FixedStepAlgorithm baseStepSize"))
    if c.hint is not None:
        if base is None:
            return c.hint, "osp:StepSizeHint"
        n = max(1, int(_ns(c.hint) // _ns(base)))       # libcosim's decimation factor: whole base steps
        return n * base, "osp:StepSizeHint (whole base steps)"
    if base is not None:
        return base, named
    if flat.oms_step is not None:
        return flat.oms_step, "oms:FixedStepMaster stepSize"
    de = c.md.defaultExperiment
    step = float(de.stepSize) if de is not None and de.stepSize not in (None, "") else None
    if step is not None and step > 0:
        return step, f"DefaultExperiment stepSize of {c.member}"
    return None, ""


def _ns(seconds: float) -> int:
    return int(round(seconds * 1e9))


def interface(c: ssp_flat.Comp) -> str:
    """How the master runs component ``c``: "cs" (its Co-Simulation interface: asked for, or "any" and it has
    one) or "me" (its Model Exchange interface, integrated by the master: asked for, or the only one)."""
    md = c.md
    if c.implementation == "ModelExchange" or (c.implementation == "any" and md.coSimulation is None):
        return "me"
    return "cs"


def refusal(flat: ssp_flat.Flat) -> Optional[str]:
    """What the master cannot run of this package, in one line with the remedy (None: it runs all of it)."""
    from fmpy import platform, platform_tuple, sharedLibraryExtension
    for c in flat.components.values():
        md = c.md
        where = f"{flat.source.name}: component {c.name} ({c.member})"
        if c.implementation not in ("any", "CoSimulation", "ModelExchange"):
            return (f"{where} asks for implementation {c.implementation!r}: an SSP 2.0 / FMI 3.0 feature not "
                    f"supported (supported: CoSimulation, ModelExchange, any)")
        kind = interface(c)
        have = md.modelExchange if kind == "me" else md.coSimulation
        if have is None:
            asked = "Model Exchange" if kind == "me" else "Co-Simulation"
            other = "CoSimulation" if kind == "me" else "ModelExchange"
            return (f"{where} asks for {asked}, which its FMU does not have (give implementation=\"{other}\" "
                    f"or \"any\" in the .ssd)")
        if kind == "me" and md.fmiVersion not in ME_FMI:
            return (f"{where} is an FMI {md.fmiVersion} Model Exchange FMU: the master integrates FMI "
                    f"{' and '.join(ME_FMI)} Model Exchange FMUs (export it from its tool as an FMI 2.0 FMU, "
                    f"or as a Co-Simulation FMU)")
        if md.fmiVersion not in RUN_FMI:
            return (f"{where} is an FMI {md.fmiVersion} FMU: the master runs FMI {', '.join(RUN_FMI)} FMUs "
                    f"(export it from its tool as an FMI 2.0 FMU)")
        folder = platform_tuple if md.fmiVersion.startswith("3.") else platform
        binary = f"binaries/{folder}/{have.modelIdentifier}{sharedLibraryExtension}"
        import io
        import zipfile
        with zipfile.ZipFile(io.BytesIO(flat.source.read(c.member))) as zf:
            names = zf.namelist()
        if binary not in names:
            found = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
            return (f"{where} has no binary for this platform ({binary}; it has {', '.join(found) or 'none'}): "
                    f"only its tool can build one, ask for the FMU with a {folder} binary")
    return None


def _link_refusal(flat: ssp_flat.Flat, hop: ssp_flat.Hop, src: Any, dst: Any) -> Optional[str]:
    """Why the master cannot carry ``hop``'s value from the output ``src`` into the input ``dst`` (foreign.Vars),
    in one line."""
    if not hop.table:
        return None
    where = (f"{flat.source.name}: the mapping transformation into {hop.dst[0]}.{hop.dst[1]} (from "
             f"{(hop.src or ('', ''))[0]}.{src.name})")
    if "Real" in (src.type, dst.type):
        return f"{where}: a mapping table maps Integer, Enumeration or Boolean values, not Real ones"
    want = bool if dst.type == "Boolean" else int
    for pair in hop.table:
        for x, end in zip(pair, (src, dst)):
            if type(x) is not want:
                role = "source" if end is src else "target"
                what = (f"is no item of its enumeration ({', '.join(n for n, _ in end.items)})"
                        if isinstance(x, str) and end.items else
                        f"is not {'a Boolean' if want is bool else 'an integer'} value")
                return f"{where}: the {role} value {x!r} {what} (the connection joins {src.type} to {dst.type})"
    return None


def load(path: Path, sets: Sequence[str] = (), overrides: Optional[Mapping[str, Any]] = None,
         system_file: Optional[Path] = None, roles: Sequence[str] = (), whole_stop: bool = False) -> System:
    """The System of the package at ``path`` (module docstring); UserError (one line) before anything is
    written for what is wrong or cannot run.  ``system_file``: the system.toml (default: beside the
    package, when it exists); ``sets``: ``--set`` texts, ``overrides`` a dict of them; ``roles``:
    ``--role ROLE=COMPONENT`` texts; ``whole_stop``: the stop time rounded up to whole periods."""
    path = Path(path)
    with Source(path) as src:
        flat = ssp_flat.read(src)
        opts = ssp_options.read(path, system_file, sets, overrides, roles, list(flat.components))
        opts.whole_stop = whole_stop
        why = refusal(flat)
        if why is not None:
            raise UserError(why)
        members = {c.name: c.member for c in flat.components.values()}
        created = src.kind == "archive" and not ssp_source_entry_exists(path)
        files = src.files(members.values())
        try:
            return _system(flat, opts, files, members, path)
        except BaseException:
            if created:
                import shutil

                from scara_cosim.interop.ssp_source import entry_for
                shutil.rmtree(entry_for(path), ignore_errors=True)
            raise


def ssp_source_entry_exists(path: Path) -> bool:
    from scara_cosim.interop.ssp_source import entry_for
    return entry_for(path).is_dir()


def _system(flat: ssp_flat.Flat, opts: ssp_options.Options, files: Dict[str, Path], members: Dict[str, str],
            path: Path) -> System:
    from scara_cosim.fmutools import foreign
    from scara_cosim.system.from_scenario import period as common_period
    name_of = {c.name: c for c in flat.components.values()}
    role_of = {v: k for k, v in opts.roles.items()}
    comps: List[Component] = []
    steps: Dict[str, Tuple[float, str]] = {}
    tolerated: List[str] = []
    for c in flat.components.values():
        kind = interface(c)
        try:
            info = foreign.describe(files[c.member], c.name, kind)
        except UserError as exc:            # named by its member, never by the cache's path
            text = str(exc).replace(f"{c.name} FMU {files[c.member]} ", "")
            raise UserError(f"{flat.source.name}: component {c.name} ({c.member}) "
                            f"{text.replace(str(files[c.member]), c.member)}") from None
        if info.tolerated:
            tolerated.append(f"component {c.name} ({c.member}): its model description is read through what it "
                             f"gets wrong: {' '.join(info.tolerated)}")
        values = dict(c.values)
        for var, value in opts.values.get(c.name, {}).items():
            values[var] = ssp_options.coerce(info, c.name, var, value)
        h, where = _step_of(flat, c, opts, role_of.get(c.name), values, info)
        if h is None:
            hint = ("sample_period = T in system.toml" if role_of.get(c.name) == "controller"
                    else f"steps.{_quote(c.name)} = T in system.toml (or --set steps.{c.name}=T), or a base step "
                         f"for every component: step_size = T (--set experiment.step_size=T)")
            raise UserError(f"{flat.source.name}: no step size for component {c.name}: the package has no "
                            f"osp:StepSizeHint or FixedStepAlgorithm baseStepSize and its FMU {c.member} no "
                            f"DefaultExperiment stepSize: give {hint}")
        steps[c.name] = (h, where)
        comps.append(Component(c.name, info, values, files[c.member], role_of.get(c.name), interface=kind,
                               ours=False))
    links, notes = _links(flat, opts, comps)
    P, N = common_period(max(h for h, _ in steps.values()), {n: h for n, (h, _) in steps.items()})
    comps = [_with_steps(c, N[c.name]) for c in comps]
    stop, start = opts.stop_time, flat.start_time
    if stop is None:
        if flat.stop_time is None:
            stop = DEFAULT_STOP
            notes.append(f"the package gives no stop time: {DEFAULT_STOP:g} s (as fmpy's simulate_ssp); give "
                         f"stop_time in system.toml or --set experiment.stop_time=T")
        else:
            stop = flat.stop_time - (start if opts.start_time is None else 0.0)
    if start != 0.0 and opts.start_time is None:
        raise UserError(f"{flat.source.name}: the DefaultExperiment's startTime is {start!r} s: this master starts "
                        f"at t = 0; give start_time = 0 in system.toml to run the package from t = 0")
    n = stop / P
    if opts.whole_stop:
        import math
        n = float(max(1, math.ceil(n - 1e-9)))
    if abs(n - round(n)) > 1e-6 * max(1.0, n) or round(n) < 1:
        raise UserError(f"{flat.source.name}: the stop time {stop!r} s is not a whole number of the period {P!r} s "
                        f"(the common multiple of the components' steps): give stop_time = "
                        f"{max(1, round(n)) * P:.12g} in system.toml or --set experiment.stop_time=...")
    algorithm = opts.algorithm or flat.algorithm or "jacobi"
    outcome, extra = ssp_options.outcome(opts, comps)
    columns = tuple(Column(f"{c.name}.{v}", "output", c.name, v, _unit(c, v)) for c in comps
                    for v in c.output_names()) + extra
    order = default_order(tuple(comps), links)
    init = _init_order(comps, links)
    ctrl = opts.roles.get("controller")
    source = "" if ctrl is None else f"{ctrl} step: {steps[ctrl][1]}"
    if flat.open_inputs:
        shown = ", ".join(f"{a}.{b}" for a, b in flat.open_inputs[:6])
        more = f" and {len(flat.open_inputs) - 6} more" if len(flat.open_inputs) > 6 else ""
        notes.append(f"inputs nothing drives keep their start values: {shown}{more}")
    run = PackageRun(path, opts, steps, flat.version, flat.name, flat.source.kind, members, flat.base_step,
                     tuple(flat.enumerations))
    name = re.sub(r"[^A-Za-z0-9_.-]", "-", flat.name or flat.system or path.stem).strip(".-") or "ssp"
    del name_of
    return System(name, tuple(comps), links, P, float(round(n) * P), algorithm, order, init, columns, outcome,
                  source or "the components' steps", "loop", list(flat.warnings) + list(opts.warnings) + tolerated,
                  notes, run)


def _quote(name: str) -> str:
    return f'"{name}"' if not re.fullmatch(r"[A-Za-z0-9_-]+", name) else name


def _with_steps(c: Component, n: int) -> Component:
    c.steps = n
    return c


def _unit(c: Component, var: str) -> str:
    u = c.info.variables[var].unit
    return u.name if u is not None else ""


def _links(flat: ssp_flat.Flat, opts: ssp_options.Options,
           comps: List[Component]) -> Tuple[Tuple[Link, ...], List[str]]:
    by = {c.name: c for c in comps}
    notes: List[str] = []
    links: Dict[Tuple[str, str], Link] = {}
    for hop in flat.hops:
        target = by[hop.dst[0]]
        if hop.src is None:
            target.values.setdefault(hop.dst[1], hop.value)
            continue
        why = _link_refusal(flat, hop, by[hop.src[0]].info.variables[hop.src[1]], target.info.variables[hop.dst[1]])
        if why is not None:
            raise UserError(why)
        links[hop.dst] = Link(hop.src[0], hop.src[1], hop.dst[0], hop.dst[1], hop.factor, hop.offset, hop.table)
    for (dst, var), (src, svar, f, o) in opts.connections.items():
        for comp, v, causality in ((dst, var, "input"), (src, svar, "output")):
            if comp not in by or by[comp].info.variables.get(v) is None or \
                    by[comp].info.variables[v].causality != causality:
                raise UserError(f"connections.{dst}.{var}: {comp}.{v} is not an {causality} of a component "
                                f"(components: {', '.join(by)})")
        link = Link(src, svar, dst, var, f, o)
        why = link_problem(by, link)
        if why is not None:
            raise UserError(f"connections.{dst}.{var}: {why}")
        links[(dst, var)] = link
    return tuple(links.values()), notes


def _init_order(comps: List[Component], links: Tuple[Link, ...]) -> Tuple[str, ...]:
    """Initialisation (and step) order: a component after those that feed it, so that their initial outputs
    reach it during its initialisation (as libcosim's initialisation passes them on); in a loop the one with
    the fewest connected inputs first (a plant before its controller: the controller then starts from the
    plant's initial outputs, as in libcosim), then the declared order."""
    names = [c.name for c in comps]
    need = {n: {k.src for k in links if k.dst == n and k.src != n} for n in names}
    inputs = {n: len({k.dst_var for k in links if k.dst == n}) for n in names}
    out: List[str] = []
    left = list(names)
    while left:
        ready = [n for n in left if not (need[n] - set(out))] or sorted(left, key=lambda n: inputs[n])[:1]
        out.append(ready[0])
        left.remove(ready[0])
    return tuple(out)
