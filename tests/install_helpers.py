"""The project as a user gets it: a wheel built from the files git tracks (tests/test_install.py and
tests/test_python_versions.py share it: one build per test process)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path
from typing import Dict

import pytest

import orch_helpers as H

ROOT = H.ROOT
_WHEEL: Dict[str, Path] = {}


def tracked_copy(dest: Path) -> Path:
    """The files git tracks (and new ones it does not ignore), copied to ``dest``."""
    try:
        files = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                               capture_output=True, check=True, timeout=60).stdout.decode().split("\0")
    except (OSError, subprocess.SubprocessError):
        files = []
    files = [f for f in files if f and (ROOT / f).is_file()]
    if not files:
        pytest.skip("not a git checkout: cannot tell the project's files from build products")
    for f in files:
        (dest / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, dest / f)
    return dest


def run(cmd, cwd: Path, env, timeout=300) -> subprocess.CompletedProcess:
    """Run ``cmd``; its exit code must be 0 (else the assertion shows the ends of stdout and stderr)."""
    p = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, f"{cmd}: exit {p.returncode}\n{p.stdout[-2000:]}\n{p.stderr[-3000:]}"
    return p


def clean_env() -> Dict[str, str]:
    """This process's environment without anything that would point a child Python at this one."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


def wheel_and_source(tmp_path_factory) -> Dict[str, Path]:
    """{"wheel": the project's wheel, "src": the tracked copy it was built from}, built once per process.

    Built without build isolation (setuptools comes with the test extra) and without an index."""
    if not _WHEEL:
        base = tmp_path_factory.mktemp("wheel")
        src = tracked_copy(base / "src")
        wheels = base / "wheels"
        run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-q",
             "-w", wheels, src], cwd=base, env=clean_env())
        (wheel,) = wheels.glob("scara_cosim-*.whl")
        _WHEEL.update(wheel=wheel, src=src)
    return dict(_WHEEL)


def _listing(folder: Path):
    return sorted(p.name for p in folder.iterdir() if p.name != "__pycache__")


def install_wheel(wheel: Path, base: Path, env: Dict[str, str]) -> Dict:
    """``wheel`` installed (no deps, no index) into a fresh venv base/venv that reaches this environment's
    dependencies through one .pth line (whose folder's own .pth files are not run, so scara_cosim can only
    come from the wheel).  ``env`` gains SCARA_COSIM_CACHE = base/cache; base/work is made.  Returns
    {"bin", "site", "env", "work", "cache", "added" (what site-packages gained), "wheel"}."""
    target = base / "venv"
    # no pip in the venv (ensurepip costs seconds): this environment's pip installs into it (pip --python)
    venv.EnvBuilder(with_pip=False).create(target)
    py = target / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    before = _listing(site)
    (site / "_scara_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    run([sys.executable, "-m", "pip", "--python", py, "install", "--no-deps", "--no-index", "-q", wheel], cwd=base,
        env=env)
    added = sorted(set(_listing(site)) - set(before) - {"_scara_test_deps.pth"})
    env["SCARA_COSIM_CACHE"] = str(base / "cache")
    work = base / "work"
    work.mkdir()
    return {"bin": target / "bin", "site": site, "env": env, "work": work, "cache": base / "cache",
            "added": added, "wheel": wheel}
