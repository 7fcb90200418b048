"""Tests of orchestrator/analysis/linear.py and ``scara-cosim analyze`` (docs/analysis.md).

Reference values here come from a second route: hand-derived roots and limits,
numpy.roots of polynomials written out literally, Jury's cubic inequalities, a
dense scan, and the models' recursions iterated in scalar form.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from scara_cosim.analysis import linear
from scara_cosim.cli import main

# --------------------------------------------------------------------------- literal polynomials (docs/analysis.md)


def literal(model: str, x: float, b: float) -> np.ndarray:
    """The characteristic polynomials as written in docs/analysis.md, x = lambda Ts, b = loop gain."""
    if model == "euler":
        return np.array([1.0, -(2 - b), 1 - b + x * (1 + b), -x])
    if model == "zoh":
        return np.array([1.0, -(2 - b) + x * (1 + b) / 2, 1 - b + x * b / 2, -x / 2])
    # (2 z (z-1)(z^2 - z + b) + x (z+1)((1+b) z - 1)) / 2, expanded by hand
    return np.array([1.0, -2.0, 1 + b + x * (1 + b) / 2, -b + x * b / 2, -x / 2])


def literal_radius(model: str, xs: np.ndarray, b: float) -> np.ndarray:
    """Spectral radius of the literal polynomials over a grid of x."""
    return companion_radius(np.array([literal(model, x, b) for x in xs]))


def companion_radius(coeffs: np.ndarray) -> np.ndarray:
    """Largest root modulus of each monic polynomial (rows, highest power first), by companion matrices."""
    n = coeffs.shape[1] - 1
    comp = np.zeros((coeffs.shape[0], n, n))
    comp[:, 0, :] = -coeffs[:, 1:]
    comp[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    return np.abs(np.linalg.eigvals(comp)).max(axis=1)


def scan_boundaries(stable: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """Grid points where a dense scan changes between stable and unstable."""
    return xs[np.nonzero(np.diff(stable.astype(int)))[0]]


# --------------------------------------------------------------------------- the thesis' polynomial


@pytest.mark.parametrize("beta", [0.3, 1.0, 1.7])
def test_thesis_polynomial_at_zero_lambda_ts_has_roots_0_1_and_1_minus_beta(beta):
    # x = 0: z^3 - (2 - b) z^2 + (1 - b) z = z (z - 1)(z - (1 - b))
    got = np.sort_complex(np.roots(linear.thesis_polynomial(0.0, beta)))
    assert np.allclose(got, np.sort_complex(np.array([0.0, 1.0, 1.0 - beta], complex)), atol=1e-12)


def test_thesis_polynomial_at_its_limit_beta_1_matches_hand_roots():
    # beta = 1: z^3 - z^2 + 2x z - x = (z - x)(z^2 - 2 cos t z + 1) iff x^2 + x - 1 = 0, cos t = (1 - x)/2
    x = (math.sqrt(5) - 1) / 2
    c = (1 - x) / 2
    hand = np.sort_complex(np.array([x, c + 1j * math.sqrt(1 - c * c), c - 1j * math.sqrt(1 - c * c)]))
    assert np.allclose(np.sort_complex(np.roots(linear.thesis_polynomial(x, 1.0))), hand, atol=1e-12)
    lam = 5.0
    assert np.allclose(np.sort_complex(linear.poles("euler", lam, x / lam, 1.0)), hand, atol=1e-12)


@pytest.mark.parametrize("x,beta", [(0.05, 1.0), (0.25, 1.0), (1.0, 1.0), (0.5, 0.7), (1.0, 0.7)])
def test_euler_poles_are_the_roots_of_the_literal_thesis_polynomial(x, beta):
    lit = np.sort_complex(np.roots([1.0, -(2 - beta), 1 - beta + x * (1 + beta), -x]))
    lam = 5.0
    assert np.allclose(np.sort_complex(linear.poles("euler", lam, x / lam, beta)), lit, atol=1e-10)


# --------------------------------------------------------------------------- matrices vs polynomials


@pytest.mark.parametrize("model", linear.MODELS)
def test_state_matrix_characteristic_polynomial_equals_the_derived_one(model):
    rng = np.random.default_rng(7)
    for _ in range(20):
        lam, ts, b = rng.uniform(0.5, 60), rng.uniform(1e-3, 0.3), rng.uniform(0.05, 2.5)
        a = linear.state_matrix(model, lam, ts, b)
        assert a.shape == (linear.ORDER[model],) * 2
        want = literal(model, lam * ts, b)
        assert np.allclose(np.poly(a), want, atol=1e-9)
        assert np.allclose(linear.charpoly(a), want, atol=1e-9)
    if model == "euler":   # the thesis' polynomial as the code prints it
        assert np.allclose(linear.thesis_polynomial(0.37, 0.8), literal("euler", 0.37, 0.8))


@pytest.mark.parametrize("model", linear.MODELS)
def test_poles_depend_on_lambda_ts_only_and_polynomial_is_affine_in_it(model):
    p1 = np.sort_complex(linear.poles(model, 5.0, 0.2, 0.9))
    p2 = np.sort_complex(linear.poles(model, 50.0, 0.02, 0.9))
    assert np.allclose(p1, p2, atol=1e-10)
    q0, q1 = linear.affine_parts(model, 0.9)
    assert np.allclose(q0 + 2.7 * q1, linear.model_polynomial(model, 2.7, 0.9), atol=1e-12)


# --------------------------------------------------------------------------- stability limits


def test_closed_form_limits_at_beta_1():
    (lo, hi), = linear.stable_set("euler", 1.0)
    assert lo == 0.0 and hi == pytest.approx((math.sqrt(5) - 1) / 2, rel=1e-9)
    (lo, hi), = linear.stable_set("zoh", 1.0)
    assert lo == 0.0 and hi == pytest.approx(2 / math.sqrt(3), rel=1e-9)


def jury_cubic(p: np.ndarray) -> bool:
    """Jury's necessary and sufficient conditions for a monic cubic z^3 + a2 z^2 + a1 z + a0."""
    _, a2, a1, a0 = p
    return (1 + a2 + a1 + a0 > 0) and (1 - a2 + a1 - a0 > 0) and abs(a0) < 1 and 1 - a0 ** 2 > abs(a1 - a0 * a2)


@pytest.mark.parametrize("model", ["euler", "zoh"])
@pytest.mark.parametrize("beta", [0.2, 0.5, 0.7, 1.0, 1.5, 1.9])
def test_limits_agree_with_jury_and_bisection(model, beta):
    lo, hi = 1e-6, 2.5           # stable at 1e-6, unstable at 2.5 for beta in (0, 2)
    assert jury_cubic(literal(model, lo, beta)) and not jury_cubic(literal(model, hi, beta))
    while hi - lo > 1e-12:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if jury_cubic(literal(model, mid, beta)) else (lo, mid)
    intervals = linear.stable_set(model, beta)
    assert len(intervals) == 1 and intervals[0][0] == 0.0
    assert intervals[0][1] == pytest.approx(lo, rel=1e-8)


CASES = [("euler", 0.3), ("euler", 1.0), ("euler", 1.8), ("euler", 2.3), ("zoh", 0.3), ("zoh", 1.0),
         ("zoh", 1.9), ("zoh", 2.3), ("zoh_delay", 0.3), ("zoh_delay", 0.7), ("zoh_delay", 1.0),
         ("zoh_delay", 1.5)]


@pytest.mark.parametrize("model,beta", CASES)
def test_limits_agree_with_a_dense_scan(model, beta):
    step = 4e-4
    xs = np.arange(1, 7501) * step            # (0, 3]
    stable = literal_radius(model, xs, beta) < 1.0
    found = linear.stable_set(model, beta)
    edges = [e for iv in found for e in iv if 0.0 < e < 3.0]
    scan = scan_boundaries(stable, xs)
    assert len(edges) == len(scan), (found, scan)
    for e, s in zip(edges, scan):
        assert s <= e + 1e-9 and e <= s + step + 1e-9
    assert bool(stable[0]) == (bool(found) and found[0][0] == 0.0)


def test_refinement_bisects_when_the_candidate_is_off():
    p0, p1 = linear.affine_parts("euler", 1.0)
    exact = (math.sqrt(5) - 1) / 2
    for guess in (0.5, 0.61, exact * (1 + 1e-6), 0.8):   # stable at 0.3, unstable at 0.9
        assert linear._refine(p0, p1, guess, 0.3, 0.9) == pytest.approx(exact, rel=1e-9)
    assert linear._refine(p0, p1, exact, 0.9, 0.3) == pytest.approx(exact, rel=1e-9)


def test_an_island_is_found_and_reported_separately():
    # a cubic affine in x whose stable set has two pieces (found by a random search, checked by a scan here)
    p0, p1 = np.array([1.0, -0.9, 0.34, -0.16]), np.array([0.0, 1.14, 0.62, 0.4])
    xs = np.arange(1, 40001) * 1e-4
    stable = companion_radius(p0[None, :] + xs[:, None] * p1[None, :]) < 1
    scan = scan_boundaries(stable, xs)
    assert len(scan) == 3 and stable[0]
    got = linear.stable_intervals(p0, p1)
    assert len(got) == 2
    assert got[0][0] == 0.0
    for e, s in zip([got[0][1], got[1][0], got[1][1]], scan):
        assert s <= e <= s + 1e-4 + 1e-12


def test_a_stable_set_that_does_not_start_at_zero():
    # euler at beta = 2.3: x = 0 has the pole 1 - beta = -1.3, a band of x is stable
    r = linear.analyze(lam=5.0, ts=0.05, alpha=0.5, gamma=0.036, phi=0.02)
    assert r["beta"] == pytest.approx(2.3)
    e = r["models"]["euler"]
    lo, hi = e["stable_lambda_ts"]
    assert 0.0 < lo < 0.25 < hi
    assert e["stable"] is True and e["max_stable_ts"] is None
    assert any(w.startswith("euler, inside loop") and "not one interval" in w for w in r["warnings"])


def test_an_empty_stable_interval_is_reported_as_empty():
    # zoh_delay at beta = 1: the pair exp(+-i pi/3) of x = 0 moves out as |z| ~ 1 + 3x/4
    assert linear.spectral_radius("zoh_delay", 1e-4, 1.0) == pytest.approx(1 + 0.75e-4, abs=1e-7)
    assert linear.stable_set("zoh_delay", 1.0) == ()
    r = linear.analyze(lam=5.0, ts=0.01, alpha=0.5, gamma=0.01, phi=0.02)
    d = r["models"]["zoh_delay"]
    assert d["stable_lambda_ts"] is None and d["max_stable_ts"] is None and d["stable"] is False
    assert d["prediction"] == "chattering"           # the reaching loop (alpha = 0.5) is stable
    assert any("zoh_delay, inside loop" in w and "empty" in w for w in r["warnings"])
    assert linear.stable_set("zoh_delay", 0.99)[0][0] == 0.0     # beta < 1: small Ts stable again


# --------------------------------------------------------------------------- the recursions themselves


def iterate(model: str, lam: float, ts: float, g: float, n: int) -> float:
    """max |e| over the last 200 of n samples from e = 1, written in scalar form (no matrices)."""
    e, ev, e_prev, a_prev = 1.0, 0.0, 1.0, 0.0
    tail = 0.0
    for k in range(n):
        a = (-lam * (e - e_prev) - g * (ev + lam * e)) / ts     # error acceleration of sample k
        if model == "euler":
            e_new, ev_new = e + ts * ev, ev + ts * a
        elif model == "zoh":
            e_new, ev_new = e + ts * ev + ts ** 2 / 2 * a, ev + ts * a
        else:                                                  # held acceleration of the previous sample
            e_new, ev_new = e + ts * ev + ts ** 2 / 2 * a_prev, ev + ts * a_prev
            a_prev = a
        e_prev, e, ev = e, e_new, ev_new
        if k >= n - 200:
            tail = max(tail, abs(e))
    return tail


@pytest.mark.parametrize("model,g", [("euler", 1.0), ("zoh", 1.0), ("zoh_delay", 0.7),
                                     ("euler", 0.5), ("zoh", 0.5), ("zoh_delay", 0.5)])
def test_recursion_decays_just_inside_and_grows_just_outside_the_limit(model, g):
    lam = 5.0
    x_hi = linear.stable_set(model, g)[0][1]
    ts_max = linear.max_stable_ts(linear.stable_set(model, g), lam)
    assert ts_max == pytest.approx(x_hi / lam)
    assert iterate(model, lam, 0.99 * ts_max, g, 20000) < 1e-3
    assert iterate(model, lam, 1.01 * ts_max, g, 20000) > 1e3


@pytest.mark.parametrize("model", linear.MODELS)
def test_stable_flag_matches_the_reported_interval(model):
    lam = 5.0
    for ts in np.linspace(0.002, 0.4, 60):
        rep = linear.loop_report(model, lam, float(ts), 0.7)
        lo, hi = rep["stable_lambda_ts"]
        assert rep["stable"] == (lo < lam * ts < hi)


def test_prediction_rule_and_model_of_a_setup():
    assert linear.predict(True, True) == linear.predict(True, False) == "converged"
    assert linear.predict(False, True) == "chattering"
    assert linear.predict(False, False) == "diverged"
    assert linear.model_for(False, "gauss-seidel") == "zoh"
    assert linear.model_for(False, "gauss-seidel", plant_integrator_euler=True) == "euler"
    assert linear.model_for(True, "gauss-seidel") == "zoh_delay"
    assert linear.model_for(False, "jacobi") == "zoh_delay"
    assert linear.model_for(True, "jacobi", plant_integrator_euler=True) is None
    # m Euler steps per sample (m > 1) is not the thesis' difference model; the accurate plant does not care
    assert linear.model_for(False, "gauss-seidel", plant_integrator_euler=True, plant_substeps=2) is None
    assert linear.model_for(False, "gauss-seidel", plant_integrator_euler=False, plant_substeps=4) == "zoh"
    assert linear.model_for(True, "gauss-seidel", plant_integrator_euler=False, plant_substeps=4) == "zoh_delay"


def test_thesis_table_predictions():
    # docs/model.md section 4; euler agrees with the thesis' stable/diverges statements
    table = {(5, 0.01, 0.02): ("converged", "converged", "chattering"),
             (5, 0.05, 0.02): ("converged", "converged", "chattering"),
             (5, 0.2, 0.02): ("diverged", "converged", "diverged"),
             (10, 0.05, 0.05): ("converged", "converged", "diverged"),
             (50, 0.02, 0.05): ("diverged", "converged", "diverged")}
    for (lam, ts, phi), want in table.items():
        r = linear.analyze(lam=lam, ts=ts, alpha=0.5, gamma=0.01, phi=phi)
        assert tuple(r["models"][m]["prediction"] for m in linear.MODELS) == want, (lam, ts, phi)


# --------------------------------------------------------------------------- the command


KEYS = {"poles", "spectral_radius", "stable", "max_stable_ts", "stable_lambda_ts"}


def run_json(capsys, *argv):
    assert main(["analyze", "--json", *argv]) == 0
    return json.loads(capsys.readouterr().out)


def test_cli_json_interface(capsys):
    r = run_json(capsys)
    assert {"beta", "models", "warnings", "conditions"} <= set(r)
    assert r["beta"] == pytest.approx(0.5 + 0.01 / 0.02)
    assert set(r["models"]) == set(linear.MODELS) | {"zoh_fractional"}      # issue 15: the d-dependent model
    assert r["law"] == "thesis" and r["delay_fraction"] == 0.0
    for model, m in r["models"].items():
        assert KEYS | {"reaching", "prediction"} <= set(m)
        assert KEYS <= set(m["reaching"])
        assert m["prediction"] in linear.OUTCOMES
        assert len(m["poles"]) == dict(linear.ORDER, zoh_fractional=4)[model] and all(len(p) == 2 for p in m["poles"])
        assert m["spectral_radius"] == pytest.approx(max(math.hypot(*p) for p in m["poles"]))
    assert {"reaching", "phi_gt_gamma", "rule_of_thumb"} <= set(r["conditions"])
    assert all(isinstance(c["met"], bool) for c in r["conditions"].values())
    assert r["models"]["euler"]["max_stable_ts"] == pytest.approx((math.sqrt(5) - 1) / 2 / 5, rel=1e-6)


def test_cli_scenario_flags_and_set(capsys):
    r = run_json(capsys, "thesis-fig35", "--ts", "0.01")
    assert r["inputs"]["lambda"] == 50 and r["inputs"]["Ts"] == 0.01 and r["inputs"]["phi"] == 0.05
    assert r["applies"] == "zoh"
    r = run_json(capsys, "--set", "controller.phi=0.05")
    assert r["inputs"]["phi"] == 0.05 and r["beta"] == pytest.approx(0.7)
    r = run_json(capsys, "thesis-fig19", "--set", "controller.computation_delay=true")
    assert r["applies"] == "zoh_delay"
    r = run_json(capsys, "--phi", "0.01")     # phi = gamma: allowed, the condition is reported not met
    assert r["conditions"]["phi_gt_gamma"]["met"] is False


@pytest.mark.parametrize("argv,text", [
    (["--alpha", "2.5"], "controller.alpha = 2.5 is outside (0, 2)"),
    (["--alpha", "0"], "controller.alpha = 0.0 is outside (0, 2)"),
    (["--lambda", "0"], "controller.lambda = 0.0 is outside (0, inf)"),
    (["--ts", "-0.01"], "controller.Ts = -0.01 is outside (0, inf)"),
    (["--phi", "0"], "controller.phi = 0.0 is outside (0, inf)"),
    (["--gamma", "-1"], "controller.gamma = -1.0 is outside [0, inf)"),
    (["--lambda", "nan"], "controller.lambda = nan is not a finite number"),
    (["--ts", "inf"], "controller.Ts = inf is not a finite number"),
    (["thesis-fig13", "--set", "controller.alpha=3"], "controller.alpha = 3 is outside (0, 2)"),
])
def test_cli_refuses_bad_values_with_one_line(capsys, argv, text):
    assert main(["analyze", *argv]) == 2
    out = capsys.readouterr()
    assert out.out == ""
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and text in lines[0]


def test_cli_text_and_plots(capsys, tmp_path):
    folder = tmp_path / "figs"
    assert main(["analyze", "--plots", str(folder)]) == 0
    out = capsys.readouterr().out
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["outcome_regions.png", "root_locus.png", "stability_regions.png"]
    for name in names:
        data = (folder / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20000
        assert str(folder / name) in out
    assert "zoh_delay" in out and "chattering" in out and "empty" in out


def test_cli_help_explains_models(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["analyze", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for word in ("euler", "zoh_delay", "--lambda", "[1/s]", "--json", "--plots"):
        assert word in text
