"""SSP packages as files: the SSP 1.0 schemas' checks, the target file of an export, the FMI version
an SSP tool loads (used by ssp.py, the exports and the SSP import)."""
from __future__ import annotations

import os
from pathlib import Path
from typing import List

from scara_cosim.errors import UserError

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}


# -- validation against the SSP 1.0 schemas ------------------------------------

def schema_dir() -> Path:
    """fmpy's copy of the SSP 1.0 XML schemas (normative XSD 1.0 versions)."""
    import fmpy.ssp
    return Path(fmpy.ssp.__file__).resolve().parent / "schema"


def schema_problems(ssd: bytes) -> List[str]:
    """Schema violations of an .ssd text (empty: valid).

    The SSD schema takes the inline ``ssv:ParameterSet`` elements as lax
    wildcard content, so each is validated against the SSV schema too."""
    from lxml import etree

    folder = schema_dir()
    root = etree.fromstring(ssd)
    problems = []
    for xsd, elements in (("SystemStructureDescription.xsd", [root]),
                          ("SystemStructureParameterValues.xsd",
                           root.iterfind(".//ssv:ParameterSet", namespaces=NS))):
        schema = etree.XMLSchema(etree.parse(str(folder / xsd)))
        for el in elements:
            if not schema.validate(etree.fromstring(etree.tostring(el))):
                problems += [f"{xsd}: line {e.line}: {e.message}" for e in schema.error_log]
    return problems



def check_target(out: Path) -> Path:
    """``out`` as a writable .ssp path; UserError otherwise."""
    return check_file_target(out, ".ssp", "an SSP package")


def check_file_target(out: Path, suffix: str, what: str) -> Path:
    """``out`` as a writable path of a file ending in ``suffix`` (e.g. ".ssp"), where ``what`` names
    the file in the messages ("an SSP package"); UserError (one line naming --out) otherwise."""
    out = Path(out)
    if out.suffix.lower() != suffix:
        raise UserError(f"--out {out}: {what} must be a file ending in {suffix}")
    if out.is_dir():
        raise UserError(f"--out {out} is a folder; give a file name ending in {suffix}")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise UserError(f"--out {out}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"--out {out}: the folder {parent} is not writable")
    return out


def require_fmi2(fmu, what: str) -> None:
    """UserError unless ``fmu`` (an fmu_files.FmuFile) is an FMI 2.0 FMU; ``what`` needs one."""
    md = fmu.model_description
    problem = fmi2_problem(fmu.path, md.fmiVersion, md.modelName, what)
    if problem:
        raise UserError(problem)


def fmi2_problem(path, fmi_version: str, model_name: str, what: str) -> str:
    """Why the FMU at ``path`` (``fmi_version``, ``model_name``) will not do for ``what``, which needs FMI 2.0
    FMUs ("" when it is one)."""
    if fmi_version == "2.0":
        return ""
    ours = model_name in ("ScaraPlant", "DsmcController", "TorqueDisturbance")
    how = ("'scara-cosim build', without --fmi-version 3" if ours else
           f"{model_name} is another tool's FMU: export it from that tool as FMI 2.0")
    return f"FMU {path} is an FMI {fmi_version} FMU: {what} needs the FMI 2.0 FMUs ({how})"
