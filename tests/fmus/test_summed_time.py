"""Hosts that sum their time (t += h): the controller FMU takes their points as the sample instants.

A host that sums its steps drifts from k Ts by rounding: fmpy's simulate_ssp, stepping 0.01 s, is
1e-9 Ts off after 9169 steps, where the controller used to refuse the step as one crossing the
instant.  The controller now takes a point within time_tolerance (controller/fmu.py: at most
(n + 3) eps |t| after n steps, between 1e-9 Ts and 1e-4 of the step) as the instant.  Pinned here:

* the rule's known values, and that it covers the drift of real summation (t += Ts over 2e5 steps)
  for the periods of the module docstring with a margin of 4;
* a host loop of plain FMU2Slave calls, plant + controller, summing its time over 8000 samples
  (past the old tolerance, which each test checks the drift exceeds) under every delay mode (none,
  computation_delay, delay_fraction = 0.5 landing on t_k + Ts / 2 by summing half steps) runs
  without a refused step and gives the index-timed loop's rows: the same sampled reference bit for
  bit (it depends on k alone), the plant and the torques to rounding (the plant integrates from
  each host's own t);
* a step that ends beyond an instant (or beyond t_k + d Ts) by more than the tolerance is refused
  with the same message, early (the floor 1e-9 Ts) and late (the grown tolerance); by less, it
  is the instant.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from scara_cosim.controller.fmu import time_tolerance

DISCARD = 2
EPS = 2.0 ** -52
# a design that converges in all three delay modes at Ts = 0.1 s (analyze: zoh, zoh_delay and
# zoh_fractional inside-loop stable), so that 8000 samples are 800 s of tracking, not of a divergence
DESIGN = {"Ts": 0.1, "lambda": 1.0, "alpha": 0.3, "phi": 0.2, "gamma": 0.02}
N_SAMPLES = 8000        # the summed instants pass 1e-9 Ts after 7415 (steps of Ts) / 7122 (of Ts / 2)
PLANT_OUT = ("q1", "q2", "qd1", "qd2")
CTRL_OUT = ("tau1", "tau2", "s1", "s2", "e1", "e2", "q1_d", "q2_d")
MODES = {   # name: (controller parameters, host steps per sample)
    "no delay": ({}, 1),
    "computation_delay": ({"computation_delay": True}, 1),
    "delay_fraction 0.5": ({"delay_fraction": 0.5}, 2),
}


@pytest.mark.parametrize("t, t0, h, Ts, want", [
    (0.5, 0.0, 0.01, 0.01, 1e-11),                       # 50 steps: (53) eps 0.5 = 5.9e-15, the floor
    (20.0, 0.0, 0.01, 0.01, 1e-11),                      # 2000 steps: 8.9e-12, still the floor
    (1000.0, 0.0, 0.01, 0.01, 100003 * EPS * 1000.0),    # 1e5 steps: 2.2e-8 s = 2.2e-6 Ts
    (1000.0, 0.0, 1e-3, 1e-3, 1e-7),                     # 1e6 steps: 2.2e-7 s, capped at 1e-4 h
    (1000.0, 0.0, 1e-3, 0.01, 1e-7),                     # plant substeps Ts / 10: 1e-4 of the step
    (1000.0, 0.0, 1e-7, 0.01, 1e-11),                    # Ts / 1e5: 1e-4 h = 1e-11 s, the floor
    (1e6 + 1.0, 1e6, 0.01, 0.01, 103 * EPS * (1e6 + 1.0)),   # from t0 = 1e6 s: the ulps of t0
    (1e6, 0.0, 0.3, 0.1, 1e-5),                          # a step longer than Ts: 1e-4 Ts, not 1e-4 h
])
def test_time_tolerance_known_values(t, t0, h, Ts, want):
    assert time_tolerance(t, t0, h, Ts) == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("Ts", [1e-3, 0.005, 0.01, 0.013, 0.05, 0.2])
def test_the_tolerance_covers_real_summation_fourfold(Ts):
    """t += Ts, 2e5 steps: every instant's drift from k Ts is at most a quarter of the tolerance."""
    t, worst, drift = 0.0, 0.0, 0.0
    for k in range(1, 200_001):
        t += Ts
        e = abs(t - k * Ts)
        worst = max(worst, e / time_tolerance(t, 0.0, Ts, Ts))
        drift = max(drift, e)
    print(f"Ts = {Ts}: summed 2e5 steps, drift {drift / Ts:.3g} Ts, at most {worst:.3f} of the tolerance")
    assert drift > 1e-9 * Ts            # the old tolerance: this host was refused
    assert worst <= 0.25


def _loop(instantiate, params, M, summed):
    """Gauss-Seidel host of plain FMU2Slave calls: at each point set the controller's inputs from the
    plant, read its outputs, give the torques to the plant, step both by h = Ts / M.  Time summed
    (t += h) or from the index (t = n h).  Rows (t, plant outputs, controller outputs)."""
    p, c = instantiate("ScaraPlant"), instantiate("DsmcController")
    p.init()
    c.init(**DESIGN, **params)
    plant, ctrl = p.slave, c.slave
    vy, vq, vu = [p.vr(n) for n in PLANT_OUT], [c.vr(n) for n in PLANT_OUT], [c.vr(n) for n in CTRL_OUT]
    vtau = [p.vr("tau1"), p.vr("tau2")]
    h = DESIGN["Ts"] / M
    rows = []
    t = 0.0
    for n in range(N_SAMPLES * M):
        y = plant.getReal(vy)
        ctrl.setReal(vq, y)
        u = ctrl.getReal(vu)
        plant.setReal(vtau, u[:2])
        rows.append((t, *y, *u))
        plant.doStep(t, h)
        ctrl.doStep(t, h)
        t = t + h if summed else (n + 1) * h
    return np.array(rows)


# 2 x 8000 samples through the FMUs per mode, five times as long under coverage: the first mode is
# measured, the delay modes run untraced (pytest-cov's no_cover; their lines run in tests/cosim/test_delay_fraction.py)
@pytest.mark.parametrize("mode", [m if m == "no delay" else pytest.param(m, marks=pytest.mark.no_cover) for m in MODES])
def test_a_host_summing_its_time_runs_the_index_timed_loop(instantiate, mode):
    params, M = MODES[mode]
    summed = _loop(instantiate, params, M, summed=True)         # raises on a refused step
    indexed = _loop(instantiate, params, M, summed=False)
    Ts = DESIGN["Ts"]
    k = np.arange(len(indexed)) / M                             # sample (or t_k + Ts / 2) of each row
    drift = np.abs(summed[:, 0] - indexed[:, 0])
    print(f"{mode}: {len(summed)} summed steps, drift up to {drift.max() / Ts:.3g} Ts "
          f"(the index-timed times: {np.abs(indexed[:, 0] - k * Ts).max() / Ts:.2g} Ts)")
    assert drift.max() > 1e-9 * Ts                              # past the old tolerance
    assert drift.max() < 1e-7 * Ts                              # rounding, not a lost step
    # the sampled reference depends on k alone: bit for bit, so every sample is taken at the same k
    qd = [1 + len(PLANT_OUT) + CTRL_OUT.index(n) for n in ("q1_d", "q2_d")]
    assert np.array_equal(summed[:, qd], indexed[:, qd])
    # the plant integrates [t, t + h] at each host's rounding of t: the loop converges, so that
    # stays at rounding (measured 6e-13 rad, 5e-11 N.m); a sample late or lost would be 1e-3 or more
    dq = np.abs(summed[:, 1:5] - indexed[:, 1:5]).max()
    dtau = np.abs(summed[:, 5:7] - indexed[:, 5:7]).max()
    print(f"{mode}: max |summed - indexed| = {dq:.2g} rad (q, qd), {dtau:.2g} N.m (tau)")
    assert dq <= 1e-11 and dtau <= 1e-9
    # and it is the tracking loop: on the reference (amplitude 1 rad) to a few hundredths, torques not zero
    e = np.abs(indexed[-200:, 1 + len(PLANT_OUT) + CTRL_OUT.index("e1")]).max()
    print(f"{mode}: |e1| over the last 20 s at most {e:.3g} rad")
    assert e < 0.05
    assert np.abs(indexed[:, 1 + len(PLANT_OUT)]).max() > 1.0


def _summed_controller(instantiate, params, M, samples):
    """A controller stepped alone by a summing host for ``samples`` samples of DESIGN's Ts, M steps
    each, with fixed inputs: (instance, its time)."""
    c = instantiate("DsmcController")
    c.init(**DESIGN, **params)
    c.set(q1=0.1, q2=0.2, qd1=0.0, qd2=0.0)
    h = DESIGN["Ts"] / M
    t = 0.0
    for _ in range(samples * M):
        c.slave.doStep(t, h)
        t += h
    return c, t


def _try(c, t, t_end):
    """Step from ``t`` to ``t_end`` [s]: None if taken, else the message of the refusal."""
    try:
        c.slave.doStep(t, t_end - t)
    except FMICallException as exc:
        assert exc.status == DISCARD
        return c.messages[-1].text
    return None


@pytest.mark.parametrize("samples", [1, N_SAMPLES])
def test_a_step_beyond_the_tolerance_still_crosses_the_instant(instantiate, samples):
    """Early the tolerance is the floor 1e-9 Ts; after 8000 summed steps of Ts = 0.1 s (t = 800 s) it is
    (8003) eps 800 s = 1.42e-9 s = 1.42e-8 Ts.  Beyond it by a fifth: refused, as before; within it:
    the instant (the next full sample step is taken)."""
    Ts = DESIGN["Ts"]
    tol = 1e-9 * Ts if samples == 1 else 8003 * EPS * 800.0
    c, t = _summed_controller(instantiate, {}, 1, samples)
    assert time_tolerance(t, 0.0, Ts, Ts) == pytest.approx(tol, rel=1e-3)
    t_next = (samples + 1) * Ts
    msg = _try(c, t, t_next + 1.2 * tol)
    assert msg == (f"controller: the step from t = {t!r} s of {t_next + 1.2 * tol - t!r} s crosses the sample "
                   f"instant {t_next!r} s without landing on it (Ts = {Ts!r} s): every sample instant k Ts "
                   f"must be a communication point")
    assert _try(c, t, t_next + 0.8 * tol) is None
    t_end = t_next + 0.8 * tol
    assert _try(c, t_end, t_end + Ts) is None       # it was the instant: the next instant is a sample away
    assert _try(c, t_end + Ts, t_end + 2.5 * Ts) is not None


@pytest.mark.parametrize("samples", [1, N_SAMPLES])
def test_a_step_beyond_the_tolerance_still_crosses_t_k_plus_d_ts(instantiate, samples):
    """With delay_fraction = 0.5 a host summing half steps of Ts = 0.1 s for 8000 samples is at 800 s
    after 16000 steps: tolerance (16003) eps 800 s = 2.84e-9 s (early: 1e-9 Ts)."""
    Ts = DESIGN["Ts"]
    tol = 1e-9 * Ts if samples == 1 else 16003 * EPS * 800.0
    c, t = _summed_controller(instantiate, {"delay_fraction": 0.5}, 2, samples)
    t_a = (samples + 0.5) * Ts
    assert time_tolerance(t_a, 0.0, Ts / 2, Ts) == pytest.approx(tol, rel=1e-3)
    msg = _try(c, t, t_a + 1.2 * tol)
    assert msg is not None and msg.startswith(f"controller: the step from t = {t!r} s of ")
    assert f"crosses t_k + d Ts = {t_a!r} s (delay_fraction d = 0.5, Ts = {Ts!r} s)" in msg
    assert _try(c, t, t_a + 0.8 * tol) is None
    assert _try(c, t_a + 0.8 * tol, (samples + 1) * Ts) is None
    assert c.get1("tau1") != 0.0                    # the sample taken at t_k is at the outputs
    assert not math.isnan(c.get1("tau1"))
