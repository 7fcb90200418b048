"""The rate estimators (rate_source 2, 3, 4) through the FMUs and the master: the co-simulation equals the
in-process loop bit for bit with each estimator in every law, delay and sensor effect; rate_source 0 and 1
are untouched by the estimators' parameters."""
from __future__ import annotations

import numpy as np
import pytest

import orch_helpers as H
from scara_cosim.controller import variables as controller_vars
from scara_cosim.cosim import direct
from scara_cosim.fmi_runtime import spec
from scara_cosim.system.arm import COLUMNS

C = {n: i for i, n in enumerate(COLUMNS)}
ESTIMATOR_ROWS = ("observer_pole", "observer_noise_ratio", "smo_pole", "smo_layer", "red_L")
OTHER_VALUES = ("controller.observer_pole=0.3", "controller.observer_noise_ratio=0.2", "controller.smo_pole=0.1",
                "controller.smo_layer=0.05", "controller.red_L=40")
SENSOR = ["controller.encoder_counts=4096", "controller.noise_q=1e-4", "controller.noise_seed=3"]


def _laws():
    return list(spec.parse_range(controller_vars.ROWS["law"].range)[4])


@pytest.fixture(scope="module")
def master(tmp_path_factory):
    with H.make_master(H.built_fmus(tmp_path_factory)) as m:
        yield m


@pytest.mark.parametrize("rate", [0, 1])
@pytest.mark.parametrize("name", ["thesis-fig13", "thesis-fig19"])
def test_measured_and_difference_rates_ignore_the_estimator_rows(master, tmp_path, rate, name):
    """The estimators' rows at their defaults, explicitly, and at other values: the same rows bit for bit."""
    starts = spec.defaults(controller_vars.TABLE)
    base = SENSOR + [f"controller.rate_source={rate}"]
    _, plain = H.cosim(H.load(name, base), tmp_path / "plain", None, master)
    _, explicit = H.cosim(H.load(name, base + [f"controller.{n}={starts[n]!r}" for n in ESTIMATOR_ROWS]),
                          tmp_path / "explicit", None, master)
    _, other = H.cosim(H.load(name, base + list(OTHER_VALUES)), tmp_path / "other", None, master)
    assert np.array_equal(plain, explicit) and np.array_equal(plain, other)


@pytest.mark.parametrize("rate", [2, 3, 4])
@pytest.mark.parametrize("delay", ["controller.delay_fraction=0.0", "controller.delay_fraction=0.5",
                                   "controller.computation_delay=true"])
@pytest.mark.parametrize("law", _laws())
def test_the_fmu_equals_the_in_process_loop_with_every_estimator(master, tmp_path, rate, delay, law):
    sc = H.load(None, SENSOR + [f"controller.rate_source={rate}", f"controller.law={law}", delay,
                                "controller.tau_max1=2000", "controller.observer_noise_ratio=0.05"], 1.0)
    _, got = H.cosim(sc, tmp_path / "r", None, master)
    H.assert_equal_to(got, direct.simulate_direct(sc), 0.0)
    assert np.max(np.abs(got[:, C["tau1"]])) > 10.0             # a real run (super-twisting: about 50 N.m)


@pytest.mark.parametrize("rate", [2, 3, 4])
def test_with_an_encoder_and_noise_every_estimator_keeps_the_fig13_design_in_its_layer(master, tmp_path, rate):
    """Where the difference leaves the layer (thesis-like chattering, docs/robustness.md section 5), each
    estimator keeps |s| within the layer over most of the tail (the estimated rate read back from s)."""
    sc = H.load("thesis-fig13", SENSOR + [f"controller.rate_source={rate}"], 20.0)
    _, rows = H.cosim(sc, tmp_path / "r", None, master)
    tail = rows[rows[:, C["time"]] >= 16.0]
    s = np.abs(tail[:, [C["s1"], C["s2"]]])
    assert np.mean(np.any(s > sc.controller["phi"], axis=1)) < 0.1
    sc1 = H.load("thesis-fig13", SENSOR + ["controller.rate_source=1"], 20.0)
    _, rows1 = H.cosim(sc1, tmp_path / "d", None, master)
    tail1 = rows1[rows1[:, C["time"]] >= 16.0]
    assert np.mean(np.any(np.abs(tail1[:, [C["s1"], C["s2"]]]) > sc.controller["phi"], axis=1)) > 0.5
