"""Foreign FMUs in the loop: one master for any system (cosim/master.py), the scenario's sections
(system/scenario.py, sections.py), the connections (system/wiring.py), a loop's result table and summary.

The FMUs come from tests/foreign_fmus.py: written without scara_cosim, built at test time (a C PD
controller compiled against fmpy's FMI headers, FMI 2.0 and 3.0; a pythonfmu PD in degrees and kN.m;
a pythonfmu textbook arm integrated by RK4; a pythonfmu relay).  What is asserted:

* our own FMUs given by path are recognised as ours: the arm's result table and summary, bit for bit;
* our own FMUs given as another tool's (their model descriptions naming another author) run as a loop
  of foreign FMUs and give our rows bit for bit (one system, two records);
* the reference columns the master adds equal our controller's own e and q_d (two computations);
* the C PD and the degree PD (other names, other units, converted) give the same loop;
* FMI 3.0 and FMI 2.0 builds of the same C controller give the same rows;
* without declared feedthrough the torque of y(t_k) acts from t_(k+1), computed from the rows;
* our DSMC drives the separately written arm to our own run's trajectory;
* the outcome rule: converged, chattering, diverged on loops known to do so.
"""
from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import foreign_fmus as F
import numpy as np
import pytest

from orch_helpers import built_fmus, folder_files
from scara_cosim import api, cli, engines
from scara_cosim.cosim import runner
from scara_cosim.cosim.columns import ColumnStore
from scara_cosim.errors import UserError
from scara_cosim.fmutools.fmu_files import default_paths
from scara_cosim.system import ours as ours_mod, scenario
from scara_cosim.system.arm import COLUMNS

needs_gcc = pytest.mark.skipif(F.gcc() is None, reason="gcc is not installed: the C FMUs cannot be compiled")


@pytest.fixture(scope="module")
def ours(tmp_path_factory):
    return built_fmus(tmp_path_factory)


@pytest.fixture(scope="module")
def foreign(tmp_path_factory):
    """Folder -> the foreign FMUs by a short name (the C ones only with gcc)."""
    d = tmp_path_factory.mktemp("foreign")
    out = {"deg": F.py_pd_controller_deg(d / "deg"), "arm": F.py_rk4_plant(d / "arm"),
           "arm_nodist": F.py_rk4_plant(d / "arm_nodist", disturbance_inputs=False),
           "relay": F.py_relay_controller(d / "relay")}
    if F.gcc() is not None:
        out.update(pd=F.c_pd_controller(d / "pd2"), pd3=F.c_pd_controller(d / "pd3", fmi_version=3),
                   pd_delayed=F.c_pd_controller(d / "pdd", feedthrough=False))
    return out


def _mk(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    return path


def _store(sc: scenario.Scenario) -> ColumnStore:
    """A store for every column of the system ``sc`` describes, sized for a complete run."""
    system = engines.system_of(sc)
    return ColumnStore(("time",) + tuple(c.name for c in system.columns), runner.rows(system))


def run(sc: scenario.Scenario, fmu_dir: Path, folder=None):
    """(summary, columns by name) of ``sc`` through ``engines.simulate``, our FMUs from ``fmu_dir``."""
    store = _store(sc)
    summary = engines.simulate(sc, folder, "fmpy", fmu_dir, store=store)
    return summary, store.columns()


def ours_run(sc: scenario.Scenario, fmu_dir: Path, folder=None):
    """(summary, columns by name) of ``sc`` through a session on our FMUs in ``fmu_dir``."""
    store = _store(sc)
    with engines.Session("fmpy", fmu_dir) as m:
        summary = m.simulate(sc, folder, store=store)
    return summary, store.columns()


def disguised(fmu: Path, out: Path) -> Path:
    """A copy of our FMU ``fmu`` whose model description names another author: the same binary and variables,
    no longer recognised as ours (system/ours.py ``recognise``), so it runs as another tool's FMU."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode("utf-8")
                mark = f'author="{ours_mod.AUTHOR}"'
                assert text.count(mark) == 1
                data = text.replace(mark, 'author="another tool"').encode("utf-8")
            dst.writestr(item, data)
    return out


@pytest.fixture(scope="module")
def as_theirs(ours, tmp_path_factory):
    """Our plant and controller FMUs as another tool's (``disguised``), by model name."""
    d = tmp_path_factory.mktemp("theirs")
    paths = default_paths(ours)
    return {m: disguised(paths[m], d / f"{m}.fmu") for m in ("ScaraPlant", "DsmcController")}


def _without_wall_time(summary):
    return {k: v for k, v in summary.items() if k not in ("wall_time_s", "real_time_factor")}


# -- our FMUs given by path: ours; given as another tool's: one loop, two records ----------------------

CASES = pytest.mark.parametrize("name,sets", [
    ("thesis-fig13", []),
    ("thesis-fig25", ["master.algorithm=jacobi"]),
    ("thesis-fig13", ["experiment.plant_substeps=3"]),
    ("robust-step-disturbance", []),
])


@CASES
def test_our_fmus_given_by_path_are_ours_bit_for_bit(ours, tmp_path, name, sets):
    """DsmcController.fmu and ScaraPlant.fmu named by path ([controller] fmu, [plant] fmu) are recognised
    from their model descriptions as our models: the arm's system, its result table (d1, d2 included) and
    its summary, equal to the run that leaves the paths out, bit for bit (but the wall time); scenario.toml
    records the files."""
    paths = default_paths(ours)
    base = scenario.load(name, ["experiment.stop_time=2"] + sets)
    s0, c0 = ours_run(base, ours, tmp_path / "plain")
    data = base.as_dict()            # every value of the scenario, now for the FMUs given by path
    data["controller"]["fmu"] = str(paths["DsmcController"])
    data["plant"]["fmu"] = str(paths["ScaraPlant"])
    sc = scenario.resolve(data)
    assert sc.fmus.keys() == {"plant", "controller"} and not sc.foreign and not sc.is_foreign
    system = engines.system_of(sc)
    assert system.record == "arm" and all(c.ours for c in system.components)
    s1, c1 = run(sc, ours, tmp_path / "by_path")
    assert c1.keys() == c0.keys() and list(c0) == list(COLUMNS)
    for col in c0:
        assert np.array_equal(c0[col], c1[col]), col
    assert _without_wall_time(s1) == _without_wall_time(s0)
    assert (tmp_path / "by_path" / "result.csv").read_bytes() == (tmp_path / "plain" / "result.csv").read_bytes()
    again = scenario.load(str(tmp_path / "by_path" / "scenario.toml"))
    assert {r: info.path for r, info in again.fmus.items()} == {"plant": paths["ScaraPlant"],
                                                                "controller": paths["DsmcController"]}
    assert sc.Ts == base.Ts and s1["rows"] == runner.rows(system)


@CASES
def test_our_fmus_as_another_tools_give_our_rows_bit_for_bit(ours, as_theirs, name, sets):
    """Our FMUs whose model descriptions name another author run as a loop of foreign FMUs (every value
    checked against their model descriptions, the connections by name, the controller stepped by
    sample_period_parameter = "Ts"): every row equals our arm's run, bit for bit."""
    base = scenario.load(name, ["experiment.stop_time=2"] + sets)
    s0, c0 = ours_run(base, ours)
    data = base.as_dict()
    data["controller"].update(fmu=str(as_theirs["DsmcController"]), sample_period_parameter="Ts")
    data["plant"]["fmu"] = str(as_theirs["ScaraPlant"])
    sc = scenario.resolve(data)
    assert sc.foreign.keys() == {"plant", "controller"} and not sc.fmus
    assert engines.system_of(sc).record == "loop"
    s1, c1 = run(sc, ours)
    for col in ("time", "q1", "q2", "qd1", "qd2", "tau1", "tau2", "s1", "s2", "e1", "e2"):
        assert np.array_equal(c0[col], c1[col]), col
    if base.disturbance is not None:
        assert np.array_equal(c0["d1"], c1["d1"])
    assert s1["rows"] == s0["rows"]
    assert s1["outcome_rule"].startswith("tracking")
    assert s1["sample_period_source"] == "controller.Ts (sample_period_parameter)" and sc.Ts == base.Ts


def test_our_delayed_controller_given_by_path_is_the_run_without_it(ours, tmp_path):
    """thesis-fig13 with --controller-fmu of our own DsmcController.fmu and controller.delay_fraction = 0.5
    (t_k + Ts / 2 on the grid) is the run without --controller-fmu, bit for bit: result.csv, summary.json
    (but the wall time); scenario.toml then records the FMU's path."""
    fmu = default_paths(ours)["DsmcController"]
    common = ["run", "thesis-fig13", "--set", "experiment.stop_time=2", "--set", "controller.delay_fraction=0.5",
              "--fmus", str(ours), "--no-plots", "--quiet"]
    assert cli.main(common + ["--out", str(tmp_path / "plain")]) == 0
    assert cli.main(common + ["--controller-fmu", str(fmu), "--out", str(tmp_path / "by_path")]) == 0
    a, b = tmp_path / "plain", tmp_path / "by_path"
    assert folder_files(a) == folder_files(b)
    assert (a / "result.csv").read_bytes() == (b / "result.csv").read_bytes()
    sa, sb = (json.loads((f / "summary.json").read_text()) for f in (a, b))
    assert sa["complete"] and sa["rows"] == 2 * 200 + 1           # t_k and t_k + Ts / 2
    assert _without_wall_time(sa) == _without_wall_time(sb)
    assert "fmu" not in scenario.load(str(a / "scenario.toml")).as_dict()["controller"]
    again = scenario.load(str(b / "scenario.toml"))
    assert again.fmus["controller"].path == fmu and again.controller["delay_fraction"] == 0.5
    assert again.controller == scenario.load(str(a / "scenario.toml")).controller


def test_reference_columns_equal_our_controllers_own(ours, as_theirs):
    """The master computes q_d and e = q - q_d from [reference]; our controller computes them inside the
    FMU from its ref_* parameters: with plant_substeps = 1 under Gauss-Seidel they are the same doubles
    to rounding."""
    sc = scenario.load("thesis-fig13", ["experiment.stop_time=2", "controller.sample_period=0.01",
                                        "reference.omega=1.0"], controller_fmu=as_theirs["DsmcController"])
    _, c = run(sc, ours)
    assert np.max(np.abs(c["reference.e1"] - c["e1"])) < 1e-13
    assert np.max(np.abs(c["reference.q2_d"] - c["q2_d"])) < 1e-13


# -- foreign controllers -----------------------------------------------------------------------------

@needs_gcc
def test_c_pd_law_and_fmi3_build(ours, foreign):
    """The native PD's first torque is the PD law of the initial state (tau1 = kp1 (q1_d(0) - 0) =
    400 (0 - 1) N.m); its FMI 3.0 build gives the FMI 2.0 build's rows bit for bit."""
    sc2 = scenario.load(None, ["experiment.stop_time=3"], controller_fmu=foreign["pd"])
    sc3 = scenario.load(None, ["experiment.stop_time=3"], controller_fmu=foreign["pd3"])
    s2, c2 = run(sc2, ours)
    s3, c3 = run(sc3, ours)
    assert c2["tau1"][0] == pytest.approx(400.0 * (0.0 - 1.0), rel=1e-15)
    assert c2["tau2"][0] == pytest.approx(200.0 * (2.0 - 1.0 - 0.0), rel=1e-15)
    for col in ("q1", "q2", "tau1", "tau2"):
        assert np.array_equal(c2[col], c3[col]), col
    assert s2["outcome"] == s3["outcome"] == "converged"
    assert s3["components"]["controller"]["fmi_version"] == "3.0"
    assert s2["sample_semantics"].startswith("direct feedthrough")
    assert s2["sample_period_source"] == "controller.sample_period"   # the thesis scenario's Ts, kept


@needs_gcc
def test_degree_pd_with_connections_is_the_c_pd_loop(ours, foreign, tmp_path):
    """The pythonfmu PD in degrees and kN.m, connected by a [connections] table with unit conversion,
    runs the loop of the C PD in rad and N.m: the same trajectory to rounding (the conversions'
    factors 180/pi and 1000 cost a few ulps)."""
    fmu = tmp_path / "DegPd.fmu"
    fmu.write_bytes(foreign["deg"].read_bytes())
    (tmp_path / "deg.toml").write_text(
        '[experiment]\nstop_time = 3.0\n[controller]\nfmu = "DegPd.fmu"\nsample_period_parameter = "period"\n'
        '[connections]\n"controller.angle1" = "plant.q1"\n"controller.angle2" = "plant.q2"\n'
        '"controller.rate1" = "plant.qd1"\n"controller.rate2" = "plant.qd2"\n'
        '"plant.tau1" = "controller.torque1"\n"plant.tau2" = "controller.torque2"\n')
    sc = scenario.load(str(tmp_path / "deg.toml"))         # the FMU path is relative to the scenario file
    assert sc.foreign["controller"].path == tmp_path / "DegPd.fmu"
    s, c = run(sc, ours, tmp_path / "out")
    ref = scenario.load(None, ["experiment.stop_time=3"], controller_fmu=foreign["pd"])
    _, r = run(ref, ours)
    assert np.max(np.abs(c["q1"] - r["q1"])) < 1e-12
    assert np.max(np.abs(c["q2"] - r["q2"])) < 1e-12
    assert np.max(np.abs(1000.0 * c["torque1"] - r["tau1"])) < 1e-9
    assert s["sample_period_source"] == "controller.period (sample_period_parameter)"
    units = json.loads((tmp_path / "out" / "units.json").read_text())
    assert units["torque1"] == "kN.m" and units["q1"] == "rad" and units["e1"] == "rad"
    again = scenario.load(str(tmp_path / "out" / "scenario.toml"))      # re-runnable, same values
    assert again.controller == sc.controller and again.connections == sc.connections
    assert again.Ts_source == sc.Ts_source


@needs_gcc
def test_no_feedthrough_torque_acts_one_sample_later(ours, foreign):
    """A controller that declares no direct feedthrough: the torque at t_(k+1) is the PD law of the state
    at t_k (computed here from the rows), and the summary and a note say so."""
    sc = scenario.load(None, ["experiment.stop_time=2"], controller_fmu=foreign["pd_delayed"])
    assert any("acts from t_(k+1)" in n for n in sc.notes)
    s, c = run(sc, ours)
    assert s["sample_semantics"].startswith("no direct feedthrough")
    t, q1, qd1 = c["time"], c["q1"], c["qd1"]
    law = 400.0 * ((0.0 - np.cos(t)) - q1) + 80.0 * (np.sin(t) - qd1)
    assert np.max(np.abs(c["tau1"][1:] - law[:-1])) < 1e-9 * np.max(np.abs(law))
    assert c["tau1"][0] == 0.0          # nothing computed before the first sample


def test_relay_chatters_pd_converges_and_diverges(ours, foreign):
    """The outcome rule of a foreign controller on loops known to do each: a sampled relay switches its
    torque every sample or two (chattering); a PD at Ts = 0.01 s converges, at Ts = 0.2 s diverges
    (|q| passes the bound)."""
    relay = scenario.load(None, ["experiment.stop_time=10"], controller_fmu=foreign["relay"])
    s, c = run(relay, ours)
    assert s["outcome"] == "chattering"
    assert s["torque_sign_changes_tail"] > 0.3 * 0.2 * 10 / 0.01
    assert set(np.unique(np.abs(c["tau1"][1:]))) == {300.0}
    if F.gcc() is None:
        return
    ok = scenario.load(None, ["experiment.stop_time=10"], controller_fmu=foreign["pd"])
    assert run(ok, ours)[0]["outcome"] == "converged"
    bad = scenario.load(None, ["experiment.stop_time=10", "controller.sample_period=0.2",
                               "controller.sample_period_parameter=\"Ts\""], controller_fmu=foreign["pd"])
    s, c = run(bad, ours)
    assert s["outcome"] == "diverged" and s["t_diverged"] is not None
    assert max(abs(c["q1"][-1]), abs(c["q2"][-1])) >= 50.0


# -- foreign plants ----------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["thesis-fig13", "robust-step-disturbance"])
def test_dsmc_drives_the_textbook_arm_to_our_trajectory(ours, foreign, name):
    """Our DSMC controller on the separately written arm (fixed-step RK4, h_max = 1e-4 s) gives our run's
    trajectory: RK4's global error is O(h^4) = 1e-16 per unit of the state's fourth derivative and our
    plant's DP5(4) runs at rtol 1e-11, atol 1e-12, so over 5 s the two agree far below 1e-9 rad; the
    torques, through the controller's 1/Ts gains, below 1e-6 N.m.  The disturbance FMU drives the arm's
    tau_dist inputs as it drives ours."""
    base = scenario.load(name, ["experiment.stop_time=5"])
    s0, c0 = ours_run(base, ours)
    sc = scenario.load(name, ["experiment.stop_time=5"], plant_fmu=foreign["arm"])
    assert any("integrator" in n for n in sc.notes)          # our plant's integrator is not applied to it
    s1, c1 = run(sc, ours)
    assert s1["outcome"] == s0["outcome"] == "converged"
    assert s1["outcome_rule"].startswith("sliding")
    assert np.max(np.abs(c1["q1"] - c0["q1"])) < 1e-9
    assert np.max(np.abs(c1["q2"] - c0["q2"])) < 1e-9
    assert np.max(np.abs(c1["tau1"] - c0["tau1"])) < 1e-6


def test_disturbance_beside_a_plant_without_its_inputs_is_refused(foreign):
    with pytest.raises(UserError, match=r"^the \[disturbance\] section needs plant inputs tau_dist1, tau_dist2 .*"
                                        r"its inputs: tau1, tau2\)"):
        scenario.load("robust-step-disturbance", plant_fmu=foreign["arm_nodist"])


# -- refusals before anything runs ----------------------------------------------------------------

@needs_gcc
@pytest.mark.parametrize("sets,pattern", [
    (["controller.kp=400"], r"^unknown key controller\.kp \(did you mean 'kp\d'\?\); parameters of PdController\.fmu: "
                            r"kp1, kp2, kd1, kd2, Ts"),
    (["controller.kp1=\"x\""], r"^controller\.kp1 = 'x' must be a number \(a Real parameter of PdController\.fmu\)$"),
    (["controller.mode=2"], r"^controller\.mode = 2 is outside \[0, 1\] \(min and max of mode in PdController\.fmu\)$"),
    (["controller.mode=0.5"], r"^controller\.mode = 0\.5 must be an integer"),
    (["controller.enabled=1"], r"^controller\.enabled = 1 must be true or false"),
    (["controller.law=\"PID\""], r"^controller\.law = 'PID' is not an item of the enumeration law"),
    (["controller.tau1=3"], r"^controller\.tau1 = 3: tau1 is an output of PdController\.fmu, not a parameter"),
    (["controller.sample_period=-1"], r"^controller\.sample_period = -1 is outside \(0, inf\) s$"),
    (["controller.sample_period_parameter=\"kp9\""], r"^controller\.sample_period_parameter = 'kp9' is not a Real "
                                                     r"parameter of PdController\.fmu"),
    (["connections.\"controller.q9\"=\"plant.q1\""], r"^connection: controller\.q9 does not exist; the controller "
                                                     r"FMU PdController\.fmu has the inputs q1, q2, qd1, qd2$"),
    (["connections.\"plant.tau1\"=\"controller.q1\""], r"^connection: controller\.q1 is an input of PdController\.fmu, "
                                                       r"it must be an output"),
    (["reference.omegaa=1"], r"^unknown key reference\.omegaa \(did you mean 'omega'\?\)"),
])
def test_bad_values_for_a_foreign_controller_are_refused_in_one_line(foreign, sets, pattern):
    with pytest.raises(UserError, match=pattern):
        scenario.load(None, sets, controller_fmu=foreign["pd"])


@needs_gcc
def test_enumeration_by_name_and_integer_values_are_accepted(foreign):
    sc = scenario.load(None, ["controller.law=\"P\"", "controller.mode=1", "controller.enabled=false"],
                       controller_fmu=foreign["pd"])
    law = sc.foreign["controller"].variables["law"]
    assert sc.controller["law"] == dict(law.items)["P"]
    assert sc.controller["mode"] == 1 and sc.controller["enabled"] is False


@needs_gcc
@needs_gcc
def test_a_period_parameter_other_than_ts_is_warned_about(foreign):
    """A controller sampling by its own period parameter while the master steps it at another Ts samples
    on the wrong grid: the scenario warns, naming the parameter and the key that ties the two."""
    sc = scenario.load(None, ["controller.sample_period=0.05"], controller_fmu=foreign["pd"])
    assert any(w.startswith("controller.Ts = 0.01 s differs from the sample period 0.05 s") for w in sc.warnings)
    tied = scenario.load(None, ["controller.sample_period=0.05", "controller.sample_period_parameter=\"Ts\""],
                         controller_fmu=foreign["pd"])
    assert not any("differs from the sample period" in w for w in tied.warnings) and tied.controller["Ts"] == 0.05


def test_sample_period_sources(foreign):
    """Ts from the scenario, from a named parameter (set from it when both are given), or the FMU's
    DefaultExperiment stepSize; a contradiction between the two is refused."""
    a = scenario.load(None, ["controller.sample_period=0.02", "controller.sample_period_parameter=\"Ts\""],
                      controller_fmu=foreign["pd"])
    assert a.Ts == 0.02 and a.controller["Ts"] == 0.02
    b = scenario.load(None, ["controller.sample_period_parameter=\"Ts\"", "controller.Ts=0.005"],
                      controller_fmu=foreign["pd"])
    assert b.Ts == 0.005 and b.Ts_source == "controller.Ts (sample_period_parameter)"
    data = {"controller": {"fmu": str(foreign["pd"])}}
    c = scenario.resolve(data)
    assert c.Ts == 0.01 and c.Ts_source == "the DefaultExperiment stepSize of PdController.fmu"
    with pytest.raises(UserError, match=r"disagree"):
        scenario.resolve({"controller": {"fmu": str(foreign["pd"]), "Ts": 0.02, "sample_period": 0.01,
                                         "sample_period_parameter": "Ts"}})


def test_unconvertible_units_and_missing_outputs_are_refused(foreign, tmp_path):
    if F.gcc() is None:
        pytest.skip("gcc is not installed: the C FMUs cannot be compiled")
    with pytest.raises(UserError, match=r"^connection controller\.q1 = plant\.q1: units 'rad' and 'm' do not convert"):
        scenario.load(None, controller_fmu=F.bad_controller(_mk(tmp_path / "u"), "bad_units"))
    with pytest.raises(UserError, match=r"^the plant input tau2 is not connected: the controller FMU "
                                        r"BadController_missing_output\.fmu has no output tau2; .*its outputs: tau1\)"):
        scenario.load(None, controller_fmu=F.bad_controller(_mk(tmp_path / "m"), "missing_output"))


def test_connections_need_a_foreign_fmu_and_our_reference_is_ours():
    with pytest.raises(UserError, match=r"^\[connections\] and \[reference\] are for a loop with a foreign FMU"):
        scenario.resolve({"connections": {"controller.q1": "plant.q1"}})
    with pytest.raises(UserError, match=r"^unknown key plant\.fmu_sha256|is for a foreign FMU"):
        scenario.resolve({"plant": {"fmu_sha256": "0"}, "reference": {}})


# -- faults of foreign FMUs: one line naming the component, the call and the time ---------------------

@pytest.mark.parametrize("kind,pattern", [
    ("error", r"failed: controller fmi2DoStep failed at t = 0\.05 s \(error\): "
              r"\[controller ERROR\] controller fault at t = 0\.05 s \(error_time = 0\.05 s\)$"),
    ("nan", r"failed: controller fmi2GetReal at t = 0\.05 s returned tau1 = nan: not a finite number$"),
    ("raise", r"failed: controller fmi2DoStep failed at t = 0\.05 s \((error|fatal)\): .*RaisingController: "
              r"deliberate fault at t = 0\.05 s"),
])
def test_a_failing_foreign_fmu_stops_the_run_with_one_line_and_keeps_the_rows(ours, tmp_path, kind, pattern):
    if kind != "raise" and F.gcc() is None:
        pytest.skip("gcc is not installed: the C FMUs cannot be compiled")
    fmu = F.bad_controller(_mk(tmp_path / kind), kind)
    with pytest.raises(api.SimulationError, match=pattern) as err:
        api.simulate(None, overrides={"experiment.stop_time": 1.0}, controller_fmu=fmu, out=tmp_path / "out",
                     fmus=ours, echo=lambda line: None)
    res = err.value.result
    assert res.summary["complete"] is False and res.summary["stop_reason"] == "fmu_error"
    assert res.summary["failure"]["component"] == "controller" and res.summary["failure"]["time"] == pytest.approx(0.05)
    assert (tmp_path / "out" / "result.partial.csv").is_file()
    assert not (tmp_path / "out" / "result.csv").exists()
    t = res.data["time"]
    assert t[-1] == pytest.approx(0.05) or t[-1] == pytest.approx(0.04)


def test_columns_prefix_a_shared_name(as_theirs):
    """Where a column's name is taken the column is prefixed: the reference columns of a controller that
    outputs q1_d, e1 itself (ours, as another tool's) are reference.q1_d, ..."""
    sc = scenario.load(None, ["controller.sample_period=0.01"], controller_fmu=as_theirs["DsmcController"])
    system = engines.system_of(sc)
    names = [c.name for c in system.columns]
    outputs = [c.name for c in system.columns if c.kind == "output"]
    extra = [c.name for c in system.columns if c.kind in ("reference", "error")]
    assert "q1" in names and "tau1" in names and "q1_d" in outputs and len(set(names)) == len(names)
    assert extra == ["reference.q1_d", "reference.q2_d", "reference.e1", "reference.e2"]  # ours has q1_d, e1
    assert math.isclose(sc.Ts, 0.01)


@needs_gcc
def test_a_native_fmus_formatted_messages_never_call_what_was_in_fmpys_slot(ours, foreign, tmp_path):
    """fmpy's C logger proxy has one process-wide slot for its Python logger, whose owner may be freed at
    any time.  A run with a native FMU puts its own dispatcher there (a callback that lives as long as the
    process) and leaves it there; a message it cannot route is counted and dropped, never handed to what
    the slot held before; the native FMU's own message arrived formatted."""
    import ctypes

    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.logging import addLoggerProxy

    from scara_cosim.cosim import formatted_log
    if not formatted_log.acquire():
        pytest.skip("fmpy's logger proxy slot was not found in this fmpy build: messages arrive raw")
    formatted_log.release()
    slot = formatted_log._STATE["slot"]
    heard = []
    other = fmi2CallbackFunctions()
    other.logger = fmi2CallbackLoggerTYPE(lambda *args: heard.append(args[4]))
    addLoggerProxy(ctypes.byref(other))          # another user takes the slot
    theirs = ctypes.c_void_p.from_address(slot).value
    fmu = F.bad_controller(_mk(tmp_path / "e"), "error")
    with pytest.raises(api.SimulationError, match=r"controller fault at t = 0\.05 s \(error_time = 0\.05 s\)"):
        api.simulate(None, overrides={"experiment.stop_time": 0.2}, controller_fmu=fmu, fmus=ours,
                     echo=lambda line: None)
    ours_now = ctypes.c_void_p.from_address(slot).value
    assert ours_now != theirs and ours_now == ctypes.cast(formatted_log._STATE["callback"], ctypes.c_void_p).value
    before = formatted_log.dropped()
    other.logger(None, b"someone", 0, b"info", b"a message nobody of ours routes")   # through the proxy
    assert formatted_log.dropped() == before + 1 and heard == []
