"""A regular install: a wheel built from the repository, installed into a fresh venv, used from elsewhere.

One wheel, one install (slow-ish: about half a minute).  The wheel is built from a
copy of the files git tracks (no build/ or egg-info of a checkout can leak into
it), without build isolation (setuptools comes with the test extra), and
installed with ``pip install --no-deps --no-index``: it must bring every file of
the project itself.  The fresh venv reaches the dependencies (fmpy, numpy, ...)
through one .pth line naming this environment's site-packages, so the test
needs no network; that line adds a folder to sys.path, and the .pth files in
that folder (the editable install's finder among them) are not run, so
scara_cosim can only come from the wheel.  Checked from a temporary folder,
with the source tree nowhere on the path:

* site-packages gains exactly ``scara_cosim`` and its dist-info;
* ``scara-cosim run`` (no scenario: thesis-fig13) writes results/ into the
  current folder, builds the FMUs into $SCARA_COSIM_CACHE/fmus/<build id>/
  and never writes into site-packages; ``plot``, ``analyze`` and
  ``export-ssp`` work; the shipped scenarios are found;
* the Python API (``scara_cosim.load_scenario``) works, and no module of the
  source tree is loaded.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import install_helpers as IH
import orch_helpers as H

ROOT = H.ROOT


def _listing(folder: Path):
    return sorted(p.name for p in folder.iterdir() if p.name != "__pycache__")


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(fresh venv's bin folder, its site-packages, an environment for it, a work folder)."""
    base = tmp_path_factory.mktemp("install")
    env = IH.clean_env()
    wheel = IH.wheel_and_source(tmp_path_factory)["wheel"]

    return IH.install_wheel(wheel, base, env)


def test_site_packages_gains_only_scara_cosim(installed):
    assert installed["added"] == ["scara_cosim", "scara_cosim-0.1.0.dist-info"]
    pkg = installed["site"] / "scara_cosim"
    for sub in ("fmi_runtime", "plant", "controller", "controller/laws", "disturbance", "cosim", "fmutools", "interop",
                "analysis", "plots", "studies", "bench", "bench/items", "cli"):
        assert (pkg / sub / "__init__.py").is_file(), sub
    assert sorted(p.name for p in (pkg / "scenarios").glob("*.toml")) == [
        "encoder-12bit.toml", "identify-excitation.toml", "robust-payload.toml", "robust-step-disturbance.toml",
        "saturated.toml", "thesis-fig13.toml", "thesis-fig19.toml", "thesis-fig25.toml", "thesis-fig29.toml",
        "thesis-fig35.toml"]


def test_commands_work_from_any_folder(installed):
    exe, env, work = installed["bin"] / "scara-cosim", installed["env"], installed["work"]
    site_before = sorted(str(p.relative_to(installed["site"])) for p in installed["site"].rglob("*")
                         if "__pycache__" not in p.parts)
    IH.run([exe, "--help"], work, env)
    run = IH.run([exe, "run", "--set", "experiment.stop_time=2"], work, env)
    assert "thesis-fig13: converged" in run.stdout
    folder = work / "results" / "thesis-fig13"
    assert {"result.csv", "summary.json", "units.json", "scenario.toml", "tracking.png"} <= set(_listing(folder))
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["complete"] and summary["versions"]["scara-cosim"] == "0.1.0"

    builds = list((installed["cache"] / "fmus").iterdir())
    assert len(builds) == 1 and len(builds[0].name) == 12          # keyed by build id
    assert _listing(builds[0]) == ["DsmcController.fmu", "ScaraPlant.fmu", "TorqueDisturbance.fmu"]
    for model, guid in summary["fmu_guids"].items():
        import fmpy
        assert fmpy.read_model_description(str(builds[0] / f"{model}.fmu")).guid == guid

    IH.run([exe, "plot", folder], work, env)
    analyze = json.loads(IH.run([exe, "analyze", "thesis-fig25", "--json"], work, env).stdout)
    assert analyze["applies"] == "zoh"
    IH.run([exe, "export-ssp", "thesis-fig29", "--quiet", "--out", work / "fig29.ssp"], work, env)
    assert (work / "fig29.ssp").is_file()
    again = IH.run([exe, "run", "thesis-fig19", "--no-plots", "--quiet", "--set", "experiment.stop_time=1"], work, env)
    assert "building the FMUs" not in again.stderr                     # the cached build is reused
    site_after = sorted(str(p.relative_to(installed["site"])) for p in installed["site"].rglob("*")
                        if "__pycache__" not in p.parts)
    assert site_after == site_before                                   # nothing written into site-packages


def test_python_api_from_the_wheel(installed):
    code = (
        "import sys, scara_cosim\n"
        "sc = scara_cosim.load_scenario('thesis-fig25', {'controller.lambda': 10})\n"
        "assert sc.controller['lambda'] == 10.0 and sc.name == 'thesis-fig25'\n"
        "try:\n"
        "    scara_cosim.load_scenario(None, {'controller.alpha': 2})\n"
        "except scara_cosim.ScenarioError as exc:\n"
        "    print('refused:', exc)\n"
        "from scara_cosim.cli import main\n"
        "assert main(['run', '--quiet', '--no-plots', '--set', 'experiment.stop_time=0.5', '--out', 'api-run']) == 0\n"
        "res = scara_cosim.simulate(overrides={'experiment.stop_time': 0.5})\n"
        "print('simulate:', res.outcome, len(res.data['time']), res.units['tau1'])\n"
        "print('analyze:', scara_cosim.analyze(lam=5, ts=0.05)['models']['zoh']['prediction'])\n"
        f"src = {tuple(str(ROOT / d) + os.sep for d in ('orchestrator', 'plant', 'controller'))!r}\n"
        "mine = [m for m, mod in sys.modules.items() if (getattr(mod, '__file__', None) or '').startswith(src)]\n"
        "print('from the source tree:', mine)\n"
        "print('package at', scara_cosim.__file__)\n")
    p = IH.run([installed["bin"] / "python", "-c", code], installed["work"], installed["env"])
    assert "refused: controller.alpha = 2 is outside (0, 2)" in p.stdout
    assert "simulate: converged 51 N.m" in p.stdout and "analyze: converged" in p.stdout
    assert "from the source tree: []" in p.stdout
    assert f"package at {installed['site'] / 'scara_cosim' / '__init__.py'}" in p.stdout


def test_type_checkers_see_the_api_types(installed, tmp_path):
    """The wheel ships py.typed: mypy --strict on a user's file sees the API's own types (not Any), and
    finds the package in the fresh venv's site-packages (the wheel), not in the source tree."""
    assert (installed["site"] / "scara_cosim" / "py.typed").is_file()
    user = tmp_path / "user.py"
    user.write_text("import scara_cosim\n"
                    "sc = scara_cosim.load_scenario('thesis-fig25', {'controller.lambda': 10})\n"
                    "reveal_type(sc)\n"
                    "reveal_type(scara_cosim.load_scenario)\n"
                    "ts: float = sc.Ts\n")
    env = {k: v for k, v in installed["env"].items() if k != "MYPYPATH"}
    p = subprocess.run([sys.executable, "-m", "mypy", "--strict", "--no-incremental",
                        "--python-executable", str(installed["bin"] / "python"), str(user)],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert 'Revealed type is "scara_cosim.system.scenario.Scenario"' in p.stdout
    assert "def (name_or_path:" in p.stdout and "-> scara_cosim.system.scenario.Scenario" in p.stdout
