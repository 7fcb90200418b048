"""Every Python version the project claims, tried with the interpreters this machine has.

The claim is pyproject.toml's: ``requires-python`` and the ``Programming Language :: Python :: 3.X``
classifiers (the README and CONTRIBUTING.md say the same; checked here).  The whole suite runs on the
interpreter running it (the README's test command, on the default ``python3``).  For every OTHER
claimed version whose interpreter is found (PATH, pyenv's versions folder), this module:

* installs the project's wheel (tests/install_helpers.py: the one tests/test_install.py installs) into
  a fresh venv made by that interpreter (no pip in it: this environment's pip runs under that
  interpreter, ``pip --python``), with ``pip install --no-deps --no-index``;
* runs ``scara-cosim run`` of a short thesis-fig13 and ``scara_cosim.simulate`` from another folder;
* runs the FMU and master tests (tests/fmus/test_fmus.py, tests/cosim/test_master.py) with it, on the
  installed wheel (the tests come from the tracked copy the wheel was built from);
* crosses the FMUs: this interpreter's FMUs run there and that interpreter's FMUs run here, and the
  ``--standalone-host`` FMUs (tied to this interpreter's libpython) run there; every run gives the
  same result.csv, byte for byte.

A claimed version with no interpreter here is a skip that names it and where it was looked for.

The dependencies (numpy, fmpy, ... and pytest) of each other version are installed once with pip
(network or the local index) into a folder of the user cache, keyed by the interpreter's version and
the dependency list, and the fresh venv reaches them through one .pth line, as tests/test_install.py
reaches this environment's: the venv and the wheel are new on every run, the third-party packages are
not downloaded again.  ``SCARA_COSIM_TEST_DEPS`` chooses another folder for them.
"""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import pytest

import install_helpers as IH
import orch_helpers as H

ROOT = H.ROOT
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
SMOKE_TESTS = ("tests/fmus/test_fmus.py", "tests/cosim/test_master.py")
SHORT = ("--set", "experiment.stop_time=0.5")


def claimed_versions() -> List[Tuple[int, int]]:
    """The (3, minor) versions of pyproject.toml's classifiers, lowest first."""
    classifiers = PYPROJECT["project"]["classifiers"]
    found = [re.fullmatch(r"Programming Language :: Python :: 3\.(\d+)", c) for c in classifiers]
    return sorted((3, int(m.group(1))) for m in found if m)


OTHERS = [v for v in claimed_versions() if v != sys.version_info[:2]]


def _pyenv_root() -> Optional[Path]:
    if os.environ.get("PYENV_ROOT"):
        return Path(os.environ["PYENV_ROOT"])
    exe = shutil.which("pyenv")
    if exe:
        try:
            out = subprocess.run([exe, "root"], capture_output=True, text=True, timeout=30).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            out = ""
        if out:
            return Path(out)
    home = Path.home() / ".pyenv"
    return home if home.is_dir() else None


def _candidates(version: Tuple[int, int]) -> Tuple[List[Path], str]:
    """Executables that may be Python ``version``, and a sentence saying where they were looked for."""
    name = f"python{version[0]}.{version[1]}"
    found: List[Path] = []
    on_path = shutil.which(name)           # may be a pyenv shim that refuses: each one is tried below
    if on_path:
        found.append(Path(on_path))
    root = _pyenv_root()
    where = f"{name} on PATH"
    if root is not None:
        found += sorted((root / "versions").glob(f"{version[0]}.{version[1]}.*/bin/{name}"), reverse=True)
        where += f" and {root}/versions/{version[0]}.{version[1]}.*/bin/{name}"
    return found, where


def find_interpreter(version: Tuple[int, int]) -> Tuple[Optional[Path], str]:
    """(an interpreter of ``version`` that can make a venv, or None; where it was looked for)."""
    candidates, where = _candidates(version)
    probe = "import sys, venv; print('%d.%d' % sys.version_info[:2])"
    for exe in candidates:
        try:
            out = subprocess.run([str(exe), "-c", probe], capture_output=True, text=True, timeout=60).stdout
        except (OSError, subprocess.SubprocessError):
            continue
        if out.strip() == f"{version[0]}.{version[1]}":
            return exe, where
    return None, where


def _dependencies() -> List[str]:
    return list(PYPROJECT["project"]["dependencies"]) + ["pytest>=7"]


def _deps_folder(py: Path, version_text: str) -> Path:
    """The folder holding the dependencies for interpreter ``py``, installed there on first use."""
    base = Path(os.environ.get("SCARA_COSIM_TEST_DEPS") or "")
    if not os.environ.get("SCARA_COSIM_TEST_DEPS"):
        import platformdirs
        base = Path(platformdirs.user_cache_dir("scara-cosim-tests")) / "deps"
    key = hashlib.sha256("\n".join([version_text, *_dependencies()]).encode()).hexdigest()[:12]
    folder = base / f"py{version_text}-{key}"
    if not (folder / ".complete").is_file():
        base.mkdir(parents=True, exist_ok=True)
        tmp = base / f".{folder.name}.{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        _pip(py, ["install", "-q", "--target", tmp, *_dependencies()], base, timeout=1800)
        (tmp / ".complete").write_text(version_text + "\n")
        try:
            os.replace(tmp, folder)        # a folder left half-written by a killed run has no .complete
        except OSError:
            if not (folder / ".complete").is_file():
                shutil.rmtree(folder, ignore_errors=True)
                os.replace(tmp, folder)
        shutil.rmtree(tmp, ignore_errors=True)    # another run finished the same folder first
    return folder


def _pip(py: Path, args: List, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """This environment's pip, run by interpreter ``py`` for ``py``'s environment (pip --python)."""
    return IH.run([sys.executable, "-m", "pip", "--python", py, *args], cwd=cwd, env=IH.clean_env(),
                  timeout=timeout)


def _maps_code() -> str:
    return ("import scara_cosim, sys\n"
            "res = scara_cosim.simulate(overrides={'experiment.stop_time': 0.5}, fmus=sys.argv[1], out=sys.argv[2])\n"
            "libs = sorted({l.split()[-1].rsplit('/', 1)[-1] for l in open('/proc/self/maps') if 'libpython' in l})\n"
            "print(res.outcome, '%d.%d' % sys.version_info[:2], ' '.join(libs))\n")


@pytest.fixture(scope="module", params=OTHERS, ids=[f"py{v[0]}.{v[1]}" for v in OTHERS])
def other(request, tmp_path_factory) -> Dict:
    """A fresh venv of another claimed version with the wheel installed: bin folder, env, work folders."""
    version = request.param
    exe, where = find_interpreter(version)
    if exe is None:
        pytest.skip(f"Python {version[0]}.{version[1]} is claimed (pyproject.toml classifiers) but no interpreter "
                    f"of it is on this machine: looked for {where}")
    built = IH.wheel_and_source(tmp_path_factory)
    base = tmp_path_factory.mktemp(f"py{version[0]}{version[1]}")
    env = IH.clean_env()
    IH.run([exe, "-m", "venv", "--without-pip", base / "venv"], cwd=base, env=env)
    py = base / "venv" / "bin" / "python"
    site = Path(IH.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], base, env)
                .stdout.strip())
    full = IH.run([py, "-c", "import platform; print(platform.python_version())"], base, env).stdout.strip()
    deps = _deps_folder(py, ".".join(full.split(".")[:2]))
    (site / "_scara_test_deps.pth").write_text(f"{deps}\n")
    _pip(py, ["install", "--no-deps", "--no-index", "-q", built["wheel"]], base)
    env["SCARA_COSIM_CACHE"] = str(base / "cache")
    env["PYTHONDONTWRITEBYTECODE"] = "1"            # the tests run from the tracked copy: write nothing there
    work = base / "work"
    work.mkdir()
    return {"bin": py.parent, "env": env, "work": work, "base": base, "src": built["src"], "version": full,
            "site": site, "cache": base / "cache"}


_ONCE: Dict[str, object] = {}


def _baseline(tmp_path_factory) -> bytes:
    """result.csv of the short thesis-fig13 on this interpreter, with FMUs it built (run once)."""
    if "baseline" not in _ONCE:
        from scara_cosim.cli import main
        out = tmp_path_factory.mktemp("baseline") / "run"
        assert main(["run", "--quiet", "--no-plots", "--fmus", str(H.built_fmus(tmp_path_factory)), *SHORT,
                     "--out", str(out)]) == 0
        _ONCE["baseline"] = (out / "result.csv").read_bytes()
    return _ONCE["baseline"]  # type: ignore[return-value]


def test_the_claims_agree():
    """requires-python, the classifiers, ruff's target, the README's and CONTRIBUTING.md's sentence: one range."""
    versions = claimed_versions()
    low = f"{versions[0][0]}.{versions[0][1]}"
    assert versions == [(3, m) for m in range(versions[0][1], versions[-1][1] + 1)]    # no gap
    assert PYPROJECT["project"]["requires-python"] == f">={low}"
    assert PYPROJECT["tool"]["ruff"]["target-version"] == "py" + low.replace(".", "")
    assert not [d for d in PYPROJECT["project"]["dependencies"] if "python_version" in d]
    span = f"Python {low} to {versions[-1][0]}.{versions[-1][1]}"
    assert span in (ROOT / "README.md").read_text(encoding="utf-8")
    assert span in (ROOT / "CONTRIBUTING.md").read_text(encoding="utf-8")
    assert sys.version_info[:2] in versions            # the suite itself runs on a claimed version


def test_cli_and_api_from_another_folder(other, tmp_path_factory):
    """`scara-cosim run` and `scara_cosim.simulate` converge from a folder outside the source tree, on the
    wheel, and give this interpreter's numbers byte for byte."""
    exe, env, work = other["bin"] / "scara-cosim", other["env"], other["work"]
    run = IH.run([exe, "run", *SHORT], work, env)
    assert "thesis-fig13: converged" in run.stdout
    csv = (work / "results" / "thesis-fig13" / "result.csv").read_bytes()
    assert csv == _baseline(tmp_path_factory)
    code = ("import sys, scara_cosim\n"
            "res = scara_cosim.simulate(overrides={'experiment.stop_time': 0.5}, out='api-run')\n"
            "print('simulate:', res.outcome, len(res.data['time']), '%d.%d' % sys.version_info[:2])\n"
            "print('package at', scara_cosim.__file__)\n")
    p = IH.run([other["bin"] / "python", "-c", code], work, env)
    assert f"simulate: converged 51 {'.'.join(other['version'].split('.')[:2])}" in p.stdout
    assert f"package at {other['site'] / 'scara_cosim' / '__init__.py'}" in p.stdout
    assert (work / "api-run" / "result.csv").read_bytes() == csv


def test_fmu_and_master_tests(other):
    """The FMU and master tests pass on that interpreter, against the installed wheel."""
    # -o addopts=: pyproject's "-n auto" needs pytest-xdist, which that interpreter's dependencies do not hold
    p = subprocess.run([str(other["bin"] / "python"), "-m", "pytest", "-q", "-p", "no:cacheprovider", "-o", "addopts=",
                        *SMOKE_TESTS],
                       cwd=other["src"], env=other["env"], capture_output=True, text=True, timeout=900)
    tail = p.stdout.strip().splitlines()[-1] if p.stdout.strip() else ""
    assert p.returncode == 0, p.stdout[-4000:] + p.stderr[-2000:]
    assert re.fullmatch(r"\d+ passed(, \d+ xfailed)? in .*", tail), tail


def test_fmus_cross_python_versions(other, tmp_path_factory):
    """An FMU built by one Python runs under the other, both ways, with the same numbers: pythonfmu's binary
    takes the C API from the host process, and the bundled code is plain Python."""
    from scara_cosim.cli import main
    env, work = other["env"], other["work"] / "cross"
    work.mkdir()
    mine = H.built_fmus(tmp_path_factory)
    IH.run([other["bin"] / "scara-cosim", "run", "--quiet", "--no-plots", "--fmus", mine, *SHORT, "--out", "a"],
           work, env)
    theirs = work / "theirs"
    IH.run([other["bin"] / "scara-cosim", "build", "--out", theirs], work, env)
    assert main(["run", "--quiet", "--no-plots", "--fmus", str(theirs), *SHORT, "--out", str(work / "b")]) == 0
    base = _baseline(tmp_path_factory)
    assert (work / "a" / "result.csv").read_bytes() == base
    assert (work / "b" / "result.csv").read_bytes() == base


def test_standalone_host_fmus_under_another_version(other, tmp_path_factory, capsys):
    """A --standalone-host FMU needs this interpreter's libpython; a Python host of another version loads that
    library beside its own, but the FMU's calls bind to the host's (loaded first, global), so it runs with the
    same numbers.  The second libpython is mapped and never initialised."""
    from scara_cosim.cli import main
    if "standalone" not in _ONCE:
        out = tmp_path_factory.mktemp("standalone")
        code = main(["build", "--out", str(out), "--standalone-host"])
        _ONCE["standalone"] = out if code == 0 else capsys.readouterr().err.strip()
    out = _ONCE["standalone"]
    if not isinstance(out, Path):
        pytest.skip(f"--standalone-host cannot build here: {out}")
    here = f"{sys.version_info[0]}.{sys.version_info[1]}"
    there = ".".join(other["version"].split(".")[:2])
    p = IH.run([other["bin"] / "python", "-c", _maps_code(), out, "standalone-run"], other["work"], other["env"])
    outcome, version, *libs = p.stdout.split()
    assert (outcome, version) == ("converged", there)
    assert f"libpython{here}.so.1.0" in libs                  # the FMU's own, loaded beside the host's
    assert (other["work"] / "standalone-run" / "result.csv").read_bytes() == _baseline(tmp_path_factory)
