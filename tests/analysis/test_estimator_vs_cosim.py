"""The three-region prediction with a rate estimator in the loop against co-simulation of the real arm.

As tests/analysis/test_laws_vs_cosim.py (lambda = 5, alpha = 0.5, gamma = 0.01, phi = 0.02: beta = 1;
Ts 12 % on each side of each finite limit of the inside and the reaching loop; runs of 120 s and at
least 1000 samples) for the linear observer (rate_source 3, double pole 0.5, and the Kalman gains of
tracking index 0.05) in the setups thesis (euler), continuous (zoh), delayed (zoh_delay) and with
d = 0.5 (zoh_fractional), and for the backward difference (rate_source 1) in euler and zoh; and the
observer in the laws implicit and predictor (euler, zoh, zoh_delay). One known miss, marked
xfail(strict), as in test_laws_vs_cosim.py: a slow limit cycle entrained by the reference.
Ideal angles: the analysis is of the loop, not of the noise.
"""
from __future__ import annotations

import pytest

from scara_cosim.analysis import estimator_loop as el, laws
from scara_cosim.controller import estimators
from scara_cosim.cosim import setups
from scara_cosim.system import scenario

LAM, ALPHA, GAMMA, PHI = 5.0, 0.5, 0.01, 0.02
SETUP_OF = {"euler": ("thesis", 0.0), "zoh": ("continuous", 0.0), "zoh_delay": ("delayed", 0.0),
            "zoh_fractional": ("continuous", 0.5)}
# Runs of 1000 samples and more, through the FMUs: under coverage (--cov) they take five times as long.
# The first point of each test is measured; the others run untraced (pytest-cov's no_cover): the same
# lines of the estimators, the FMUs and the classifier run in the first point and in tests/cosim.
UNTRACED = pytest.mark.no_cover
ESTIMATORS = {"difference": (1, [], (0.0, 0.0)),
              "pole0.5": (3, ["controller.observer_pole=0.5"], estimators.pole_gains(0.5)),
              "kalman0.05": (3, ["controller.observer_noise_ratio=0.05"], estimators.kalman_gains(0.05))}


def _points():
    out = []
    for name, (rate, _, (l1, l2)) in ESTIMATORS.items():
        for model, (_, d) in SETUP_OF.items():
            if rate == 1 and model not in ("euler", "zoh"):
                continue
            for which, lim in el.limits("thesis", model, ALPHA, GAMMA, PHI, d, rate, l1, l2).items():
                if lim is None or lim == float("inf"):
                    continue
                for f in (0.88, 1.12):
                    out.append(pytest.param(name, model, d, f * lim / LAM, marks=[UNTRACED] if out else [],
                                            id=f"{name}-{model}-{which}-{f}"))
    return out


# as tests/analysis/test_laws_vs_cosim.py's SLOW_CYCLES: the implicit law just outside its inside limit
# (spectral radius 1.011 at Ts = 1.35 s, 4.6 samples per reference period) follows the reference's period
ENTRAINED = {("implicit", "euler", "inside", 1.12)}


def _law_points():
    """The linear observer in the laws implicit and predictor (euler, zoh, zoh_delay: the models in which
    tests/analysis/test_laws_vs_cosim.py has no known miss)."""
    out = []
    l1, l2 = ESTIMATORS["pole0.5"][2]
    for law in ("implicit", "predictor"):
        g = dict(zip(("inside", "reaching"), laws.gains(law, ALPHA, GAMMA, PHI)))
        for model in ("euler", "zoh", "zoh_delay"):
            for which, gain in g.items():
                iv = el.stable_set(law, model, gain, 0.0, 3, l1, l2)
                if not iv or iv[0][0] > 0.0 or iv[0][1] == float("inf"):
                    continue
                for f in (0.88, 1.12):
                    marks = [UNTRACED] if out else []
                    if (law, model, which, f) in ENTRAINED:
                        marks.append(pytest.mark.xfail(strict=True, reason="a slow limit cycle entrained by the "
                                                       "reference (classified converged); with ref_omega = 0 it "
                                                       "agrees, below"))
                    out.append(pytest.param(law, model, f * iv[0][1] / LAM, marks=marks,
                                            id=f"{law}-{model}-{which}-{f}"))
    return out


@pytest.mark.parametrize("law,model,ts", _law_points())
def test_prediction_matches_cosimulation_in_the_other_laws(master, law, model, ts):
    n = max(1000, round(120.0 / ts))
    sc = scenario.load(None, setups.overrides(SETUP_OF[model][0]) + [
        "controller.rate_source=3", "controller.observer_pole=0.5", f"controller.law={laws.LAWS.index(law)}",
        f"controller.Ts={ts!r}", f"controller.lambda={LAM}", f"controller.alpha={ALPHA}",
        f"controller.gamma={GAMMA}", f"controller.phi={PHI}", f"experiment.stop_time={n * ts!r}"])
    pred = el.extend(laws.analyze(LAM, ts, ALPHA, GAMMA, PHI, law, 0.0), 3, sc.controller)["models"][model]
    summary = master.simulate(sc, None)
    assert summary["complete"], summary["message"]
    assert summary["outcome"] == pred["prediction"], (law, model, ts, summary["outcome"], summary["max_abs_s_tail"])


@pytest.mark.parametrize("name,model,d,ts", _points())
def test_prediction_matches_cosimulation(master, name, model, d, ts):
    rate, sets, _ = ESTIMATORS[name]
    n = max(1000, round(120.0 / ts))
    sc = scenario.load(None, setups.overrides(SETUP_OF[model][0]) + sets + [
        f"controller.rate_source={rate}", f"controller.delay_fraction={d!r}", f"controller.Ts={ts!r}",
        f"controller.lambda={LAM}", f"controller.alpha={ALPHA}", f"controller.gamma={GAMMA}",
        f"controller.phi={PHI}", f"experiment.stop_time={n * ts!r}"])
    pred = el.extend(laws.analyze(LAM, ts, ALPHA, GAMMA, PHI, "thesis", d), rate,
                     sc.controller)["models"][model]["prediction"]
    summary = master.simulate(sc, None)
    assert summary["complete"], summary["message"]
    assert summary["outcome"] == pred, (name, model, ts, summary["outcome"], pred, summary["max_abs_s_tail"])


@pytest.mark.parametrize("f", [0.88, pytest.param(1.12, marks=UNTRACED)])
def test_with_a_constant_reference_the_implicit_law_with_the_observer_agrees(master, f):
    """The xfail case above without the reference's forcing: each side of the limit as predicted."""
    l1, l2 = ESTIMATORS["pole0.5"][2]
    ts = f * el.stable_set("implicit", "euler", 1.0, 0.0, 3, l1, l2)[0][1] / LAM
    sc = scenario.load(None, setups.overrides("thesis") + [
        "controller.rate_source=3", "controller.observer_pole=0.5", "controller.law=1", "controller.ref_omega=0.0",
        f"controller.Ts={ts!r}", f"controller.lambda={LAM}", f"controller.alpha={ALPHA}",
        f"controller.gamma={GAMMA}", f"controller.phi={PHI}", f"experiment.stop_time={1000 * ts!r}"])
    pred = el.extend(laws.analyze(LAM, ts, ALPHA, GAMMA, PHI, "implicit", 0.0), 3, sc.controller)
    summary = master.simulate(sc, None)
    assert summary["outcome"] == pred["models"]["euler"]["prediction"] == ("converged" if f < 1 else "chattering")
