"""Identification (studies/identify*.py, ``scara-cosim identify``, ``scara_cosim.identify``): the arm and a
payload recovered from noisy, quantised logs within the targets of docs/identification.md, and the
refusals of bad logs."""
from __future__ import annotations

import math

import numpy as np
import pytest

import orch_helpers as H
from scara_cosim import api
from scara_cosim.cli import main as cli
from scara_cosim.controller import effects, variables as controller_vars
from scara_cosim.cosim import results
from scara_cosim.errors import UserError
from scara_cosim.studies import identify, identify_data, identify_fit
from scara_cosim.system import scenario as scenario_mod

ENCODER = ["controller.encoder_counts=4096", "controller.noise_q=1e-4", "controller.noise_seed=3"]


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


def _run(tmp, fmu_dir, name, sets, scenario="identify-excitation", stop_time=20.0):
    sc = scenario_mod.load(scenario, [f"experiment.stop_time={stop_time!r}"] + list(sets))
    H.cosim(sc, tmp / name, fmu_dir)
    return tmp / name


@pytest.fixture(scope="module")
def payload_run(fmu_dir, tmp_path_factory):
    """20 s of excitation, 12-bit encoder and 1e-4 rad noise; the arm carries 10 kg, the controller
    believes 5 kg (robust-payload's mismatch)."""
    return _run(tmp_path_factory.mktemp("ident"), fmu_dir, "payload",
                ENCODER + ["plant.payload=10", "controller.payload=5"])


def test_every_base_parameter_and_the_payload_within_the_targets(payload_run, tmp_path):
    rep = api.identify(payload_run, tmp_path / "id.toml")
    assert [r["name"] for r in rep["base"]] == ["a", "b", "d", "b1", "b2", "fc1", "fc2"]
    for r in rep["base"]:
        assert r["within_target"], r
        assert abs(r["error"]) <= max(0.01 * abs(r["plant"]), 3 * r["std_error"])
    # the inertias themselves to 0.2 %: the excitation is rich (condition number of the scaled regressor)
    for r in rep["base"][:3]:
        assert abs(r["rel_error"]) < 2e-3
    assert rep["condition"] < 10
    p = rep["payload"]
    assert p["plant"] == 10.0 and p["nominal"] == 5.0
    assert abs(p["estimate"] - 10.0) < max(0.01 * 10.0, 3 * p["std_error"])
    assert abs(p["estimate"] - 5.0) > 100 * p["std_error"]         # the mismatch is found, not hidden in noise
    assert rep["individual"]["identifiable"] == ["b1", "b2", "fc1", "fc2"]
    assert rep["individual"]["only_in_combination"]["J1"] == ["a"]
    assert rep["individual"]["only_in_combination"]["payload"] == ["a", "b", "d"]


def test_the_written_scenario_has_the_identified_coefficients_and_the_logged_plant(payload_run, tmp_path):
    rep = api.identify(payload_run, tmp_path / "id.toml", base="thesis-fig13")
    sc = scenario_mod.load(str(tmp_path / "id.toml"))
    k = controller_vars.coefficients(sc.controller)
    est = {r["name"]: r["estimate"] for r in rep["base"]}
    assert (k.a, k.b, k.d) == pytest.approx((est["a"], est["b"], est["d"]), rel=1e-12)
    assert sc.plant["payload"] == 10.0                      # the logged arm
    p = rep["payload"]
    assert sc.controller["payload"] == p["estimate"] and abs(p["estimate"] - 5.0) > 3 * p["std_error"]
    for n in ("L1", "l1", "l2", "L2", "M1"):                 # the nominal links kept
        assert sc.controller[n] == controller_vars.ROWS[n].start
    assert sc.controller["ref_omega"] == 1.0 and sc.name == "thesis-fig13-identified"   # the base's design


def test_the_thesis_design_on_the_identified_model_gives_the_true_models_band(payload_run, fmu_dir, tmp_path):
    api.identify(payload_run, tmp_path / "id.toml", base="thesis-fig13")
    band = {}
    for name, source, sets in (("identified", str(tmp_path / "id.toml"), []),
                               ("true", "thesis-fig13", ["plant.payload=10", "controller.payload=10"]),
                               ("mismatch", "robust-payload", [])):
        sc = scenario_mod.load(source, sets)
        band[name] = H.cosim(sc, tmp_path / name, fmu_dir)[0]["max_abs_s_tail"]
    assert band["identified"] == pytest.approx(band["true"], rel=0.05)
    assert band["mismatch"] > 20 * band["true"]         # what the identification removed


def test_the_measured_angle_is_the_encoder_reading_of_the_plant_angle(payload_run):
    """e + q_d (the controller's outputs) against the plant's true angle through the sensor model."""
    log = identify_data.read_log(payload_run)
    data = results.read_result(payload_run)
    fx = controller_vars.effects_of(log.scenario.controller)
    sensor = effects.Sensor(fx, log.Ts)
    again = np.array([sensor.measure(k, data["q1"][k], data["q2"][k], 0.0, 0.0)[:2] for k in range(len(log.q))])
    assert np.max(np.abs(log.q - again)) < 1e-12
    dq = 2 * math.pi / 4096
    assert np.max(np.abs(log.q / dq - np.round(log.q / dq))) < 1e-9      # whole counts
    assert np.max(np.abs(log.q - np.column_stack([data["q1"], data["q2"]])[:len(log.q)])) > dq / 4


def test_triangle_average_is_the_central_second_difference_of_a_held_acceleration():
    """A double integrator under a held acceleration: (q(t+Ts) - 2 q(t) + q(t-Ts)) / Ts^2 is the
    triangle-weighted mean, also with rows finer than Ts and a torque that acts from t_k + d Ts."""
    rng = np.random.default_rng(1)
    Ts = 0.01
    for sub, d in ((1, 0.0), (4, 0.0), (4, 0.5), (1, 1.0)):
        h = Ts / sub
        t = np.arange(0, 2 + 1e-12, h)
        a = rng.normal(size=(t.size, 2))
        v = np.vstack([[0, 0], np.cumsum(a[:-1] * h, axis=0)])
        q = np.vstack([[0, 0], np.cumsum(v[:-1] * h + a[:-1] * h * h / 2, axis=0)])
        centre = np.arange(1, int(round(t[-1] / Ts))) * Ts + d * Ts
        centre = centre[centre + Ts <= t[-1] + 1e-12]
        idx = np.round(centre / h).astype(int)
        step = sub
        diff = (q[idx + step] - 2 * q[idx] + q[idx - step]) / Ts ** 2
        assert np.max(np.abs(identify_data.triangle_average(t, a, centre, Ts) - diff)) < 1e-8


def test_savgol_weights_are_scipys():
    signal = pytest.importorskip("scipy.signal")
    for window, order in ((5, 2), (51, 2), (21, 4)):
        assert np.allclose(identify_fit.savgol(window, order), signal.savgol_coeffs(window, order), atol=1e-12)


def test_friction_is_identified_under_a_jacobi_master(fmu_dir, tmp_path):
    """Viscous and Coulomb friction in both joints; the Jacobi master delays every torque one sample."""
    folder = _run(tmp_path, fmu_dir, "friction", ENCODER + ["plant.b1=0.5", "plant.b2=0.2", "plant.fc1=0.3",
                                                             "plant.fc2=0.1", "master.algorithm=jacobi"])
    rep = api.identify(folder)
    assert rep["loop_delay"] == 1.0
    assert rep["scenario"] is None
    got = {r["name"]: r for r in rep["base"]}
    for r in got.values():
        assert r["within_target"], r
    # found, not zero: each joint's pair (b_i, fc_i) is far from (0, 0) in its own covariance (Wald
    # chi-square, 2 dof: > 13.8 is p < 0.001), though each alone may not be, for one reference frequency
    # separates viscous from Coulomb friction poorly: their estimates are strongly anticorrelated
    order = [r["name"] for r in rep["base"]]
    corr = np.array(rep["correlation"])
    for b, fc in (("b1", "fc1"), ("b2", "fc2")):
        i, j = order.index(b), order.index(fc)
        se = np.array([got[b]["std_error"], got[fc]["std_error"]])
        cov = corr[np.ix_([i, j], [i, j])] * np.outer(se, se)
        x = np.array([got[b]["estimate"], got[fc]["estimate"]])
        assert x @ np.linalg.solve(cov, x) > 13.8
        assert corr[i, j] < -0.8


def test_a_bare_csv_of_one_row_per_sample_is_identified_alike(payload_run, tmp_path):
    data = results.read_result(payload_run)
    cols = identify_data.COLUMNS
    path = tmp_path / "log.csv"
    np.savetxt(path, np.column_stack([data[c] for c in cols]), delimiter=",", header=",".join(cols), comments="")
    a = api.identify(payload_run)
    b = api.identify(path)      # Ts from the time steps, not the scenario: equal to rounding
    assert [r["estimate"] for r in b["base"]] == pytest.approx([r["estimate"] for r in a["base"]], rel=1e-6, abs=1e-9)
    assert b["base"][0]["plant"] is None and b["payload"]["nominal"] == 0.0      # no scenario: the defaults


# -- bad input: one line, exit 2, nothing written ---------------------------------------------------

def _refused(capsys, tmp_path, source, *more):
    out = tmp_path / "never.toml"
    code = cli(["identify", str(source), "--out", str(out), *more])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("scara-cosim identify: error: "), err
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    return err


def test_too_few_samples_are_refused(fmu_dir, tmp_path, capsys):
    folder = _run(tmp_path, fmu_dir, "short", ENCODER, stop_time=2.0)
    err = _refused(capsys, tmp_path, folder)
    assert "the log holds 201 samples (2 s at Ts = 0.01 s, 101 after the first 1 s); identification needs " \
           "at least 163 (the smoother's window of 21 and 20 per base parameter: a, b, d, b1, b2, fc1, fc2)" in err
    assert cli(["identify", str(folder), "--out", str(tmp_path / "x.toml"), "--skip", "0"]) == 0
    capsys.readouterr()


def test_a_reference_that_does_not_move_joint_2_names_its_parameters(fmu_dir, tmp_path, capsys):
    folder = _run(tmp_path, fmu_dir, "still", ["controller.ref_amp2=0", "plant.q2_0=2"], stop_time=5.0)
    err = _refused(capsys, tmp_path, folder)
    assert "the run does not excite every base parameter: b2, fc2 cannot be identified (joint 2 never moves " \
           "faster than 0.02 rad/s)" in err


def test_missing_columns_and_nan_are_refused(payload_run, tmp_path, capsys):
    data = results.read_result(payload_run)
    cols = [c for c in identify_data.COLUMNS if c != "e2"]
    path = tmp_path / "no_e2.csv"
    np.savetxt(path, np.column_stack([data[c] for c in cols]), delimiter=",", header=",".join(cols), comments="")
    assert "has no column e2: identification needs time, tau1, tau2, e1, e2, q1_d, q2_d" in \
        _refused(capsys, tmp_path, path)
    cols = identify_data.COLUMNS
    rows = np.column_stack([data[c] for c in cols])
    rows[300, 1] = np.nan
    path = tmp_path / "nan.csv"
    np.savetxt(path, rows, delimiter=",", header=",".join(cols), comments="")
    assert "row 301 (t = 3 s): tau1 is nan; identification needs finite values" in _refused(capsys, tmp_path, path)
    assert "does not exist" in _refused(capsys, tmp_path, tmp_path / "nothing")
    with pytest.raises(UserError, match="--window 0 must be a positive number of seconds"):
        identify.identify(payload_run, None, window_s=0)
    with pytest.raises(UserError, match="--skip -1 must be a number of seconds >= 0"):
        identify.identify(payload_run, None, skip_s=-1)
    for bad in ("nan", "inf", "-0.1"):
        assert "--window" in _refused(capsys, tmp_path, payload_run, "--window", bad)
    with pytest.raises(UserError, match="its folder does not exist"):
        identify.identify(payload_run, tmp_path / "no" / "x.toml")
    with pytest.raises(UserError, match="is a folder"):
        identify.identify(payload_run, tmp_path)


def test_the_cli_prints_the_table_and_writes_the_scenario(payload_run, tmp_path, capsys):
    out = tmp_path / "x.toml"
    assert cli(["identify", str(payload_run), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "payload with the nominal links: " in text and "only in combination: J1 (a)" in text
    assert scenario_mod.load(str(out)).name == "identify-excitation-identified"
    assert cli(["identify", str(payload_run), "--out", str(out), "--json"]) == 0
    assert '"nominal_model"' in capsys.readouterr().out


def test_with_gravity_the_gravity_terms_are_identified_too(fmu_dir, tmp_path):
    """A vertical arm (grav = 9.81 in the plant and the nominal model) with a 2 kg payload the
    controller does not know: g1c, g2c join the base parameters, and the written model has them."""
    folder = _run(tmp_path, fmu_dir, "gravity", ENCODER + ["plant.grav=9.81", "controller.grav=9.81",
                                                            "plant.payload=2"])
    rep = api.identify(folder, tmp_path / "g.toml")
    assert [r["name"] for r in rep["base"]][-2:] == ["g1c", "g2c"]
    for r in rep["base"]:
        assert r["within_target"], r
    p = rep["payload"]
    assert abs(p["estimate"] - 2.0) < max(0.02, 3 * p["std_error"])
    k = controller_vars.coefficients(scenario_mod.load(str(tmp_path / "g.toml")).controller)
    est = {r["name"]: r["estimate"] for r in rep["base"]}
    assert (k.a, k.b, k.d, k.g1c) == pytest.approx((est["a"], est["b"], est["d"], est["g1c"]), rel=1e-12)


def test_a_fractional_delay_and_plant_substeps_are_read_at_the_sample_instants(fmu_dir, tmp_path):
    """Rows every Ts / 4; the sample taken at t_k is shown (and its torque acts) from t_k + Ts / 2."""
    folder = _run(tmp_path, fmu_dir, "delay", ENCODER + ["experiment.plant_substeps=4",
                                                          "controller.delay_fraction=0.5"])
    log = identify_data.read_log(folder)
    # one measured angle per sample, not per row: k = 0 .. 1999 (the sample at stop_time would be shown
    # from 20.005 s, after the log ends)
    assert log.delay == 0.5 and len(log.q) == 2000
    rep = api.identify(folder)
    for r in rep["base"]:
        assert r["within_target"], r
