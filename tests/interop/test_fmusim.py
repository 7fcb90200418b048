"""Our FMUs in fmusim, the Reference FMUs' simulator (the strictest common FMI importer at hand).

* the Model Exchange plant under fmusim's CVODE equals the Co-Simulation plant run by fmpy within
  1e-6 rad at every output point, and the initial event iteration ends after one call;
* the Co-Simulation plant (FMI 2.0 and 3.0) in fmusim equals fmpy's run of the same FMU bit for bit
  (up to fmusim's %.16g printing) in every output; the controller alone runs 2 s at its Ts with no
  refused step and equals fmpy's run the same way; a communication step that crosses a sample
  instant is refused (the check can see a refusal);
* the fixture: where it looks for build.sh, the variable's missing file, the build under the lock,
  a failed build naming its log;
* the closed-loop FMU (``export-fmu``) runs to the end at Ts and equals our master's run of the scenario
  (1e-9, the bound of test_interop_container.py).

fmusim comes from the ``fmusim`` fixture (conftest.py, fmusim_host.py: ``SCARA_COSIM_FMUSIM`` or the shared
tools' build.sh); without it these tests skip, saying why.  Inputs are constant start values: fmusim does
not restart CVODE after an input jump.
"""
from __future__ import annotations

import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest

import fmusim_host
from interop_helpers import load, ours
from scara_cosim import cli
from scara_cosim.interop import container
from scara_cosim.system.arm import COLUMNS

STOP, DT = 2.0, 0.01
GRID = np.arange(201) * DT
# gravity, viscous friction, an initial angle and constant torques: the arm moves (q1 by about 1 rad)
START = {"b1": 0.3, "b2": 0.2, "grav": 9.81, "q1_0": 0.2, "q2_0": -0.4, "tau1": 5.0, "tau2": -2.0}
CLOSED_LOOP = ["controller.computation_delay=true", "controller.lambda=7.5"]     # as test_interop_container
TOL_CONTAINER = 1e-9


@pytest.fixture(params=["2", "3"], ids=["fmi2", "fmi3"])
def cs_dir(request, fmu_dir, fmi3_dir) -> Path:
    """The Co-Simulation FMUs of one FMI version."""
    return fmu_dir if request.param == "2" else fmi3_dir


def _starts(values) -> list:
    return [a for name, v in values.items() for a in ("--start-value", name, repr(float(v)))]


def _cs_args(interval: float, starts=None) -> list:
    return ["--interface-type", "cs", "--stop-time", repr(STOP), "--output-interval", repr(interval)] + \
        _starts(starts or {})


def _printed(values) -> np.ndarray:
    """``values`` as fmusim writes them (%.16g, which need not round-trip a double) and reads back."""
    return np.array([float(f"{float(v):.16g}") for v in values])


def _assert_equal_to_fmpy(got, ref, names):
    """Bit for bit, up to fmusim's printing: every value equals fmpy's printed with %.16g."""
    assert len(got["time"]) == len(ref) and np.array_equal(got["time"], _printed(ref["time"]))
    for name in names:
        assert np.array_equal(got[name], _printed(ref[name])), (name, float(np.abs(got[name] - ref[name]).max()))


def test_model_exchange_plant_under_cvode_equals_the_cosimulation_plant(fmusim, me_dir, fmu_dir, tmp_path):
    """CVODE at rtol 1e-10 against our adaptive Co-Simulation plant: the same trajectory within 1e-6 rad (the
    difference measured is about 1e-8). A plant whose event iteration never ended would not get past t = 0."""
    run = fmusim.run(me_dir / "ScaraPlant.fmu", ["--interface-type", "me", "--solver", "cvode", "--tolerance",
                                                 "1e-10", "--stop-time", repr(STOP), "--output-interval", repr(DT)]
                     + _starts(START), tmp_path / "me.csv")
    assert run.refused() == []
    updates = [c for c in run.calls if c.startswith("fmi3UpdateDiscreteStates(")]
    assert len(updates) == 1 and "discreteStatesNeedUpdate=0" in updates[0]   # no events: the initial one
    got = run.table()
    ref = fmpy.simulate_fmu(str(fmu_dir / "ScaraPlant.fmu"), stop_time=STOP, output_interval=DT,
                            start_values=START, output=["q1", "q2"])
    assert np.allclose(got["time"], GRID, rtol=0, atol=1e-12) and np.allclose(ref["time"], GRID, rtol=0, atol=1e-12)
    worst = max(float(np.abs(got[q] - ref[q]).max()) for q in ("q1", "q2"))
    print(f"fmusim CVODE (ME) vs the Co-Simulation plant (fmpy), 2 s: max |dq| = {worst:.3g} rad")
    assert worst <= 1e-6
    assert abs(ref["q1"][-1] - START["q1_0"]) > 0.5 and abs(ref["q2"][-1] - START["q2_0"]) > 0.5   # it moves


def test_cosimulation_plant_equals_fmpys_run(fmusim, cs_dir, tmp_path):
    plant = cs_dir / "ScaraPlant.fmu"
    run = fmusim.run(plant, _cs_args(DT, START), tmp_path / "plant.csv")
    assert run.refused() == []
    got = run.table()
    names = [n for n in got if n != "time"]
    assert {"q1", "q2", "qd1", "qd2", "E_total", "n_deriv"} <= set(names)
    ref = fmpy.simulate_fmu(str(plant), stop_time=STOP, output_interval=DT, start_values=START, output=names)
    _assert_equal_to_fmpy(got, ref, names)
    assert abs(got["q1"][-1] - START["q1_0"]) > 0.5


def test_controller_runs_at_its_sampling_period_without_a_refused_step(fmusim, cs_dir, tmp_path):
    ctrl = cs_dir / "DsmcController.fmu"
    ts = float({v.name: v.start for v in fmpy.read_model_description(str(ctrl)).modelVariables}["Ts"])
    run = fmusim.run(ctrl, _cs_args(ts), tmp_path / "ctrl.csv")
    assert run.refused() == []
    assert sum(1 for c in run.calls if "DoStep(" in c) == round(STOP / ts)
    got = run.table()
    assert got["time"][-1] == pytest.approx(STOP, abs=1e-12)
    names = [n for n in got if n != "time"]
    ref = fmpy.simulate_fmu(str(ctrl), stop_time=STOP, output_interval=ts, output=names)
    _assert_equal_to_fmpy(got, ref, names)
    assert np.abs(got["tau1"]).max() > 1.0          # the law acts on the zero state's error


def test_a_step_across_a_sample_instant_is_refused(fmusim, cs_dir, tmp_path):
    """The check above can fail: an output interval of 1.5 Ts crosses the first sample instant, the
    controller answers Discard (its message says why) and fmusim stops at t = 0."""
    ctrl = cs_dir / "DsmcController.fmu"
    run = fmusim.run(ctrl, _cs_args(0.015) + ["--logging-on"], tmp_path / "ctrl.csv", check=False)
    refused = run.refused()
    assert len(refused) == 1 and "DoStep(currentCommunicationPoint=0, communicationStepSize=0.015" in refused[0]
    assert refused[0].endswith("-> Discard")
    assert "crosses the sample instant 0.01 s without landing on it" in run.output
    assert float(run.table()["time"].max()) == 0.0


def test_closed_loop_fmu_runs_to_the_end_and_equals_our_master(fmusim, fmi3_dir, tmp_path):
    """``export-fmu`` (the FMI 3.0 FMUs nested, its default) in fmusim at Ts: every output equals our
    master's Gauss-Seidel run of the scenario on the same FMUs (the container's loop with a delayed
    controller is ours)."""
    out = tmp_path / "ScaraClosedLoop.fmu"
    sets = CLOSED_LOOP + [f"experiment.stop_time={STOP!r}"]
    assert cli.main(["export-fmu", "thesis-fig13", "--fmus", str(fmi3_dir), "--out", str(out), "--quiet"]
                    + [a for s in sets for a in ("--set", s)]) == 0
    sc = load(CLOSED_LOOP, stop_time=STOP)
    run = fmusim.run(out, _cs_args(sc.Ts), tmp_path / "cl.csv")
    assert run.refused() == []
    got = run.table()
    ref = ours(fmi3_dir, sc, "gauss-seidel")
    assert len(got["time"]) == len(ref) == 201 and got["time"][-1] == pytest.approx(STOP, abs=1e-12)
    names = container.EXPOSED["plant"] + container.EXPOSED["controller"]
    worst = max((float(np.abs(got[n] - ref[:, COLUMNS.index(n)]).max()), n) for n in ("time",) + names)
    print(f"closed-loop FMU in fmusim vs our master, 2 s: max |diff| = {worst[0]:.3g} ({worst[1]})")
    assert worst[0] <= TOL_CONTAINER, worst
    assert np.abs(got["tau1"]).max() > 1e3 and abs(got["q1"][-1]) > 0.1


# -- how the fixture finds and builds fmusim (fmusim_host.py; no fmusim needed) -------------------------

def test_build_sh_is_looked_for_beside_the_checkout_and_beside_its_main_checkout(tmp_path):
    main, wt = tmp_path / "main", tmp_path / "trees" / "wt"
    (main / ".git" / "worktrees" / "wt").mkdir(parents=True)
    (main / ".git" / "worktrees" / "wt" / "commondir").write_text("../..\n")
    wt.mkdir(parents=True)
    (wt / ".git").write_text(f"gitdir: {main / '.git' / 'worktrees' / 'wt'}\n")
    assert fmusim_host.candidates(wt) == [tmp_path / "trees" / fmusim_host.TOOL, tmp_path / fmusim_host.TOOL]
    assert fmusim_host.candidates(main) == [tmp_path / fmusim_host.TOOL]


def test_build_sh_is_looked_for_beside_the_repository_a_clone_was_made_from(tmp_path):
    """A fresh clone (as CI makes) of a repository on this machine looks beside that repository too; a
    clone of a remote repository does not."""
    for url, want in (("/work/x/main", [Path("/work/x/shared/tools/fmusim/build.sh")]),
                      ("file:///work/x/main/.git", [Path("/work/x/shared/tools/fmusim/build.sh")]),
                      ("../../main", [tmp_path / fmusim_host.TOOL]),
                      ("https://github.com/x/scara-cosim.git", []), ("git@github.com:x/scara-cosim.git", [])):
        clone = tmp_path / "ci" / "clone"
        (clone / ".git").mkdir(parents=True, exist_ok=True)
        (clone / ".git" / "config").write_text(f'[core]\n\tbare = false\n[remote "origin"]\n\turl = {url}\n'
                                               f'\tfetch = +refs/heads/*:refs/remotes/origin/*\n')
        assert fmusim_host.candidates(clone) == [tmp_path / "ci" / fmusim_host.TOOL] + want, url


def test_the_variable_names_a_missing_file(monkeypatch, tmp_path):
    monkeypatch.setenv(fmusim_host.ENV, str(tmp_path / "none"))
    with pytest.raises(fmusim_host.Unavailable) as err:
        fmusim_host.find()
    assert str(err.value) == f"SCARA_COSIM_FMUSIM={tmp_path / 'none'}: no such file (give the fmusim binary or " \
                             f"its build.sh)"


def test_the_variable_gives_a_build_script_run_under_the_lock(monkeypatch, tmp_path):
    """The script runs while the build lock is held: its own non-blocking attempt at the lock fails."""
    cache, exe = tmp_path / "cache", tmp_path / "fmusim"
    exe.write_text("#!/bin/sh\n")
    exe.chmod(0o755)
    script = tmp_path / "build.sh"
    lock = cache / "fmusim-build.lock"
    probe = f"import fcntl; fcntl.flock(open({str(lock)!r}, 'a'), fcntl.LOCK_EX | fcntl.LOCK_NB)"
    script.write_text(f"if {sys.executable} -c \"{probe}\" 2>/dev/null; then\n"
                      f"  echo 'not under the lock' >&2; exit 1\nfi\necho building >&2\necho {exe}\n")
    monkeypatch.setenv(fmusim_host.ENV, str(script))
    monkeypatch.setattr(fmusim_host, "CACHE", cache)
    found = fmusim_host.find()
    assert found.binary == exe and found.libpython.is_file()
    assert (cache / "fmusim-build.log").read_text() == f"building\n{exe}\n"


def test_a_failed_build_names_its_log(monkeypatch, tmp_path):
    script = tmp_path / "build.sh"
    script.write_text("echo 'apt-get: command not found' >&2\nexit 127\n")
    monkeypatch.setattr(fmusim_host, "CACHE", tmp_path)
    with pytest.raises(fmusim_host.Unavailable) as err:
        fmusim_host.build(script)
    assert str(err.value) == f"fmusim could not be built: bash {script} exited 127; its output is in " \
                             f"{tmp_path / 'fmusim-build.log'} (last line: apt-get: command not found)"
