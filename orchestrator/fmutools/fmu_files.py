"""Locating, checking and extracting the FMU files (extraction cached by content hash, in ``locations.cache_dir()``)."""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterable, Optional

from scara_cosim.errors import UserError
from scara_cosim.fmutools.locations import cache_dir


@dataclass(frozen=True)
class FmuFile:
    """An FMU read once: its model description, where it is extracted, its variables by name."""

    path: Path
    model_description: Any           # fmpy.model_description.ModelDescription
    unzipdir: Path
    variables: Dict[str, Any]        # name -> fmpy ScalarVariable

    @property
    def guid(self) -> str:
        return self.model_description.guid

    def vr(self, name: str) -> int:
        """Value reference of the variable ``name``."""
        return self.variables[name].valueReference


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:20]


def _extract_cached(path: Path, name: str) -> Path:
    """Extract ``path`` once into the cache (atomic rename, safe with parallel workers)."""
    root = cache_dir()
    target = root / f"{name}-{_digest(path)}"
    if (target / "modelDescription.xml").is_file():
        return target
    try:
        root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
    except OSError:
        # no writable cache: extract into a private temporary folder for this process
        tmp = Path(tempfile.mkdtemp(prefix=f"scara-{name}-"))
        with zipfile.ZipFile(path) as zf:
            zf.extractall(tmp)
        return tmp
    try:
        with zipfile.ZipFile(path) as zf:
            zf.extractall(tmp)
        os.rename(tmp, target)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
        if not (target / "modelDescription.xml").is_file():
            raise
    return target


def _archive_problem(path: Path, md) -> Optional[str]:
    """What the archive lacks to be loaded here, or None.

    Checked before anything is loaded: pythonfmu's binary crashes the host process
    (segmentation fault in fmi2Instantiate) when the module named in
    resources/slavemodule.txt is missing."""
    from fmpy import platform, platform_tuple, sharedLibraryExtension
    folder = platform_tuple if md.fmiVersion.startswith("3.") else platform     # x86_64-linux / linux64
    kind = md.coSimulation if md.coSimulation is not None else md.modelExchange
    binary = f"binaries/{folder}/{kind.modelIdentifier}{sharedLibraryExtension}"
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            if binary not in names:
                return f"it has no binary for this platform ({binary})"
            if "resources/slavemodule.txt" not in names:
                return "resources/slavemodule.txt (where pythonfmu finds the FMU class) is missing"
            module = zf.read("resources/slavemodule.txt").decode("utf-8", "replace").strip()
    except (zipfile.BadZipFile, OSError) as exc:
        return f"the archive cannot be read ({exc})"
    if f"resources/{module}.py" not in names:
        return f"resources/{module}.py (the FMU class named in resources/slavemodule.txt) is missing"
    return None


def open_fmu(path: Path, model: str, required: Iterable[str], model_exchange: bool = False) -> FmuFile:
    """Read and extract the FMU at ``path``, checking that it is the ``model`` FMU with ``required`` variables
    (a Co-Simulation FMU; ``model_exchange``: an FMI 3.0 Model Exchange FMU)."""
    # An FMU run in this process imports ``pythonfmu`` from its own resources unless the installed
    # package is imported first; that bundled copy has no FMU binaries, so a later build in the same
    # process would write FMUs without them.  Import the installed one before any FMU is loaded.
    import pythonfmu  # noqa: F401
    from fmpy import read_model_description
    try:                  # the same for the FMI 3.0 FMUs' pythonfmu3 (an optional dependency)
        import pythonfmu3  # noqa: F401
    except ImportError:
        pass
    from scara_cosim.fmutools import pythonfmu_exit
    pythonfmu_exit.install()          # whatever host instantiates it, this process exits cleanly

    path = Path(path)
    if not path.is_file():
        what = "is not a file" if path.exists() else "does not exist"
        raise UserError(f"FMU {path} {what} (run 'scara-cosim build')")
    try:
        md = read_model_description(str(path))
    except zipfile.BadZipFile:
        raise UserError(f"FMU {path} is not a valid FMU archive (not a zip file or truncated); "
                        f"rebuild it with 'scara-cosim build'") from None
    except Exception as exc:  # fmpy raises plain exceptions for missing/invalid XML
        raise UserError(f"FMU {path} has no valid modelDescription.xml ({exc}); "
                        f"rebuild it with 'scara-cosim build'") from None
    if model_exchange and (md.fmiVersion != "3.0" or md.modelExchange is None):
        raise UserError(f"FMU {path} is not an FMI 3.0 Model Exchange FMU (build one with 'scara-cosim build "
                        f"--fmi-version 3 --interface model-exchange')")
    if not model_exchange and (md.fmiVersion not in ("2.0", "3.0") or md.coSimulation is None):
        raise UserError(f"FMU {path} is not an FMI 2.0 or 3.0 Co-Simulation FMU")
    if md.modelName != model:
        raise UserError(f"FMU {path} is a {md.modelName!r} FMU, expected {model!r}")
    variables = {v.name: v for v in md.modelVariables}
    missing = [n for n in required if n not in variables]
    if missing:
        raise UserError(f"FMU {path} lacks the variables {', '.join(missing)}: it is not a {model} "
                        f"FMU of this version; rebuild it with 'scara-cosim build'")
    problem = _archive_problem(path, md)
    if problem:
        raise UserError(f"FMU {path} is incomplete: {problem}; rebuild it with 'scara-cosim build'")
    try:
        unzipdir = _extract_cached(path, model)
    except (zipfile.BadZipFile, OSError) as exc:
        raise UserError(f"FMU {path} cannot be extracted: {exc}") from None
    return FmuFile(path, md, unzipdir, variables)


def default_paths(fmu_dir: Optional[Path] = None) -> Dict[str, Path]:
    """Paths of the two FMUs in ``fmu_dir`` (default: ``build.default_out()``, see ``locations``)."""
    from scara_cosim.fmutools import build
    d = Path(fmu_dir) if fmu_dir else build.default_out()
    return {m: d / f"{m}.fmu" for m in build.MODELS}


def open_foreign(path: Path, role: str, interface: str = "cs") -> FmuFile:
    """Read and extract any FMI 1.0, 2.0 or 3.0 Co-Simulation FMU (``interface`` "me": an FMI 2.0 or 3.0 Model
    Exchange FMU; ``role`` names it in messages): the archive must hold a binary for this platform
    (binaries/<platform>/: linux64 for FMI 1.0 and 2.0, x86_64-linux for 3.0, as fmpy loads them), and a
    pythonfmu FMU its class (see ``_archive_problem``: pythonfmu's binary crashes the host when it is missing)."""
    import pythonfmu  # noqa: F401   (the installed package first: see open_fmu)
    from fmpy import platform, platform_tuple, sharedLibraryExtension

    from scara_cosim.fmutools import foreign, pythonfmu_exit
    pythonfmu_exit.install()
    info = foreign.describe(path, role, interface)
    md_path = Path(path)
    md, _ = foreign.model_description(md_path)
    folder = platform_tuple if md.fmiVersion.startswith("3.") else platform
    kind = md.modelExchange if interface == "me" else md.coSimulation
    binary = f"binaries/{folder}/{kind.modelIdentifier}{sharedLibraryExtension}"
    with zipfile.ZipFile(md_path) as zf:
        names = set(zf.namelist())
    if binary not in names:
        have = sorted(n for n in names if n.startswith("binaries/") and not n.endswith("/"))
        raise UserError(f"{role} FMU {md_path} has no binary for this platform ({binary}); it has "
                        f"{', '.join(have) or 'no binaries'}")
    if info.pythonfmu:
        problem = _archive_problem(md_path, md)
        if problem:
            raise UserError(f"{role} FMU {md_path} is incomplete: {problem}")
    try:
        unzipdir = _extract_cached(md_path, f"foreign-{kind.modelIdentifier}")
    except (zipfile.BadZipFile, OSError) as exc:
        raise UserError(f"{role} FMU {md_path} cannot be extracted: {exc}") from None
    return FmuFile(md_path, md, unzipdir, {v.name: v for v in md.modelVariables})
