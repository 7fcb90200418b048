"""The robustness studies (studies/band.py, chattering.py, encoder_map.py) on small grids."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

import orch_helpers as H
from scara_cosim.errors import UserError
from scara_cosim.studies import band, chattering, encoder_map, robust_runs


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


def test_band_at_a_set_point_is_the_derived_band_and_its_slope_is_one(fmu_dir, tmp_path):
    res = band.band_study(tmp_path / "band", fmu_dir, ts="0.01:0.1:3", stop_time=20.0,   # settled: the fixed point
                          laws="0,1,2,3")
    assert {p.name for p in (tmp_path / "band").iterdir()} == {"band.csv", "band.json", "band.png", "band_laws.png"}
    sp = [f for f in res["fits"] if f["reference"] == "setpoint" and f["disturbance"] == "constant"]
    assert len(sp) == 4 * 4                                 # 4 laws x 2 setups x 2 joints
    # the derived band is the thesis' law's; the predictor without delay is that law; the implicit law (no
    # boundary layer) has another band, which this derivation does not describe
    assert {f["law"] for f in sp} == {0, 1, 2, 3}
    for f in (f for f in sp if f["law"] in (0, 2)):
        assert f["measured_slope"] == pytest.approx(f["derived_slope"], abs=1e-3)
        assert f["measured_slope"] == pytest.approx(1.0, abs=0.01)
        assert 1 - 1e-6 < f["measured_over_derived_min"] <= f["measured_over_derived_max"] < 1 + 1e-6
        assert f["ts_interval"] == pytest.approx([0.01, 0.1])
    # the estimator cancels a constant disturbance at a set point: no band to fit; under the slow one slope 2
    thesis = {(f["setup"], f["joint"]): f["largest_s"] for f in sp if f["law"] == 0}
    for f in (f for f in sp if f["law"] == 3):
        assert f["measured_slope"] is None and f["largest_s"] < 1e-6 * thesis[(f["setup"], f["joint"])]
    slow = [f for f in res["fits"] if f["reference"] == "setpoint" and f["disturbance"] == "slow" and f["law"] == 3]
    assert slow and all(f["measured_slope"] == pytest.approx(2.0, abs=0.01) for f in slow)
    on_disk = json.loads((tmp_path / "band" / "band.json").read_text())
    assert len(on_disk["rows"]) == len(res["rows"]) == 4 * 2 * 2 * 2 * 3     # laws x setups x refs x dists x Ts


def test_band_laws_are_refused_in_one_line():
    with pytest.raises(UserError, match=r"--law 'thesis,foo': 'foo' is not a law; allowed: all"):
        band.parse_laws("thesis,foo")
    assert band.parse_laws("all") == [0, 1, 2, 3, 4] and band.parse_laws("disturbance-estimate,0") == [3, 0]


def test_derived_band_inside_and_outside_the_layer_meet_at_phi():
    c = {"alpha": 0.5, "gamma": 0.01, "phi": 0.02}
    beta = 1.0
    assert band.derived_band(0.01, 1.0, c) == pytest.approx(0.01 * 1.0 / beta)
    edge = (c["alpha"] * c["phi"] + c["gamma"]) / 0.01        # Ts delta = alpha phi + gamma: s* = phi
    assert band.derived_band(0.01, edge, c) == pytest.approx(c["phi"])
    assert band.derived_band(0.01, 10 * edge, c) == pytest.approx((0.1 * edge - c["gamma"]) / c["alpha"])


@pytest.mark.parametrize("ts, amp, msg", [("0.01:0.05:5", (1, 1), "decades"), ("0.1:0.01:5", (1, 1), "START < STOP"),
                                          ("0.01:0.1:2", (1, 1), "COUNT"), ("x", (1, 1), "START:STOP:COUNT"),
                                          ("0.01:0.1:5", (0, 0), "not both 0"), ("0.01:0.1:5", (1,), "two")])
def test_band_options_are_refused(ts, amp, msg):
    with pytest.raises(UserError, match=msg):
        band.check_options(ts, amp)


def test_verdict_needs_the_tail_outside_the_layer():
    assert chattering.verdict("chattering", 0.9) == "chattering"
    assert chattering.verdict("chattering", 0.3) == "converged"
    assert chattering.verdict("converged", 0.9) == "lost"
    assert chattering.verdict("diverged", 1.0) == "diverged"


def test_rate_by_difference_makes_fig19_chatter_in_the_euler_model_only(fmu_dir):
    """In the Euler model (q(k) - q(k-1)) / Ts is qd(k-1): the rate is a sample late, and the Fig. 19
    design chatters out of the layer; on the accurate plant it converges (docs/robustness.md)."""
    got = {}
    with robust_runs.Runner(fmu_dir) as runner:
        for setup in ("thesis", "continuous"):
            for rate in (0, 1):
                sc = robust_runs.load("thesis-fig19", {**chattering.SETUPS[setup], "controller.rate_source": rate})
                m = runner.run(sc)
                got[setup, rate] = (chattering.verdict(m.outcome, m.outside), m.outside, max(m.max_s))
    assert got["thesis", 0][0] == got["continuous", 0][0] == got["continuous", 1][0] == "converged"
    assert got["thesis", 1][0] == "chattering" and got["thesis", 1][1] > 0.8 and got["thesis", 1][2] > 5 * 0.02


def test_encoder_map_coarse_counts_set_the_error(fmu_dir, tmp_path):
    res = encoder_map.encoder_study(tmp_path / "enc", fmu_dir, ts="0.005:0.02:3", bits="8:16:8", stop_time=10.0)
    assert {p.name for p in (tmp_path / "enc").iterdir()} == {"encoder.csv", "encoder.json", "encoder.png"}
    rows = {(r["bits"], round(r["Ts"], 6)): r for r in res["rows"]}
    assert len(rows) == 3 * 3
    for Ts in {k[1] for k in rows}:
        assert rows[8, Ts]["max_abs_e"] > 3 * rows[0, Ts]["max_abs_e"]     # 8 bit: the quantisation's error
        assert rows[8, Ts]["thesis_like"]                                   # a count throws s out of the layer
        assert rows[8, Ts]["count_jump_over_phi"] > 1


@pytest.mark.parametrize("args, msg", [(["band", "--ts", "0.01:0.02:5"], "decades"),
                                       (["encoder", "--bits", "8:40:2"], "--bits"),
                                       (["band", "--amplitude", "1"], "--amplitude"),
                                       (["chattering", "--stop-time", "-1"], "--stop-time")])
def test_study_cli_refuses_bad_options_with_one_line_and_writes_nothing(tmp_path, args, msg, fmu_dir):
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "scara_cosim.cli", "study", *args, "--out", str(out),
                        "--fmus", str(fmu_dir), "--quiet"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 2 and msg in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_sweep_runs_the_three_fmu_system_over_a_disturbance_parameter(fmu_dir, tmp_path):
    from scara_cosim.fmutools.fmu_files import default_paths
    from scara_cosim.studies import grid, sweep
    from scara_cosim.system import scenario
    base = scenario.load(None, ["experiment.stop_time=3", "disturbance.kind=step"])
    axes = [grid.parse_grid("disturbance.amplitude2=0:20:3")]
    paths = default_paths(fmu_dir)
    sw = sweep.sweep(tmp_path / "sw", axes, base, "continuous",
                     (str(paths["ScaraPlant"]), str(paths["DsmcController"])), workers=1, progress=False)
    rows = sorted(sw.done.values(), key=lambda r: float(r["disturbance.amplitude2"]))
    assert [r["status"] for r in rows] == ["done"] * 3
    s = [float(r["max_abs_s_tail"]) for r in rows]
    assert s[0] < 1e-4 < s[1] < s[2]               # the disturbance reaches the plant in every cell
    # both outside the layer, where s* = (Ts delta - gamma) / alpha grows faster than d: (2x - g)/(x - g) > 2
    assert s[1] > base.controller["phi"] and s[2] > 2 * s[1]
