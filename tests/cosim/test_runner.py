"""runner.simulate: the result folder (result.csv, units.json, summary.json), divergence, FMU failures."""
from __future__ import annotations

import json
import math
from importlib import metadata

import numpy as np
import pytest
from fmpy import read_model_description

import orch_helpers as H
from scara_cosim.cosim import classify, results
from scara_cosim.fmutools.fmu_files import default_paths
from scara_cosim.system.arm import COLUMNS

SUMMARY_KEYS = ("outcome", "max_abs_e_tail", "max_abs_s_tail", "max_abs_tau", "t_diverged",
                "wall_time_s", "real_time_factor", "fmu_guids", "versions")


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


@pytest.fixture(scope="module")
def model_descriptions(fmu_dir):
    paths = default_paths(fmu_dir)
    return {m: read_model_description(str(p)) for m, p in paths.items()}


@pytest.fixture(scope="module")
def default_run(tmp_path_factory, fmu_dir):
    """The default scenario for 2 s: (folder, summary)."""
    folder = tmp_path_factory.mktemp("default_run") / "out"
    sc = H.load(None, [], 2.0)
    with H.make_master(fmu_dir) as m:
        summary = m.simulate(sc, folder)
    return folder, summary


def _outputs(md, real_only=True):
    return [v for v in md.modelVariables if v.causality == "output" and (v.type == "Real" or not real_only)]


def test_result_folder_holds_exactly_the_four_files(default_run):
    folder, summary = default_run
    assert H.folder_files(folder) == sorted([results.RESULT, results.UNITS, results.SCENARIO, results.SUMMARY])
    assert summary["complete"] is True and summary["stop_reason"] == "completed"


def test_header_is_time_then_plant_then_controller_outputs(default_run, model_descriptions):
    folder, _ = default_run
    header, data = H.read_csv(folder / results.RESULT)
    plant = [v.name for v in _outputs(model_descriptions["ScaraPlant"])]
    ctrl = [v.name for v in _outputs(model_descriptions["DsmcController"])]
    dist = [v.name for v in _outputs(model_descriptions["TorqueDisturbance"])]    # 0 without a disturbance
    assert header == ["time"] + plant + ctrl + dist
    # the one output that is not a column: the plant's Integer cost counter, reported in the summary
    assert [v.name for v in _outputs(model_descriptions["ScaraPlant"], real_only=False)
            if v.type != "Real"] == ["n_deriv"]
    assert data.shape == (201, len(header))
    assert np.array_equal(data[:, 0], np.arange(201) * 0.01)     # n * h, never a running sum


def test_units_cover_every_column_as_the_fmus_declare_them(default_run, model_descriptions):
    folder, _ = default_run
    units = json.loads((folder / results.UNITS).read_text())
    header, _ = H.read_csv(folder / results.RESULT)
    assert sorted(units) == sorted(header)
    declared = {v.name: v.unit or "" for md in model_descriptions.values() for v in _outputs(md)}
    assert units["time"] == "s"
    for col in header[1:]:
        assert units[col] == declared[col], col
    assert units["tau1"] == "N.m" and units["s1"] == "rad/s" and units["q1"] == "rad"


def test_summary_fields_and_that_they_agree_with_result_csv(default_run, model_descriptions):
    folder, returned = default_run
    s = json.loads((folder / results.SUMMARY).read_text())
    for key in SUMMARY_KEYS:
        assert key in s, key
    assert s["format_version"] == results.FORMAT_VERSION
    assert s["outcome"] in classify.OUTCOMES and s["outcome"] == returned["outcome"]
    assert s["t_diverged"] is None and s["t_end"] == 2.0 and s["complete"] is True
    assert s["fmu_guids"] == {m: md.guid for m, md in model_descriptions.items() if m != "TorqueDisturbance"}
    for pkg in ("fmpy", "pythonfmu"):
        assert s["versions"][pkg] == metadata.version(pkg)
    assert s["versions"]["python"].count(".") == 2
    assert s["wall_time_s"] > 0 and s["real_time_factor"] == pytest.approx(2.0 / s["wall_time_s"])
    assert s["plant_derivative_evaluations"] > 200        # the adaptive plant: several per sample
    # the statistics recomputed from the CSV as written
    cols = results.read_result(folder)
    tail = cols["time"] >= 0.8 * 2.0
    assert s["max_abs_tau"] == max(np.max(np.abs(cols["tau1"])), np.max(np.abs(cols["tau2"])))
    assert s["max_abs_e_tail"] == max(np.max(np.abs(cols["e1"][tail])), np.max(np.abs(cols["e2"][tail])))
    assert s["max_abs_s_tail"] == max(np.max(np.abs(cols["s1"][tail])), np.max(np.abs(cols["s2"][tail])))
    assert s["rows"] == len(cols["time"])


def test_no_folder_writes_nothing_and_summarises_the_same(default_run, fmu_dir, tmp_path, monkeypatch):
    folder, with_folder = default_run
    monkeypatch.chdir(tmp_path)
    with H.make_master(fmu_dir) as m:
        s = m.simulate(H.load(None, [], 2.0), None)
    assert H.folder_files(tmp_path) == []
    for key in ("outcome", "max_abs_e_tail", "max_abs_s_tail", "max_abs_tau", "rows", "t_end", "fmu_guids"):
        assert s[key] == with_folder[key], key


# -- divergence -------------------------------------------------------------------------------

def test_diverging_run_stops_early_at_t_diverged(tmp_path, fmu_dir):
    sc = H.load("thesis-fig25", ["plant.integrator=1"], stop_time=None)
    assert sc.experiment["stop_time"] == 20.0
    with H.make_master(fmu_dir) as m:
        s = m.simulate(sc, tmp_path)
    assert s["outcome"] == "diverged" and s["stop_reason"] == "diverged"
    assert s["complete"] is True                         # a diverged run is a finished experiment
    assert s["t_diverged"] is not None and 0 < s["t_diverged"] < 20.0
    assert s["t_end"] == s["t_diverged"]
    assert (tmp_path / results.RESULT).is_file() and not (tmp_path / results.PARTIAL).exists()
    cols = results.read_result(tmp_path)
    t = cols["time"]
    assert t[-1] == s["t_diverged"] and len(t) == s["rows"]
    assert np.allclose(np.diff(t), 0.2)
    # it stopped at the first point past a bound: the last row is past one, no earlier row is
    past = [classify.out_of_bounds(q1, q2, s1, s2)
            for q1, q2, s1, s2 in zip(cols["q1"], cols["q2"], cols["s1"], cols["s2"])]
    assert past[-1] and not any(past[:-1])
    assert json.loads((tmp_path / results.SUMMARY).read_text())["t_diverged"] == s["t_diverged"]


# -- FMU failures -----------------------------------------------------------------------------

def _assert_failed_run(folder, s, t_end):
    assert s["stop_reason"] == "fmu_error" and s["complete"] is False and s["outcome"] is None
    assert s["t_end"] == pytest.approx(t_end)
    assert not (folder / results.RESULT).exists()
    assert (folder / results.PARTIAL).is_file()
    assert [n for n in H.folder_files(folder) if n.startswith(".")] == []     # no stream left behind
    on_disk = json.loads((folder / results.SUMMARY).read_text())
    assert on_disk["complete"] is False and on_disk["stop_reason"] == "fmu_error"
    header, data = H.read_csv(folder / results.PARTIAL)
    assert header == list(COLUMNS)
    assert data[-1, 0] == pytest.approx(t_end)           # every point up to the failing step
    return data


def test_plant_failure_mid_run(tmp_path, fmu_dir, monkeypatch):
    """A genuine mid-run failure of the plant FMU: thesis-fig25 under a Jacobi master with the
    Euler plant diverges; with the orchestrator's divergence bounds lifted (so the run goes on
    instead of being stopped as "diverged"), the state grows until the plant's acceleration
    overflows and the plant returns fmi2Discard from the step at t = 5.4 s."""
    monkeypatch.setattr(classify, "Q_BOUND", math.inf)
    monkeypatch.setattr(classify, "S_BOUND", math.inf)
    sc = H.load("thesis-fig25", ["master.algorithm=jacobi", "plant.integrator=1"], stop_time=None)
    with H.make_master(fmu_dir) as m:
        s = m.simulate(sc, tmp_path)
    data = _assert_failed_run(tmp_path, s, 5.4)
    assert len(data) == 28 and s["rows"] == 28
    assert "[plant ERROR]" in s["message"] and "acceleration not finite" in s["message"]
    assert s["message"].startswith("plant fmi2DoStep failed at t = 5.4 s (discard): [plant ERROR]")
    assert np.all(np.isfinite(data))


def test_plant_failure_at_the_first_step(tmp_path, fmu_dir):
    """A tolerance no double can meet: the plant's first step fails (fmi2Discard)."""
    sc = H.load(None, ["plant.rtol=1e-300", "plant.atol=1e-300"])
    with H.make_master(fmu_dir) as m:
        s = m.simulate(sc, tmp_path)
    data = _assert_failed_run(tmp_path, s, 0.0)
    assert len(data) == 1
    assert "[plant ERROR] plant: step from t = 0.0 s to 0.01 s failed" in s["message"]


def test_a_rerun_into_the_same_folder_replaces_the_old_result(tmp_path, fmu_dir):
    """A failed run after a good one leaves no stale result.csv; a good one after a failed one
    no stale result.partial.csv."""
    with H.make_master(fmu_dir) as m:
        m.simulate(H.load(None, []), tmp_path)
        assert (tmp_path / results.RESULT).is_file()
        m.simulate(H.load(None, ["plant.rtol=1e-300", "plant.atol=1e-300"]), tmp_path)
        assert not (tmp_path / results.RESULT).exists() and (tmp_path / results.PARTIAL).is_file()
        m.simulate(H.load(None, []), tmp_path)
        assert (tmp_path / results.RESULT).is_file() and not (tmp_path / results.PARTIAL).exists()
