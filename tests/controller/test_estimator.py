"""The estimator law (controller/laws/estimator.py, docs/model.md section 2.8) and the super-twisting law
(controller/laws/supertwisting.py, section 2.9), through the direct loop (cosim/direct.py, the FMUs' code).

* laws 0-2 are today's numbers bit for bit (sha256 of the direct loop's rows, computed on main before
  laws 3 and 4 existed);
* a constant disturbance at a set point is cancelled: laws 3 and 4 leave no band (the thesis' law leaves
  Ts delta / beta);
* a slowly varying disturbance: halving Ts divides the band by 4 (laws 3, 4) and by 2 (the thesis' law);
* the implicit super-twisting step solves its inclusion exactly; the estimator's linear analysis has the
  thesis' law's limits in every model, and its poles are the thesis' poles and zeros;
* the super-twisting conditions are warnings with the values.
"""
from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from scara_cosim.analysis import laws
from scara_cosim.controller import variables
from scara_cosim.controller.laws import supertwisting
from scara_cosim.cosim import direct
from scara_cosim.system import scenario
from scara_cosim.system.arm import COLUMNS

S = [COLUMNS.index("s1"), COLUMNS.index("s2")]
TODAY = {(0, 0.0): "44a47e331b941b01", (0, 0.5): "c23b10e5ab68274c", (1, 0.0): "4f3a0d3a0f282b8b",
         (1, 0.5): "a434ff8b60fbd8c7", (2, 0.0): "44a47e331b941b01", (2, 0.5): "58ee86c8bb172325"}
SETPOINT = ["controller.ref_amp1=0", "controller.ref_amp2=0", "controller.ref_omega=0", "plant.q1_0=0",
            "plant.q2_0=2"]


def rows(sets):
    return direct.simulate_direct(scenario.load("thesis-fig13", sets))


@pytest.mark.parametrize("law, d", sorted(TODAY))
def test_laws_0_to_2_are_todays_numbers(law, d):
    r = np.ascontiguousarray(rows([f"controller.law={law}", f"controller.delay_fraction={d}",
                                   "experiment.stop_time=2.0", "experiment.plant_substeps=2"]), dtype=np.float64)
    assert hashlib.sha256(r.tobytes()).hexdigest()[:16] == TODAY[(law, d)]


def band(law, Ts, kind, stop=20.0):
    r = rows(SETPOINT + [f"controller.law={law}", f"controller.Ts={Ts}", f"experiment.stop_time={stop}",
                         f"disturbance.kind={kind}", "disturbance.amplitude1=1", "disturbance.amplitude2=1",
                         "disturbance.frequency=0.05"])
    tail = r[r[:, 0] >= 0.8 * r[-1, 0]]
    return float(np.abs(tail[:, S]).max())


def test_a_constant_disturbance_at_a_set_point_is_cancelled():
    thesis = band(0, 0.02, "step")
    assert thesis > 1e-4                                  # Ts delta / beta, delta ~ 1/15 rad/s^2
    for law in (3, 4):
        assert band(law, 0.02, "step") < 1e-12                   # rounding [rad/s]


@pytest.mark.parametrize("law, slope", [(0, 1), (3, 2), (4, 2)])
def test_the_band_under_a_slow_disturbance_shrinks_as_ts_to_the_expected_power(law, slope):
    ratio = band(law, 0.02, "sine") / band(law, 0.01, "sine")
    assert math.log2(ratio) == pytest.approx(slope, abs=0.1)


@pytest.mark.parametrize("s, z", [(0.3, -2.0), (-1.0, 0.5), (1e-7, 0.0), (0.0, 1e-6), (-2e-5, 3e-3), (5.0, 40.0)])
def test_the_super_twisting_step_solves_its_inclusion(s, z):
    Ts, k1, k2 = 0.01, 3.0, 2.0
    y, xi = supertwisting.step(s, z, Ts, k1, k2)
    residual = s + Ts * z - Ts * k1 * math.sqrt(abs(y)) * xi - Ts * Ts * k2 * xi - y
    assert abs(residual) < 1e-12 * max(1.0, abs(s) + Ts * abs(z))
    if y == 0.0:
        assert -1.0 <= xi <= 1.0
    else:
        assert xi == math.copysign(1.0, y)


@pytest.mark.parametrize("model, d", [("euler", 0.0), ("zoh", 0.0), ("zoh_delay", 0.0), ("zoh_fractional", 0.25),
                                      ("zoh_fractional", 0.5), ("zoh_fractional", 0.75)])
@pytest.mark.parametrize("gain", [0.5, 1.0, 1.5])
def test_the_estimator_has_the_thesis_limits_and_poles(model, d, gain):
    a, b = laws.stable_set("thesis", model, gain, d), laws.stable_set("disturbance-estimate", model, gain, d)
    assert len(a) == len(b) and all(x == pytest.approx(y, rel=1e-9) for p, q in zip(a, b) for x, y in zip(p, q))
    zt = laws.poles("thesis", model, 5.0, 0.05, gain, d)
    ze = laws.poles("disturbance-estimate", model, 5.0, 0.05, gain, d)
    extra = len(ze) - len(zt)
    assert extra == 2
    assert np.sort(np.abs(ze))[:extra] == pytest.approx(0.0, abs=1e-7)
    assert np.sort_complex(ze[:len(zt)]) == pytest.approx(np.sort_complex(zt), abs=1e-9)


def test_super_twisting_is_not_analysed_linearly():
    with pytest.raises(ValueError, match="super-twisting.*not linear"):
        laws.stable_set("super-twisting", "zoh", 1.0, 0.0)


def test_super_twisting_conditions_are_warnings():
    c = {v.name: v.start for v in variables.TABLE if v.start is not None}
    c.update(law=4, st_k1=1.0, st_k2=0.5, st_L=1.0)
    errors, warnings = variables.validate(c)
    assert not errors
    assert warnings == [
        "controller.st_k2 = 0.5 is not > controller.st_L = 1.0: super-twisting rejects a disturbance of slope L "
        "only with k2 > L",
        "controller.st_k1 = 1.0 is below sqrt(st_k2 + st_L) = 1.225: the super-twisting condition "
        "k1 >= sqrt(k2 + L) is not met"]
    c.update(st_k1=3.0, st_k2=2.0)
    assert variables.validate(c) == ([], [])
