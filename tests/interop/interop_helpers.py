"""Helpers of the interop tests (imported by the test modules; the fixtures are in conftest.py)."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path
from typing import Iterable, List, Optional, Sequence, Tuple

import numpy as np

from scara_cosim.cosim.master import COLUMNS, Master
from scara_cosim.fmutools.fmu_files import default_paths
from scara_cosim.system import scenario

ROOT = Path(__file__).resolve().parent.parent.parent
HERE = Path(__file__).resolve().parent
C_HOST_SOURCE = HERE / "c_host.c"


def load(sets: Iterable[str] = (), stop_time: float = 3.0, name: Optional[str] = None):
    """A validated scenario (default thesis-fig13) with ``sets`` and a short stop_time."""
    return scenario.load(name, [f"experiment.stop_time={stop_time!r}"] + list(sets))


def collect(master, sc) -> Tuple[object, np.ndarray]:
    """(RunInfo, rows) of one run; each row is (t, PLANT_OUT..., CTRL_OUT...) as the sink got it."""
    out: List[Tuple[float, ...]] = []

    def sink(t, y, u):
        out.append((t, *y, *u))
        return True

    info = master.run(sc, sink)
    return info, np.array(out)


def ours(fmu_dir: Path, sc, algorithm: str) -> np.ndarray:
    """Rows of our fmpy master (``algorithm`` = "gauss-seidel" | "jacobi") on ``sc``."""
    sc = scenario.resolve({**sc.as_dict(), "master": {"algorithm": algorithm}})
    paths = default_paths(fmu_dir)
    dist = paths["TorqueDisturbance"] if sc.disturbance is not None else None
    with Master(paths["ScaraPlant"], paths["DsmcController"], echo=lambda line: None, disturbance_fmu=dist) as m:
        info, rows = collect(m, sc)
    assert info.completed, info.message
    return rows


def libcosim(fmu_dir: Path, sc, wiring: str = "ssp") -> np.ndarray:
    """Rows of libcosim on ``sc`` (through the exported SSP package, or wired by hand)."""
    from scara_cosim.interop.libcosim_engine import LibcosimMaster

    paths = default_paths(fmu_dir)
    with LibcosimMaster(paths["ScaraPlant"], paths["DsmcController"], wiring=wiring) as m:
        info, rows = collect(m, sc)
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
