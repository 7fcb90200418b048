"""Property-based tests (hypothesis): any allowed design runs to a classified end; anything just outside is refused.

* Inside the ranges: Ts, lambda, phi, gamma, alpha of the controller and the plant's
  inertias, masses, lengths and friction (J(q) positive definite), the integrator, the
  master algorithm, the computation delay, plant substeps, a reference amplitude and
  initial angles, for a few samples up to about 1 s.  Every run ends either classified
  (converged / chattering / diverged, ``complete`` true) or as a clean FMU failure
  (``stop_reason`` fmu_error, ``complete`` false, a message, the time reached); never
  an exception.  All runs go through ONE reused Master (instances reset between runs,
  re-instantiated after an fmi2Fatal), and at the end that Master still gives, bit for
  bit, what a fresh one gives.
* Just outside a range (the boundary itself where it is open, the nearest doubles
  beyond it, a little further, NaN, +-inf): scenario.resolve refuses with a UserError
  naming section.key and the allowed range.  A J(q) that is not positive definite is
  refused naming the inertia parameters.
* Long runs: the memory runner.simulate allocates does not grow with the run's length
  (the cheap check; benchmarks/long_run.py runs 2000 s at Ts = 1 ms and measures RSS).
"""
from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings, strategies as st

import orch_helpers as H
from scara_cosim.controller import variables as cv
from scara_cosim.cosim import results
from scara_cosim.errors import UserError
from scara_cosim.fmi_runtime import spec
from scara_cosim.plant import dynamics, variables as pv
from scara_cosim.system import scenario
from scara_cosim.system.arm import COLUMNS

OUTCOMES = ("converged", "chattering", "diverged")
# derandomize: the same 300 designs in every run (a fresh random draw once held a design whose plant
# integrates slowly, and the test took 150 s instead of 20 s)
SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)


@pytest.fixture(scope="module")
def master(tmp_path_factory):
    """The one Master every run of this module goes through."""
    m = H.make_master(H.built_fmus(tmp_path_factory))
    yield m
    m.close()


def log_uniform(lo: float, hi: float):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda x: 10.0 ** x)


@st.composite
def designs(draw):
    """Raw scenario sections with every drawn value inside its allowed range."""
    Ts = draw(log_uniform(1e-3, 0.5))
    samples = draw(st.integers(1, max(1, min(60, int(1.0 / Ts)))))
    plant = {
        "J1": draw(st.floats(0.0, 20.0)), "J2": draw(st.floats(0.0, 10.0)),
        "M1": draw(st.floats(0.0, 5.0)), "M2": draw(st.floats(0.0, 5.0)),
        "L1": draw(st.floats(0.0, 2.0)), "l1": draw(st.floats(0.0, 1.0)), "l2": draw(st.floats(0.0, 1.0)),
        "fc1": draw(st.floats(0.0, 2.0)), "fc2": draw(st.floats(0.0, 2.0)),
        "b1": draw(st.floats(0.0, 2.0)), "b2": draw(st.floats(0.0, 2.0)),
        "grav": draw(st.sampled_from([0.0, 9.81])),
        "q1_0": draw(st.floats(-3.0, 3.0)), "q2_0": draw(st.floats(-3.0, 3.0)),
        "qd1_0": draw(st.floats(-100.0, 100.0)),
        "integrator": draw(st.sampled_from([pv.ADAPTIVE, pv.EULER])),
        # tolerances anywhere in their ranges: one no double can meet makes the plant's step fail
        "rtol": draw(st.one_of(st.just(1e-11), log_uniform(1e-300, 0.5))),
        "atol": draw(st.one_of(st.just(1e-12), log_uniform(1e-300, 1.0))),
    }
    k = dynamics.coefficients(*(plant[n] for n in ("J1", "J2", "M1", "M2", "L1", "l1", "l2")))
    # keep J(q) clearly positive definite (an almost singular arm is a different test: its refusal)
    assume(dynamics.inertia_problem(k) is None and k.d > 1e-3
           and min((k.a + 2 * k.b * c) * k.d - (k.d + k.b * c) ** 2 for c in (-1.0, 1.0)) > 1e-3)
    controller = {
        "Ts": Ts,
        "lambda": draw(log_uniform(1e-2, 1e4)),
        "phi": draw(log_uniform(1e-6, 10.0)),
        "gamma": draw(st.one_of(st.just(0.0), log_uniform(1e-6, 10.0))),
        "alpha": draw(st.floats(0.0, 2.0, exclude_min=True, exclude_max=True)),
        "computation_delay": draw(st.booleans()),
        "ref_amp1": draw(st.floats(-2.0, 2.0)),
    }
    if draw(st.booleans()):     # the controller's nominal model: the plant's, or its own defaults
        controller.update({n: plant[n] for n in cv.NOMINAL})
        controller["grav"] = plant["grav"]
    return {
        "experiment": {"name": "prop", "stop_time": samples * Ts, "plant_substeps": draw(st.integers(1, 4))},
        "master": {"algorithm": draw(st.sampled_from(scenario.ALGORITHMS))},
        "plant": plant,
        "controller": controller,
    }


@SETTINGS
@given(data=designs())
def test_every_allowed_design_ends_classified_or_as_a_clean_fmu_failure(master, data):
    sc = scenario.resolve(data)                         # allowed: never refused
    s = master.simulate(sc, None)               # never raises
    event(f"{s['stop_reason']}: {s['outcome']}")
    stop = sc.experiment["stop_time"]
    if s["stop_reason"] == "fmu_error":
        assert s["complete"] is False and s["outcome"] is None
        assert s["message"].strip() and "failed at t = " in s["message"]
        assert 0.0 <= s["t_end"] <= stop
    else:
        assert s["complete"] is True, s
        assert s["outcome"] in OUTCOMES, s
        assert s["stop_reason"] in ("completed", "diverged")
        if s["stop_reason"] == "completed":
            assert s["t_end"] == stop and s["t_diverged"] is None
        else:
            assert s["outcome"] == "diverged" and 0.0 <= s["t_diverged"] <= stop
        assert s["rows"] >= 1


# -- just outside the ranges ---------------------------------------------------------------------

def _outside(var: spec.Variable):
    """Values just outside ``var``'s range: the open boundary itself, the nearest doubles beyond a
    boundary, a little further, and the non-finite values."""
    lo, hi, lo_closed, hi_closed, choices = spec.parse_range(var.range)
    if choices is not None:
        vals = [min(choices) - 1, max(choices) + 1, 10 ** 6, -(10 ** 6)]
        return st.sampled_from(vals)
    vals = [st.sampled_from([math.nan, math.inf, -math.inf])]
    if math.isfinite(lo):
        below = [np.nextafter(lo, -np.inf), lo - 1e-12 * max(1.0, abs(lo)), lo - 1.0]
        if not lo_closed:
            below.append(lo)
        vals.append(st.sampled_from([float(v) for v in below]))
        vals.append(st.floats(max_value=float(np.nextafter(lo, -np.inf)), min_value=lo - 1e6))
    if math.isfinite(hi):
        above = [np.nextafter(hi, np.inf), hi + 1e-12 * max(1.0, abs(hi)), hi + 1.0]
        if not hi_closed:
            above.append(hi)
        vals.append(st.sampled_from([float(v) for v in above]))
    return st.one_of(*vals)


RANGED = [("controller", v) for v in cv.TABLE if v.causality == spec.PARAMETER and v.range and v.type != spec.BOOLEAN] \
    + [("plant", v) for v in pv.TABLE if v.causality == spec.PARAMETER and v.range]


@st.composite
def just_outside(draw):
    section, var = draw(st.sampled_from(RANGED))
    return section, var, draw(_outside(var))


@settings(max_examples=300, deadline=None)
@given(case=just_outside())
def test_a_value_just_outside_its_range_is_refused_naming_the_key(case):
    section, var, value = case
    data = {section: {var.name: value}}
    assert spec.problem(section, var, value) is not None        # the strategy: outside indeed
    with pytest.raises(UserError) as info:
        scenario.resolve(data)
    msg = str(info.value)
    assert f"{section}.{var.name} = " in msg, msg
    assert var.range in msg, msg
    assert "\n" not in msg


@st.composite
def singular_arms(draw):
    """J22 = M2 l2^2 + J2 = 0 (no link 2 inertia), or det J(q) = 0 at q2 = 0 (point masses on the
    links only at the joints' far ends: J1 = J2 = 0 and no link-1 inertia about joint 1)."""
    L1, l2 = draw(st.floats(0.0, 2.0)), draw(st.floats(0.0, 1.0))
    if draw(st.booleans()):
        values = {"J1": draw(st.floats(0.0, 20.0)), "J2": 0.0, "M1": draw(st.floats(0.0, 5.0)), "M2": 0.0}
    else:
        values = {"J1": 0.0, "J2": 0.0, "M1": 0.0, "M2": draw(st.floats(0.1, 5.0))}
        l2 = draw(st.floats(0.01, 1.0))
    values.update(L1=L1, l2=l2, l1=draw(st.floats(0.0, 1.0)))
    return values


@settings(max_examples=100, deadline=None)
@given(values=singular_arms(), section=st.sampled_from(["plant", "controller"]))
def test_an_inertia_that_is_not_positive_definite_is_refused(values, section):
    k = dynamics.coefficients(*(values[n] for n in ("J1", "J2", "M1", "M2", "L1", "l1", "l2")))
    assume(dynamics.inertia_problem(k) is not None)     # (rounding may leave det J a hair above 0)
    with pytest.raises(UserError) as info:
        scenario.resolve({section: values})
    msg = str(info.value)
    assert "J1, J2, M1, M2, L1, l1, l2" in msg and "must be > 0" in msg, msg


# -- the reused Master is as good as new ---------------------------------------------------------

def test_the_reused_master_still_equals_a_fresh_one(master, tmp_path, tmp_path_factory):
    """After every run above (fmi2Fatal, Discard, early stops among them) the reused Master's
    instances give bit for bit what a fresh Master gives."""
    sc = H.load(None, [], 0.5)
    a = master.simulate(sc, tmp_path / "reused")
    with H.make_master(H.built_fmus(tmp_path_factory)) as fresh:
        b = fresh.simulate(sc, tmp_path / "fresh")
    assert a["complete"] and b["complete"]
    assert (tmp_path / "reused" / results.RESULT).read_bytes() == (tmp_path / "fresh" / results.RESULT).read_bytes()


# -- long runs: flat memory ----------------------------------------------------------------------

ROW_BYTES = len(COLUMNS) * 8          # one result row as the sink holds it (float64)
CHUNK = 4096                          # rows per flush (ResultSink's default)


def _peak_bytes(sc, folder, master) -> int:
    """Peak of Python and numpy allocations (tracemalloc) during one runner.simulate."""
    tracemalloc.start()
    try:
        s = master.simulate(sc, folder)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert s["complete"] and s["stop_reason"] == "completed", s["message"]
    return peak


# without coverage (pytest-cov's no_cover): tracemalloc would count coverage's own allocations, and
# these 220 s of runs took three times as long traced; the same runner lines run in the runs above
@pytest.mark.no_cover
@pytest.mark.parametrize("to_disk", [True, False], ids=["result-folder", "no-folder"])
def test_memory_does_not_grow_with_the_length_of_the_run(to_disk, master, tmp_path, monkeypatch):
    """20 s and 200 s at Ts = 0.01 s (2001 and 20001 rows; the Euler plant, for speed: the sink
    does not care), after a warm-up run.  Keeping the 18000 extra rows would take 18000 * 160 B
    = 2.9 MB more at the peak.  With a result folder the rows are streamed to disk and nothing
    per row stays in memory: the peak must grow by less than half of that (it is nearer to not
    growing than to keeping the rows; the peak of traced allocations varies by a few hundred kB
    with the garbage collector's timing and with whether a run fills a 4096-row chunk).  Without
    a folder (sweeps) the sink keeps the last HISTORY_ROWS rows for the tail of an early stop,
    here 1024 so that both runs exceed it: the peak may grow by those rows and two chunks (the
    kept ones, a new chunk and its copy), which is less than keeping every row."""
    monkeypatch.setattr(results, "HISTORY_ROWS", 1024)
    folder = (lambda name: tmp_path / name) if to_disk else (lambda name: None)
    _peak_bytes(H.load(None, ["plant.integrator=1"], 2.0), folder("warm"), master)   # first-run imports
    short = _peak_bytes(H.load(None, ["plant.integrator=1"], 20.0), folder("short"), master)
    long = _peak_bytes(H.load(None, ["plant.integrator=1"], 200.0), folder("long"), master)
    kept_rows_cost = (20001 - 2001) * ROW_BYTES
    bound = kept_rows_cost / 2 if to_disk else (results.HISTORY_ROWS + 2 * CHUNK) * ROW_BYTES
    assert bound < kept_rows_cost                         # the check tells keeping every row from not
    assert long - short < bound, (short, long, bound)
