"""The rate-estimator study (studies/estimators.py) on small grids, and its refusals."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import orch_helpers as H
from scara_cosim.errors import UserError
from scara_cosim.studies import estimators


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


def test_a_small_study_writes_its_files_and_reads_the_rates_back(fmu_dir, tmp_path):
    res = estimators.study(tmp_path / "est", fmu_dir, ts="0.01:0.1:3", lam="2:10:3", stop_time=3.0)
    assert {p.name for p in (tmp_path / "est").iterdir()} == {
        "estimators.json", "estimators.md", "estimators_designs.csv", "estimators_band.csv", "estimators_map.csv",
        "estimators_band.png", "estimators_map.png"}
    n = len(estimators.ESTIMATORS)
    assert len(res["designs"]) == n * 5 * 2 and len(res["band"]) == n * 2 * 3 and len(res["map"]) == n * 9
    # the measured rates read back from s, e and v_d are the plant's: the reading is exact
    assert all(r["rate_error_rms"] < 1e-12 for r in res["band"] if r["rate_source"] == 0)
    meas = next(s for s in res["summary"] if s["rate_source"] == 0)
    assert meas["map_cells_as_measured"] == 9 and meas["measured_outcomes_kept"] == {"thesis": 5, "continuous": 5}
    # one count per sample: the difference's rate error is far above the observer's at Ts = 0.01 s
    err = {r["rate_source"]: r["rate_error_rms"] for r in res["band"]
           if r["Ts"] == pytest.approx(0.01) and r["condition"] == "exact model"}
    assert err[1] > 3 * err[3]
    assert set(res["answer"]) == set(estimators.CONDITIONS)
    on_disk = json.loads((tmp_path / "est" / "estimators.json").read_text())
    assert on_disk["answer"] == json.loads(json.dumps(res["answer"]))
    assert "Answer (exact model)" in (tmp_path / "est" / "estimators.md").read_text()


def test_rate_error_is_infinite_for_a_run_that_blew_up():
    sc = H.load(None, [], 1.0)
    from scara_cosim.system.arm import COLUMNS
    rows = np.zeros((11, len(COLUMNS)))
    rows[:, 0] = np.linspace(0, 1, 11)
    rows[-3, COLUMNS.index("s1")] = np.nan
    assert estimators.rate_error(sc, rows) == float("inf")


@pytest.mark.parametrize("args,msg", [
    (["--lambda", "5:1:3"], "--lambda '5:1:3': START and STOP must be finite with 0 < START < STOP"),
    (["--ts", "0.01:0.1:2"], "--ts '0.01:0.1:2': COUNT = 2 must be in [3, 200]"),
])
def test_bad_grids_are_refused_in_one_line_before_anything_runs(tmp_path, args, msg):
    r = subprocess.run([sys.executable, "-m", "scara_cosim.cli", "study", "estimators", "--out", str(tmp_path / "o"),
                        "--fmus", str(tmp_path / "f")] + args, capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip().endswith(msg) and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists() and not (tmp_path / "f").exists()


def test_the_api_refuses_the_same_grids():
    from scara_cosim import api
    with pytest.raises(UserError, match="COUNT = 1"):
        api.study_estimators(None, lam="1:60:1")
