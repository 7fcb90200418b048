"""The two FMUs as FMI 3.0 Co-Simulation FMUs (pythonfmu3): ``scara-cosim build --fmi-version 3``.

The same runtime modules as the FMI 2.0 build (``build.runtime_modules``,
bundled under the same flat names with their own build id), the same variable
tables and the same FMU classes: their ``from pythonfmu import X`` and
``from pythonfmu.enums import X`` lines are rewritten to import from
``fmi_runtime/fmi2_on_fmi3.py`` (pythonfmu's FMI 2.0 API on pythonfmu3),
which is bundled too.  pythonfmu3 finds the FMU class by the text
``class X(... Fmi3Slave ...):`` in the entry module named by
``resources/slavemodule.txt``; that module is generated (``ENTRY``): the
model's class with ``Fmi3Slave`` as a further base, registering the
independent variable ``time`` that FMI 3.0 requires.

The model description is completed from the variable tables as for FMI 2.0:
units, descriptions, exact start values (pythonfmu3 writes 16 digits), no
start for outputs, Output dependencies, InitialUnknowns, author, version, a
content instantiationToken; pythonfmu3's C++ sources are left out; the archive
is deterministic.  Every value reference is the FMI 2.0 FMU's; ``time`` comes last.
Needs pythonfmu3 (``pip install 'scara-cosim[fmi3]'``) at build time only: the
FMUs carry it under ``resources/pythonfmu3``.
"""
from __future__ import annotations

import hashlib
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple, cast

from scara_cosim import atomic
from scara_cosim.errors import UserError
from scara_cosim.fmutools import build

SUBFOLDER = "fmi3"                  # default: <the FMI 2.0 FMU folder>/fmi3
PYTHONFMU3 = ">=0.3.4,<0.4"         # the versions fmi2_on_fmi3 is written for (pyproject: extra fmi3)
COMPAT: build.Module = ("fmi_runtime", "fmi2_on_fmi3")
_PYFMU_IMPORT = re.compile(r"^from pythonfmu(\.enums)? import ([\w, ]+)$", re.M)
_ANY_PYFMU = re.compile(r"^\s*(from|import) pythonfmu\b(?!3)", re.M)

ENTRY = '''"""FMI 3.0 entry module of {model} (written by scara-cosim build --fmi-version 3)."""
from pythonfmu3 import Fmi3Slave

import {impl} as _impl
from {compat} import register_time


class {model}(_impl.{model}, Fmi3Slave):
    """{model} (scara_cosim.{pkg}.fmu) as an FMI 3.0 Co-Simulation slave."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        register_time(self)
'''


def default_out() -> Path:
    """Where ``build --fmi-version 3`` writes by default: ``fmi3/`` in the FMI 2.0 FMUs' folder."""
    return build.default_out() / SUBFOLDER


def _pythonfmu3() -> Tuple[Any, Any]:
    try:
        import pythonfmu3
        from pythonfmu3 import FmuBuilder
    except ImportError:
        from scara_cosim.fmutools import extras
        raise build.BuildError("FMI 3.0 FMUs are built with pythonfmu3, which is not installed: "
                               + extras.install_line("fmi3") + " (pythonfmu3" + PYTHONFMU3 + ")") from None
    if not FmuBuilder.has_binary():
        raise build.BuildError(f"pythonfmu3 at {Path(pythonfmu3.__file__).parent} has no FMU binary for this "
                               f"platform (is it a copy bundled in an FMU that was loaded first?): install "
                               f"pythonfmu3")
    return pythonfmu3, FmuBuilder


def needs_build(out: Path) -> bool:
    """True when an FMI 3.0 FMU is missing from ``out`` or older than one of its sources (or this builder)."""
    if build.needs_build(out):
        return True
    built = min((Path(out) / f"{model}.fmu").stat().st_mtime for model in build.MODELS)
    return any(s.stat().st_mtime > built for s in (Path(__file__), build._source(*COMPAT)))


def ensure_fmus(fmu_dir: Optional[Path], quiet: bool) -> Path:
    """The FMU folder to use: ``fmu_dir`` as given, else ``default_out()`` with the FMI 3.0 FMUs, (re)built
    when missing or stale; UserError (one line) when they cannot be built (e.g. no pythonfmu3)."""
    if fmu_dir is not None:
        return fmu_dir
    out = default_out()
    try:
        if needs_build(out):
            _pythonfmu3()                 # refused before anything is said or built
            if not quiet:
                print("building the FMI 3.0 FMUs (missing or older than their sources) ...", file=sys.stderr)
            main(out, quiet=True)
    except build.BuildError as exc:
        raise UserError(str(exc)) from None
    return out


def build_id() -> str:
    """Hash (12 hex digits) of the FMI 2.0 build id, pythonfmu3's version and the compat module."""
    pythonfmu3, _ = _pythonfmu3()
    h = hashlib.sha256(f"fmi3 {pythonfmu3.__version__} {build.build_id()}\0".encode())
    h.update(build._source(*COMPAT).read_bytes())
    return h.hexdigest()[:12]


def rewrite(text: str, bid: str, mods) -> str:
    """The FMI 2.0 build's import rewriting, plus ``from pythonfmu import X`` -> the compat module."""
    text = build.rewrite_imports(text, bid, mods)
    compat = build.bundled_name(*COMPAT, bid)
    text = _PYFMU_IMPORT.sub(lambda m: f"from {compat} import {m.group(2)}", text)
    if _ANY_PYFMU.search(text):
        raise build.BuildError("runtime modules may import pythonfmu only as 'from pythonfmu import X' or "
                               "'from pythonfmu.enums import X' (one line): the FMI 3.0 build maps those")
    return text


def build_all(out: Path, postprocess: Optional[build.PostProcess] = None) -> List[build.Built]:
    """Build both FMI 3.0 FMUs into ``out``; ``postprocess`` as for ``build.build_all``."""
    _pythonfmu3()
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise build.BuildError(f"cannot create the output folder {out}: {exc.strerror}") from None
    if not os.access(out, os.W_OK):
        raise build.BuildError(f"the output folder {out} is not writable")
    bid = build_id()
    return [_build_one(model, bid, out, postprocess) for model in build.MODELS]


def _build_one(model: str, bid: str, out: Path, postprocess, mods: Optional[Tuple[build.Module, ...]] = None,
               entry_text: str = ENTRY, complete: Optional[Callable[[bytes, str, Dict[str, bytes]], bytes]] = None,
               ) -> build.Built:
    """One FMU: ``mods`` (default: the model's runtime modules and the compat module, which comes last)
    bundled, ``entry_text`` (``ENTRY``'s fields) its entry module, ``complete`` (default:
    ``complete_model_description``) its model description."""
    _, FmuBuilder = _pythonfmu3()
    mods = mods if mods is not None else build.runtime_modules(model) + (COMPAT,)
    names = [build.bundled_name(p, m, bid) for p, m in mods]
    entry_name = f"scara_{model.lower()}_fmi3_{bid}"
    with tempfile.TemporaryDirectory(prefix="scara_build3_") as tmp:
        stage = Path(tmp) / "src"
        stage.mkdir()
        files = []
        for (pkg, mod), name in zip(mods, names):
            target = stage / f"{name}.py"
            target.write_text(rewrite(build._source(pkg, mod).read_text(encoding="utf-8"), bid, mods))
            files.append(target)
        entry = stage / f"{entry_name}.py"
        entry.write_text(entry_text.format(model=model, impl=names[0], compat=names[-1], pkg=mods[0][0]))
        try:
            raw = FmuBuilder.build_FMU(entry, dest=Path(tmp) / "raw", project_files=files)
        finally:
            for name in names + [entry_name]:      # the builder imported them: keep this process clean
                sys.modules.pop(name, None)
            sys.path[:] = [p for p in sys.path if p != str(stage)]
        entries = {n: b for n, b in build._read_zip(raw).items() if not n.startswith("sources/")}
    if postprocess is not None:
        entries = postprocess(model, entries)
    md = (complete or complete_model_description)(entries["modelDescription.xml"], model, entries)
    entries["modelDescription.xml"] = md
    token = cast(str, ET.fromstring(md).get("instantiationToken"))   # written just above
    target = out / f"{model}.fmu"
    atomic.write_zip(target, entries)
    return build.Built(model, target, token)


def _start(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


def complete_model_description(xml: bytes, model: str, entries: Dict[str, bytes]) -> bytes:
    """Units, descriptions, exact starts, Output dependencies, InitialUnknowns, a content token."""
    return build.stamped(completed(xml, model), entries, "instantiationToken")


def completed(xml: bytes, model: str, extra: Optional[Dict[str, Tuple[str, str]]] = None) -> ET.Element:
    """The model description ``xml`` with units, descriptions, exact starts, Output dependencies and
    InitialUnknowns; ``extra``: name -> (description, unit) of variables that are not in the table."""
    extra = extra or {}
    variables = build._table(model)
    rows = variables.ROWS
    root = ET.fromstring(xml)
    root.attrib.pop("generationDateAndTime", None)
    root.set("description", variables.DESCRIPTION)
    root.set("version", build._version())
    root.set("author", "scara-cosim")
    cs = root.find("CoSimulation")                             # pythonfmu3 writes these elements
    if cs is not None:
        cs.set("canHandleVariableCommunicationStepSize", "true")  # pythonfmu3 0.3.4 writes a stray value
    else:
        cs = cast(ET.Element, root.find("ModelExchange"))
    used = sorted({v.unit for v in variables.TABLE if v.unit} | {"s"}    # "s": the variable time
                  | {u for _, u in extra.values() if u})
    units = ET.Element("UnitDefinitions")
    for name in used:
        unit = ET.SubElement(units, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in build._UNITS[name].items()})
    root.insert(list(root).index(cs) + 1, units)
    vr: Dict[str, str] = {}
    for sv in cast(ET.Element, root.find("ModelVariables")):
        name = cast(str, sv.get("name"))                          # required attributes (FMI 3.0)
        vr[name] = cast(str, sv.get("valueReference"))
        if sv.get("causality") == "independent":
            continue
        if name in extra:
            sv.set("description", extra[name][0])
            if extra[name][1]:
                sv.set("unit", extra[name][1])
            continue
        row = rows[name]
        sv.set("description", row.description)
        if row.unit:
            sv.set("unit", row.unit)
        if row.causality == "output":
            sv.attrib.pop("start", None)
        else:
            sv.set("start", _start(row.start))
    missing = set(rows) - set(vr)
    if missing:
        raise build.BuildError(f"{model}: variables missing from the built FMU: {sorted(missing)}")
    feed = getattr(variables, "FEEDTHROUGH", ())
    inputs = " ".join(vr[n] for n in variables.INPUTS)
    structure = cast(ET.Element, root.find("ModelStructure"))
    for child in list(structure):
        structure.remove(child)
    for name in variables.OUTPUTS:
        ET.SubElement(structure, "Output", valueReference=vr[name], dependencies=inputs if name in feed else "")
    for name in variables.OUTPUTS:
        ET.SubElement(structure, "InitialUnknown", valueReference=vr[name])
    return root


def main(out: Optional[Path] = None, quiet: bool = False,
         postprocess: Optional[build.PostProcess] = None) -> List[build.Built]:
    """Build both FMI 3.0 FMUs into ``out`` (default: ``default_out()``); print where they are."""
    built = build_all(Path(out) if out else default_out(), postprocess)
    if not quiet:
        for b in built:
            print(f"built {b.path}  (FMI 3.0, instantiationToken {b.guid})")
    return built
