"""The FMI 3.0 versions of both FMUs (``build --fmi-version 3``, pythonfmu3).

* fmpy's validation is clean; the variables (names, causalities, value references,
  units, descriptions, start values) are the FMI 2.0 FMUs', plus the independent
  variable ``time`` that FMI 3.0 requires;
* our master runs them (fmpy FMU3Slave, detected from the model description) and gets
  the FMI 2.0 trajectories bit for bit (asserted to 1e-12) in every setup of every
  shipped scenario, delay mode, Jacobi and plant substeps included; the same status
  codes and messages for bad input; fmpy.simulate_fmu of the plant alone;
* a plain C host (tests/interop/c_host3.c: dlopen, fmi3* functions) runs them with
  libpython preloaded, and ``--standalone-host`` FMI 3.0 FMUs without it.
"""
from __future__ import annotations

import os
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu
from fmu_lifetime import Watch, abandon, keep_alive

from interop_helpers import collect, extract, gcc, system
from scara_cosim import cli, engines
from scara_cosim.cosim import setups
from scara_cosim.cosim.master import Master
from scara_cosim.fmutools import build, build_fmi3, native_host
from scara_cosim.system import scenario
from scara_cosim.system.arm import COLUMNS

TOL = 1e-12
HERE = Path(__file__).resolve().parent
SCENARIOS = ("thesis-fig13", "thesis-fig19", "thesis-fig25", "thesis-fig29", "thesis-fig35")
N_STEPS = 300
PLANT_REC = ("q1", "q2", "qd1", "qd2", "qdd1", "qdd2", "E_total", "x_tip")
CTRL_REC = ("tau1", "tau2", "s1", "s2", "e1", "e2", "q1_d")
MODIFIED = {"plant": {"M2": 0.7, "q1_0": 0.2, "b1": 0.3, "integrator": 1},
            "controller": {"lambda": 8.0, "alpha": 0.7, "M2": 0.6, "computation_delay": True}}


def _rows(fmu_dir: Path, sc):
    """(RunInfo, rows) of our master; a run stops once |q1| or |q2| exceeds 100 rad (diverged)."""
    out = []
    q1, q2 = COLUMNS.index("q1") - 1, COLUMNS.index("q2") - 1         # the row holds the columns after time

    def sink(t, row):
        out.append((t, *row))
        return abs(row[q1]) < 100.0 and abs(row[q2]) < 100.0

    s = system(sc, fmu_dir)
    with Master(s, echo=lambda line: None) as m:
        info = m.run(s, sink)
    return info, np.array(out)


@pytest.mark.parametrize("model", build.MODELS)
def test_fmpy_validation_is_clean(fmi3_dir, model):
    path = fmi3_dir / f"{model}.fmu"
    assert validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path), validate=True)
    assert md.fmiVersion == "3.0" and md.coSimulation is not None and md.modelExchange is None


@pytest.mark.parametrize("model", build.MODELS)
def test_same_variables_as_fmi2(fmi3_dir, fmu_dir, model):
    md2 = fmpy.read_model_description(str(fmu_dir / f"{model}.fmu"))
    md3 = fmpy.read_model_description(str(fmi3_dir / f"{model}.fmu"))
    kind = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}

    def start(v, t):
        if v.causality == "output" or v.start is None:
            return None
        return v.start.lower() if t == "Boolean" else float(v.start)      # the same number, e.g. 5 and 5.0

    def row(v, t):
        return (v.name, v.valueReference, v.causality, v.variability, t, v.unit, v.description, start(v, t))

    want = [row(v, kind[v.type]) for v in md2.modelVariables]
    got = [row(v, v.type) for v in md3.modelVariables if v.name != "time"]
    assert got == want
    (time,) = [v for v in md3.modelVariables if v.name == "time"]
    assert (time.causality, time.type, time.unit, time.valueReference) == ("independent", "Float64", "s",
                                                                          len(md2.modelVariables))
    assert md3.description == md2.description and md3.version == md2.version
    assert {u.name for u in md3.unitDefinitions} == {u.name for u in md2.unitDefinitions} | {"s"}
    assert [u.variable.name for u in md3.outputs] == [u.variable.name for u in md2.outputs]
    deps2 = [sorted(d.name for d in u.dependencies or []) for u in md2.outputs]
    deps3 = [sorted(d.name for d in u.dependencies or []) for u in md3.outputs]
    assert deps3 == deps2
    assert md3.coSimulation.canHandleVariableCommunicationStepSize
    if md2.defaultExperiment is not None:
        assert float(md3.defaultExperiment.stepSize) == float(md2.defaultExperiment.stepSize)


def test_runtime_code_is_the_fmi2_code(fmi3_dir, fmu_dir):
    """The same modules (import lines aside), plus the compat layer and the generated entry module."""
    for model in build.MODELS:
        with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as z2, zipfile.ZipFile(fmi3_dir / f"{model}.fmu") as z3:
            src2 = {n.split("/")[-1].rsplit("_", 1)[0]: z2.read(n).decode() for n in z2.namelist()
                    if n.startswith("resources/scara_")}
            src3 = {n.split("/")[-1].rsplit("_", 1)[0]: z3.read(n).decode() for n in z3.namelist()
                    if n.startswith("resources/scara_")}
            assert set(src3) == set(src2) | {"scara_fmi_runtime_fmi2_on_fmi3", f"scara_{model.lower()}_fmi3"}
            for name, text in src2.items():
                strip = [ln for ln in text.splitlines() if not ln.startswith(("import scara_", "from "))]
                assert [ln for ln in src3[name].splitlines() if not ln.startswith(("import scara_", "from "))] \
                    == strip, name
            assert not any(n.startswith("resources/pythonfmu/") for n in z3.namelist())
            assert any(n.startswith("resources/pythonfmu3/") for n in z3.namelist())


def test_build_is_deterministic(fmi3_dir, tmp_path):
    again = {b.model: b for b in build_fmi3.build_all(tmp_path)}
    for model in build.MODELS:
        assert again[model].path.read_bytes() == (fmi3_dir / f"{model}.fmu").read_bytes()


CASES = [(name, setup) for name in SCENARIOS for setup in setups.NAMES]


@pytest.mark.parametrize("name, setup", CASES)
def test_master_gives_fmi2_trajectories(fmi3_dir, fmu_dir, name, setup):
    sc = scenario.load(name, setups.overrides(setup) + ["experiment.stop_time=4.0"])
    i2, r2 = _rows(fmu_dir, sc)
    i3, r3 = _rows(fmi3_dir, sc)
    assert (i3.completed, i3.stop_reason, i3.t_end, i3.n_deriv) == (i2.completed, i2.stop_reason, i2.t_end,
                                                                     i2.n_deriv)
    assert r3.shape == r2.shape and len(r2) > 1
    assert float(np.abs(r3 - r2).max()) <= TOL


@pytest.mark.parametrize("sets", [["master.algorithm=jacobi"], ["experiment.plant_substeps=4"],
                                  ["controller.computation_delay=true", "master.algorithm=jacobi",
                                   "plant.fc1=0.5", "plant.q1_0=-0.3", "controller.M2=0.6"]],
                         ids=["jacobi", "substeps", "delay-jacobi-changed"])
def test_master_gives_fmi2_trajectories_other_setups(fmi3_dir, fmu_dir, sets):
    sc = scenario.load("thesis-fig13", sets + ["experiment.stop_time=3.0"])
    i2, r2 = _rows(fmu_dir, sc)
    i3, r3 = _rows(fmi3_dir, sc)
    assert i2.completed and i3.completed and i3.n_deriv == i2.n_deriv
    assert float(np.abs(r3 - r2).max()) <= TOL


def test_fmi2_and_fmi3_fmus_in_one_master(fmi3_dir, fmu_dir):
    """An FMI 3.0 plant with the FMI 2.0 controller in one process and one master."""
    sc = scenario.load("thesis-fig13", ["experiment.stop_time=2.0"])
    _, ref = _rows(fmu_dir, sc)
    mixed = engines.system_of(sc).with_fmus({"ScaraPlant": fmi3_dir / "ScaraPlant.fmu",
                                             "DsmcController": fmu_dir / "DsmcController.fmu"})
    assert [c.fmu for c in mixed.components] == [fmi3_dir / "ScaraPlant.fmu", fmu_dir / "DsmcController.fmu"]
    with Master(mixed, echo=lambda line: None) as m:
        info, rows = collect(m, mixed)
    assert info.completed and float(np.abs(rows - ref).max()) <= TOL


def _status(path: Path, calls):
    """Run ``calls`` on one FMI 3.0 instance; (the status of each call, the messages logged above OK).

    No call follows one that returned fatal (FMI 3.0 allows none): that instance is abandoned, kept
    referenced for good.  The others are not freed either (as before): each stays referenced with its
    logger callback, which the FMU keeps a pointer to (fmu_lifetime)."""
    from fmpy.fmi3 import FMU3Slave
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU3Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path)),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    msgs = []
    s.instantiate(loggingOn=True, logMessage=lambda env, st, cat, m: msgs.append((st, m.decode())))
    keep_alive(s, s.logMessage)
    watch = Watch(s)
    out = []
    for call in calls:
        if watch.fatal:
            out.append("not called")
            continue
        try:
            call(s, vr)
            out.append("ok")
        except Exception as exc:          # fmpy's FMICallException names the status
            out.append(str(exc).rsplit("(", 1)[-1].rstrip(").").strip())
    if watch.fatal:
        abandon(s)
    return out, [m for st, m in msgs if st > 0]


def _init(s, vr):
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()


@pytest.mark.parametrize("model, calls, statuses, message", [
    ("ScaraPlant", [lambda s, vr: s.setFloat64([vr["M1"]], [-1.0]), _init], ["ok", "fatal"],
     "plant.M1 = -1.0 is outside [0, inf)"),
    ("ScaraPlant", [_init, lambda s, vr: s.setFloat64([vr["tau1"]], [float("nan")])], ["ok", "fatal"],
     "plant input tau1 = nan is not finite"),
    ("ScaraPlant", [_init, lambda s, vr: s.doStep(5.0, 0.01)], ["ok", "discard"],
     "plant: doStep at t = 5.0 s, but the plant is at t = 0.0 s"),
    ("DsmcController", [_init, lambda s, vr: s.doStep(0.0, 0.015)], ["ok", "discard"],
     "crosses the sample instant 0.01 s without landing on it"),
    ("DsmcController", [lambda s, vr: s.setFloat64([vr["phi"]], [0.005]), _init], ["ok", "ok"],
     "controller.phi = 0.005 is not > controller.gamma = 0.01"),
])
def test_status_codes_are_the_fmi2_ones(fmi3_dir, model, calls, statuses, message):
    got, msgs = _status(fmi3_dir / f"{model}.fmu", calls)
    assert got == statuses
    assert any(message in m for m in msgs), msgs


def test_simulate_fmu_of_the_plant_alone(fmi3_dir, fmu_dir):
    kw = dict(stop_time=2.0, step_size=0.01, output_interval=0.01, output=["q1", "q2", "E_total", "n_deriv"],
              start_values={"qd1_0": 1.0, "tau_dist2": 0.5, "b1": 0.1})
    r2 = fmpy.simulate_fmu(str(fmu_dir / "ScaraPlant.fmu"), **kw)
    r3 = fmpy.simulate_fmu(str(fmi3_dir / "ScaraPlant.fmu"), **kw)
    assert len(r3) == len(r2) == 201
    for name in ("time", "q1", "q2", "E_total", "n_deriv"):
        assert float(np.abs(r3[name] - r2[name]).max()) <= TOL, name
    assert abs(r3["q1"][-1]) > 0.5                    # it moved


# -- a host that is not Python ----------------------------------------------------

@pytest.fixture(scope="module")
def c_host3(tmp_path_factory) -> Path:
    if gcc() is None:
        pytest.skip("gcc is not installed: the plain C FMI host cannot be compiled")
    exe = tmp_path_factory.mktemp("c_host3") / "c_host3"
    subprocess.run([gcc(), "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(HERE / "c_host3.c"), "-ldl"],
                   check=True, capture_output=True, text=True)
    return exe


def _plan(tmp: Path, fmu_dir: Path, values) -> Path:
    lines, mds = [], {}
    for comp, model in (("plant", "ScaraPlant"), ("controller", "DsmcController")):
        md = fmpy.read_model_description(str(fmu_dir / f"{model}.fmu"))
        mds[comp] = {v.name: v for v in md.modelVariables}
        where = extract(fmu_dir / f"{model}.fmu", tmp / comp)
        lines.append(f"fmu {comp} {where} {md.coSimulation.modelIdentifier} {md.guid}")
    lines.append(f"steps {N_STEPS} 0.01")
    for comp, vals in values.items():
        for name, value in vals.items():
            v = mds[comp][name]
            lines.append(f"{ {'Float64': 'real', 'Int32': 'int', 'Boolean': 'bool'}[v.type]} {comp} "
                         f"{v.valueReference} {float(value)!r}")
    for n in ("q1", "q2", "qd1", "qd2"):
        lines.append(f"p2c {mds['plant'][n].valueReference} {mds['controller'][n].valueReference}")
    for n in ("tau1", "tau2"):
        lines.append(f"c2p {mds['controller'][n].valueReference} {mds['plant'][n].valueReference}")
    lines += [f"rec plant {mds['plant'][n].valueReference}" for n in PLANT_REC]
    lines += [f"rec controller {mds['controller'][n].valueReference}" for n in CTRL_REC]
    plan = tmp / "plan.txt"
    plan.write_text("\n".join(lines) + "\n")
    return plan


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}
    env.update(extra)
    return env


def _fmi2_rows(fmu_dir: Path, values) -> np.ndarray:
    sets = [f"{c}.{k}=" + (str(v).lower() if isinstance(v, bool) else repr(v))
            for c, vals in values.items() for k, v in vals.items()]
    info, rows = _rows(fmu_dir, scenario.load(None, sets + [f"experiment.stop_time={N_STEPS * 0.01!r}"]))
    assert info.completed
    return rows[:N_STEPS, [COLUMNS.index(n) for n in ("time",) + PLANT_REC + CTRL_REC]]


def _run_c(c_host3, plan, env) -> subprocess.CompletedProcess:
    return subprocess.run([str(c_host3), str(plan)], capture_output=True, text=True, env=env, timeout=120)


def _compare(done, ref, label):
    assert done.returncode == 0, done.stderr
    rows = np.array([[float(x) for x in line.split()] for line in done.stdout.splitlines()])
    assert rows.shape == ref.shape
    d = float(np.abs(rows - ref).max())
    print(f"{label}: C host (FMI 3.0) vs our master on the FMI 2.0 FMUs, {N_STEPS} steps: max |diff| = {d:.3g}")
    assert d <= TOL and np.abs(ref[:, 1]).max() > 0.1


def test_c_host_needs_libpython(c_host3, fmi3_dir, tmp_path):
    done = _run_c(c_host3, _plan(tmp_path, fmi3_dir, {}), _env())
    assert done.returncode == 3, done.stderr
    assert "undefined symbol: _Py" in done.stderr or "undefined symbol: Py" in done.stderr


@pytest.mark.parametrize("values", [{}, MODIFIED], ids=["defaults", "modified"])
def test_c_host_with_preloaded_libpython(c_host3, fmi3_dir, fmu_dir, tmp_path, values):
    lib = native_host.find_libpython()
    done = _run_c(c_host3, _plan(tmp_path, fmi3_dir, values), _env(LD_PRELOAD=str(lib.path)))
    _compare(done, _fmi2_rows(fmu_dir, values), "LD_PRELOAD")


def test_standalone_fmi3_fmus_need_no_preload(c_host3, fmu_dir, tmp_path):
    out = tmp_path / "standalone3"
    build_fmi3.build_all(out, postprocess=native_host.make_standalone)
    with zipfile.ZipFile(out / "ScaraPlant.fmu") as zf:
        assert f"binaries/x86_64-linux/{native_host.SHIM_NAME}" in zf.namelist()
    done = _run_c(c_host3, _plan(tmp_path, out, MODIFIED), _env())
    _compare(done, _fmi2_rows(fmu_dir, MODIFIED), "standalone host")


# -- the command -----------------------------------------------------------------

def test_cli_builds_fmi3(tmp_path, capsys):
    assert cli.main(["build", "--fmi-version", "3", "--out", str(tmp_path)]) == 0
    assert "FMI 3.0" in capsys.readouterr().out
    for model in build.MODELS:
        assert fmpy.read_model_description(str(tmp_path / f"{model}.fmu")).fmiVersion == "3.0"


def test_cli_without_pythonfmu3_is_one_line(monkeypatch, tmp_path, capsys):
    import builtins
    real = builtins.__import__

    def no_pythonfmu3(name, *args, **kwargs):
        if name.split(".")[0] == "pythonfmu3":
            raise ImportError(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pythonfmu3)
    code = cli.main(["build", "--fmi-version", "3", "--out", str(tmp_path / "x")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1
    assert "pythonfmu3, which is not installed: pip install 'scara-cosim[fmi3]'" in lines[0]
    assert not (tmp_path / "x").exists()


def test_default_folder_is_fmi3_below_the_fmi2_one():
    assert build_fmi3.default_out() == build.default_out() / "fmi3"


@pytest.mark.parametrize("command", [["export-ssp", "--out", "{tmp}/s.ssp"],
                                     ["run", "--engine", "libcosim", "--out", "{tmp}/run"]],
                         ids=["export-ssp", "libcosim"])
def test_fmi2_only_tools_refuse_fmi3_fmus(fmi3_dir, tmp_path, capsys, command):
    """SSP 1.0 here, fmpy's simulate_ssp and libcosim 0.11 take FMI 2.0 FMUs: one line, nothing written."""
    if command[0] == "run":
        from scara_cosim.interop import libcosim_engine
        if libcosim_engine.available():
            pytest.skip(libcosim_engine.available())
    args = [a.replace("{tmp}", str(tmp_path)) for a in command] + ["--fmus", str(fmi3_dir)]
    code = cli.main(args + ["--set", "experiment.stop_time=0.5"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert "is an FMI 3.0 FMU" in lines[-1] and "needs the FMI 2.0 FMUs" in lines[-1]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("model", build.MODELS)
def test_bundled_python_imports_only_stdlib_and_pythonfmu3(fmi3_dir, model):
    """Like the FMI 2.0 FMUs: the standard library, the bundled pythonfmu3 and the bundled modules."""
    import ast
    import sys
    with zipfile.ZipFile(fmi3_dir / f"{model}.fmu") as zf:
        sources = {n: zf.read(n) for n in zf.namelist() if n.startswith("resources/") and n.endswith(".py")}
    bundled = {n[len("resources/"):-3] for n in sources if n.count("/") == 1}
    allowed = set(sys.stdlib_module_names) | {"pythonfmu3"} | bundled
    bad = []
    for name, text in sources.items():
        for node in ast.walk(ast.parse(text, filename=name)):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                mods = [node.module]
            else:
                continue
            bad += [f"{name}: {m}" for m in mods if m.split(".")[0] not in allowed]
    # pythonfmu3 imports numpy only for array variables (check_numpy), which these FMUs do not have
    assert [b for b in bad if not b.endswith(": numpy")] == []
