"""The master algorithm against an independent loop, against itself, and across resets (issue 6).

Every comparison reads result.csv back as written (%.17g, so a float survives
the round trip exactly) and compares every column by name.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import orch_helpers as H
from scara_cosim.cosim import direct
from scara_cosim.system.arm import COLUMNS

EXACT = 1e-12          # the bound for loops that are the same computation
TAU = [COLUMNS.index("tau1"), COLUMNS.index("tau2")]
STATE = [COLUMNS.index(n) for n in ("q1", "q2", "qd1", "qd2")]


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


INTEGRATORS = pytest.mark.parametrize("integ", [0, 1], ids=["adaptive", "euler"])
SUBSTEPS = pytest.mark.parametrize("m", [1, 4], ids=["substeps1", "substeps4"])


@INTEGRATORS
@SUBSTEPS
@pytest.mark.parametrize("delay", [False, True], ids=["nodelay", "delay"])
def test_gauss_seidel_equals_direct_loop(tmp_path, fmu_dir, integ, m, delay):
    sets = [f"plant.integrator={integ}", f"experiment.plant_substeps={m}",
            f"controller.computation_delay={str(delay).lower()}"]
    sc, got = H.run(tmp_path, fmu_dir, "gs", sets)
    want = direct.simulate_direct(sc)
    assert got.shape == (200 * m + 1, len(COLUMNS))
    H.assert_equal_to(got, want, EXACT)
    # a non-trivial run: the arm moved and a torque was applied
    assert np.max(np.abs(got[:, STATE])) > 0.1 and np.max(np.abs(got[:, TAU])) > 1.0


@INTEGRATORS
@SUBSTEPS
def test_jacobi_sample_delay(tmp_path, fmu_dir, integ, m):
    """Jacobi gives the plant each torque one sample late: with computation_delay = true both
    orderings are the same loop; with computation_delay = false Jacobi is that same delayed loop
    (docs/model.md section 5: the master adds the sample of delay the controller did not ask for)."""
    base = [f"plant.integrator={integ}", f"experiment.plant_substeps={m}"]
    _, gs0 = H.run(tmp_path, fmu_dir, "gs0", base)
    _, gs1 = H.run(tmp_path, fmu_dir, "gs1", base + ["controller.computation_delay=true"])
    _, j0 = H.run(tmp_path, fmu_dir, "j0", base + ["master.algorithm=jacobi"])
    _, j1 = H.run(tmp_path, fmu_dir, "j1", base + ["master.algorithm=jacobi", "controller.computation_delay=true"])
    H.assert_equal_to(j1, gs1, EXACT)
    H.assert_equal_to(j0, gs1, EXACT)
    H.assert_equal_to(j0, j1, EXACT)
    # ... and not the undelayed loop: the first torque differs by its whole size, the state follows
    assert H.max_diff(j0[:, TAU], gs0[:, TAU]) > 100.0
    assert H.max_diff(j0[:, STATE], gs0[:, STATE]) > 1e-3
    # the delay is exactly one sample: Jacobi's torque at sample k is Gauss-Seidel-with-delay's,
    # and at t = 0 it is the blank (zero) output
    assert np.all(j0[0, TAU] == 0.0) and np.all(gs0[0, TAU] != 0.0)


@pytest.mark.parametrize("delay", [False, True], ids=["nodelay", "delay"])
def test_substeps_same_samples_within_integrator_tolerance(tmp_path, fmu_dir, delay):
    """plant_substeps = 4 against 1, the default (adaptive) plant, at every controller instant.

    Tolerance, fixed before looking at the numbers: the plant's own rtol and atol (read
    from the scenario: the FMU's defaults), applied as |diff| <= rtol * S + atol with S the
    column's largest magnitude over the run.  The integrator keeps each step's local error
    below rtol |y| + atol per component; both runs integrate the same held-torque intervals
    and differ only in where the steps end, so each sample is within that of the exact
    sampled-data trajectory, and the converging loop does not accumulate it.  The torque
    columns use S = max(|tau1|, |tau2|): tau = J(q) a couples the joints, so an error in
    one joint's acceleration shows in both torques at the scale of the larger.
    Full 20 s run (errors would accumulate, if they did, over the whole run).
    """
    d = str(delay).lower()
    sc1, one = H.run(tmp_path, fmu_dir, "m1", [f"controller.computation_delay={d}"], stop_time=None)
    _, four = H.run(tmp_path, fmu_dir, "m4", [f"controller.computation_delay={d}",
                                              "experiment.plant_substeps=4"], stop_time=None)
    assert sc1.plant["integrator"] == 0 and sc1.experiment["stop_time"] == 20.0
    rtol, atol = sc1.plant["rtol"], sc1.plant["atol"]
    assert four.shape[0] == 4 * (one.shape[0] - 1) + 1
    at_samples = four[::4]
    assert np.array_equal(at_samples[:, 0], one[:, 0])
    _within_tolerance(at_samples, one, rtol, atol)
    # the substeps are really there: points between the samples that are not the samples
    assert not np.allclose(four[1::4, STATE], four[0:-1:4, STATE])


def _within_tolerance(a, b, rtol, atol):
    bad = []
    for i, name in enumerate(COLUMNS):
        S = np.max(np.abs(b[:, TAU])) if i in TAU else np.max(np.abs(b[:, i]))
        d = np.max(np.abs(a[:, i] - b[:, i]))
        if not d <= rtol * S + atol:
            bad.append(f"{name}: {d:.3e} > {rtol * S + atol:.3e}")
    assert not bad, "; ".join(bad)


def test_substeps_check_can_fail(tmp_path, fmu_dir):
    """The same check on the Euler plant, where 4 substeps are a different difference model
    (4 Euler steps of Ts/4), must fail: the check above is not vacuous."""
    sc1, one = H.run(tmp_path, fmu_dir, "e1", ["plant.integrator=1"])
    _, four = H.run(tmp_path, fmu_dir, "e4", ["plant.integrator=1", "experiment.plant_substeps=4"])
    with pytest.raises(AssertionError):
        _within_tolerance(four[::4], one, sc1.plant["rtol"], sc1.plant["atol"])


# -- reset: a reused Master gives what a fresh one gives, bit for bit --------------------------

def test_run_after_reset_equals_fresh_run(tmp_path, fmu_dir):
    a = H.load(None, [])
    b = H.load("thesis-fig19", ["master.algorithm=jacobi", "plant.integrator=1",
                                "controller.computation_delay=true"])
    with H.make_master(fmu_dir) as fresh:
        fresh.simulate(a, tmp_path / "fresh_a")
    with H.make_master(fmu_dir) as fresh:
        fresh.simulate(b, tmp_path / "fresh_b")
    with H.make_master(fmu_dir) as m:
        m.simulate(a, tmp_path / "r1")
        m.simulate(b, tmp_path / "r2")
        m.simulate(a, tmp_path / "r3")
        plant = m.master.inst["plant"]
        assert plant is not None and plant.alive     # the same instances were reset, not remade
    fa = (tmp_path / "fresh_a" / "result.csv").read_bytes()
    fb = (tmp_path / "fresh_b" / "result.csv").read_bytes()
    assert fa != fb
    assert (tmp_path / "r1" / "result.csv").read_bytes() == fa
    assert (tmp_path / "r2" / "result.csv").read_bytes() == fb
    assert (tmp_path / "r3" / "result.csv").read_bytes() == fa


def test_reused_master_keeps_instances(tmp_path, fmu_dir):
    """Reuse means fmi2Reset of the live instances, not new ones (the point of reuse)."""
    sc = H.load(None, [], 0.1)
    with H.make_master(fmu_dir) as m:
        m.simulate(sc, None)
        master = m.master
        plant, ctrl = master.inst["plant"], master.inst["controller"]
        m.simulate(sc, None)
        assert m.master is master and master.inst["plant"] is plant and master.inst["controller"] is ctrl


def test_run_after_fmu_error_equals_fresh_run(tmp_path, fmu_dir):
    """A run that failed in the plant (fmi2Discard at the first step) leaves the Master usable."""
    bad = H.load(None, ["plant.rtol=1e-300", "plant.atol=1e-300"])
    good = H.load(None, [])
    with H.make_master(fmu_dir) as fresh:
        fresh.simulate(good, tmp_path / "fresh")
    with H.make_master(fmu_dir) as m:
        s = m.simulate(bad, tmp_path / "bad")
        assert s["stop_reason"] == "fmu_error"
        m.simulate(good, tmp_path / "after")
    assert (tmp_path / "after" / "result.csv").read_bytes() == (tmp_path / "fresh" / "result.csv").read_bytes()


# -- FMU messages reach the instance that logged them ------------------------------------------

def test_fmu_messages_are_attributed_and_survive_other_masters(fmu_dir):
    """Regression: with fmpy's process-wide logger proxy, a plant error was labelled
    '[controller ...]', and after another Master was freed the next FMU message called a
    freed callback and killed the process.  Run in a subprocess so a crash is a failure,
    not the end of the test session."""
    code = textwrap.dedent(f"""
        import gc, sys
        from scara_cosim import engines
        from scara_cosim.system import scenario
        from scara_cosim.cosim.master import Master
        sc = scenario.load(None, ["experiment.stop_time=0.1", "plant.rtol=1e-300", "plant.atol=1e-300"])
        system = engines.Session("fmpy", {str(fmu_dir)!r}).prepare(sc)
        mk = lambda: Master(system, echo=lambda line: None)     # instantiates every component
        a = mk()
        b = mk()
        b.close(); del b; gc.collect()
        junk = [bytearray(1000) for _ in range(20000)]
        info = a.run(system, lambda t, row: True)
        print(info.stop_reason)
        print(info.message)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    reason, message = proc.stdout.strip().splitlines()[:2]
    assert reason == "fmu_error"
    assert "[plant ERROR] plant: step from t = 0.0 s" in message


# -- fmi2Fatal: the failed instance is never called again ----------------------------------------

def test_fatal_instance_is_never_called_again_and_the_master_recovers(tmp_path, fmu_dir, monkeypatch):
    """FMI 2.0 allows no call after fmi2Fatal; pythonfmu's fmi2FreeInstance after a fatal error
    releases the FMU's Python objects a second time (heap corruption, then crashes).  A
    controller parameter the FMU refuses (validation bypassed on purpose: the scenario is
    changed after it was validated) gives fmi2Fatal at exitInitializationMode."""
    from fmpy.fmi2 import FMU2Slave

    calls = []                                  # (FMU2Slave object, method)
    for name in ("terminate", "freeInstance", "reset"):
        orig = getattr(FMU2Slave, name)

        def spy(self, *a, _orig=orig, _name=name, **k):
            calls.append((self, _name))
            return _orig(self, *a, **k)
        monkeypatch.setattr(FMU2Slave, name, spy)

    good = H.load(None, [], 0.5)
    with H.make_master(fmu_dir) as fresh:
        fresh.simulate(good, tmp_path / "fresh")
    bad = H.load(None, [], 0.5)
    bad.controller["lambda"] = -5.0
    fatal, healthy = [], []
    with H.make_master(fmu_dir) as m:
        for i in range(3):                      # repeatedly: a double release would show by now
            s = m.simulate(bad, tmp_path / f"bad{i}")
            assert s["stop_reason"] == "fmu_error" and s["complete"] is False
            assert "[controller FATAL]" in s["message"] and "controller.lambda = -5.0" in s["message"]
            ctrl, plant = m.master.inst["controller"], m.master.inst["plant"]
            assert not ctrl.alive
            fatal.append(ctrl.slave)
            healthy.append(plant.slave)
        m.simulate(good, tmp_path / "after")
    assert len({id(x) for x in fatal}) == 3     # a new controller instance for every run
    assert [name for obj, name in calls if any(obj is f for f in fatal)] == []
    # the plant, which did not fail, was terminated and freed (or reset) as usual
    assert all(any(obj is h for obj, _ in calls) for h in healthy)
    assert (tmp_path / "after" / "result.csv").read_bytes() == (tmp_path / "fresh" / "result.csv").read_bytes()
