"""reproduce: the short version (8 s of simulated time), one run shared by the tests (the conftest's
``reproduce_run``, through the API with its progress bar; the CLI's form is run by tests/test_docs_commands.py).

The table has all 15 rows; wherever the matching model predicts divergence
with a clear margin (both loops' spectral radius >= 1.05) the run diverges;
wherever it predicts stability with a clear margin (inside loop <= 0.95) the run
converges, or chatters with |s| inside a stated bound; the Fig. 11 energy check's
energy never rises.
"""
from __future__ import annotations

import json

import pytest

from scara_cosim import cli
from scara_cosim.cosim import setups
from scara_cosim.studies import energy, reproduce

MARGIN = 0.05
# a stable inside loop may still chatter on the nonlinear arm, but only about the layer:
# |s| over the tail stays below this many phi
CHATTER_BOUND_PHI = 20.0


@pytest.fixture(scope="module")
def report(reproduce_run):
    return reproduce_run.folder


def test_table_has_every_scenario_in_every_setup(report):
    rows = json.loads((report / "table.json").read_text())
    assert len(rows) == 15
    assert {(r["scenario"], r["setup"]) for r in rows} == {
        (s, u) for s in reproduce.SCENARIOS for u in setups.NAMES}
    csv_lines = (report / "table.csv").read_text().strip().splitlines()
    assert len(csv_lines) == 16
    for name in ("report.md", "report.html", "energy.png", "root_locus.png"):
        assert (report / name).stat().st_size > 0
    for r in rows:
        assert (report / r["folder"] / "summary.json").is_file()
        assert (report / r["folder"] / "tracking.png").is_file()


def _radii(row):
    from scara_cosim.analysis import linear
    pred = linear.analyze(lam=row["lambda"], ts=row["Ts"], alpha=0.5, gamma=0.01, phi=row["phi"])
    m = pred["models"][row["model"]]
    return m["spectral_radius"], m["reaching"]["spectral_radius"]


def test_clear_predictions_hold(report):
    rows = json.loads((report / "table.json").read_text())
    checked_div = checked_stable = 0
    for r in rows:
        inside, reaching = _radii(r)
        if inside >= 1 + MARGIN and reaching >= 1 + MARGIN:
            assert r["outcome"] == "diverged", r
            checked_div += 1
        elif inside <= 1 - MARGIN:
            assert r["outcome"] in ("converged", "chattering"), r
            assert r["max_abs_s_tail"] <= CHATTER_BOUND_PHI * r["phi"], r
            checked_stable += 1
    # the thesis' table has both kinds with a clear margin: the test must have checked some of each
    assert checked_div >= 3 and checked_stable >= 5


def test_report_states_each_disagreement(report):
    rows = json.loads((report / "table.json").read_text())
    md = (report / "report.md").read_text()
    for r in rows:
        if r["agrees_with_thesis"] is False or not r["agrees_with_prediction"]:
            assert f"{r['scenario']} / {r['setup']}:" in md


def test_energy_never_rises(reproduce_run):
    check = reproduce_run.table.energy          # the report's own check: energy.STOP_TIME of free motion
    assert check["stop_time"] == energy.STOP_TIME >= 25.0
    assert check["monotone"], check["max_rise"]
    assert check["E_end"] < check["E_start"]
    assert check["t_rest"] is not None and check["t_rest"] < 25.0
    assert (reproduce_run.folder / "energy.png").stat().st_size > 0


def test_bad_arguments_are_refused(tmp_path, capsys):
    assert cli.main(["reproduce", "--out", str(tmp_path / "r"), "--stop-time", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--stop-time -1.0 is outside (0, inf) s" in err[0]
    assert not (tmp_path / "r").exists()


def test_the_progress_bar_counts_the_runs_the_table_has(reproduce_run):
    table, err = reproduce_run.table, reproduce_run.err
    assert len(table) == 15
    assert "15/15" in err and "/16" not in err
    assert "the energy check (Fig. 11)" in err


def test_the_cli_passes_its_options_and_prints_the_tables_counts(reproduce_run, tmp_path, capsys, monkeypatch):
    """`scara-cosim reproduce` is api.reproduce with its options, then two lines counted from the table (the
    shared run's table stands for the run here; the CLI's own full run is tests/test_docs_commands.py's)."""
    from scara_cosim import api
    calls = []

    def fake(out, **kwargs):
        calls.append((out, kwargs))
        return reproduce_run.table
    monkeypatch.setattr(api, "reproduce", fake)
    out = tmp_path / "r"
    assert cli.main(["reproduce", "--out", str(out), "--stop-time", "8", "--workers", "3", "--quiet"]) == 0
    assert calls == [(out, {"stop_time": 8.0, "workers": 3, "progress": False})]
    rows = json.loads((reproduce_run.folder / "table.json").read_text())
    agree = sum(r["agrees_with_prediction"] for r in rows)
    thesis = sum(r["agrees_with_thesis"] is True for r in rows)
    energy_word = "monotone" if reproduce_run.table.energy["monotone"] else "NOT monotone"
    assert capsys.readouterr().out.splitlines() == [
        f"15 runs: {agree} agree with their model's prediction, {thesis} with the thesis; energy check: {energy_word}",
        f"report: {out}/report.md and report.html (tables: table.csv, table.json)"]


def _row(outcome, prediction, rho_in, thesis_outcome=None, setup="continuous"):
    """A table row as reproduce makes it, for the report's sentences (reproduce_report.explain)."""
    model = setups.MODEL_OF_SETUP[setup]
    return {"scenario": "thesis-fig19", "setup": setup, "model": model, "lambda_Ts": 0.5, "beta": 1.0,
            "outcome": outcome, "prediction": prediction, "agrees_with_prediction": outcome == prediction,
            "thesis_outcome": thesis_outcome, "thesis_reports": "converges",
            "agrees_with_thesis": None if thesis_outcome is None else outcome == thesis_outcome,
            "_model": {"spectral_radius": rho_in, "stable": rho_in < 1,
                       "reaching": {"spectral_radius": 0.5, "stable": True}}}


def test_each_kind_of_disagreement_has_its_sentence():
    from scara_cosim.studies import reproduce_report as rr
    cases = [(_row("chattering", "converged", 1.01), "cannot tell"),
             (_row("chattering", "converged", 0.5), "ignores the nonlinear arm"),
             (_row("converged", "chattering", 1.5), "can die out"),
             (_row("diverged", "converged", 0.5), "linearises the arm"),
             (_row("diverged", "diverged", 1.5, "converged", "thesis"), "the thesis' own difference model"),
             (_row("diverged", "diverged", 1.5, "converged"), "a different experiment whose stability is that of")]
    for r, words in cases:
        (text,) = rr.explain(r)
        assert text.startswith("thesis-fig19 / " + r["setup"] + ": ") and words in text, (words, text)
    assert rr.explain(_row("converged", "converged", 0.5, "converged")) == []
    assert rr._fmt(None) == "-" and rr._fmt(False) == "**no**" and rr._fmt(0.12345) == "0.123"
