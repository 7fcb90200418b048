"""Helpers of the interop tests (imported by the test modules; the fixtures are in conftest.py)."""
from __future__ import annotations

import dataclasses
import shutil
import subprocess
from pathlib import Path
from typing import Any, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from scara_cosim import engines
from scara_cosim.cosim.master import Master
from scara_cosim.system import scenario
from scara_cosim.system.arm import COLUMNS
from scara_cosim.system.model import System

ROOT = Path(__file__).resolve().parent.parent.parent
HERE = Path(__file__).resolve().parent
C_HOST_SOURCE = HERE / "c_host.c"


def load(sets: Iterable[str] = (), stop_time: float = 3.0, name: Optional[str] = None):
    """A validated scenario (default thesis-fig13) with ``sets`` and a short stop_time."""
    return scenario.load(name, [f"experiment.stop_time={stop_time!r}"] + list(sets))


def system(sc: Any, fmu_dir: Optional[Path] = None, engine: str = "fmpy") -> System:
    """The system of the scenario (or system) ``sc`` as ``engine`` runs it, every FMU filled in: our models'
    from ``fmu_dir`` (None: the system as it is, our models' FMUs left to the engine)."""
    if fmu_dir is None:
        return engines.system_of(sc)
    with engines.Session(engine, fmu_dir) as session:
        return session.prepare(sc)


def collect(master, system: System) -> Tuple[object, np.ndarray]:
    """(RunInfo, rows) of one run of ``system`` by ``master``; each row is (t, the system's columns...) as the
    sink got it (for our arm: t, PLANT_OUT..., CTRL_OUT..., DIST_OUT...: COLUMNS)."""
    out: List[Tuple[float, ...]] = []

    def sink(t, row):
        out.append((t, *row))
        return True

    info = master.run(system, sink)
    return info, np.array(out)


def ours(fmu_dir: Path, sc, algorithm: str) -> np.ndarray:
    """Rows of our master (``algorithm`` = "gauss-seidel" | "jacobi") on the scenario or system ``sc``."""
    s = dataclasses.replace(system(sc, fmu_dir), algorithm=algorithm)
    with Master(s, echo=lambda line: None) as m:
        info, rows = collect(m, s)
    assert info.completed, info.message
    return rows


def libcosim(fmu_dir: Path, sc, wiring: str = "ssp") -> np.ndarray:
    """Rows of libcosim on ``sc`` (through the exported SSP package, or wired by hand)."""
    from scara_cosim.interop.libcosim_engine import LibcosimMaster

    s = system(sc, fmu_dir, "libcosim")
    with LibcosimMaster(s, wiring=wiring, echo=lambda line: None) as m:
        info, rows = collect(m, s)
    assert info.completed, info.message
    return rows


def max_diff(a: np.ndarray, b: np.ndarray, columns: Sequence[str] = COLUMNS) -> Tuple[float, str]:
    """(largest absolute difference, the column it is in) of two equally shaped row arrays."""
    assert a.shape == b.shape, (a.shape, b.shape)
    d = np.abs(a - b).max(axis=0)
    i = int(np.argmax(d))
    return float(d[i]), columns[i]


def col(name: str) -> int:
    return COLUMNS.index(name)


def gcc() -> Optional[str]:
    return shutil.which("gcc")


def compile_c_host(out_dir: Path) -> Path:
    """Compile tests/interop/c_host.c with gcc; the executable's path."""
    exe = Path(out_dir) / "c_host"
    subprocess.run([gcc(), "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(C_HOST_SOURCE), "-ldl"],
                   check=True, capture_output=True, text=True)
    return exe


def extract(fmu: Path, where: Path) -> Path:
    import zipfile
    where.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(where)
    return where
