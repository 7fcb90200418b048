"""plots.run_figures: the figure set of a result folder, read from its files (never recomputed)."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import orch_helpers as H
from scara_cosim.cosim import results
from scara_cosim.errors import UserError
from scara_cosim.plots import run_figures
from scara_cosim.system.arm import COLUMNS

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result_folder(tmp_path_factory):
    fmu_dir = H.built_fmus(tmp_path_factory)
    folder = tmp_path_factory.mktemp("figures") / "run"
    H.cosim(H.load("thesis-fig19", stop_time=2.0), folder, fmu_dir)
    return folder


@pytest.fixture
def copy(result_folder, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(result_folder, dst)
    for png in dst.glob("*.png"):
        png.unlink()
    return dst


def test_load_folder_gives_the_columns_the_summary_and_the_scenario(result_folder):
    cols, summary, sc = run_figures.load_folder(result_folder)
    data = H.table(result_folder)
    assert list(cols) == list(COLUMNS)
    assert np.array_equal(cols["tau1"], data[:, COLUMNS.index("tau1")])
    assert summary == json.loads((result_folder / results.SUMMARY).read_text())
    assert sc == H.load("thesis-fig19", stop_time=2.0).as_dict()          # every value the run used


def test_plot_folder_writes_the_set_whole(copy):
    written = run_figures.plot_folder(copy)
    assert [p.name for p in written] == list(run_figures.FIGURES) == list(results.FIGURES)
    for p in written:
        assert p.parent == copy and p.read_bytes()[:8] == PNG and p.stat().st_size > 5000
    assert [p.name for p in copy.iterdir() if p.name.startswith(".")] == []     # no temporary left
    again = run_figures.plot_folder(copy)                                       # redrawn in place
    assert [p.name for p in again] == [p.name for p in written]


def test_a_partial_result_is_drawn_too(copy):
    (copy / results.RESULT).rename(copy / results.PARTIAL)
    assert len(run_figures.plot_folder(copy)) == len(run_figures.FIGURES)


@pytest.mark.parametrize("spoil,fragment", [
    (lambda f: shutil.rmtree(f), "no such folder"),
    (lambda f: (f / results.SUMMARY).unlink(), "summary.json is missing"),
    (lambda f: (f / results.SUMMARY).write_text("{not json"), "is not valid JSON"),
    (lambda f: (f / results.SCENARIO).write_text("[controller]\nTs = -1.0\n"), "is not a scenario this version wrote"),
    (lambda f: (f / results.RESULT).unlink(), "has no readable result.csv"),
    (lambda f: (f / results.RESULT).write_text("time,q1\n0,0\n"), "lacks the columns"),
])
def test_a_spoilt_folder_is_refused_and_nothing_drawn(copy, spoil, fragment):
    spoil(copy)
    with pytest.raises(UserError) as exc:
        run_figures.plot_folder(copy)
    assert fragment in str(exc.value)
    assert not copy.exists() or not list(copy.glob("*.png"))
