"""Issue 15 through the FMUs and the master: every law and a computation delay d Ts of any length.

* defaults change nothing (law = 0, delay_fraction = 0 are today's numbers: also checked against
  main's outputs by hand, see the report); delay_fraction = 1 is computation_delay = true bit for bit;
  the predictor without delay is the thesis' law bit for bit;
* 0 < d < 1: the master lands on t_k + d Ts and the co-simulation equals the independent direct loop
  (cosim/direct.py) for every law, with and without substeps, Jacobi equal to Gauss-Seidel;
* the torque of the sample at t_k starts at t_k + d Ts (rows), and the predictor's predicted errors
  there are the arm's actual ones (its nominal model is the plant);
* a controller step that crosses t_k + d Ts is discarded naming d; inconsistent settings are refused.
"""
from __future__ import annotations

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

import orch_helpers as H
from scara_cosim.cosim import direct
from scara_cosim.errors import UserError
from scara_cosim.system.arm import COLUMNS

EXACT = 1e-12
TAU = [COLUMNS.index("tau1"), COLUMNS.index("tau2")]
DISCARD = 2


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


def _bytes(tmp_path, fmu_dir, name, sets):
    H.run(tmp_path, fmu_dir, name, sets)
    return (tmp_path / name / "result.csv").read_bytes()


@pytest.mark.parametrize("law", [0, 1, 2, 3, 4])
def test_delay_fraction_one_is_computation_delay(tmp_path, fmu_dir, law):
    a = _bytes(tmp_path, fmu_dir, "cd", [f"controller.law={law}", "controller.computation_delay=true"])
    b = _bytes(tmp_path, fmu_dir, "d1", [f"controller.law={law}", "controller.delay_fraction=1.0"])
    c = _bytes(tmp_path, fmu_dir, "d0", [f"controller.law={law}"])
    assert a == b and a != c


def test_predictor_without_delay_is_the_thesis_law(tmp_path, fmu_dir):
    assert (_bytes(tmp_path, fmu_dir, "p", ["controller.law=2"])
            == _bytes(tmp_path, fmu_dir, "t", ["controller.law=0"])
            == _bytes(tmp_path, fmu_dir, "n", ['controller.law="thesis"']))
    assert (_bytes(tmp_path, fmu_dir, "i", ["controller.law=1"])
            == _bytes(tmp_path, fmu_dir, "iname", ['controller.law="implicit"']))
    for code, name in ((3, "disturbance-estimate"), (4, "super-twisting")):
        assert (_bytes(tmp_path, fmu_dir, f"l{code}", [f"controller.law={code}"])
                == _bytes(tmp_path, fmu_dir, f"n{code}", [f'controller.law="{name}"']))


@pytest.mark.parametrize("law", [0, 1, 2, 3, 4])
@pytest.mark.parametrize("m,d", [(1, 0.5), (4, 0.5), (4, 0.3)], ids=["m1-d0.5", "m4-d0.5-ongrid", "m4-d0.3"])
def test_fractional_delay_equals_direct_loop(tmp_path, fmu_dir, law, m, d):
    sets = [f"controller.law={law}", f"controller.delay_fraction={d}", f"experiment.plant_substeps={m}"]
    sc, got = H.run(tmp_path, fmu_dir, "gs", sets)
    want = direct.simulate_direct(sc)
    on_grid = abs(d * m - round(d * m)) < 1e-9
    assert got.shape == (200 * m + 1 + (0 if on_grid else 200), len(COLUMNS))
    H.assert_equal_to(got, want, EXACT)
    # t_k + d Ts is a row, and the torque changes there (not at t_k)
    Ts = sc.Ts
    for k in (3, 50, 150):
        t = got[:, 0]
        i_k = int(np.argmin(np.abs(t - k * Ts)))
        i_a = int(np.argmin(np.abs(t - (k + d) * Ts)))
        assert abs(t[i_a] - (k + d) * Ts) < 1e-12 and i_a > i_k
        assert np.all(got[i_k:i_a, TAU] == got[i_k - 1, TAU])          # held over [t_k, t_a)
        assert np.all(got[i_a, TAU] != got[i_a - 1, TAU])              # the new sample from t_a on
    _, jac = H.run(tmp_path, fmu_dir, "jac", sets + ["master.algorithm=jacobi"])
    H.assert_equal_to(jac, got, EXACT)


@pytest.mark.parametrize("law", [3, 4])
@pytest.mark.parametrize("d", [0.0, 0.5, 1.0])
def test_new_laws_with_every_effect_equal_the_direct_loop(tmp_path, fmu_dir, law, d):
    """Laws 3 and 4 with an encoder, angle noise, the rate by difference, torque limits and a model error,
    at every kind of delay: the FMU's co-simulation is the direct loop's (the same code, another host)."""
    sets = [f"controller.law={law}", f"controller.delay_fraction={d}", "experiment.plant_substeps=2",
            "controller.encoder_counts=65536", "controller.noise_q=1e-5", "controller.noise_seed=7",
            "controller.rate_source=1", "controller.tau_max1=200", "controller.tau_max2=100",
            "controller.J1=12.0"]        # and a model error for the estimate to measure
    sc, got = H.run(tmp_path, fmu_dir, "fx", sets)
    H.assert_equal_to(got, direct.simulate_direct(sc), EXACT)
    assert np.all(np.isfinite(got)) and np.abs(got[:, TAU[0]]).max() <= 200.0


def test_predictor_predicts_the_state_where_its_torque_starts(tmp_path, fmu_dir):
    """Nominal model = plant (no friction): the predicted e at t_k + d Ts (the sample's output e,
    shown from t_a on) is the arm's e there, to the prediction's RK4 and the plant's DP5 accuracy."""
    sc, got = H.run(tmp_path, fmu_dir, "p", ["controller.law=2", "controller.delay_fraction=0.5",
                                            "plant.rtol=1e-10", "plant.atol=1e-12"])
    t = got[:, 0]
    col = {n: COLUMNS.index(n) for n in ("q1", "q2", "e1", "e2", "q1_d", "q2_d")}
    rows = [i for i in range(len(t)) if abs((t[i] / sc.Ts) % 1.0 - 0.5) < 1e-9 and t[i] > 0.1]
    assert len(rows) > 150
    for i in rows:
        for j in (1, 2):
            actual = got[i, col[f"q{j}"]] - got[i, col[f"q{j}_d"]]
            assert abs(got[i, col[f"e{j}"]] - actual) < 1e-7, (t[i], j)


def test_predictor_recovers_the_zero_delay_tail(tmp_path, fmu_dir):
    """Thesis' law with one sample of delay chatters at the thesis' design; the predictor with the
    same delay converges to the zero-delay loop's tail (its nominal model is exact)."""
    sc = H.load(None, ["controller.computation_delay=true"], None)
    s_thesis = H.cosim(sc, tmp_path / "t", fmu_dir)[0]
    s_pred = H.cosim(H.load(None, ["controller.computation_delay=true", "controller.law=2"], None),
                     tmp_path / "p", fmu_dir)[0]
    s_none = H.cosim(H.load(None, [], None), tmp_path / "n", fmu_dir)[0]
    assert s_thesis["outcome"] == "chattering"
    assert s_pred["outcome"] == s_none["outcome"] == "converged"
    assert abs(s_pred["max_abs_e_tail"] - s_none["max_abs_e_tail"]) < 1e-3 * s_none["max_abs_e_tail"]


def test_step_across_t_a_is_discarded_naming_d(instantiate):
    ctrl = instantiate("DsmcController")
    ctrl.init(delay_fraction=0.5)
    ctrl.set(q1=0.1, q2=0.2, qd1=0.0, qd2=0.0)
    with pytest.raises(FMICallException) as info:
        ctrl.step(0.0, 0.01)            # a master that ignores d: the torque would act 0.005 s late
    assert info.value.status == DISCARD
    assert "delay_fraction d = 0.5" in ctrl.messages[-1].text and "0.005" in ctrl.messages[-1].text
    blank = ctrl.get("tau1", "tau2")
    ctrl.step(0.0, 0.005)               # nothing was committed: the right steps go on
    tau = ctrl.get("tau1", "tau2")
    assert blank == [0.0, 0.0] and tau != blank
    ctrl.step(0.005, 0.005)
    assert ctrl.get("tau1", "tau2") == tau


@pytest.mark.parametrize("sets,words", [
    (["controller.computation_delay=true", "controller.delay_fraction=0.5"], "contradicts"),
    (["controller.delay_fraction=1.5"], "outside [0, 1]"),
    (["controller.law=5"], "not one of {0, 1, 2, 3, 4}"),
    (['controller.law="implict"'], "did you mean 'implicit'"),
])
def test_bad_settings_are_refused_in_one_line(sets, words):
    with pytest.raises(UserError) as info:
        H.load(None, sets)
    assert words in str(info.value) and "\n" not in str(info.value)


def test_libcosim_and_ssp_step_a_fractional_delay_finer_and_refuse_only_what_no_grid_holds(tmp_path):
    """d = 0.5: every FMU of the fixed-step system steps Ts / 2 (tests/interop/test_interop_fractional.py
    runs it); a d that no grid of at most ssp.MAX_FIXED_SUBSTEPS steps per Ts holds is refused."""
    from scara_cosim import engines
    from scara_cosim.interop import ssp

    def controller_ns(system):
        t = ssp.timing(system)
        return t, t.base_ns * t.every(system.component("controller"))

    t, ns = controller_ns(engines.system_of(H.load(None, ["controller.delay_fraction=0.5"])))
    assert (t.substeps, t.base_ns, ns) == (2, 5_000_000, 5_000_000)
    system = engines.system_of(H.load(None, ["controller.delay_fraction=0.1234567"]))
    for call in (lambda: ssp.timing(system), lambda: ssp.system_structure(system, {})):
        with pytest.raises(UserError) as info:
            call()
        assert "delay_fraction = 0.1234567" in str(info.value) and "engine fmpy" in str(info.value)
    t, ns = controller_ns(engines.system_of(H.load(None, ["controller.delay_fraction=1.0", "controller.law=1"])))
    assert (t.substeps, ns) == (1, 10_000_000)      # d = 1: Ts per step
