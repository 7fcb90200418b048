"""cosim.decide: early decisions, on signals whose outcome is known by construction and on known loops.

Two computations of one outcome throughout: the tail test (classify.classify over the last 20 % of the
whole run) and the early rule on the run's first windows.  The synthetic signals are fed window by
window as the judge feeds them (the envelope and the sign changes of each window); the co-simulated
loops run twice in one session, to the stop time and with ``early_stop``: the decided outcome is the
full run's, the early run's rows are the full run's first rows bit for bit, and the decision's figures
are the tail test's on the rows of its virtual tail.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import orch_helpers as H
from scara_cosim import engines
from scara_cosim.cosim import classify, decide, runner
from scara_cosim.cosim.columns import ColumnStore
from scara_cosim.system import scenario

PHI, OMEGA = 0.02, 1.0
FLOOR = classify.FLOOR_PHI * PHI


def _classify_full(s: np.ndarray, ts: float) -> str:
    """The tail test over the whole series s (one joint; the other zero), sampled every ts."""
    t = np.arange(len(s)) * ts
    stop = t[-1]
    st = classify.TailStats(t_tail=(1 - classify.TAIL) * stop, t_mid=(1 - classify.TAIL / 2) * stop)
    st.update(t, (s, s), (s, np.zeros_like(s)))
    return classify.classify(st, PHI, ts, False, OMEGA)


def _decide(s: np.ndarray, ts: float):
    """The rule over s (n + 1 samples: t = 0 .. n ts) fed window by window as Sliding.window feeds it."""
    n = len(s) - 1
    d = decide.Decider(n, ts, OMEGA, PHI, PHI, classify.S_BOUND)
    w = d.W
    last = 0.0
    for k in range(len(s) // w):
        x = s[k * w:(k + 1) * w]
        sg = np.sign(x)
        sg = sg[sg != 0]
        c = int(np.count_nonzero(sg[1:] != sg[:-1])) + int(bool(last) and sg.size > 0 and sg[0] != last)
        last = float(sg[-1]) if sg.size else last
        a = float(np.max(np.abs(x)))
        out = d.window(a, (a, a), (c, 0), FLOOR)
        if out is not None:
            return d, out
    return d, None


def _alternating(n: int) -> np.ndarray:
    return (-1.0) ** np.arange(n + 1)


# -- the rule on signals whose outcome is known ----------------------------------------------------

def test_a_geometric_decay_inside_the_layer_is_decided_converged_by_its_measured_ratio():
    ts, n = 0.005, 4000
    r = 0.994                                        # per sample: a2 / a1 over 0.1 n = 400 samples is r^400
    s = 0.5 * PHI * r ** np.arange(n + 1) * _alternating(n)
    assert _classify_full(s, ts) == "converged"
    d, out = _decide(s, ts)
    assert out is not None and (out.reason, out.outcome) == ("decay", "converged")
    assert d.W == 100 and d.L == 4
    # the measured ratio is the decay over one half of the tail, computed here from r
    assert out.figures["ratio"] == pytest.approx(r ** 400, rel=1e-9) and r ** 400 < decide.DECAY_DECIDED
    # decided as soon as the decay is seen over the virtual tail and the half-tail before it
    assert out.window == 3 * d.L
    assert out.window * d.W < n


def test_the_fall_of_a_transient_to_a_steady_response_is_not_taken_for_a_decay():
    """One window of transient, then a steady response (a tracking loop's first samples): the virtual
    tail's ratio is tiny, but the half-tail before it shows no decay: not "decay"."""
    d = decide.Decider(2000, 0.1, OMEGA, 1e-6, None, 50.0, tail_n=200)      # L = 1: spans of one window
    assert d.L == 1
    outs = [d.window(0.05, (a, a), (4, 4), 1e-3) for a in (800.0, 2.84, 2.84)]
    assert outs[1] is None                                    # (800 -> 2.84: no span before it yet)
    assert outs[2] is None or outs[2].reason != "decay"


def test_switching_that_stops_within_the_virtual_tail_is_not_chattering():
    """Enough sign changes over the whole virtual tail, but in its first half only: not "switching"."""
    d = decide.Decider(4000, 0.005, OMEGA, PHI, PHI, classify.S_BOUND)
    L = d.L
    first = [d.window(1.2 * PHI, (1.2 * PHI,) * 2, (95, 95), FLOOR) for _ in range(L)]
    last = [d.window(1.2 * PHI, (1.2 * PHI,) * 2, (5, 5), FLOOR) for _ in range(L)]
    assert all(o is None for o in first + last)
    total = (95 + 5) * L * d.c_scale                           # the virtual tail's count, over the tail
    assert total >= decide.MARGIN * d.c_thr                   # what the whole count alone would accept


def test_a_decay_in_the_uncertain_band_is_not_decided_by_its_ratio_but_below_the_floor():
    ts, n = 0.005, 4000
    r = 0.4 ** (1 / 400)                              # a2 / a1 = 0.4: between DECAY_DECIDED and DECAY_RATIO
    assert decide.DECAY_DECIDED < 0.4 < classify.DECAY_RATIO
    s = 0.5 * PHI * r ** np.arange(n + 1) * _alternating(n)
    d, out = _decide(s, ts)
    assert out is not None and out.reason == "floor"
    # the first window after which the last half of the virtual tail is below floor / MARGIN
    k = next(k for k in range(2 * d.L, n // d.W)
             if np.max(np.abs(s[(k - d.L) * d.W:k * d.W])) <= FLOOR / decide.MARGIN)
    assert out.window == k
    assert _classify_full(s, ts) == "converged"


def test_steady_switching_is_decided_chattering_and_its_count_is_the_tails():
    ts, n = 0.005, 4000
    s = 1.2 * PHI * _alternating(n)
    assert _classify_full(s, ts) == "chattering"
    d, out = _decide(s, ts)
    assert out is not None and (out.reason, out.outcome) == ("switching", "chattering")
    # a sign change at every sample: the tail (0.2 n samples) holds 0.2 n of them
    assert out.figures["sign_changes_per_tail"] == pytest.approx(0.2 * n, rel=0.01)
    assert out.window == 2 * d.L


def test_switching_at_a_rate_near_the_threshold_is_left_to_the_tail():
    ts, n = 0.005, 4000
    # a sign change every 7 samples: 0.14 per sample, between the threshold (0.1) and MARGIN times it
    k = np.arange(n + 1)
    s = 1.2 * PHI * np.where((k // 7) % 2 == 0, 1.0, -1.0)
    assert _classify_full(s, ts) == "chattering"
    _, out = _decide(s, ts)
    assert out is None


def test_sustained_growth_is_decided_diverged_a_growth_that_ends_in_a_plateau_is_not():
    ts, n = 0.005, 8000
    k = np.arange(n + 1)
    grow = PHI * 1.004 ** k * _alternating(n)        # x 24.6 per half of the tail (800 samples)
    d, out = _decide(grow, ts)
    assert out is not None and (out.reason, out.outcome) == ("growth", "diverged")
    assert out.window == 3 * d.L                     # three half-tails of growth: the first that can show it
    assert out.figures["growth_ratio"] == pytest.approx(1.004 ** 800, rel=1e-6)
    # the same growth up to a limit cycle at 30 phi (the tail test: chattering): no growth decision
    plateau = np.minimum(np.abs(grow), 30 * PHI) * _alternating(n)
    assert _classify_full(plateau, ts) == "chattering"
    _, out = _decide(plateau, ts)
    assert out is not None and out.outcome == "chattering"


def test_a_plateau_that_could_still_reach_the_bound_is_decided_only_once_it_no_longer_can():
    # steady switching at 0.4 x S_BOUND: growing at the edge of what still looks steady (STEADY's upper
    # end per half-tail), it would pass the bound before the end, until the end is near enough
    ts, n = 0.01, 20000
    s = 0.4 * classify.S_BOUND * _alternating(n)
    d, out = _decide(s, ts)
    first = next(k for k in range(2 * d.L, n // d.W + 1)
                 if 0.4 * decide.STEADY[1] ** ((n - k * d.W) / (0.1 * n)) < 1.0)
    assert first > 2 * d.L
    assert out is not None and out.reason == "switching" and out.window == first
    assert _classify_full(s, ts) == "chattering"


def test_below_the_floor_but_growing_is_not_converged():
    ts, n = 0.005, 4000
    k = np.arange(n + 1)
    # far below the floor, growing by x 3 per half-tail: the floor rule must not call it converged
    s = 1e-9 * 3.0 ** (k / 400) * _alternating(n)
    d, out = _decide(s, ts)
    assert out is None or out.reason != "floor"


def test_a_run_too_short_for_a_virtual_tail_is_never_decided():
    d = decide.Decider(150, 0.1, OMEGA, PHI, PHI, classify.S_BOUND)
    assert not d.enabled
    for _ in range(10):
        assert d.window(0.0, (0.0, 0.0), (0, 0), FLOOR) is None


def test_windows_grow_with_the_run_and_hold_about_four_per_half_tail():
    assert decide.window_samples(2000) == 100 and decide.window_samples(4000) == 100
    assert decide.window_samples(40000) == 1000
    for n in (2000, 4000, 8000, 20000, 40000, 100000):
        w = decide.window_samples(n)
        assert w % decide.W == 0 and 2 <= 0.1 * n / w < 2 * decide.HALF_WINDOWS


# -- known loops: the full run and the early run in one session ------------------------------------

@pytest.fixture(scope="module")
def session(tmp_path_factory):
    with engines.Session("fmpy", H.built_fmus(tmp_path_factory)) as s:
        yield s


def _thesis(ts: float, lam: float, stop: float):
    """The thesis setup (Euler plant) at Ts [s], lambda [1/s], for ``stop`` [s] in whole samples."""
    return scenario.load(None, ["plant.integrator=1", f"controller.Ts={ts!r}", f"controller.lambda={lam!r}",
                                f"experiment.stop_time={scenario.whole_samples(stop, ts)!r}"])


def _both(session, sc):
    """(full summary, full rows, early summary, early rows) of one scenario."""
    out = []
    for early in (False, True):
        system = session.prepare(sc)
        store = ColumnStore(("time",) + tuple(c.name for c in system.columns), runner.rows(system))
        summary = session.simulate(system, None, store=store, prepared=True, early_stop=early)
        out += [summary, np.array(store.table())]
    return out


# (Ts [s], lambda [1/s], stop time [s], the full run's outcome): thesis setup (Euler plant), phi = 0.02
LOOPS = [(0.01, 5.0, 20.0, "converged"),            # thesis-fig13's values
         (0.010652, 56.97436, 20.0, "converged"),   # near the inside limit: decays at 0.33 per window
         (0.01171, 55.46154, 20.0, "chattering"),   # just past it: a limit cycle at about 2.5 phi
         (0.06, 20.0, 20.0, "diverged")]           # past both limits


@pytest.mark.parametrize("ts,lam,stop,expected", LOOPS, ids=[o for *_, o in LOOPS])
def test_a_cell_decided_early_gives_the_full_runs_outcome(session, ts, lam, stop, expected):
    sc = _thesis(ts, lam, stop)
    full, rows_full, early, rows_early = _both(session, sc)
    assert full["outcome"] == expected and full["complete"] and "early_stop" not in full
    assert early["outcome"] == expected and early["complete"]
    n = len(rows_early)
    assert np.array_equal(rows_early, rows_full[:n])         # the same run, stopped: bit for bit
    assert early["rows"] == n and early["t_end"] == rows_early[-1, 0]
    es = early["early_stop"]
    if expected == "diverged":                              # the bound decides, at the same sample
        assert early["stop_reason"] == "diverged" and es["decided_by"] == "bound"
        assert early["t_diverged"] == full["t_diverged"] and n == len(rows_full)
        return
    assert early["stop_reason"] == "decided" and es["decided_by"] in decide.REASONS
    assert decide.OUTCOME_OF[es["decided_by"]] == expected
    assert es["t_decided"] == early["t_end"] < early["stop_time"] == sc.experiment["stop_time"]
    assert n < 0.6 * len(rows_full)                          # it stopped well before the end
    # the decision's tail figures are the tail test's on its virtual tail, computed here from the rows
    f = es["figures"]
    t = rows_early[:, 0]
    names = ("time",) + tuple(c.name for c in session.prepare(sc).columns)
    col = {k: rows_early[:, i] for i, k in enumerate(names)}
    st = classify.TailStats(t_tail=f["t_tail"], t_mid=f["t_mid"])
    st.update(t, (col["e1"], col["e2"]), (col["s1"], col["s2"]))
    assert early["max_abs_s_tail"] == st.max_s and early["sign_changes_tail"] == st.sign_changes
    assert max(st.max_s_first, st.max_s_last) == max(f["a1"], f["a2"])
    assert classify.classify(st, 0.02, ts, False, 1.0) == expected
    assert f["t_mid"] - f["t_tail"] == pytest.approx(f["t"] + ts - f["t_mid"], abs=1e-9)   # two equal halves


def test_without_early_stop_the_summary_is_todays(session):
    sc = _thesis(0.01, 5.0, 3.0)
    a = session.simulate(sc, None)
    b = session.simulate(sc, None, early_stop=False)
    for s in (a, b):
        s.pop("wall_time_s"), s.pop("real_time_factor")
    assert a == b and "early_stop" not in a and a["stop_reason"] == "completed" and a["t_end"] == 3.0


def test_a_decided_run_writes_a_complete_result_folder(session, tmp_path):
    sc = _thesis(0.01, 5.0, 20.0)
    s = session.simulate(sc, tmp_path / "run", early_stop=True)
    assert s["stop_reason"] == "decided" and s["complete"]
    names = sorted(p.name for p in (tmp_path / "run").iterdir())
    assert names == ["result.csv", "scenario.toml", "summary.json", "units.json"]
    header, data = H.read_csv(tmp_path / "run" / "result.csv")
    assert len(data) == s["rows"] and data[-1, 0] == s["t_end"] and math.isclose(data[1, 0], 0.01)


def test_an_undecided_run_goes_to_its_stop_time_and_the_tail_decides(session):
    """1 s at Ts = 0.01 s: 100 samples, too few for a virtual tail of two windows: the rule never
    decides, the run is the full run (rows bit for bit) and its tail test decides ("tail")."""
    sc = _thesis(0.01, 5.0, 1.0)
    full, rows_full, early, rows_early = _both(session, sc)
    assert np.array_equal(rows_early, rows_full)
    assert early["stop_reason"] == full["stop_reason"] == "completed" and early["t_end"] == full["t_end"] == 1.0
    assert early["early_stop"]["decided_by"] == "tail" and "t_decided" not in early["early_stop"]
    assert (early["outcome"], early["max_abs_s_tail"]) == (full["outcome"], full["max_abs_s_tail"])


@pytest.mark.parametrize("bad", ["soon", -1.0, 0, float("nan"), None])
def test_simulate_early_stop_must_be_a_flag_or_a_positive_time(tmp_path, bad):
    import scara_cosim
    with pytest.raises(scara_cosim.ScenarioError) as exc:
        scara_cosim.simulate(None, out=tmp_path / "run", early_stop=bad)
    assert str(exc.value) == f"early_stop={bad!r}: must be True, False or a time T in (0, 1e6) s"
    assert not (tmp_path / "run").exists()
