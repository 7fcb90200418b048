"""The three-region prediction of every law against co-simulation of the real arm (issue 15).

As tests/analysis/test_prediction_vs_cosim.py (lambda = 5, alpha = 0.5, gamma = 0.01, phi = 0.02:
beta = 1; Ts 12 % on each side of each finite limit of the inside and the reaching loop), for the
laws implicit and predictor in the setups thesis (euler), continuous (zoh), delayed (zoh_delay),
and for all three laws with the fractional delay d = 0.5 (zoh_fractional).  Runs last 120 s and
at least 1000 samples (a loop whose spectral radius is 1.013 per sample needs ~500 samples to
grow by 1e3; 120 s is only 116 samples at Ts = 1.03 s).

Two known misses, marked xfail(strict): the implicit law at d = 0.5 just outside its inside limit
and just inside its reaching limit, predicted chattering (inside loop unstable, reaching loop
stable).  The loop does what the prediction says: with a constant reference (ref_omega = 0) the
same runs chatter (a limit cycle at the inside loop's unstable mode, |z| = 1.024, 5.2 samples per
period at 1.12 x) and the neighbours converge / diverge as predicted
(``test_with_a_constant_reference_the_implicit_law_at_d_half_agrees``).  Under the sinusoidal
reference the limit cycle is entrained: s settles on a response of the reference's own period
(6.28 s; it repeats itself one period later to 0.1 % at 1.12 x, 8 % at 0.88 x the reaching limit),
amplitude 5 gamma and 300 gamma, which the classifier calls converged (cosim/classify.py: it tells a
slow oscillation of the loop's own from a response to the reference by that period, not by its
size).  Not tuned away: see docs/analysis.md.
"""
from __future__ import annotations

import pytest

from scara_cosim.analysis import laws, linear
from scara_cosim.cosim import setups
from scara_cosim.system import scenario

LAM, ALPHA, GAMMA, PHI = 5.0, 0.5, 0.01, 0.02
SETUP_OF = {"euler": ("thesis", 0.0), "zoh": ("continuous", 0.0), "zoh_delay": ("delayed", 1.0),
            "zoh_fractional": ("continuous", 0.5)}
# Runs of 1000 samples and more, through the FMUs: under coverage (--cov) they take five times as long.
# The first point of each test is measured; the others run untraced (pytest-cov's no_cover): the same
# lines of the laws, the FMUs and the classifier run in the first point and in tests/cosim.
UNTRACED = pytest.mark.no_cover
SLOW_CYCLES = {("implicit", "zoh_fractional", "inside", 1.12), ("implicit", "zoh_fractional", "reaching", 0.88)}


def _points():
    out = []
    for law in laws.LINEAR:
        for model, (_, d) in SETUP_OF.items():
            if law == "thesis" and model != "zoh_fractional":
                continue          # tests/analysis/test_prediction_vs_cosim.py
            g_in, g_re = laws.gains(law, ALPHA, GAMMA, PHI)
            for which, g in (("inside", g_in), ("reaching", g_re)):
                ts_max = linear.max_stable_ts(laws.stable_set(law, model, g, d), LAM)
                if ts_max is None or ts_max == float("inf"):
                    continue
                for f in (0.88, 1.12):
                    marks = [UNTRACED] if out else []
                    if (law, model, which, f) in SLOW_CYCLES:
                        marks.append(pytest.mark.xfail(strict=True, reason="limit cycle entrained by the "
                                                       "reference: a response of its period, classified converged "
                                                       "(module docstring, docs/analysis.md)"))
                    out.append(pytest.param(law, model, d, f * ts_max, marks=marks,
                                            id=f"{law}-{model}-{which}-{f}"))
    return out


@pytest.mark.parametrize("law,model,d,ts", _points())
def test_prediction_matches_cosimulation(master, law, model, d, ts):
    pred = laws.analyze(LAM, ts, ALPHA, GAMMA, PHI, law, d)["models"][model]["prediction"]
    n = max(1000, round(120.0 / ts))
    setup = SETUP_OF[model][0]
    sc = scenario.load(None, setups.overrides(setup) + [
        f"controller.law={laws.LAWS.index(law)}", f"controller.delay_fraction={d!r}" if model != "zoh_delay"
        else "controller.delay_fraction=0.0",
        f"controller.Ts={ts!r}", f"controller.lambda={LAM}", f"controller.alpha={ALPHA}",
        f"controller.gamma={GAMMA}", f"controller.phi={PHI}", f"experiment.stop_time={n * ts!r}"])
    summary = master.simulate(sc, None)
    assert summary["complete"], summary["message"]
    assert summary["outcome"] == pred, (law, model, ts, summary["outcome"], pred, summary["max_abs_s_tail"])


@pytest.mark.parametrize("which,f", [("inside", 0.88)] + [pytest.param(*p, marks=UNTRACED) for p in
                                                          (("inside", 1.12), ("reaching", 0.88), ("reaching", 1.12))])
def test_with_a_constant_reference_the_implicit_law_at_d_half_agrees(master, which, f):
    """The xfail cases above without the reference's forcing (ref_omega = 0: q_d constant, the
    start error a step): each side of both limits gives the predicted outcome."""
    g_in, g_re = laws.gains("implicit", ALPHA, GAMMA, PHI)
    ts = f * linear.max_stable_ts(laws.stable_set("implicit", "zoh_fractional", g_in if which == "inside" else g_re,
                                                  0.5), LAM)
    pred = laws.analyze(LAM, ts, ALPHA, GAMMA, PHI, "implicit", 0.5)["models"]["zoh_fractional"]["prediction"]
    n = max(1000, round(120.0 / ts))
    sc = scenario.load(None, setups.overrides("continuous") + [
        "controller.law=1", "controller.delay_fraction=0.5", "controller.ref_omega=0.0", f"controller.Ts={ts!r}",
        f"controller.lambda={LAM}", f"controller.alpha={ALPHA}", f"controller.gamma={GAMMA}",
        f"controller.phi={PHI}", f"experiment.stop_time={n * ts!r}"])
    summary = master.simulate(sc, None)
    assert summary["outcome"] == pred, (which, f, summary["outcome"], pred, summary["max_abs_s_tail"])
