"""cosim.classify: the outcome of a run from its tail, on signals whose outcome is known by construction."""
from __future__ import annotations

import math

import numpy as np
import pytest

from scara_cosim.cosim import classify

PHI, TS, OMEGA = 0.02, 0.01, 1.0
STOP = 20.0


def _stats(s1, s2=None, e=None, stop=STOP, chunks=1, ts=TS):
    """TailStats of signals s1 (and s2, e) sampled every ``ts`` over [0, stop], fed in ``chunks`` pieces."""
    t = np.arange(len(s1)) * ts
    s2 = np.zeros_like(s1) if s2 is None else s2
    e = np.zeros_like(s1) if e is None else e
    st = classify.TailStats(t_tail=(1 - classify.TAIL) * stop, t_mid=(1 - classify.TAIL / 2) * stop)
    for idx in np.array_split(np.arange(len(t)), chunks):
        st.update(t[idx], (e[idx], e[idx]), (s1[idx], s2[idx]))
    return st


def _t():
    return np.arange(int(round(STOP / TS)) + 1) * TS


def _classify(s1, **kw):
    return classify.classify(_stats(s1, **kw), PHI, TS, False, OMEGA)


def test_a_decaying_sliding_variable_converges():
    assert _classify(0.5 * PHI * np.exp(-_t())) == "converged"


def test_switching_every_sample_at_a_steady_amplitude_is_chattering():
    t = _t()
    assert _classify(0.5 * PHI * (-1.0) ** np.arange(len(t))) == "chattering"


def test_the_smooth_residual_that_follows_the_reference_is_not_chattering():
    # a fast reference (20 rad/s) sampled coarsely (Ts = 0.1 s): s ~ 1e-4 sin(20 t) changes sign about
    # 25 times in the 4 s tail, more than MIN_SIGN_CHANGES and once every 1.6 samples, but only at the
    # reference's own rate: REF_FACTOR times that would be needed
    ts, omega = 0.1, 20.0
    t = np.arange(int(round(STOP / ts)) + 1) * ts
    st = _stats(1e-4 * np.sin(omega * t + 0.3), ts=ts)
    assert st.sign_changes["s1"] >= classify.MIN_SIGN_CHANGES
    assert classify.classify(st, PHI, ts, False, omega) == "converged"
    assert classify.classify(st, PHI, ts, False, 0.0) == "chattering"     # the reference rule decides


def test_an_oscillation_that_dies_out_in_the_tail_is_not_chattering():
    t = _t()
    s = 0.5 * PHI * (-1.0) ** np.arange(len(t)) * np.exp(-2.0 * np.maximum(t - 0.8 * STOP, 0.0))
    assert _classify(s) == "converged"


def test_switching_below_the_rounding_floor_is_not_chattering():
    t = _t()
    assert _classify(0.1 * classify.FLOOR_PHI * PHI * (-1.0) ** np.arange(len(t))) == "converged"


def test_growth_through_the_tail_is_divergence():
    t = _t()
    s = PHI * np.exp(np.maximum(t - 0.8 * STOP, 0.0))        # x e^2 = 7.4 over the tail's two halves
    assert _classify(s) == "diverged"
    assert classify.classify(_stats(np.zeros_like(t)), PHI, TS, True, OMEGA) == "diverged"


def test_growth_that_stays_inside_the_layer_is_not_divergence():
    t = _t()
    s = 1e-3 * PHI * np.exp(np.maximum(t - 0.8 * STOP, 0.0))
    assert _classify(s) == "converged"


def test_tail_statistics_do_not_depend_on_how_the_rows_arrive():
    rng = np.random.default_rng(3)
    t = _t()
    s1 = rng.normal(size=len(t)) * PHI
    s2 = np.sin(40 * t) * PHI
    e = rng.normal(size=len(t)) * 1e-3
    one, many = _stats(s1, s2, e), _stats(s1, s2, e, chunks=37)
    assert one == many
    assert one.reference_mismatch(1.0) == many.reference_mismatch(1.0) is not None
    tail = t >= 0.8 * STOP
    assert one.max_s == pytest.approx(max(np.abs(s1[tail]).max(), np.abs(s2[tail]).max()))
    assert one.max_e == pytest.approx(np.abs(e[tail]).max())
    signs = np.sign(s1[tail])
    assert one.sign_changes["s1"] == int(np.count_nonzero(signs[1:] != signs[:-1]))


def test_out_of_bounds():
    assert not classify.out_of_bounds(0.0, 1.0, 0.0, -1.0)
    assert classify.out_of_bounds(classify.Q_BOUND, 0.0, 0.0, 0.0)
    assert classify.out_of_bounds(0.0, 0.0, 0.0, -classify.S_BOUND)
    assert classify.out_of_bounds(math.nan, 0.0, 0.0, 0.0)
    assert classify.out_of_bounds(0.0, 0.0, math.inf, 0.0)


def test_thresholds_are_the_constants_in_use():
    th = classify.thresholds()
    assert th["q_bound_rad"] == classify.Q_BOUND and th["s_bound_rad_per_s"] == classify.S_BOUND
    assert th["min_sign_changes"] == classify.MIN_SIGN_CHANGES and th["tail_fraction"] == classify.TAIL
    assert set(classify.OUTCOMES) == {"converged", "chattering", "diverged"}


# -- slow oscillations of the loop's own (the reference-period rule) ----------------------------

SLOW_STOP, SLOW_TS = 100.0, 0.2       # 500 samples: a tail of 20 s = 3.2 reference periods


def _slow(s, stop=SLOW_STOP, ts=SLOW_TS, omega=OMEGA, phi=PHI):
    return classify.classify(_stats(s, stop=stop, ts=ts), phi, ts, False, omega)


def _slow_t(stop=SLOW_STOP, ts=SLOW_TS):
    return np.arange(int(round(stop / ts)) + 1) * ts


def test_a_slow_limit_cycle_not_at_the_reference_period_is_chattering():
    """The delayed map's slow corner: s oscillates with a period of 11 samples (2.2 s), 6.7 phi, for
    good: 2.9 x the reference's sign-change rate, below the fast-switching rules' 4 x."""
    t = _slow_t()
    s = 6.7 * PHI * np.sin(2 * np.pi * t / 2.2 + 0.4)
    st = _stats(s, stop=SLOW_STOP, ts=SLOW_TS)
    # fewer sign changes than REF_FACTOR times the reference's: the fast-switching rules miss it
    assert classify.MIN_SIGN_CHANGES <= st.sign_changes["s1"] < classify.REF_FACTOR * OMEGA / math.pi * 0.2 * SLOW_STOP
    # one reference period is 2.86 of its periods: s(t) - s(t - T_ref) reaches 2 sin(0.14 pi) = 0.87 of
    # it, less the interpolation's error bound at half a sample, 1/8 of the second difference 2 (1 - cos(2 pi
    # 0.2 / 2.2)) = 0.32 of it
    d2 = 2 * (1 - math.cos(2 * math.pi * SLOW_TS / 2.2))
    assert st.reference_mismatch(2 * math.pi / OMEGA) == pytest.approx(2 * math.sin(math.pi * 0.144) - d2 / 8,
                                                                       abs=0.03)
    # with Ts the lag is 2 T_ref (62.83 samples: 0.17 of a sample from whole): 5.71 of its periods
    assert st.reference_mismatch(2 * math.pi / OMEGA, SLOW_TS) == pytest.approx(
        2 * abs(math.sin(math.pi * 4 * math.pi / 2.2)) - 0.168 * 0.832 / 2 * d2, abs=0.03)
    assert _slow(s) == "chattering"


@pytest.mark.parametrize("ts", [0.01, 0.2, 0.8])
def test_a_response_at_the_reference_period_is_not_chattering_however_large(ts):
    """A stable loop's response to q_d = o - A cos(omega t), harmonics included, at 5 phi and more:
    periodic with 2 pi / omega.  Linear interpolation of the samples at t - T_ref is exact to
    (n omega Ts)^2 / 8 of harmonic n: at Ts = 0.8 s, 0.08 of the fundamental and 0.72 of the third."""
    t = _slow_t(ts=ts)
    s = 5 * PHI * (np.sin(OMEGA * t + 0.3) + 0.3 * np.sin(3 * OMEGA * t + 1.0))
    st = _stats(s, stop=SLOW_STOP, ts=ts)
    assert st.reference_mismatch(2 * math.pi / OMEGA) < (0.01 if ts < 0.1 else 0.6 * classify.PERIOD_MISMATCH)
    assert _slow(s, ts=ts) == "converged"


def test_the_slow_rule_needs_an_oscillation_outside_the_layer_that_does_not_decay():
    t = _slow_t()
    cycle = np.sin(2 * np.pi * t / 2.2)
    assert _slow(0.5 * PHI * cycle) == "converged"                              # inside the layer
    assert _slow(6.7 * PHI * cycle * np.exp(-0.1 * t) + 1e-9) == "converged"   # dies out
    st = _stats(6.7 * PHI * cycle, stop=SLOW_STOP, ts=SLOW_TS)
    assert classify.classify(st, 2e3 * PHI, SLOW_TS, False, OMEGA) == "converged"  # a wide layer holds it


def test_the_slow_rule_needs_a_tail_of_one_and_a_half_reference_periods():
    """A 20 s run has a 4 s tail, shorter than one period of 6.3 s: the rule does not apply."""
    t = _slow_t(stop=20.0)
    st = _stats(6.7 * PHI * np.sin(2 * np.pi * t / 2.2), stop=20.0, ts=SLOW_TS)
    assert st.reference_mismatch(2 * math.pi / OMEGA) is None
    assert classify.classify(st, PHI, SLOW_TS, False, OMEGA) == "converged"


@pytest.mark.parametrize("omega,ts", [(3.0, 0.2), (3.0, 0.3), (2 * math.pi, 0.15)])
def test_a_periodic_response_rich_in_harmonics_with_few_samples_a_period_is_not_chattering(omega, ts):
    """Review finding: thesis-fig25 at ref_omega = 3 (10.5 samples a reference period) has a response of
    the reference's period with strong 2nd and 3rd harmonics; linear interpolation at t - T_ref missed
    them by 0.4 of the amplitude and called it chattering.  The lag nearest whole samples and the
    interpolation's error bound leave it converged."""
    t = _slow_t(ts=ts)
    s = 5 * PHI * (0.4 * np.sin(omega * t + 0.3) + np.sin(2 * omega * t + 1.0) + 0.8 * np.sin(3 * omega * t))
    st = _stats(s, stop=SLOW_STOP, ts=ts)
    assert st.reference_mismatch(2 * math.pi / omega, ts) < 0.5 * classify.PERIOD_MISMATCH
    assert _slow(s, ts=ts, omega=omega) == "converged"
    # the same response plus a slow cycle of its own at 1.7 s, as large: still seen
    cycle = s + 5 * PHI * np.sin(2 * np.pi * t / 1.7)
    assert _slow(cycle, ts=ts, omega=omega) == "chattering"


@pytest.mark.parametrize("stop,ts,omega", [(100.6, 0.2, 3.0), (100.0, 0.15, 2 * math.pi), (100.1, 0.3, 1.0)])
def test_a_tail_that_starts_between_samples_compares_only_samples_of_the_tail(stop, ts, omega):
    """Review finding: with 0.8 stop off the sample grid, t - T_ref was clamped to the tail's first
    sample and a pure sinusoid at the reference's period looked like a mismatch."""
    t = _slow_t(stop=stop, ts=ts)
    s = 5 * PHI * np.sin(omega * t + 0.3)
    st = _stats(s, stop=stop, ts=ts)
    assert st.reference_mismatch(2 * math.pi / omega, ts) < 0.5 * classify.PERIOD_MISMATCH
    assert _slow(s, stop=stop, ts=ts, omega=omega) == "converged"
