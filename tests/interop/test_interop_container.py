"""The closed loop as one FMU (``export-fmu``: fmpy 0.3.32's container FMU holding both FMUs).

fmpy.simulate_fmu of the container equals our run of the same scenario to 1e-9
(delay mode: the container's master is Jacobi-style); with the zero-delay
controller its arm follows our Jacobi run.  Its parameters carry the scenario's
values and take a host's start values; a plain C host runs it with
``--standalone-host`` FMUs inside.
"""
from __future__ import annotations

import json
import os
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from interop_helpers import extract, gcc, load, ours, system
from scara_cosim import cli
from scara_cosim.fmutools import build, native_host
from scara_cosim.interop import container
from scara_cosim.system import scenario
from scara_cosim.system.arm import COLUMNS

TOL = 1e-9
HERE = Path(__file__).resolve().parent
SETS = ["controller.computation_delay=true", "controller.lambda=7.5"]
OUTPUTS = container.EXPOSED["plant"] + container.EXPOSED["controller"]


def _simulate(path: Path, sc, **kw):
    h = sc.Ts / sc.experiment["plant_substeps"]
    return fmpy.simulate_fmu(str(path), stop_time=sc.experiment["stop_time"], output_interval=h, **kw)


def _diff(res, ref, names=OUTPUTS):
    assert len(res) == len(ref)
    worst = (float(np.abs(res["time"] - ref[:, 0]).max()), "time")
    for name in names:
        worst = max(worst, (float(np.abs(res[name] - ref[:, COLUMNS.index(name)]).max()), name))
    return worst


@pytest.fixture(scope="module")
def closed_loop(fmu_dir, tmp_path_factory):
    sc = scenario.load("thesis-fig13", SETS)
    path = container.export(system(sc, fmu_dir), tmp_path_factory.mktemp("container") / "ScaraClosedLoop.fmu")
    return sc, path


def test_container_equals_our_run_over_20_s(closed_loop, fmu_dir):
    sc, path = closed_loop
    res = _simulate(path, sc)
    ref = ours(fmu_dir, sc, "gauss-seidel")
    assert len(ref) == 2001
    d, where = _diff(res, ref)
    print(f"container (fmpy.simulate_fmu) vs our run, 20 s: max |diff| = {d:.3g} ({where})")
    assert d <= TOL, (d, where)
    assert np.abs(res["tau1"]).max() > 1e3


def test_validation_and_model_description(closed_loop):
    sc, path = closed_loop
    assert validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path), validate=True)
    assert md.fmiVersion == "3.0" and md.modelName == "ScaraClosedLoop"
    assert float(md.coSimulation.fixedInternalStepSize) == sc.Ts == 0.01
    assert float(md.defaultExperiment.stopTime) == 20.0
    v = {x.name: x for x in md.modelVariables}
    assert md.modelVariables[0].name == "time" and md.modelVariables[0].valueReference == 0
    assert [u.variable.name for u in md.outputs] == list(OUTPUTS)
    for comp, values in (("plant", sc.plant), ("controller", sc.controller)):
        for name, value in values.items():
            p = v[f"{comp}.{name}"]
            assert p.causality == "parameter"
            assert (p.start == ("true" if value else "false")) if isinstance(value, bool) else \
                float(p.start) == value
    assert v["controller.lambda"].start == "7.5" and v["controller.computation_delay"].start == "true"
    assert v["tau1"].unit == "N.m" and v["q1"].unit == "rad"


def test_archive_holds_both_fmus_and_six_connections_torque_first(closed_loop, fmu_dir):
    _, path = closed_loop
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
        cfg = json.loads(zf.read("resources/container.json"))
        for model in ("ScaraPlant", "DsmcController"):     # the two-FMU closed loop
            nested = zipfile.ZipFile(fmu_dir / f"{model}.fmu")
            for n in nested.namelist():
                assert zf.read(f"resources/{model}/{n}") == nested.read(n), n
    assert "Container.zip" not in names and "binaries/x86_64-linux/container_fmu.so" in names
    comps = [c["name"] for c in cfg["components"]]
    got = [(comps[c["srcComponent"]], comps[c["dstComponent"]], len(c["srcValueReferences"]))
           for c in cfg["connections"]]
    assert got == [("controller", "plant", 1)] * 2 + [("plant", "controller", 1)] * 4
    assert cfg["fixedStepSize"] == 0.01 and cfg["parallelDoStep"] is False


def test_a_hosts_start_value_reaches_the_nested_fmu(closed_loop, fmu_dir):
    sc, path = closed_loop
    short = scenario.resolve({**sc.as_dict(), "experiment": {**sc.experiment, "stop_time": 3.0}})
    res = _simulate(path, short, start_values={"controller.lambda": 5.0, "plant.M2": 0.6})
    other = load(["controller.computation_delay=true", "plant.M2=0.6"], stop_time=3.0)
    assert _diff(res, ours(fmu_dir, other, "gauss-seidel"))[0] <= TOL
    assert _diff(res, ours(fmu_dir, short, "gauss-seidel"))[0] > 1e-3       # the values did change the run


def test_zero_delay_controller_runs_the_jacobi_loop(fmu_dir, tmp_path):
    sc = load([], stop_time=3.0)
    assert container.warnings_for(system(sc)) and not container.warnings_for(system(load(SETS)))
    path = container.export(system(sc, fmu_dir), tmp_path / "zero.fmu")
    res = _simulate(path, sc)
    arm = container.EXPOSED["plant"]
    assert _diff(res, ours(fmu_dir, sc, "jacobi"), arm)[0] <= TOL
    assert _diff(res, ours(fmu_dir, sc, "gauss-seidel"), arm)[0] > 1e-3


def test_plant_substeps_make_the_fixed_step(fmu_dir, tmp_path):
    sc = load(["controller.computation_delay=true", "experiment.plant_substeps=4"], stop_time=2.0)
    path = container.export(system(sc, fmu_dir), tmp_path / "sub.fmu")
    assert float(fmpy.read_model_description(str(path)).coSimulation.fixedInternalStepSize) == 0.0025
    res = _simulate(path, sc)
    assert len(res) == 801 and _diff(res, ours(fmu_dir, sc, "gauss-seidel"))[0] <= TOL


def test_export_is_deterministic(closed_loop, fmu_dir, tmp_path):
    sc, path = closed_loop
    again = container.export(system(sc, fmu_dir), tmp_path / "again.fmu")
    assert again.read_bytes() == path.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again.fmu"]


def test_c_host_runs_it_with_standalone_fmus_inside(fmu_dir, tmp_path):
    """A host that is not Python: nested --standalone-host FMUs load without LD_PRELOAD."""
    if gcc() is None:
        pytest.skip("gcc is not installed")
    exe = tmp_path / "c_one_fmu3"
    subprocess.run([gcc(), "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(HERE / "c_one_fmu3.c"), "-ldl"],
                   check=True, capture_output=True, text=True)
    standalone = tmp_path / "standalone"
    build.build_all(standalone, postprocess=native_host.make_standalone)
    sc = load(SETS, stop_time=3.0)
    path = container.export(system(sc, standalone), tmp_path / "cl.fmu")
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = ("q1", "q2", "tau1", "tau2", "s1")
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}
    done = subprocess.run([str(exe), str(extract(path, tmp_path / "x")), "container_fmu", md.guid, "300", "0.01"]
                          + [str(vr[n]) for n in names], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = np.array([[float(x) for x in line.split()] for line in done.stdout.splitlines()])
    ref = ours(fmu_dir, sc, "gauss-seidel")[:, [0] + [COLUMNS.index(n) for n in names]]
    assert rows.shape == ref.shape
    assert float(np.abs(rows - ref).max()) <= TOL


# -- the command -----------------------------------------------------------------

def test_cli_writes_it(fmu_dir, tmp_path, capsys):
    out = tmp_path / "CL.fmu"
    code = cli.main(["export-fmu", "thesis-fig19", "--set", "controller.computation_delay=true",
                     "--fmus", str(fmu_dir), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0 and f"wrote {out}" in captured.out
    # FMI 2.0 FMUs nested: only the logging warning (test_interop_container_logging.py)
    assert [w for w in captured.err.splitlines() if "warning" in w and "are FMI 2.0 FMUs" not in w] == []
    md = fmpy.read_model_description(str(out))
    assert float(md.coSimulation.fixedInternalStepSize) == 0.05
    assert {v.name: v.start for v in md.modelVariables}["controller.Ts"] == "0.05"


def test_cli_warns_for_the_zero_delay_controller(fmu_dir, tmp_path, capsys):
    assert cli.main(["export-fmu", "--fmus", str(fmu_dir), "--out", str(tmp_path / "z.fmu")]) == 0
    assert "warning: controller.computation_delay = false" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--out", "{tmp}/x.zip"], "--out {tmp}/x.zip: the closed-loop FMU must be a file ending in .fmu"),
    (["--out", "{tmp}/missing/x.fmu"], "the folder {tmp}/missing does not exist"),
    (["--set", "controller.alpha=3", "--out", "{tmp}/x.fmu"], "controller.alpha = 3 is outside (0, 2)"),
    (["--fmus", "{tmp}/none", "--out", "{tmp}/x.fmu"], "FMU {tmp}/none/ScaraPlant.fmu does not exist"),
])
def test_cli_bad_input_is_one_line_exit_2_and_writes_nothing(args, message, fmu_dir, tmp_path, capsys):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if "--fmus" not in args:
        args += ["--fmus", str(fmu_dir)]
    code = cli.main(["export-fmu"] + args)
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and lines[-1].startswith("scara-cosim export-fmu: error: ")
    assert message.replace("{tmp}", str(tmp_path)) in lines[-1]
    assert list(tmp_path.iterdir()) == []


def test_cli_help_explains(capsys):
    with pytest.raises(SystemExit):
        cli.main(["export-fmu", "--help"])
    text = capsys.readouterr().out
    for phrase in ("FMI 3.0", "container", "Jacobi", "--standalone-host", "simulate_fmu", "computation_delay"):
        assert phrase in text, phrase


def test_a_fractional_delay_runs_in_the_container_on_the_finer_grid(fmu_dir, tmp_path):
    """Issue 15: with 0 < d < 1 the container's fixed step is Ts / M (ssp.fixed_substeps: d M whole), so
    t_k + d Ts is a communication point; it then equals our run with plant_substeps = M."""
    from scara_cosim.interop import ssp

    sc = load(["controller.delay_fraction=0.3", "controller.law=2"], stop_time=2.0)
    path = container.export(system(sc, fmu_dir), tmp_path / "frac.fmu")
    md = fmpy.read_model_description(str(path))
    assert float(md.coSimulation.fixedInternalStepSize) == sc.Ts / 10
    assert container.warnings_for(system(sc)) == []
    res = fmpy.simulate_fmu(str(path), stop_time=2.0, output_interval=sc.Ts / 10)
    d, where = _diff(res, ours(fmu_dir, ssp.fixed_step_system(system(sc)), "gauss-seidel"))
    print(f"container, d = 0.3: vs our run with plant_substeps = 10: max |diff| = {d:.3g} ({where})")
    assert d <= TOL, (d, where)


def test_a_disturbed_scenario_holds_the_disturbance_fmu_and_equals_our_run(fmu_dir, tmp_path):
    """robust-step-disturbance (steps of 10, 5 N.m from t = 10 s) in delay mode: three nested FMUs,
    the disturbance's d1, d2 drive the plant's tau_dist1, tau_dist2; equal to our run over 12 s."""
    sc = scenario.load("robust-step-disturbance", ["controller.computation_delay=true", "experiment.stop_time=12.0"])
    path = container.export(system(sc, fmu_dir), tmp_path / "disturbed.fmu")
    assert validate_fmu(str(path)) == []
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
        config = json.loads(zf.read("resources/container.json"))
    assert any(n.startswith("resources/TorqueDisturbance/") for n in names)
    v = {x.name: x for x in fmpy.read_model_description(str(path)).modelVariables}
    assert float(v["disturbance.amplitude1"].start) == 10.0 and int(v["disturbance.kind"].start) == 1
    assert "d1" in v and v["d1"].causality == "output"
    assert len(config["connections"]) == 8
    res = _simulate(path, sc)
    ref = ours(fmu_dir, sc, "gauss-seidel")
    d, where = _diff(res, ref, OUTPUTS + ("d1", "d2"))
    assert d <= TOL, (d, where)
    # the step acts: before t_start the disturbance is 0, after it (10, 5) N.m reach the plant
    t = res["time"]
    assert np.all(res["d1"][t < 9.99] == 0.0) and np.all(res["d1"][t > 10.01] == 10.0)
    assert np.all(res["d2"][t > 10.01] == 5.0)
    # and it moves the arm: the same scenario with kind = none differs after t_start only
    calm_sc = scenario.load("robust-step-disturbance", ["controller.computation_delay=true",
                                                        "experiment.stop_time=12.0", "disturbance.kind=0"])
    calm = container.export(system(calm_sc, fmu_dir), tmp_path / "calm.fmu")
    res0 = _simulate(calm, sc)
    gap = np.abs(res["q1"] - res0["q1"])
    assert gap[t < 10.0].max() <= TOL and gap[t > 11.0].max() > 1e-6
    # review finding: the instantiation token now depends on the disturbance's values too
    tokens = [fmpy.read_model_description(str(p)).instantiationToken for p in (path, calm)]
    assert tokens[0] != tokens[1]
