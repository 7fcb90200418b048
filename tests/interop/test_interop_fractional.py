"""A fractional computation delay 0 < d < 1 in the fixed-step tools (libcosim, the SSP package, fmpy's
simulate_ssp): issue 15, "libcosim and the SSP export must still give the same trajectories as our
master in every case where the outputs do not depend on the current inputs".

With d > 0 the controller's outputs never depend on its current inputs.  A fixed-step system steps
every FMU Ts / M, M = ssp.fixed_substeps (a multiple of plant_substeps m with d M whole), so
t_k + d Ts is a communication point: the controller shows sample k from there and the Jacobi master
passes it on to the plant at that point.  Facts pinned here:

* libcosim (SSP and hand wiring, identical) and fmpy's simulate_ssp of the exported package equal our
  master run with plant_substeps = M (the same plant grid) to 1e-9, as the d = 0 / 1 tests do;
* they agree with our master at the scenario's own m (plant grid n Ts/m plus t_k + d Ts) on the rows
  both have: the plant is integrated over other intervals, so the agreement is the plant integrator's
  (rtol 1e-11): measured 1.6e-10 N.m in tau (d = 0.3, 3 s), asserted 1e-8 N.m and 1e-11 rad in q;
* a d with no M <= ssp.MAX_FIXED_SUBSTEPS, or a Ts / M that is no whole number of nanoseconds
  (libcosim only), is refused with one line naming d, Ts, m and what is allowed.
"""
from __future__ import annotations

import json
import math
import zipfile

import numpy as np
import pytest
from fmpy.ssp.simulation import simulate_ssp
from lxml import etree

import scara_cosim
from interop_helpers import col, libcosim, load, max_diff, ours, system
from scara_cosim import cli
from scara_cosim.cosim import results
from scara_cosim.errors import UserError
from scara_cosim.interop import libcosim_engine, ssp
from scara_cosim.system.arm import COLUMNS

TOL = 1e-9
CASES = {   # name: (overrides, the M they need)
    "thesis d=0.5": (["controller.delay_fraction=0.5"], 2),
    "predictor d=0.3": (["controller.delay_fraction=0.3", "controller.law=2"], 10),
    "implicit d=0.25 m=2": (["controller.delay_fraction=0.25", "controller.law=1", "experiment.plant_substeps=2",
                             "controller.Ts=0.02"], 4),
}


def _common(a: np.ndarray, b: np.ndarray):
    """The rows of ``a`` and ``b`` at the times both have (to 1e-12 s)."""
    ia = np.searchsorted(a[:, 0], b[:, 0] - 1e-12)
    ia = np.minimum(ia, len(a) - 1)
    keep = np.abs(a[ia, 0] - b[:, 0]) <= 1e-12
    return a[ia[keep]], b[keep]


@pytest.mark.parametrize("d, m, M", [(0.0, 1, 1), (1.0, 3, 3), (0.5, 1, 2), (0.3, 1, 10), (0.5, 4, 4),
                                     (0.25, 3, 12), (1 / 3, 1, 3), (0.37, 2, 100), (0.5 + 1e-12, 1, 2)])
def test_fixed_substeps_is_the_smallest_multiple_of_m_with_d_m_whole(d, m, M):
    sc = load([f"controller.delay_fraction={d!r}", f"experiment.plant_substeps={m}"])
    s = system(sc)
    assert ssp.fixed_substeps(s) == M
    run = ssp.fixed_step_system(s)
    steps = {c.name: c.steps for c in run.components}
    assert steps == {"plant": M, "controller": 1} and {c.name: c.steps for c in s.components} == {"plant": m,
                                                                                              "controller": 1}
    assert run.source.experiment["plant_substeps"] == M and sc.experiment["plant_substeps"] == m
    assert (run is s) == (M == m)


@pytest.mark.parametrize("d", [5e-10, 1 - 5e-10])
def test_a_delay_within_the_tolerance_of_0_or_1_is_refused_not_run_into_a_failing_step(d):
    """Review finding: d = 5e-10 passed with M = 1 (d M rounds to 0), and libcosim then failed at the
    first step (the controller refuses a step crossing t_k + d Ts); now no grid holds it: one line."""
    with pytest.raises(UserError, match=r"0 < d M < M"):
        ssp.fixed_substeps(system(load([f"controller.delay_fraction={d!r}"])))


def test_plant_substeps_above_the_cap_still_hold_a_delay_they_resolve():
    """Review finding: with plant_substeps > MAX_FIXED_SUBSTEPS no M was tried at all."""
    m = 2 * ssp.MAX_FIXED_SUBSTEPS
    assert ssp.fixed_substeps(system(load(["controller.delay_fraction=0.5", f"experiment.plant_substeps={m}"]))) == m


def test_a_delay_no_grid_holds_is_refused_in_one_line():
    sc = load(["controller.delay_fraction=0.1234567"])
    with pytest.raises(UserError) as exc:
        ssp.fixed_substeps(system(sc))
    msg = str(exc.value)
    assert "\n" not in msg
    for part in ("controller.delay_fraction = 0.1234567", "controller.Ts = 0.01 s", "plant_substeps = 1",
                 f"up to {ssp.MAX_FIXED_SUBSTEPS}", "allowed: d = i / M", "engine fmpy"):
        assert part in msg, part


def test_libcosim_refuses_a_grid_that_is_no_whole_number_of_nanoseconds():
    with pytest.raises(UserError, match=r"delay_fraction = 0.3333333333333333: libcosim must step every FMU "
                                        r"Ts / 3 .*10000000 ns / 3 is not a whole number"):
        ssp.timing(system(load([f"controller.delay_fraction={1 / 3!r}"])))
    s = system(load([f"controller.delay_fraction={1 / 3!r}", "controller.Ts=0.03"], stop_time=0.9))
    t = ssp.timing(s)
    controller_ns = t.base_ns * t.every(s.component("controller"))      # the controller steps Ts / M too
    assert (t.base_ns, controller_ns, t.substeps, t.controller_every, t.n_steps, t.period_ns) == (
        10_000_000, 10_000_000, 3, 1, 90, 30_000_000)


@pytest.fixture(scope="module")
def runs(fmu_dir):
    """case -> (scenario, libcosim SSP rows, libcosim hand-wired rows, ours at M, ours at m)."""
    why = libcosim_engine.available()
    if why:
        pytest.skip(why)
    out = {}
    for case, (sets, M) in CASES.items():
        sc = load(sets, stop_time=3.0)
        assert ssp.fixed_substeps(system(sc)) == M
        at_M = ours(fmu_dir, ssp.fixed_step_system(system(sc)), "gauss-seidel")
        out[case] = (sc, libcosim(fmu_dir, sc, "ssp"), libcosim(fmu_dir, sc, "manual"), at_M,
                     ours(fmu_dir, sc, "gauss-seidel"))
    return out


@pytest.mark.parametrize("case", CASES)
def test_libcosim_equals_our_master_on_the_same_grid(runs, fmu_dir, case):
    sc, lc, manual, at_M, _ = runs[case]
    assert np.array_equal(lc, manual)                    # SSP wiring = hand wiring, bit for bit
    assert len(lc) == round(3.0 / sc.Ts) * CASES[case][1] + 1          # a row every Ts / M
    d, where = max_diff(lc, at_M)
    print(f"{case}: libcosim vs ours (plant_substeps = M): max |diff| = {d:.3g} ({where})")
    assert d <= TOL, (where, d)
    assert np.array_equal(at_M, ours(fmu_dir, ssp.fixed_step_system(system(sc)), "jacobi"))   # either ordering
    # and the fixed-step system is the scenario with plant_substeps = M, bit for bit
    M = CASES[case][1]
    with_M = load(CASES[case][0] + [f"experiment.plant_substeps={M}"], stop_time=3.0)
    assert np.array_equal(at_M, ours(fmu_dir, with_M, "gauss-seidel"))
    assert np.abs(lc[:, col("tau1")]).max() > 10.0       # not a comparison of zeros


@pytest.mark.parametrize("case", CASES)
def test_the_torque_of_sample_k_reaches_the_plant_at_t_k_plus_d_ts(runs, case):
    sc, lc, _, _, _ = runs[case]
    d, Ts = sc.controller["delay_fraction"], sc.Ts
    t, tau = lc[:, 0], lc[:, col("tau1")]
    k = 50
    before = np.isclose(t, (k + d) * Ts - Ts / CASES[case][1], rtol=0, atol=1e-12)
    at = np.isclose(t, (k + d) * Ts, rtol=0, atol=1e-12)
    after = np.isclose(t, (k + 1) * Ts, rtol=0, atol=1e-12)
    assert before.sum() == at.sum() == after.sum() == 1
    assert tau[at][0] != tau[before][0]                  # the new sample from t_k + d Ts ...
    assert tau[at][0] == tau[after][0]                   # ... held over t_(k+1)


@pytest.mark.parametrize("case", CASES)
def test_libcosim_agrees_with_our_master_at_the_scenarios_own_grid(runs, case):
    sc, lc, _, _, at_m = runs[case]
    a, b = _common(lc, at_m)
    assert len(b) == len(at_m)                            # every row of ours at m is on libcosim's grid
    d, where = max_diff(a, b)
    dq = float(np.abs(a[:, [col("q1"), col("q2")]] - b[:, [col("q1"), col("q2")]]).max())
    print(f"{case}: libcosim vs ours (plant_substeps = m): max |diff| = {d:.3g} ({where}), q: {dq:.3g} rad")
    assert d <= 1e-8 and dq <= 1e-11, (where, d, dq)


def _package(fmu_dir, tmp_path, sc):
    path = ssp.export(system(sc, fmu_dir), tmp_path / "frac.ssp")
    with zipfile.ZipFile(path) as zf:
        root = etree.fromstring(zf.read(ssp.SSD_NAME))
    return path, root


def test_the_package_steps_every_fmu_ts_over_m(fmu_dir, tmp_path):
    sc = load(CASES["predictor d=0.3"][0], stop_time=1.0)
    _, root = _package(fmu_dir, tmp_path, sc)
    NS = ssp.NS
    base = float(root.find(".//osp:FixedStepAlgorithm", NS).get("baseStepSize"))
    hints = {c.get("name"): float(c.find(".//osp:StepSizeHint", NS).get("value"))
             for c in root.findall(".//ssd:Component", NS)}
    assert int(base * 1e9) == int(hints["plant"] * 1e9) == int(hints["controller"] * 1e9) == 1_000_000
    assert math.isclose(base, 0.001, rel_tol=1e-15)


@pytest.mark.parametrize("case", ["predictor d=0.3", "implicit d=0.25 m=2"])
def test_fmpy_simulate_ssp_of_the_package_equals_our_master_on_the_same_grid(fmu_dir, tmp_path, case):
    """fmpy's row at t holds the values after the step from t: compared with our row at t + h."""
    sc = load(CASES[case][0], stop_time=3.0)
    at_M = ours(fmu_dir, ssp.fixed_step_system(system(sc)), "gauss-seidel")
    path, _ = _package(fmu_dir, tmp_path, sc)
    h = sc.Ts / CASES[case][1]
    res = simulate_ssp(str(path), stop_time=sc.experiment["stop_time"], step_size=h,
                       parameter_set=scara_cosim.ssp_parameter_set(path))
    n = len(at_M) - 1
    assert len(res) in (n, n + 1)
    worst = max((float(np.abs(res[f"{comp}.{name}"][:n] - at_M[1:, COLUMNS.index(name)]).max()), name)
                for comp, names in (("plant", ("q1", "q2", "qd1", "qd2", "E_total")),
                                    ("controller", ("tau1", "tau2", "s1", "s2", "e1", "e2")))
                for name in names)
    print(f"{case}: fmpy simulate_ssp vs ours (plant_substeps = M): max |diff| = {worst[0]:.3g} ({worst[1]})")
    assert worst[0] <= TOL, worst


# -- the commands ----------------------------------------------------------------

def test_run_engine_libcosim_runs_a_fractional_delay_and_records_the_grid(fmu_dir, tmp_path, capsys,
                                                                           need_libcosim):
    out = tmp_path / "run"
    code = cli.main(["run", "--engine", "libcosim", "--set", "controller.delay_fraction=0.5", "--set",
                     "experiment.stop_time=1", "--fmus", str(fmu_dir), "--out", str(out), "--no-plots"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "libcosim steps every FMU Ts / 2" in err and "plant_substeps = 2" in err
    assert "plant_substeps = 2" in (out / "scenario.toml").read_text()
    summary = json.loads((out / results.SUMMARY).read_text())
    assert summary["engine"]["name"] == "libcosim" and summary["rows"] == 201


@pytest.mark.parametrize("command", ["run", "export-ssp"])
def test_commands_refuse_a_delay_no_grid_holds_before_writing(fmu_dir, tmp_path, capsys, command):
    out = tmp_path / ("run" if command == "run" else "s.ssp")
    args = [command, "--set", "controller.delay_fraction=0.1234567", "--fmus", str(fmu_dir), "--out", str(out)]
    if command == "run":
        args += ["--engine", "libcosim", "--no-plots"]
    code = cli.main(args)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "delay_fraction = 0.1234567" in err[0] and not out.exists()


def test_the_three_fmu_system_with_a_fractional_delay(fmu_dir, need_libcosim):
    """The TorqueDisturbance steps Ts / M with the plant in both masters."""
    sc = load(["disturbance.kind=sine", "disturbance.amplitude1=40", "disturbance.frequency=1.3",
               "controller.delay_fraction=0.5", "controller.law=1"], stop_time=2.0)
    mine = ours(fmu_dir, ssp.fixed_step_system(system(sc)), "gauss-seidel")
    assert np.max(np.abs(mine[:, col("d1")])) > 1.0
    for wiring in ("ssp", "manual"):
        d, where = max_diff(libcosim(fmu_dir, sc, wiring), mine)
        print(f"disturbed, d = 0.5: libcosim ({wiring}) vs ours (plant_substeps = 2): {d:.3g} ({where})")
        assert d <= TOL, (wiring, where, d)
