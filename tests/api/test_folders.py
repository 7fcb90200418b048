"""Results never collide silently (api/folders.py, docs/guide/run.md "Where results go"): the default folder
names what differs, and a folder that holds another kind of result is refused in one line whose remedy works."""
from __future__ import annotations

import json

import foreign_fmus as F
import pytest

import orch_helpers as H
from scara_cosim import cli
from scara_cosim.api import folders

SHORT = ["--stop-time", "0.5", "--no-plots", "--quiet"]


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


@pytest.fixture(scope="module")
def pd_fmu(tmp_path_factory):
    if F.gcc() is None:
        pytest.skip("no gcc: the C PD controller cannot be built")
    return F.c_pd_controller(tmp_path_factory.mktemp("pd"))


def run(capsys, *args):
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def _kind(folder):
    """The folder's run kind: summary.json's run_kind, or (absent, a plain run of our FMUs) the plain kind."""
    summary = json.loads((folder / "summary.json").read_text())
    return summary.get(folders.KIND_KEY) or folders.plain_kind(summary["scenario"])


def test_the_default_folders_name_what_differs(tmp_path, monkeypatch, capsys, fmu_dir, pd_fmu):
    monkeypatch.chdir(tmp_path)
    assert run(capsys, "run", "--fmus", fmu_dir, *SHORT)[0] == 0
    assert run(capsys, "run", "--fmus", fmu_dir, "--controller-fmu", pd_fmu, *SHORT)[0] == 0
    assert run(capsys, "export-ssp", "--fmus", fmu_dir, "--out", "system.ssp", "--quiet")[0] == 0
    assert run(capsys, "run", "system.ssp", *SHORT)[0] == 0
    made = sorted(p.name for p in (tmp_path / "results").iterdir())
    assert made == ["thesis-fig13", "thesis-fig13-controller-PdController", "thesis-fig13-ssp"]
    kinds = [_kind(tmp_path / "results" / name) for name in made]
    assert [(k["controller"], k["ssp"]) for k in kinds] == [(None, False), ("PdController.fmu", False),
                                                           (None, True)]


def test_engines_have_their_own_default_folder():
    sc = H.load(None, [])
    assert [str(folders.default_run_folder(sc, e)) for e in ("fmpy", "libcosim", "model-exchange")] == [
        "results/thesis-fig13", "results/thesis-fig13-libcosim", "results/thesis-fig13-model-exchange"]


def test_another_kind_of_run_is_refused_and_the_remedy_works(tmp_path, capsys, fmu_dir, pd_fmu):
    out = tmp_path / "mine"
    assert run(capsys, "run", "--fmus", fmu_dir, "--out", out, *SHORT)[0] == 0
    snapshot = H.folder_files(out), (out / "summary.json").read_bytes()
    code, stdout, err = run(capsys, "run", "--fmus", fmu_dir, "--controller-fmu", pd_fmu, "--out", out, *SHORT)
    assert code == 2 and stdout == ""
    assert err.splitlines() == [f"scara-cosim run: error: {out} holds the run of thesis-fig13: this run of "
                                f"thesis-fig13 (the controller PdController.fmu) would replace it; give another "
                                f"folder with --out (out=), e.g. --out {out}-2"]
    assert (H.folder_files(out), (out / "summary.json").read_bytes()) == snapshot      # nothing written
    code, _, err = run(capsys, "run", "--fmus", fmu_dir, "--controller-fmu", pd_fmu, "--out", f"{out}-2", *SHORT)
    assert code == 0 and err == "" and _kind(tmp_path / "mine-2")["controller"] == "PdController.fmu"
    # the same run again replaces its own folder, as before
    assert run(capsys, "run", "--fmus", fmu_dir, "--out", out, *SHORT)[0] == 0


def test_a_run_into_a_sweep_folder_is_refused(tmp_path, capsys, fmu_dir):
    sw = tmp_path / "sw"
    assert run(capsys, "sweep", "--grid", "controller.Ts=0.01:0.02:2", "--set", "experiment.stop_time=0.5",
               "--out", sw, "--fmus", fmu_dir, "--quiet", "--no-plots", "--workers", "1")[0] == 0
    code, _, err = run(capsys, "run", "--fmus", fmu_dir, "--out", sw, *SHORT)
    assert code == 2 and not (sw / "summary.json").exists()
    assert err.splitlines() == [f"scara-cosim run: error: {sw} holds a sweep (sweep.json): this run of thesis-fig13 "
                                f"would replace it; give another folder with --out (out=), e.g. --out {sw}-2"]


def test_the_api_refuses_as_the_command_line_does(tmp_path, fmu_dir):
    import scara_cosim
    out = tmp_path / "api"
    scara_cosim.simulate(overrides={"experiment.stop_time": 0.5}, out=out, fmus=fmu_dir)
    with pytest.raises(scara_cosim.ScenarioError, match=r"holds the run of thesis-fig13: this run of thesis-fig19"):
        scara_cosim.simulate("thesis-fig19", overrides={"experiment.stop_time": 0.5}, out=out, fmus=fmu_dir)
