"""studies/adaptive_stop.py: a cell runs longer only where its predicted loop is slow (issue 15)."""
from __future__ import annotations

import math

import numpy as np
import pytest

import orch_helpers as H
from scara_cosim.analysis import linear
from scara_cosim.studies import adaptive_stop
from scara_cosim.system import scenario


def _sc(x, extra=(), lam=5.0):
    Ts = x / lam
    return H.load(None, ["plant.integrator=1", f"controller.lambda={lam}", f"controller.Ts={Ts!r}", *extra],
                  stop_time=scenario.whole_samples(20.0, Ts))


def test_far_from_a_limit_the_scenario_stop_time_stays():
    sc = _sc(0.05)
    assert adaptive_stop.stop_time(sc) == sc.experiment["stop_time"]


def test_near_a_limit_the_slowest_mode_sets_the_length():
    """Thesis' Euler model at 1.005 x its inside limit: rho from the roots of the thesis' own cubic
    (linear.thesis_polynomial, docs/analysis.md section 2) for beta = 1 and for alpha = 0.5."""
    x = 1.005 * (math.sqrt(5) - 1) / 2
    sc = _sc(x)
    rho = [max(abs(np.roots(linear.thesis_polynomial(x, g)))) for g in (1.0, 0.5)]
    n = max(math.log(1e6) / abs(math.log(r)) for r in rho)
    Ts = sc.controller["Ts"]
    want = min(max(200.0, 20000 * Ts), math.ceil(n - 1e-9) * Ts)
    got = adaptive_stop.stop_time(sc)
    assert got > 21.0 and got == pytest.approx(want, rel=1e-9, abs=Ts)


def test_the_cap_holds_and_no_model_means_no_change():
    x = 1.0001 * (math.sqrt(5) - 1) / 2
    assert adaptive_stop.stop_time(_sc(x), max_stop=50.0) == pytest.approx(50.0, abs=_sc(x).Ts)
    # the Euler plant with a delay: no model describes it
    sc = _sc(x, ["controller.delay_fraction=0.5"])
    assert adaptive_stop.stop_time(sc) == sc.experiment["stop_time"]
    # the Euler plant with 2 Euler steps per sample: not the thesis' difference model, no model either
    sc = _sc(x, ["experiment.plant_substeps=2"])
    assert adaptive_stop.stop_time(sc) == sc.experiment["stop_time"]
    assert adaptive_stop.stop_time(_sc(x)) > 21.0            # the same loop with one step per sample is slow


def test_sweep_records_the_stop_time_used_and_can_turn_it_off(tmp_path_factory, capsys):
    """Two cells of the thesis' setup: one far from the Euler limit, one at 1.005 x it.  By default
    the second runs longer and sweep.csv says so; --no-adaptive-stop runs both for the scenario's."""
    import csv

    from scara_cosim.cli.main import main
    fmu_dir = H.built_fmus(tmp_path_factory)
    x_lim = (math.sqrt(5) - 1) / 2
    ts_far, ts_near = 0.02 / 5.0, 1.005 * x_lim / 5.0
    stops = {}
    for flag in ((), ("--no-adaptive-stop",)):
        out = tmp_path_factory.mktemp("sw") / "s"
        argv = ["sweep", "--grid", f"controller.Ts={ts_far!r}:{ts_near!r}:2", "--setup", "thesis",
                "--set", "experiment.stop_time=4.0", "--workers", "1", "--fmus", str(fmu_dir), "--out", str(out),
                "--quiet", "--no-plots", *flag]
        assert main(argv) == 0, capsys.readouterr().err
        with open(out / "sweep.csv", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        # the stop time each cell had (with early decisions, the default, its budget; stop_time is
        # then when it stopped, never later)
        stops[bool(flag)] = [float(r["budget"]) for r in rows]
        assert all(float(r["stop_time"]) <= float(r["budget"]) for r in rows)
    far, near = stops[False]
    assert far == pytest.approx(4.0, abs=ts_far) and near > 10 * 4.0 - 1e-9 - ts_near
    assert all(s == pytest.approx(4.0, abs=ts_near) for s in stops[True])


def test_a_law_without_a_predicted_loop_runs_what_the_classifier_needs():
    """Super-twisting (not linear): no slowest mode; a run of few samples is lengthened to MIN_SAMPLES."""
    sc = _sc(1.0, ["controller.law=4"])                     # Ts = 0.2 s: 100 samples in 20 s
    assert adaptive_stop.stop_time(sc) == pytest.approx(adaptive_stop.MIN_SAMPLES * sc.controller["Ts"])
    fine = _sc(0.05, ["controller.law=4"])                  # 2000 samples: the scenario's stop time
    assert adaptive_stop.stop_time(fine) == fine.experiment["stop_time"]
