"""``scara-cosim run system.ssp``: an SSP package run by our master (interop/ssp_scenario.py).

Our export of every shipped scenario runs back to that scenario's run, bit for bit (every row, the
outcome, the summary but its wall time); a package whose controller is a foreign FMU (the C PD
controller of tests/foreign_fmus.py; the degree controller with its unit-converting connections)
runs that controller as ``run --controller-fmu`` does; a package written by hand (other component
names, a .ssv file, a LinearTransformation) runs with ``--set`` by component name; a bad package is
one line, exit 2, and no result folder.
"""
from __future__ import annotations

import zipfile

import foreign_fmus as F
import numpy as np
import pytest
from test_ssp_import import HAND, SSV, _write

from interop_helpers import system
from scara_cosim import api
from scara_cosim.cli.main import main
from scara_cosim.interop import ssp
from scara_cosim.system import scenario

SHORT = ["experiment.stop_time=2"]


def _same_run(a, b) -> None:
    assert list(a.data) == list(b.data)
    for k in a.data:
        assert np.array_equal(a.data[k], b.data[k]), k
    sa, sb = dict(a.summary), dict(b.summary)
    for k in ("wall_time_s", "real_time_factor"):
        sa.pop(k), sb.pop(k)
    from scara_cosim.api import folders
    # what each is a run of: the package, or not (a plain run of our FMUs records no run_kind)
    kinds = [s.pop(folders.KIND_KEY, None) or folders.plain_kind(s["scenario"]) for s in (sa, sb)]
    assert {k: v for k, v in kinds[0].items() if k != "ssp"} == {k: v for k, v in kinds[1].items() if k != "ssp"}
    assert sa == sb


@pytest.mark.parametrize("name", scenario.available())
def test_our_package_of_each_shipped_scenario_runs_bit_for_bit(name, fmu_dir, tmp_path):
    sc = scenario.load(name, SHORT)
    pkg = ssp.export(system(sc, fmu_dir), tmp_path / f"{name}.ssp")
    ran = api.simulate(pkg, echo=lambda line: None)
    own = api.simulate(sc, fmus=fmu_dir, echo=lambda line: None)
    assert ran.scenario.fmu_dir is not None                 # the package's own FMUs ran
    assert not ran.scenario.is_foreign
    _same_run(own, ran)


def test_the_command_runs_our_package_into_the_scenarios_result_folder(fmu_dir, tmp_path):
    """``scara-cosim export-ssp`` then ``scara-cosim run PKG.ssp``: result.csv and units.json byte for byte, and
    summary.json but its wall time, those of ``scara-cosim run`` of the scenario (three components here)."""
    import json
    name, sets = "robust-step-disturbance", ["--set", "experiment.stop_time=11", "--set", "disturbance.t_start=1.0"]
    pkg, own, ran = tmp_path / "sys.ssp", tmp_path / "own", tmp_path / "ran"
    assert main(["export-ssp", name, *sets, "--fmus", str(fmu_dir), "--out", str(pkg), "--quiet"]) == 0
    assert main(["run", name, *sets, "--fmus", str(fmu_dir), "--out", str(own), "--no-plots", "--quiet"]) == 0
    assert main(["run", str(pkg), "--out", str(ran), "--no-plots", "--quiet"]) == 0
    for f in ("result.csv", "units.json"):
        assert (ran / f).read_bytes() == (own / f).read_bytes(), f
    summaries = [json.loads((d / "summary.json").read_text()) for d in (own, ran)]
    for s in summaries:
        s.pop("wall_time_s"), s.pop("real_time_factor")
    assert "run_kind" not in summaries[0]                      # a plain run of our FMUs: its summary as it was
    assert summaries[1].pop("run_kind")["ssp"] is True         # the package's run says what it is a run of
    assert summaries[0] == summaries[1]
    assert summaries[0]["complete"] and summaries[0]["rows"] == 1101
    header = (ran / "result.csv").read_text().split("\n", 1)[0].split(",")
    d1 = np.loadtxt(ran / "result.csv", delimiter=",", skiprows=1)[:, header.index("d1")]
    assert d1[0] == 0.0 and d1[-1] == 10.0                  # the package's disturbance acted


@pytest.fixture(scope="module")
def pd(tmp_path_factory):
    if F.gcc() is None:
        pytest.skip("gcc is not installed: the C FMUs cannot be compiled")
    return F.c_pd_controller(tmp_path_factory.mktemp("pd"))


def test_a_package_with_a_foreign_controller_runs_it(pd, fmu_dir, tmp_path):
    """export-ssp with --controller-fmu, then run: the rows of run --controller-fmu, bit for bit."""
    sc = scenario.load(None, SHORT, controller_fmu=pd)
    pkg = ssp.export(system(sc, fmu_dir), tmp_path / "pd.ssp")
    with zipfile.ZipFile(pkg) as zf:
        assert "resources/controller-PdController.fmu" in zf.namelist()
    ran = api.simulate(pkg, echo=lambda line: None)
    own = api.simulate(sc, fmus=fmu_dir, echo=lambda line: None)
    assert ran.scenario.foreign.keys() == {"controller"}
    assert ran.summary["components"]["controller"]["model_name"] == "PdController"
    for k in own.data:
        assert np.array_equal(own.data[k], ran.data[k]), k
    assert ran.summary["outcome"] == own.summary["outcome"] == "converged"


def test_a_package_whose_connections_convert_units(fmu_dir, tmp_path):
    """The degree controller behind [connections] that convert deg <-> rad and kN.m -> N.m: the package's
    connections carry the conversion (ssc:LinearTransformation), and running it gives the scenario's rows."""
    deg = F.py_pd_controller_deg(tmp_path / "deg")
    (tmp_path / "deg.toml").write_text(
        f'[experiment]\nstop_time = 2.0\n[controller]\nfmu = "{deg}"\nsample_period_parameter = "period"\n'
        '[connections]\n"controller.angle1" = "plant.q1"\n"controller.angle2" = "plant.q2"\n'
        '"controller.rate1" = "plant.qd1"\n"controller.rate2" = "plant.qd2"\n'
        '"plant.tau1" = "controller.torque1"\n"plant.tau2" = "controller.torque2"\n')
    sc = scenario.load(str(tmp_path / "deg.toml"))
    pkg = ssp.export(system(sc, fmu_dir), tmp_path / "deg.ssp")
    ssd = zipfile.ZipFile(pkg).read("SystemStructure.ssd").decode()
    assert ssd.count("LinearTransformation") == 6
    ran = api.simulate(pkg, echo=lambda line: None)
    own = api.simulate(sc, fmus=fmu_dir, echo=lambda line: None)
    for k in ("q1", "q2", "torque1", "tau2" if "tau2" in own.data else "torque2"):
        assert np.array_equal(own.data[k], ran.data[k]), k


def test_a_hand_written_package_runs_with_set_by_component_name(fmu_dir, tmp_path):
    """The hand-written package of the import tests (components arm, ctrl, gust; ctrl's values from a
    .ssv file; a LinearTransformation on tau1; a rad -> deg unit on q1 that our controller reads in
    rad): it runs as the loop it declares, and --set ctrl.lambda=7 reaches the controller."""
    ssd = (HAND.replace('<ssc:Real unit="deg"/>', '<ssc:Real unit="rad"/>')
           .replace('factor="2.0" offset="0.5"', 'factor="1.0" offset="0.0"'))
    pkg = _write(tmp_path / "hand.ssp", fmu_dir, ssd=ssd, ssv=SSV)
    res = api.simulate(pkg, overrides=["ctrl.lambda=7"], echo=lambda line: None)
    sc = res.scenario
    assert not sc.foreign and sorted(sc.fmus) == ["controller", "plant"]     # ours, from the package's files
    assert sc.controller["lambda"] == 7.0 and sc.controller["Ts"] == 0.02
    assert sc.plant["M2"] == 0.7 and sc.plant["b1"] == 0.3 and sc.experiment["plant_substeps"] == 4
    assert res.summary["complete"] is True and res.data["time"][-1] == pytest.approx(3.0)


def test_a_bad_package_is_one_line_exit_2_and_no_result_folder(tmp_path, capsys):
    bad = tmp_path / "bad.ssp"
    bad.write_bytes(b"not a zip")
    out = tmp_path / "out"
    assert main(["run", str(bad), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not an SSP package (not a zip archive)" in err[0]
    assert not out.exists()


def test_a_package_given_as_a_scenario_file_says_how_to_run_it(tmp_path):
    from scara_cosim.errors import UserError
    with pytest.raises(UserError, match=r"is an SSP package, not a scenario file"):
        scenario.load(str(tmp_path / "x.ssp"))


def test_a_jacobi_scenario_round_trips_with_its_algorithm(fmu_dir, tmp_path):
    """SSP says nothing of the master's algorithm: our export annotates a non-default one, and the run of
    the package uses it (thesis-fig29 converges under Gauss-Seidel but diverges under Jacobi)."""
    sc = scenario.load("thesis-fig29", SHORT + ['master.algorithm="jacobi"'])
    pkg = ssp.export(system(sc, fmu_dir), tmp_path / "jacobi.ssp")
    ran = api.simulate(pkg, echo=lambda line: None)
    assert ran.scenario.master["algorithm"] == "jacobi"
    _same_run(api.simulate(sc, fmus=fmu_dir, echo=lambda line: None), ran)
