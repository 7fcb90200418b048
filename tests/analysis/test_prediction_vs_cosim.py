"""The three-region prediction of each model against co-simulation of the real arm (issue 3).

lambda = 5, alpha = 0.5, gamma = 0.01, phi = 0.02 (beta = 1); Ts on each side of each model's two
limits (inside loop: converged | not; reaching loop: chattering | diverged), 12 % away, 120 s runs.
The limits come from analysis.linear; the setup of each model as in reproduce:
euler = Euler plant, zoh = accurate plant, zoh_delay = accurate plant with computation_delay.
"""
from __future__ import annotations

import pytest

from scara_cosim.analysis import linear
from scara_cosim.cosim import setups
from scara_cosim.system import scenario

LAM, ALPHA, GAMMA, PHI = 5.0, 0.5, 0.01, 0.02
BETA = ALPHA + GAMMA / PHI
SETUP = {model: setup for setup, model in setups.MODEL_OF_SETUP.items()}


def _limits(model):
    inside = linear.max_stable_ts(linear.stable_set(model, BETA), LAM)
    reaching = linear.max_stable_ts(linear.stable_set(model, ALPHA), LAM)
    return inside, reaching


def _points():
    out = []
    for model in ("euler", "zoh", "zoh_delay"):
        inside, reaching = _limits(model)
        ts = []
        if inside is not None:
            ts += [0.88 * inside, 1.12 * inside]
        ts += [0.88 * reaching, 1.12 * reaching]
        for t in ts:
            out.append(pytest.param(model, t, id=f"{model}-Ts{t:.4f}"))
    return out


def test_the_limits_are_ordered_as_the_regions_need():
    for model in ("euler", "zoh"):
        inside, reaching = _limits(model)
        assert 0 < inside < reaching
    inside, reaching = _limits("zoh_delay")
    assert inside is None and reaching > 0      # beta = 1: no Ts stable inside the layer


@pytest.mark.parametrize("model,ts", _points())
def test_prediction_matches_cosimulation(master, model, ts):
    pred = linear.analyze(lam=LAM, ts=ts, alpha=ALPHA, gamma=GAMMA, phi=PHI)["models"][model]["prediction"]
    n = round(120.0 / ts)
    sc = scenario.load(None, setups.overrides(SETUP[model]) + [
        f"controller.Ts={ts!r}", f"controller.lambda={LAM}", f"controller.alpha={ALPHA}",
        f"controller.gamma={GAMMA}", f"controller.phi={PHI}", f"experiment.stop_time={n * ts!r}"])
    summary = master.simulate(sc, None)
    assert summary["complete"], summary["message"]
    assert summary["outcome"] == pred, (model, ts, summary["outcome"], pred, summary["max_abs_s_tail"])
