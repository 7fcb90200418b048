"""An SSP package's parameter values checked with our FMUs' own rules before libcosim loads it (used by
libcosim_engine.open_ssp), and what of a package libcosim cannot run as we read it (``package_refusal``).

libcosim 0.11.2 runs fmi2ExitInitializationMode on a worker thread without catching the error: an FMU
that refuses its parameters there (fmi2Fatal) makes libcosim call std::terminate, which aborts the whole
process.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Optional

from scara_cosim.errors import UserError
from scara_cosim.fmi_runtime import spec
from scara_cosim.interop import ssp
from scara_cosim.system import ours
from scara_cosim.system.model import System

PACKAGE_FMI = ("1.0", "2.0")       # the FMI versions libcosim reads from a package itself


def check_package(path: Path) -> None:
    """UserError unless the parameter values in the SSP package at ``path`` are ones our FMUs accept (the
    components named plant, controller and disturbance whose FMU is our model: ``_ours_in``).

    Checking the values first (the FMUs' own checks, from their variable tables) keeps libcosim from
    aborting the process for a package whose .ssd was edited by hand; a parameter our model does not have
    is refused too (libcosim would only log a warning and run without it)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf:
            text = zf.read(ssp.SSD_NAME)
            try:
                params = ssp.read_parameters(text)
            except Exception as exc:  # lxml.etree.XMLSyntaxError
                raise UserError(f"SSP package {path}: {ssp.SSD_NAME} is not valid XML ({exc})") from None
            mine = _ours_in(zf, text)
    except (zipfile.BadZipFile, KeyError, OSError) as exc:
        raise UserError(f"SSP package {path} is not an SSP archive with a {ssp.SSD_NAME} ({exc})") from None
    for comp, model in ours.ROLE_MODEL.items():
        if comp not in params or mine.get(comp) != model:
            continue                 # absent, or another tool's component of that name: its own checks
        table = ours.table(model)
        values = spec.defaults(table.TABLE)
        for name, (kind, text_value) in params.get(comp, {}).items():
            row = table.ROWS.get(name)
            if row is None or row.causality != spec.PARAMETER:
                raise UserError(f"SSP package {path}: {comp} has no parameter {name!r}")
            try:
                value = (float(text_value) if kind == "Real" else int(text_value) if kind == "Integer"
                         else {"true": True, "1": True, "false": False, "0": False}[text_value.strip()])
            except (ValueError, KeyError):
                raise UserError(f"SSP package {path}: {comp}.{name} = {text_value!r} is not a {kind} value") from None
            msg = spec.problem(comp, row, value)
            if msg:
                raise UserError(f"SSP package {path}: {msg}")
            values[name] = value
        errors, _ = table.validate(values)
        if errors:
            raise UserError(f"SSP package {path}: {errors[0]}")


def _ours_in(zf: Any, ssd: bytes) -> Dict[str, str]:
    """Component name -> our model name, for the components of the package (open zip ``zf``, its .ssd text)
    whose FMU's model description names one of our models with this project as its author (as
    ``ours.recognise`` asks of a model description)."""
    import io
    import xml.etree.ElementTree as ET
    import zipfile

    from lxml import etree

    out = {}
    for comp in etree.fromstring(ssd).iterfind(".//ssd:Component", namespaces=ssp.NS):
        source = str(comp.get("source") or "")
        source = source[2:] if source.startswith("./") else source
        try:
            with zipfile.ZipFile(io.BytesIO(zf.read(source))) as fmu:
                md = ET.fromstring(fmu.read("modelDescription.xml"))
        except (KeyError, zipfile.BadZipFile, ET.ParseError):
            continue                 # not an FMU we can read here: libcosim says what it makes of it
        model = md.get("modelName")
        if model in ours.MODELS and ours.AUTHOR in (md.get("author"), md.get("generationTool")):
            out[str(comp.get("name"))] = str(model)
    return out


def package_refusal(system: System) -> Optional[str]:
    """Why libcosim cannot run a ``System`` read from another tool's package as we read it (None: it can)."""
    run = system.source
    o = run.options
    if o.connections or o.steps or o.sample_period is not None or o.sample_period_parameter is not None:
        return (f"{run.path}: --engine libcosim runs the package as libcosim reads it; the connections and steps "
                f"given on top of it ({o.file or '--set'}) are ours only: run it with --engine fmpy")
    if any("." in c.name for c in system.components):
        return (f"{run.path}: libcosim 0.11 reads no nested system (its components need a source): run it "
                f"with --engine fmpy")
    for c in system.components:
        if c.interface == "me":
            return (f"{run.path}: component {c.name} is a Model Exchange FMU, and libcosim runs Co-Simulation FMUs "
                    f"only: run it with --engine fmpy")
        if c.info.fmi_version not in PACKAGE_FMI:
            return (f"{run.path}: component {c.name} is an FMI {c.info.fmi_version} FMU; libcosim 0.11 reads FMI "
                    f"{' and '.join(PACKAGE_FMI)} FMUs from a package: run it with --engine fmpy")
    if run.enumerations:
        return (f"{run.path}: the package writes an Enumeration ({run.enumerations[0]}), on which libcosim 0.11's "
                f"SSP parser aborts the process: run it with --engine fmpy")
    mapped = next((k for k in system.links if k.table), None)
    if mapped is not None:
        return (f"{run.path}: libcosim 0.11 applies no mapping transformation (the connection into "
                f"{mapped.dst}.{mapped.dst_var} would carry {mapped.src}.{mapped.src_var} unmapped): run it with "
                f"--engine fmpy")
    return None
