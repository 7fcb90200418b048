"""The Python API against the CLI: the same values, bit for bit, through both doors.

simulate's in-memory columns equal result.csv of a run with a folder; its summary equals
summary.json; nothing is written without a folder; analyze/sweep/reproduce return what the
CLI's JSON/CSV outputs hold; bad input raises ScenarioError with the CLI's one line.
"""
from __future__ import annotations

import json
import tempfile

import numpy as np
import pytest

import orch_helpers as H
import scara_cosim
from scara_cosim import cli
from scara_cosim.cosim import results
from scara_cosim.system.arm import COLUMNS

TIMING = ("wall_time_s", "real_time_factor")


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


@pytest.fixture(scope="module")
def pair(fmu_dir, tmp_path_factory):
    """The same scenario run twice: without a folder (in memory) and with one."""
    folder = tmp_path_factory.mktemp("api") / "run"
    ov = {"experiment.stop_time": 2.0, "controller.lambda": 10}
    mem = scara_cosim.simulate("thesis-fig13", overrides=ov, fmus=fmu_dir)
    disk = scara_cosim.simulate("thesis-fig13", overrides=ov, fmus=fmu_dir, out=folder)
    return mem, disk, folder


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def test_data_in_memory_equals_result_csv_bit_for_bit(pair):
    mem, disk, folder = pair
    csv = results.read_result(folder)
    assert list(mem.data) == list(csv) == list(COLUMNS)
    assert len(mem.data["time"]) == 201 == mem.summary["rows"]           # 2 s at Ts = 0.01 s, both ends
    for name in COLUMNS:
        assert _bits(mem.data[name]) == _bits(csv[name]), name
        assert mem.data[name].flags.c_contiguous
    for name in COLUMNS:                                    # with a folder, data reads the CSV back
        assert _bits(disk.data[name]) == _bits(csv[name])


def test_time_is_the_plant_grid(pair, fmu_dir):
    mem, _, _ = pair
    assert np.array_equal(mem.data["time"], np.arange(201) * 0.01)
    sub = scara_cosim.simulate(overrides={"experiment.stop_time": 0.5, "experiment.plant_substeps": 4},
                               fmus=fmu_dir)
    assert len(sub.data["time"]) == 50 * 4 + 1
    assert np.allclose(np.diff(sub.data["time"]), 0.0025)


def test_summary_and_units_are_the_files(pair):
    mem, disk, folder = pair
    on_disk = json.loads((folder / results.SUMMARY).read_text())
    assert disk.summary == on_disk
    assert {k: v for k, v in mem.summary.items() if k not in TIMING} == \
        {k: v for k, v in on_disk.items() if k not in TIMING}
    assert mem.units == disk.units == json.loads((folder / results.UNITS).read_text())
    assert mem.outcome == "converged" and mem.complete and mem.folder is None


def test_the_cli_run_gives_the_same_table(pair, fmu_dir, tmp_path):
    mem, _, _ = pair
    out = tmp_path / "cli"
    assert cli.main(["run", "--set", "experiment.stop_time=2.0", "--set", "controller.lambda=10", "--quiet",
                     "--no-plots", "--fmus", str(fmu_dir), "--out", str(out)]) == 0
    csv = results.read_result(out)
    assert all(_bits(mem.data[n]) == _bits(csv[n]) for n in COLUMNS)


def test_out_none_writes_nothing(fmu_dir, tmp_path, monkeypatch):
    cwd, tmp = tmp_path / "cwd", tmp_path / "tmp"
    cwd.mkdir()
    tmp.mkdir()
    monkeypatch.chdir(cwd)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    for var in ("TMPDIR", "TEMP", "TMP"):
        monkeypatch.setenv(var, str(tmp))
    before = H.folder_files(fmu_dir)
    res = scara_cosim.simulate(overrides={"experiment.stop_time": 0.5}, fmus=fmu_dir)
    assert res.summary["rows"] == 51
    assert list(cwd.iterdir()) == [] and list(tmp.iterdir()) == []
    assert H.folder_files(fmu_dir) == before


@pytest.mark.parametrize("key,value,set_text", [
    ("controller.lambda", -1, "controller.lambda=-1"),
    ("controller.Ts", 0, "controller.Ts=0"),
    ("master.algorithm", "jacobu", "master.algorithm=jacobu"),
    ("controller.computation_delay", "yes", "controller.computation_delay=yes"),
    ("experiment.stop_time", 0.015, "experiment.stop_time=0.015"),
])
def test_bad_overrides_raise_the_cli_message(key, value, set_text, fmu_dir, tmp_path, capsys):
    out = tmp_path / "never"
    with pytest.raises(scara_cosim.ScenarioError) as exc:
        scara_cosim.simulate(overrides={key: value}, fmus=fmu_dir, out=out)
    assert not out.exists()
    assert cli.main(["run", "--set", set_text, "--quiet", "--fmus", str(fmu_dir), "--out", str(out)]) == 2
    assert capsys.readouterr().err == f"scara-cosim run: error: {exc.value}\n"
    with pytest.raises(scara_cosim.ScenarioError) as again:      # the --set texts work too
        scara_cosim.simulate(overrides=[set_text], fmus=fmu_dir)
    assert str(again.value) == str(exc.value)


def test_an_edited_scenario_is_checked_again(fmu_dir):
    sc = scara_cosim.load_scenario()
    sc.controller["lambda"] = -2.0
    with pytest.raises(scara_cosim.ScenarioError, match=r"controller.lambda = -2.0 is outside \(0, inf\)"):
        scara_cosim.simulate(sc, fmus=fmu_dir)


def test_bad_engine_and_plots_without_folder(fmu_dir):
    with pytest.raises(scara_cosim.ScenarioError, match="engine 'nope' is not one of fmpy, libcosim"):
        scara_cosim.simulate(engine="nope", fmus=fmu_dir)
    with pytest.raises(scara_cosim.ScenarioError, match="plots=True .* give out=DIR"):
        scara_cosim.simulate(plots=True, fmus=fmu_dir)


def test_to_pandas_and_plot(pair):
    mem, _, _ = pair
    pandas = pytest.importorskip("pandas")
    frame = mem.to_pandas()
    assert isinstance(frame, pandas.DataFrame) and frame.index.name == "time"
    assert list(frame.columns) == list(COLUMNS[1:]) and frame.attrs["units"]["tau1"] == "N.m"
    assert np.array_equal(frame["q1"].to_numpy(), mem.data["q1"])
    from matplotlib.figure import Figure
    fig = mem.plot("tracking")
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    line = fig.axes[0].get_lines()[1]            # q1 (arm) after q1_d
    assert np.array_equal(line.get_ydata(), mem.data["q1"])
    fig = mem.plot(["tau1", "tau2"])
    assert [a.get_ylabel() for a in fig.axes] == ["tau1 [N.m]", "tau2 [N.m]"]
    with pytest.raises(scara_cosim.ScenarioError, match="'nope' is not one of the figures"):
        mem.plot("nope")


def test_a_diverged_run_agrees_too(fmu_dir, tmp_path):
    """An early stop: the tail statistics come from the store without a folder, from the CSV with one."""
    ov = ["controller.computation_delay=true", "experiment.stop_time=5"]
    mem = scara_cosim.simulate("thesis-fig35", overrides=ov, fmus=fmu_dir)
    disk = scara_cosim.simulate("thesis-fig35", overrides=ov, fmus=fmu_dir, out=tmp_path / "d")
    assert mem.outcome == disk.outcome == "diverged" and mem.summary["t_diverged"] < 1.0
    assert {k: v for k, v in mem.summary.items() if k not in TIMING} == \
        {k: v for k, v in disk.summary.items() if k not in TIMING}
    csv = results.read_result(tmp_path / "d")
    assert len(mem.data["time"]) == mem.summary["rows"] == len(csv["time"])
    assert all(_bits(mem.data[n]) == _bits(csv[n]) for n in COLUMNS)


def test_simulation_error_carries_the_partial_result(fmu_dir, tmp_path, capsys):
    """An FMU call that fails: SimulationError with what ran; the CLI's two lines and exit 1 from it."""
    ov = ["plant.rtol=1e-300", "plant.atol=1e-300", "experiment.stop_time=1"]
    with pytest.raises(scara_cosim.SimulationError) as exc:
        scara_cosim.simulate(overrides=ov, fmus=fmu_dir, echo=lambda line: None)
    assert exc.value.result.summary["stop_reason"] == "fmu_error" and not exc.value.result.complete
    assert str(exc.value).startswith("thesis-fig13: the co-simulation failed: ")
    out = tmp_path / "cli"
    assert cli.main(["run", "--set", ov[0], "--set", ov[1], "--set", ov[2], "--quiet", "--no-plots",
                     "--fmus", str(fmu_dir), "--out", str(out)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("scara-cosim run: thesis-fig13: the co-simulation failed: ")
    assert err[1] == f"  partial results (not complete) in {out}/"


def test_adaptive_stop_keyword_runs_the_sweeps_stop_time(fmu_dir):
    """simulate(adaptive_stop=True): the stop time of studies/adaptive_stop.py (what sweep gives the
    same cell), in the Result's scenario and summary; the default keeps the scenario's."""
    from scara_cosim.studies import adaptive_stop

    ov = {"plant.integrator": 0, "controller.computation_delay": True, "controller.Ts": 0.2, "controller.lambda": 1}
    want = adaptive_stop.stop_time(scara_cosim.load_scenario(None, ov), max_stop=60.0)
    assert want == 60.0
    res = scara_cosim.simulate(None, overrides=ov, fmus=fmu_dir, adaptive_stop=True, max_stop_time=60.0,
                               echo=lambda line: None)
    assert res.scenario.experiment["stop_time"] == res.summary["stop_time"] == want
    assert res.summary["adaptive_stop"]["stop_time"] == want and len(res.data["time"]) == 301
    plain = scara_cosim.simulate(None, overrides=ov, fmus=fmu_dir)
    assert plain.summary["stop_time"] == 20.0 and "adaptive_stop" not in plain.summary
    with pytest.raises(scara_cosim.ScenarioError, match="needs adaptive_stop=True"):
        scara_cosim.simulate(None, overrides=ov, fmus=fmu_dir, max_stop_time=60.0)
