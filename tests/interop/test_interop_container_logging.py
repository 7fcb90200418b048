"""The closed-loop FMU with logging on: a nested FMU's messages reach the host, which survives.

fmpy 0.3.32's container hands a nested FMI 2.0 FMU a callback table that lives on its stack only
during fmi2Instantiate; pythonfmu keeps the pointer and calls it when it logs, and the host died with
SIGSEGV (exit 139) at the first message (orchestrator/interop/container.py says why).  export-fmu
nests the FMI 3.0 FMUs, whose logger is passed by value.  Each host runs in a child process, so a
crash is an exit code here, not the end of the test run: fmpy.simulate_fmu(debug_logging=True) and
a plain C host (tests/interop/c_one_fmu3.c, which instantiates with loggingOn = true).
"""
from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from interop_helpers import extract, gcc, ours, system
from scara_cosim import cli
from scara_cosim.fmutools import build, build_fmi3, native_host
from scara_cosim.interop import container
from scara_cosim.system import scenario
from scara_cosim.system.arm import COLUMNS

HERE = Path(__file__).resolve().parent
TOL = 1e-9
DELAY = "controller.computation_delay=true"
PHI_WARNING = "controller.phi = 0.005 is not > controller.gamma = 0.01: the thesis requires phi > gamma"
FMI3_WARNING, FMI3_ERROR = 1, 3                 # fmi3Warning, fmi3Error


def _export(fmu_dir: Path, where: Path, name, sets):
    sc = scenario.load(name, sets)
    return sc, container.export(system(sc, fmu_dir), where / "ScaraClosedLoop.fmu")


def _python_host(path: Path, stop: float, interval: float):
    """(exit code, [(status, message)], last line) of tests/interop/log_host.py on ``path``."""
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    done = subprocess.run([sys.executable, str(HERE / "log_host.py"), str(path), repr(stop), repr(interval)],
                          capture_output=True, text=True, env=env, timeout=600)
    lines = done.stdout.splitlines()
    msgs = [(int(line.split(" ", 2)[1]), line.split(" ", 2)[2]) for line in lines if line.startswith("MSG ")]
    return done.returncode, msgs, (lines[-1] if lines else done.stderr[-2000:])


def test_fmpy_with_logging_on_gets_the_controllers_warning(fmi3_dir, fmu_dir, tmp_path):
    """--set controller.phi=0.005 (phi < gamma): the controller warns at initialisation."""
    sc, path = _export(fmi3_dir, tmp_path, "thesis-fig13", [DELAY, "controller.phi=0.005",
                                                            "experiment.stop_time=0.5"])
    code, msgs, last = _python_host(path, 0.5, sc.Ts)
    assert code == 0, last
    assert (FMI3_WARNING, PHI_WARNING) in msgs
    assert last == "DONE 51"


def test_fmpy_with_logging_on_gets_the_plants_failed_step(fmi3_dir, tmp_path):
    """thesis-fig25 in delay mode diverges; the plant logs the step it cannot integrate, and the host
    gets the failed fmi3DoStep as an error status (an exception in fmpy), not a crash."""
    _, path = _export(fmi3_dir, tmp_path, "thesis-fig25", [DELAY])
    code, msgs, last = _python_host(path, 20.0, 0.2)
    assert code == 0, last
    failed = [m for s, m in msgs if s == FMI3_ERROR and m.startswith("plant: step from t = ")]
    assert failed and "failed" in failed[0]
    assert last.startswith("FAILED fmi3DoStep failed with status 3")


def test_c_host_with_logging_on_gets_the_warning_and_the_same_rows(fmi3_dir, fmu_dir, tmp_path):
    """c_one_fmu3 (loggingOn = true, its logger prints to stderr), libpython preloaded for the nested
    pythonfmu3 FMUs: exit 0, the controller's warning printed, the rows our run's."""
    if gcc() is None:
        pytest.skip("gcc is not installed")
    exe = tmp_path / "c_one_fmu3"
    subprocess.run([gcc(), "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(HERE / "c_one_fmu3.c"), "-ldl"],
                   check=True, capture_output=True, text=True)
    sc, path = _export(fmi3_dir, tmp_path, "thesis-fig13", [DELAY, "controller.phi=0.005",
                                                            "experiment.stop_time=1.0"])
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = ("q1", "q2", "tau1", "tau2", "s1")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["LD_PRELOAD"] = str(native_host.find_libpython().path)
    done = subprocess.run([str(exe), str(extract(path, tmp_path / "x")), "container_fmu", md.guid, "100", "0.01"]
                          + [str(vr[n]) for n in names], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert f"[{FMI3_WARNING} " in done.stderr and PHI_WARNING in done.stderr
    rows = np.array([[float(x) for x in line.split()] for line in done.stdout.splitlines()])
    ref = ours(fmu_dir, sc, "gauss-seidel")[:, [0] + [COLUMNS.index(n) for n in names]]
    assert rows.shape == ref.shape == (101, 6)
    assert float(np.abs(rows - ref).max()) <= TOL


def test_nested_fmi3_container_equals_our_run_over_20_s(fmi3_dir, fmu_dir, tmp_path):
    """The default nesting keeps the container's numbers: fmpy.simulate_fmu vs our run (FMI 2.0 FMUs)."""
    sc, path = _export(fmi3_dir, tmp_path, "thesis-fig13", [DELAY, "controller.lambda=7.5"])
    res = fmpy.simulate_fmu(str(path), stop_time=20.0, output_interval=sc.Ts)
    ref = ours(fmu_dir, sc, "gauss-seidel")
    assert len(res) == len(ref) == 2001
    d = max(float(np.abs(res[n] - ref[:, COLUMNS.index(n)]).max())
            for n in container.EXPOSED["plant"] + container.EXPOSED["controller"])
    print(f"container of FMI 3.0 FMUs vs our run, 20 s: max |diff| = {d:.3g}")
    assert d <= TOL and float(np.abs(res["time"] - ref[:, 0]).max()) == 0.0


def test_nesting_warnings_name_fmi2_only(fmi3_dir, fmu_dir):
    sc = scenario.load("thesis-fig13")
    assert container.nesting_warnings(system(sc, fmi3_dir)) == []
    (line,) = container.nesting_warnings(system(sc, fmu_dir))
    assert line.startswith("DsmcController, ScaraPlant are FMI 2.0 FMUs: ") and "logging on" in line


# -- the command -----------------------------------------------------------------

def _nested_versions(path: Path):
    with zipfile.ZipFile(path) as zf:
        return {m: ET.fromstring(zf.read(f"resources/{m}/modelDescription.xml")).get("fmiVersion")
                for m in ("ScaraPlant", "DsmcController")}


def test_cli_nests_fmi3_by_default(fmi3_dir, monkeypatch, tmp_path, capsys):
    """Without --fmus the FMI 3.0 FMUs of the default folder are used (built when missing)."""
    default = tmp_path / "cache" / "fmi3"
    monkeypatch.setattr(build_fmi3, "default_out", lambda: default)
    out = tmp_path / "CL.fmu"
    assert cli.main(["export-fmu", "--set", DELAY, "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "building the FMI 3.0 FMUs" in captured.err and "warning" not in captured.err
    assert _nested_versions(out) == {"ScaraPlant": "3.0", "DsmcController": "3.0"}
    assert sorted(p.name for p in default.iterdir()) == sorted(f"{m}.fmu" for m in build.MODELS)
    assert not build_fmi3.needs_build(default)


def test_cli_with_fmi2_fmus_nests_them_and_warns(fmu_dir, tmp_path, capsys):
    out = tmp_path / "CL2.fmu"
    assert cli.main(["export-fmu", "--set", DELAY, "--fmus", str(fmu_dir), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning: DsmcController, ScaraPlant are FMI 2.0 FMUs: " in err
    assert _nested_versions(out) == {"ScaraPlant": "2.0", "DsmcController": "2.0"}


def test_cli_without_pythonfmu3_is_one_line_and_writes_nothing(monkeypatch, tmp_path, capsys):
    import builtins
    real = builtins.__import__

    def no_pythonfmu3(name, *args, **kwargs):
        if name.split(".")[0] == "pythonfmu3":
            raise ImportError(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(build_fmi3, "default_out", lambda: tmp_path / "cache" / "fmi3")
    monkeypatch.setattr(builtins, "__import__", no_pythonfmu3)
    code = cli.main(["export-fmu", "--set", DELAY, "--out", str(tmp_path / "x.fmu")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1
    assert "pythonfmu3, which is not installed: pip install 'scara-cosim[fmi3]'" in lines[0]
    assert "or nest FMI 2.0 FMUs with --fmus DIR" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == []
