"""The arm as it is built (issue 16), through the FMUs and the master: the controller's sampling
effects, the TorqueDisturbance FMU and the payload, each checked on the result table."""
from __future__ import annotations

import math

import numpy as np
import pytest

import orch_helpers as H
from scara_cosim.controller import variables as controller_vars
from scara_cosim.cosim import direct, runner
from scara_cosim.cosim.master import Master
from scara_cosim.fmi_runtime import spec
from scara_cosim.plant import dynamics, variables as plant_vars
from scara_cosim.system.arm import COLUMNS

C = {n: i for i, n in enumerate(COLUMNS)}
NEW_CONTROLLER = ("payload", "L2", "encoder_counts", "rate_source", "noise_q", "noise_seed", "tau_max1", "tau_max2")


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


class _OneMaster:
    """One master (cosim/master.py) opened on the arm with all three FMUs and reused for every run, with and
    without a disturbance (a run uses the instances of its system's components): ``simulate(sc, folder)``."""

    def __init__(self, fmu_dir):
        self.session = H.make_master(fmu_dir)          # our FMUs filled into each system
        self.master = Master(self.session.prepare(H.load(None, ["disturbance.kind=step"])), echo=lambda line: None)

    @property
    def dist(self):
        return self.master.inst["disturbance"]

    def simulate(self, sc, folder):
        return runner.simulate(self.session.prepare(sc), folder, self.master)


@pytest.fixture(scope="module")
def master(fmu_dir):
    m = _OneMaster(fmu_dir)
    try:
        yield m
    finally:
        m.master.close()


def _run(master, tmp_path, name, sets, scenario_name=None, stop_time=2.0):
    sc = H.load(scenario_name, sets, stop_time)
    return sc, H.cosim(sc, tmp_path / name, None, master)[1]


def _samples(sc, data):
    """Rows at the sample instants t_k (every plant_substeps-th row, the last one excluded)."""
    return data[:-1:sc.experiment["plant_substeps"]]


# -- defaults: today's numbers ----------------------------------------------------------------
@pytest.mark.parametrize("name", ["thesis-fig13", "thesis-fig19", "thesis-fig25"])
@pytest.mark.parametrize("setup", ["plant.integrator=1", "controller.computation_delay=true"])
def test_the_new_parameters_at_their_defaults_change_nothing(master, tmp_path, name, setup):
    """Every new plant/controller parameter set explicitly to its start value gives the run that
    leaves them out, bit for bit, and the disturbance columns are zero."""
    starts = spec.defaults(controller_vars.TABLE)
    sets = [setup, "plant.payload=0.0"] + [f"controller.{n}={starts[n]!r}" for n in NEW_CONTROLLER]
    _, plain = _run(master, tmp_path, "plain", [setup], name)
    _, explicit = _run(master, tmp_path, "explicit", sets, name)
    assert np.array_equal(plain, explicit)
    assert not np.any(plain[:, [C["d1"], C["d2"]]])
    assert np.max(np.abs(plain[:, C["tau1"]])) > 100.0       # a real run


def test_a_scenario_without_a_disturbance_section_runs_two_fmus(master, tmp_path):
    sc = H.load(None, [])
    assert sc.disturbance is None and "disturbance" not in sc.as_dict()
    summary, _ = H.cosim(sc, tmp_path / "r", None, master)
    assert set(summary["fmu_guids"]) == {"ScaraPlant", "DsmcController"}
    summary, _ = H.cosim(H.load(None, ["disturbance.kind=step"]), tmp_path / "d", None, master)
    assert set(summary["fmu_guids"]) == {"ScaraPlant", "DsmcController", "TorqueDisturbance"}


def test_runs_without_a_disturbance_leave_its_instance_alone_and_the_next_disturbed_run_is_fresh(master, tmp_path):
    """The master resets only the instances a run needs and a run has used: a disturbed run, two
    undisturbed ones (the disturbance instance not reset), then the disturbed run again gives the
    first one's rows bit for bit; and the undisturbed run gives the same rows either side."""
    step = ["disturbance.kind=step", "disturbance.amplitude1=10.0", "disturbance.t_start=0.5"]
    _, d1 = _run(master, tmp_path, "d1", step)
    dist, resets = master.dist, []
    reset = dist.slave.reset
    dist.slave.reset = lambda: (resets.append(1), reset())[1]
    try:
        _, p1 = _run(master, tmp_path, "p1", [])
        _, p2 = _run(master, tmp_path, "p2", [])
        assert master.dist is dist and not resets                  # untouched by p1, p2
        _, d2 = _run(master, tmp_path, "d2", step)
        assert master.dist is dist and len(resets) == 1            # reset once, before d2
    finally:
        del dist.slave.reset
    assert np.array_equal(d1, d2) and np.array_equal(p1, p2)
    assert np.any(d1[:, C["d1"]]) and not np.array_equal(d1[:, 1:12], p1[:, 1:12])


# -- the effects ---------------------------------------------------------------------------------
def test_noise_is_the_same_for_the_same_seed_and_differs_for_another(master, tmp_path):
    noisy = ["controller.noise_q=1e-3", "controller.rate_source=1"]
    _, a = _run(master, tmp_path, "a", noisy + ["controller.noise_seed=7"])
    _, b = _run(master, tmp_path, "b", noisy + ["controller.noise_seed=7"])     # the same Master, reset
    _, c = _run(master, tmp_path, "c", noisy + ["controller.noise_seed=8"])
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    # the noise reaches the measurement: e = q_meas - q_d differs from the exact q - q_d by about noise_q
    sc = H.load(None, noisy)
    k = _samples(sc, a)
    dev = (k[:, C["e1"]] + k[:, C["q1_d"]]) - k[:, C["q1"]]
    assert 0.5e-3 < np.std(dev) < 2e-3


def test_the_saturated_torque_stays_within_its_bound_and_s_e_stay_as_computed(master, tmp_path):
    sets = ["controller.tau_max1=50", "controller.tau_max2=20"]
    sc, data = _run(master, tmp_path, "sat", sets)
    assert np.max(np.abs(data[:, C["tau1"]])) == 50.0 and np.max(np.abs(data[:, C["tau2"]])) == 20.0
    assert np.sum(np.abs(data[:, C["tau1"]]) == 50.0) >= 5        # the limit is reached, more than once
    # s and e are the law's, from the measurement (exact here): s = (qd - v_d) + lambda (q - q_d)
    ref = sc.controller
    k = _samples(sc, data)
    t = k[:, C["time"]]
    vd = (ref["ref_amp1"] * ref["ref_omega"] * np.sin(ref["ref_omega"] * t),
          ref["ref_amp2"] * ref["ref_omega"] * np.sin(ref["ref_omega"] * t))
    for i in (1, 2):
        e = k[:, C[f"q{i}"]] - k[:, C[f"q{i}_d"]]
        s = (k[:, C[f"qd{i}"]] - vd[i - 1]) + ref["lambda"] * e
        assert np.allclose(k[:, C[f"e{i}"]], e, rtol=0, atol=1e-12)
        assert np.allclose(k[:, C[f"s{i}"]], s, rtol=0, atol=1e-9)
    assert np.max(np.abs(k[:, C["s1"]])) > 1.0     # s far outside the layer: the limit was felt


@pytest.mark.parametrize("counts", [1024, 4096])
def test_the_sampled_angle_moves_in_steps_of_one_count(master, tmp_path, counts):
    sc, data = _run(master, tmp_path, "enc", [f"controller.encoder_counts={counts}", "controller.rate_source=1"])
    dq = 2 * math.pi / counts
    k = _samples(sc, data)
    for i in (1, 2):
        measured = k[:, C[f"e{i}"]] + k[:, C[f"q{i}_d"]]     # the angle the law used
        n = measured / dq
        assert np.max(np.abs(n - np.round(n))) < 1e-9 * np.max(np.abs(n))
        assert np.max(np.abs(measured - k[:, C[f"q{i}"]])) <= dq / 2 * (1 + 1e-9)
        assert len(np.unique(np.round(n))) > 20
        # the rate by backward difference: s - lambda e + v_d = (q^(k) - q^(k-1)) / Ts, whole counts per Ts
        t = k[:, C["time"]]
        c = sc.controller
        vd = c[f"ref_amp{i}"] * c["ref_omega"] * np.sin(c["ref_omega"] * t)
        rate = k[:, C[f"s{i}"]] - c["lambda"] * k[:, C[f"e{i}"]] + vd
        steps = rate * sc.Ts / dq
        assert rate[0] == pytest.approx(0.0, abs=1e-9)               # the documented first sample
        assert np.max(np.abs(steps - np.round(steps))) < 1e-6
        assert np.allclose(rate[1:], np.diff(measured) / sc.Ts, rtol=0, atol=1e-6 * dq / sc.Ts)


def test_cosimulation_equals_the_direct_loop_with_every_effect_and_a_disturbance(master, tmp_path):
    sets = ["experiment.plant_substeps=3", "controller.noise_q=1e-4", "controller.noise_seed=5",
            "controller.encoder_counts=10000", "controller.rate_source=1", "controller.tau_max1=80",
            "controller.tau_max2=30", "plant.payload=3", "controller.payload=1.5", "disturbance.kind=noise",
            "disturbance.amplitude1=5", "disturbance.amplitude2=3", "disturbance.seed=2"]
    sc, got = _run(master, tmp_path, "all", sets)
    H.assert_equal_to(got, direct.simulate_direct(sc), 0.0)


# -- the disturbance ------------------------------------------------------------------------------
def test_the_disturbance_columns_are_the_profile(master, tmp_path):
    sc, data = _run(master, tmp_path, "sine", ["disturbance.kind=sine", "disturbance.amplitude1=20",
                                               "disturbance.amplitude2=-7", "disturbance.frequency=1.5",
                                               "disturbance.phase=0.3", "disturbance.t_start=0.5"])
    t = data[:, C["time"]]
    w = np.where(t >= 0.5 - 1e-9, np.sin(2 * np.pi * 1.5 * (t - 0.5) + 0.3), 0.0)
    assert np.allclose(data[:, C["d1"]], 20 * w, rtol=0, atol=1e-12)
    assert np.allclose(data[:, C["d2"]], -7 * w, rtol=0, atol=1e-12)


def test_a_constant_disturbance_gives_the_derived_quasi_sliding_band(master, tmp_path):
    """At a set point, a step torque d is a constant acceleration delta = J(q)^-1 d; inside the layer the
    thesis' law settles at s = Ts delta / beta, beta = alpha + gamma / phi (docs/robustness.md).  Without
    the disturbance s settles at 0: the band is the disturbance's."""
    setpoint = ["controller.ref_amp1=0", "controller.ref_amp2=0", "controller.ref_omega=0", "plant.q2_0=2.0"]
    d = (1.0, 2.0)
    sets = setpoint + ["disturbance.kind=step", f"disturbance.amplitude1={d[0]}", f"disturbance.amplitude2={d[1]}"]
    sc, data = _run(master, tmp_path, "band", sets, stop_time=10.0)
    _, calm = _run(master, tmp_path, "calm", setpoint, stop_time=10.0)
    c = sc.controller
    beta = c["alpha"] + c["gamma"] / c["phi"]
    k = plant_vars.coefficients(sc.plant)
    delta = dynamics.forward(k, data[-1, C["q1"]], data[-1, C["q2"]], 0.0, 0.0, *d)
    for i in (1, 2):
        band = sc.Ts * delta[i - 1] / beta
        assert abs(band) < c["phi"]                                       # inside the layer
        assert data[-1, C[f"s{i}"]] == pytest.approx(band, rel=1e-6)
        assert data[-1, C[f"e{i}"]] == pytest.approx(band / c["lambda"], rel=1e-6)
        assert abs(calm[-1, C[f"s{i}"]]) < 1e-6 * abs(band)


def test_the_payload_the_controller_does_not_know_leaves_an_error_that_knowing_it_removes(master, tmp_path):
    _, unknown = _run(master, tmp_path, "unknown", ["plant.payload=10"], stop_time=4.0)
    _, known = _run(master, tmp_path, "known", ["plant.payload=10", "controller.payload=10"], stop_time=4.0)
    tail = slice(-100, None)

    def err(d):
        return np.max(np.abs(d[tail][:, [C["e1"], C["e2"]]]))

    assert err(unknown) > 10 * err(known)


def test_the_disturbance_noise_is_the_same_for_the_same_seed_and_differs_for_another(master, tmp_path):
    noise = ["disturbance.kind=noise", "disturbance.amplitude1=4", "disturbance.amplitude2=2",
             "disturbance.bandwidth=3"]
    _, a = _run(master, tmp_path, "a", noise + ["disturbance.seed=21"])
    _, b = _run(master, tmp_path, "b", noise + ["disturbance.seed=21"])
    _, c = _run(master, tmp_path, "c", noise + ["disturbance.seed=22"])
    assert np.array_equal(a, b) and not np.array_equal(a[:, C["d1"]], c[:, C["d1"]])
    assert not np.array_equal(a[:, C["q1"]], c[:, C["q1"]])              # and it moves the arm
    assert 2.0 < np.std(a[:, C["d1"]]) < 6.0                                # std about amplitude1 = 4 N.m


@pytest.mark.parametrize("law", [0, 2])
def test_fractional_delay_with_every_effect_and_a_disturbance_equals_the_direct_loop(master, tmp_path, law):
    """Issue 15 x 16: d = 0.4 (t_k + d Ts off the grid of 3 substeps), the sensor's effects, the
    amplifier limit and a noise disturbance, which is stepped at t_k + d Ts too."""
    sets = ["experiment.plant_substeps=3", f"controller.law={law}", "controller.delay_fraction=0.4",
            "controller.noise_q=1e-4", "controller.noise_seed=5", "controller.encoder_counts=10000",
            "controller.tau_max1=80", "controller.tau_max2=30", "disturbance.kind=noise",
            "disturbance.amplitude1=5", "disturbance.amplitude2=3", "disturbance.seed=2"]
    sc, got = _run(master, tmp_path, "frac", sets)
    assert got.shape[0] == 200 * 4 + 1
    H.assert_equal_to(got, direct.simulate_direct(sc), 0.0)
