"""analyze, sweep and reproduce through the API return what the CLI prints or writes (its JSON, its CSV)."""
from __future__ import annotations

import json

import pytest

import orch_helpers as H
import scara_cosim
from scara_cosim import cli
from scara_cosim.studies import sweep as sweep_mod

SHORT = {"experiment.stop_time": 1.0}


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


def test_analyze_is_analyze_json(capsys):
    rep = scara_cosim.analyze("thesis-fig19", overrides={"controller.phi": 0.05})
    assert cli.main(["analyze", "thesis-fig19", "--set", "controller.phi=0.05", "--json"]) == 0
    assert capsys.readouterr().out == json.dumps(rep, indent=2) + "\n"
    rep = scara_cosim.analyze(lam=5, ts=0.05)
    assert cli.main(["analyze", "--lambda", "5", "--ts", "0.05", "--json"]) == 0
    assert capsys.readouterr().out == json.dumps(rep, indent=2) + "\n"
    assert "applies" not in rep and rep["models"]["euler"]["prediction"] in ("converged", "chattering", "diverged")


def test_sweep_table_is_sweep_csv(fmu_dir, tmp_path):
    grid = {"controller.lambda": (4, 6, 2), "controller.Ts": (0.01, 0.02, 2)}
    table = scara_cosim.sweep(grid=grid, overrides=SHORT, workers=2, fmus=fmu_dir, out=tmp_path / "api")
    on_disk = sweep_mod.read_rows(tmp_path / "api" / "sweep.csv")
    assert [r["id"] for r in table] == [0, 1, 2, 3]
    assert all({k: r[k] for k in on_disk[r["id"]]} == on_disk[r["id"]] for r in table)
    assert cli.main(["sweep", "--grid", "controller.lambda=4:6:2", "--grid", "controller.Ts=0.01:0.02:2",
                     "--set", "experiment.stop_time=1.0", "--workers", "2", "--fmus", str(fmu_dir),
                     "--out", str(tmp_path / "cli"), "--quiet", "--no-plots"]) == 0
    by_cli = sweep_mod.read_rows(tmp_path / "cli" / "sweep.csv")
    same = ("controller.lambda", "controller.Ts", "outcome", "max_abs_e_tail", "max_abs_s_tail", "t_diverged")
    assert [[r[k] for k in same] for r in table] == [[by_cli[i][k] for k in same] for i in range(4)]
    assert table.grid("outcome").shape == (2, 2)
    mem = scara_cosim.sweep(grid=grid, overrides=SHORT, workers=1, fmus=fmu_dir)     # no folder at all
    assert [[r[k] for k in same] for r in mem] == [[r[k] for k in same] for r in table] and mem.folder is None


def test_analyze_takes_a_scenario_object_and_checks_values():
    sc = scara_cosim.load_scenario("thesis-fig25")
    assert scara_cosim.analyze(sc) == scara_cosim.analyze("thesis-fig25")
    assert scara_cosim.analyze(sc)["applies"] == "zoh"
    # the Euler plant: the euler model with one step per sample, none with two (and a warning says why)
    assert scara_cosim.analyze("thesis-fig13", overrides={"plant.integrator": 1})["applies"] == "euler"
    two = scara_cosim.analyze("thesis-fig13", overrides={"plant.integrator": 1, "experiment.plant_substeps": 2})
    assert two["applies"] is None
    assert any("plant_substeps = 2" in w and "no analysis model" in w for w in two["warnings"])
    with pytest.raises(scara_cosim.ScenarioError, match=r"controller.alpha = 2.5 is outside"):
        scara_cosim.analyze(alpha=2.5)


def test_sweep_refuses_bad_requests_before_running(fmu_dir, tmp_path):
    out = tmp_path / "never"
    cases = [
        (dict(grid={"controller.Ts": (0.01, 0.02, 2)}, setup="nope"), "setup 'nope' is not one of thesis"),
        (dict(grid={"controller.Ts": (0.01, 0.02)}), r"must be \(START, STOP, COUNT\)"),
        (dict(grid={"controller.lamda": (1, 2, 2)}), "unknown key controller.lamda"),
        (dict(grid={"controller.Ts": (0.01, 0.02, 2)}, overrides={"plant.integrator": 1}),
         "override 'plant.integrator' = 1 conflicts with setup 'continuous'"),
        (dict(grid={"controller.Ts": (0.01, 0.02, 2)}, workers=-1), "--workers -1 must be >= 1"),
    ]
    for kwargs, message in cases:
        with pytest.raises(scara_cosim.ScenarioError, match=message):
            scara_cosim.sweep(out=out, fmus=fmu_dir, **kwargs)
    with pytest.raises(scara_cosim.ScenarioError, match="resume=True .* give out=DIR"):
        scara_cosim.sweep(grid={"controller.Ts": (0.01, 0.02, 2)}, resume=True, fmus=fmu_dir)
    assert not out.exists()


def test_reproduce_rows_are_table_json(reproduce_run, fmu_dir):
    """The conftest's one reproduce run (through the API) of the worker: its rows are table.json's."""
    rows, out = reproduce_run.table, reproduce_run.folder
    assert len(rows) == 15
    assert rows == json.loads((out / "table.json").read_text())
    assert {(r["scenario"], r["setup"]) for r in rows} == {
        (s, u) for s in ("thesis-fig13", "thesis-fig19", "thesis-fig25", "thesis-fig29", "thesis-fig35")
        for u in ("thesis", "continuous", "delayed")}
    assert rows.folder == out and isinstance(rows.energy["monotone"], bool)
    with pytest.raises(scara_cosim.ScenarioError, match=r"--stop-time -1.0 is outside \(0, inf\) s"):
        scara_cosim.reproduce(stop_time=-1.0, fmus=fmu_dir)
