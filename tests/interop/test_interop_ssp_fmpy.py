"""fmpy's own SSP simulator (fmpy.ssp.simulation.simulate_ssp) on the exported package.

It equals our delay-mode run (and libcosim) to 1e-9 over 20 s when it gets
``scara_cosim.ssp_parameter_set`` (and over 1000 s, where its summed time is
more than 1e-9 Ts off the sample instants); without it the scenario's values are ignored
(which the test must be able to see: lambda = 7.5 instead of the default 5).
fmpy's row labelled t holds the values after the step from t: it is compared
with our row at t + h.
"""
from __future__ import annotations

import numpy as np
import pytest
from fmpy.ssp.simulation import simulate_ssp

import scara_cosim
from interop_helpers import ours, system
from scara_cosim.errors import UserError
from scara_cosim.interop import ssp, ssp_fmpy
from scara_cosim.system import scenario
from scara_cosim.system.arm import COLUMNS

TOL = 1e-9
PLANT = ("q1", "q2", "qd1", "qd2", "qdd1", "qdd2", "E_kin", "E_pot", "E_total", "x_tip", "y_tip")
CONTROLLER = ("tau1", "tau2", "s1", "s2", "e1", "e2", "q1_d", "q2_d")
SETS = ["controller.computation_delay=true", "controller.lambda=7.5"]


def _fmpy(path, sc, parameter_set):
    h = sc.Ts / sc.experiment["plant_substeps"]
    return simulate_ssp(str(path), stop_time=sc.experiment["stop_time"], step_size=h, parameter_set=parameter_set)


def _diff(res, ref):
    """max |fmpy - ours| over every recorded column, fmpy row i against our row i + 1.

    fmpy sums its time (t += h): when the sum falls just short of stop_time it takes one more step."""
    n = len(ref) - 1
    assert len(res) in (n, n + 1)
    res = res[:n]
    worst = (0.0, "")
    for comp, names in (("plant", PLANT), ("controller", CONTROLLER)):
        for name in names:
            d = float(np.abs(res[f"{comp}.{name}"] - ref[1:, COLUMNS.index(name)]).max())
            worst = max(worst, (d, name))
    return worst


@pytest.fixture(scope="module")
def exported(fmu_dir, tmp_path_factory):
    sc = scenario.load("thesis-fig13", SETS)
    assert sc.experiment["stop_time"] == 20.0
    path = ssp.export(system(sc, fmu_dir), tmp_path_factory.mktemp("ssp_fmpy") / "sys.ssp")
    return sc, path


def test_parameter_set_holds_every_value_typed(exported):
    sc, path = exported
    ps = scara_cosim.ssp_parameter_set(path)
    got = {p.name: p.value for p in ps.parameters}
    want = {f"plant.{k}": v for k, v in sc.plant.items()}
    want.update({f"controller.{k}": v for k, v in sc.controller.items()})
    assert got == want
    assert got["controller.computation_delay"] is True and got["controller.lambda"] == 7.5
    assert type(got["plant.integrator"]) is int
    kinds = {p.name: p.type for p in ps.parameters}
    assert kinds["controller.computation_delay"] == "Boolean" and kinds["plant.integrator"] == "Integer"


def test_simulate_ssp_equals_our_delay_mode_run(exported, fmu_dir):
    sc, path = exported
    res = _fmpy(path, sc, scara_cosim.ssp_parameter_set(path))
    ref = ours(fmu_dir, sc, "gauss-seidel")
    assert len(ref) == 2001 and np.isclose(res["time"][-1], 19.99)
    d, where = _diff(res, ref)
    print(f"fmpy simulate_ssp vs our delay-mode run, 20 s: max |diff| = {d:.3g} ({where})")
    assert d <= TOL, (d, where)
    assert np.abs(ref[:, COLUMNS.index("tau1")]).max() > 1e3          # not a comparison of zeros
    # the disturbance inputs stayed 0 (they are not connectors): E_total moved only by the torques
    assert "plant.tau_dist1" not in res.dtype.names


def test_without_the_parameter_set_the_scenario_is_lost(exported, fmu_dir):
    """What the issue saw: fmpy applies no ParameterBinding by itself (lambda = 5 runs, not 7.5)."""
    sc, path = exported
    res = _fmpy(path, sc, None)
    ref = ours(fmu_dir, sc, "gauss-seidel")
    assert np.abs(res["plant.q1"] - ref[1:, COLUMNS.index("q1")]).max() > 1e-2


def test_zero_delay_controller_gets_its_torque_one_sample_late(fmu_dir, tmp_path):
    """fmpy's simulator is a Jacobi master: computation_delay = false runs the delay-mode loop."""
    sc = scenario.load("thesis-fig13", ["experiment.stop_time=3.0"])
    path = ssp.export(system(sc, fmu_dir), tmp_path / "zero.ssp")
    res = _fmpy(path, sc, ssp_fmpy.ssp_parameter_set(path))
    delayed = scenario.load("thesis-fig13", ["experiment.stop_time=3.0", "controller.computation_delay=true"])
    assert _diff(res, ours(fmu_dir, delayed, "gauss-seidel"))[0] <= TOL
    assert _diff(res, ours(fmu_dir, sc, "gauss-seidel"))[0] > 1.0


def test_libcosim_runs_the_same_package(exported, fmu_dir, need_libcosim):
    from scara_cosim.interop.libcosim_engine import open_ssp, record

    sc, path = exported
    s = system(sc, fmu_dir, "libcosim")
    ex = open_ssp(path)
    rows = []
    try:
        info = record(ex, s, ssp.timing(s), lambda t, row: rows.append((t, *row)) or True)
    finally:
        ex.close()
    assert info.completed, info.message
    res = _fmpy(path, sc, ssp_fmpy.ssp_parameter_set(path))
    d, where = _diff(res, np.array(rows))
    print(f"fmpy simulate_ssp vs libcosim, 20 s: max |diff| = {d:.3g} ({where})")
    assert d <= TOL, (d, where)


# Ts = 0.1 s (a design whose delay-mode loop converges: analyze, zoh_delay): 1000 s in 10^4 steps
LONG = ["experiment.stop_time=1000.0", "controller.Ts=0.1", "controller.lambda=1.0", "controller.alpha=0.3",
        "controller.phi=0.2", "controller.gamma=0.02"]


@pytest.mark.no_cover     # 10^4 steps through the FMUs, five times as long traced; their lines run in the 20 s runs
def test_simulate_ssp_sums_its_time_for_1000_s(fmu_dir, tmp_path):
    """fmpy sums its time (t += h): at Ts = 0.1 s the sum is more than 1e-9 Ts off k Ts from step 7415
    (741.5 s) on, where the controller used to refuse the step as crossing the instant (at Ts = 0.01 s:
    9169 steps, 91.69 s).  It takes such a point as the instant now: 1000 s run, and every row equals
    our delay-mode run to TOL, as over 20 s.  The law's samples depend on k, not on the host's t, so
    the summed times enter only through the plant's rounding of [t, t + h] (measured 7e-11 N.m)."""
    sc = scenario.load("thesis-fig13", LONG)
    path = ssp.export(system(sc, fmu_dir), tmp_path / "long.ssp")
    res = _fmpy(path, sc, ssp_fmpy.ssp_parameter_set(path))
    assert len(res) >= 10_000 and abs(res["time"][9_999] - 999.9) < 1e-9         # all 1000 s
    drift = np.abs(res["time"] - np.arange(len(res)) * sc.Ts).max()
    assert 1e-9 * sc.Ts < drift < 1e-7 * sc.Ts                   # past the old tolerance, and rounding only
    ref = ours(fmu_dir, scenario.load("thesis-fig13", LONG + ["controller.computation_delay=true"]),
               "gauss-seidel")
    d, where = _diff(res, ref)
    print(f"fmpy simulate_ssp vs our delay-mode run, 1000 s (drift {drift / sc.Ts:.3g} Ts): "
          f"max |diff| = {d:.3g} ({where})")
    assert d <= TOL, (d, where)
    # the tracking loop it is: on the reference to a few hundredths of a rad at the end, torques not zero
    assert np.abs(res["controller.e1"][-200:]).max() < 0.05
    assert np.abs(res["controller.tau1"]).max() > 1.0


def test_initial_state_problem_names_the_values():
    assert ssp_fmpy.initial_state_problem({"q1_0": 0.0, "qd2_0": 0.0}) is None
    msg = ssp_fmpy.initial_state_problem({"q1_0": -0.25, "q2_0": 0.0})
    assert "plant.q1_0 = -0.25" in msg and "q2_0" not in msg


def test_bad_package_is_a_user_error(tmp_path):
    bad = tmp_path / "x.ssp"
    bad.write_bytes(b"not a zip")
    with pytest.raises(UserError, match="is not an SSP archive"):
        scara_cosim.ssp_parameter_set(bad)
