"""``scara-cosim run`` and ``scara-cosim plot`` through scara_cosim.cli.main: exit codes, messages, files.

Every run here uses ``--fmus`` with FMUs built for the tests (never the project's fmus/).
"""
from __future__ import annotations

import json
import math

import pytest

import orch_helpers as H
from scara_cosim import cli
from scara_cosim.cosim import classify, results
from scara_cosim.plots import run_figures

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


def run(capsys, *args):
    """(exit code, stdout, stderr) of ``scara-cosim ARGS``."""
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(err, command="run"):
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"scara-cosim {command}: error: ")
    return lines[0]


def assert_figures(folder):
    for name in run_figures.FIGURES:
        path = folder / name
        assert path.is_file(), name
        assert path.read_bytes()[:8] == PNG and path.stat().st_size > 5000, name


# -- the default scenario ---------------------------------------------------------------------

def test_default_scenario_converges(tmp_path, fmu_dir, capsys):
    out = tmp_path / "default"
    code, stdout, stderr = run(capsys, "run", "--no-plots", "--quiet", "--out", out, "--fmus", fmu_dir)
    assert code == 0
    assert stdout == "" and stderr == ""          # --quiet: nothing but errors
    s = json.loads((out / results.SUMMARY).read_text())
    assert s["scenario"] == "thesis-fig13"
    assert s["outcome"] == "converged" and s["complete"] is True and s["t_end"] == 20.0
    assert s["stop_time"] == 20.0 and s["t_diverged"] is None
    assert not list(out.glob("*.png"))               # --no-plots


def test_run_writes_the_figures_and_says_where(tmp_path, fmu_dir, capsys):
    out = tmp_path / "with_plots"
    code, stdout, stderr = run(capsys, "run", "--set", "experiment.stop_time=2", "--quiet", "--out", out,
                               "--fmus", fmu_dir)
    assert code == 0 and stderr == ""
    assert_figures(out)
    code, stdout, _ = run(capsys, "run", "--set", "experiment.stop_time=2", "--out", tmp_path / "loud",
                          "--fmus", fmu_dir, "--no-plots")
    assert code == 0
    assert stdout.splitlines()[0].startswith("thesis-fig13: converged  max|e| = ")
    assert f"results in {tmp_path / 'loud'}/" in stdout


def test_diverging_scenario_is_a_result_not_a_failure(tmp_path, fmu_dir, capsys):
    out = tmp_path / "div"
    code, stdout, _ = run(capsys, "run", "thesis-fig25", "--set", "plant.integrator=1", "--no-plots",
                          "--out", out, "--fmus", fmu_dir)
    assert code == 0
    assert "thesis-fig25: diverged" in stdout and "diverged at t = " in stdout
    assert json.loads((out / results.SUMMARY).read_text())["t_diverged"] < 20.0


# -- bad scenarios: exit 2, one line, nothing touched -------------------------------------------

@pytest.mark.parametrize("how,what,fragments", H.BAD, ids=H.BAD_IDS)
def test_bad_scenario_exit_2_one_line_nothing_written(how, what, fragments, tmp_path, capsys):
    name, sets = H.bad_args(how, what, tmp_path)
    no_fmus = tmp_path / "no_fmus"
    no_fmus.mkdir()
    out = tmp_path / "out"
    args = ["run"] + ([name] if name is not None else [])
    for s in sets:
        args += ["--set", s]
    code, stdout, stderr = run(capsys, *args, "--no-plots", "--fmus", no_fmus, "--out", out)
    assert code == 2
    line = assert_one_line_error(stderr)
    for f in fragments:
        assert f in line, (f, line)
    assert "FMU" not in line                       # the scenario's error, not the missing FMUs'
    assert stdout == ""
    assert not out.exists()                        # no output folder created
    assert H.folder_files(no_fmus) == []


def test_bad_scenario_leaves_an_existing_result_folder_alone(tmp_path, fmu_dir, capsys):
    out = tmp_path / "out"
    assert run(capsys, "run", "--set", "experiment.stop_time=1", "--no-plots", "--quiet", "--out", out,
               "--fmus", fmu_dir)[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    code, _, stderr = run(capsys, "run", "--set", "controller.alpha=2.5", "--out", out, "--fmus", fmu_dir)
    assert code == 2
    assert assert_one_line_error(stderr) == ("scara-cosim run: error: controller.alpha = 2.5 is outside (0, 2)")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_missing_fmus_with_a_good_scenario_is_the_fmu_error(tmp_path, capsys):
    """The contrast to the cases above: with a valid scenario the empty FMU folder is what is reported."""
    empty = tmp_path / "no_fmus"
    empty.mkdir()
    code, _, stderr = run(capsys, "run", "--set", "experiment.stop_time=1", "--no-plots", "--fmus", empty,
                          "--out", tmp_path / "out")
    assert code == 2
    line = assert_one_line_error(stderr)
    assert "ScaraPlant.fmu does not exist" in line
    assert not (tmp_path / "out" / results.SUMMARY).exists()


def test_unwritable_output_folder_is_a_user_error(tmp_path, fmu_dir, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code, _, stderr = run(capsys, "run", "--set", "experiment.stop_time=1", "--no-plots",
                          "--out", blocker / "sub", "--fmus", fmu_dir)
    assert code == 2
    assert "cannot create the output folder" in assert_one_line_error(stderr)


# -- an FMU failure: exit 1, partial results ------------------------------------------------------

def _assert_partial(out):
    assert not (out / results.RESULT).exists() and (out / results.PARTIAL).is_file()
    s = json.loads((out / results.SUMMARY).read_text())
    assert s["complete"] is False and s["stop_reason"] == "fmu_error"
    return s


def test_fmu_failure_exit_1(tmp_path, fmu_dir, capsys):
    """Reachable from the command line alone: a plant tolerance no double can meet."""
    out = tmp_path / "fail"
    code, stdout, stderr = run(capsys, "run", "--set", "plant.rtol=1e-300", "--set", "plant.atol=1e-300",
                               "--set", "experiment.stop_time=1", "--out", out, "--fmus", fmu_dir)
    assert code == 1
    assert "Traceback" not in stderr
    assert ("scara-cosim run: thesis-fig13: the co-simulation failed: plant fmi2DoStep failed at t = 0 s (discard): "
            "[plant ERROR] plant: step from t = 0.0 s to 0.01 s failed: step size underflow") in stderr
    assert f"partial results (not complete) in {out}/" in stderr
    assert stdout == ""
    s = _assert_partial(out)
    assert s["rows"] == 1
    assert not list(out.glob("*.png"))             # one row: nothing to draw


def test_fmu_failure_mid_run_exit_1_with_figures_of_what_ran(tmp_path, fmu_dir, capsys, monkeypatch):
    """The mid-run plant failure of test_runner (divergence bounds lifted) through the CLI."""
    monkeypatch.setattr(classify, "Q_BOUND", math.inf)
    monkeypatch.setattr(classify, "S_BOUND", math.inf)
    out = tmp_path / "fail"
    code, _, stderr = run(capsys, "run", "thesis-fig25", "--set", "master.algorithm=jacobi",
                          "--set", "plant.integrator=1", "--quiet", "--out", out, "--fmus", fmu_dir)
    assert code == 1
    assert "Traceback" not in stderr
    assert "the co-simulation failed: plant fmi2DoStep failed at t = 5.4 s (discard): [plant ERROR]" in stderr
    s = _assert_partial(out)
    assert s["t_end"] == pytest.approx(5.4)
    assert_figures(out)


# -- scara-cosim plot ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def plain_result(tmp_path_factory, fmu_dir):
    out = tmp_path_factory.mktemp("plain") / "out"
    assert cli.main(["run", "--set", "experiment.stop_time=2", "--no-plots", "--quiet", "--out", str(out),
                     "--fmus", str(fmu_dir)]) == 0
    return out


def test_plot_writes_the_six_figures(plain_result, capsys):
    assert not list(plain_result.glob("*.png"))
    code, stdout, stderr = run(capsys, "plot", plain_result)
    assert code == 0 and stderr == ""
    assert stdout.startswith(f"6 figures in {plain_result}/")
    assert_figures(plain_result)
    assert sorted(p.name for p in plain_result.glob("*.png")) == sorted(run_figures.FIGURES)
    assert [n for n in H.folder_files(plain_result) if n.startswith(".")] == []


def test_plot_refuses_a_folder_without_summary(tmp_path, capsys):
    (tmp_path / "result.csv").write_text("time\n0\n")
    code, stdout, stderr = run(capsys, "plot", tmp_path)
    assert code == 2 and stdout == ""
    assert "summary.json is missing" in assert_one_line_error(stderr, "plot")
    assert not list(tmp_path.glob("*.png"))


def test_plot_refuses_another_format_version(tmp_path, plain_result, capsys):
    for p in plain_result.iterdir():
        if p.suffix != ".png":
            (tmp_path / p.name).write_bytes(p.read_bytes())
    s = json.loads((tmp_path / results.SUMMARY).read_text())
    s["format_version"] = results.FORMAT_VERSION + 1
    (tmp_path / results.SUMMARY).write_text(json.dumps(s))
    code, _, stderr = run(capsys, "plot", tmp_path)
    assert code == 2
    line = assert_one_line_error(stderr, "plot")
    assert f"result format {results.FORMAT_VERSION + 1}" in line and "re-run it" in line
    assert not list(tmp_path.glob("*.png"))


def test_plot_refuses_a_missing_folder(tmp_path, capsys):
    code, _, stderr = run(capsys, "plot", tmp_path / "nothing")
    assert code == 2
    assert "no such folder" in assert_one_line_error(stderr, "plot")


# -- --adaptive-stop (issue 15: "run may offer the same as an option") -------------------------

SLOW = ["--set", "plant.integrator=0", "--set", "controller.computation_delay=true",
        "--set", "controller.Ts=0.2", "--set", "controller.lambda=1"]     # delayed setup, a slow corner cell


def test_adaptive_stop_runs_the_sweeps_stop_time_and_records_it(tmp_path, fmu_dir, capsys):
    from scara_cosim.studies import adaptive_stop
    from scara_cosim.system import scenario

    want = adaptive_stop.stop_time(scenario.load(None, SLOW[1::2]))
    assert want == 100.0                       # 500 samples of 0.2 s: longer than the scenario's 20 s
    out = tmp_path / "adaptive"
    code, _, stderr = run(capsys, "run", *SLOW, "--adaptive-stop", "--no-plots", "--out", out, "--fmus", fmu_dir)
    assert code == 0
    assert "adaptive stop: experiment.stop_time = 20.0 s -> 100.0 s" in stderr
    s = json.loads((out / results.SUMMARY).read_text())
    assert s["stop_time"] == s["t_end"] == 100.0 and s["rows"] == 501 and s["complete"]
    assert s["adaptive_stop"]["scenario_stop_time"] == 20.0 and s["adaptive_stop"]["stop_time"] == 100.0
    assert s["adaptive_stop"]["adaptive"] is True and s["adaptive_stop"]["max_stop_time"] == 4000.0
    assert "stop_time = 100.0" in (out / "scenario.toml").read_text()
    # the loop's own slow oscillation (period ~11 samples) that 20 s cannot show as chattering
    assert s["outcome"] == "chattering"
    capped = tmp_path / "capped"
    assert run(capsys, "run", *SLOW, "--adaptive-stop", "--max-stop-time", "50", "--no-plots", "--quiet",
               "--out", capped, "--fmus", fmu_dir)[0] == 0
    s = json.loads((capped / results.SUMMARY).read_text())
    assert s["stop_time"] == 50.0 and s["adaptive_stop"]["max_stop_time"] == 50.0


def test_without_adaptive_stop_the_run_is_todays(tmp_path, fmu_dir, capsys):
    out = tmp_path / "plain"
    assert run(capsys, "run", *SLOW, "--no-plots", "--quiet", "--out", out, "--fmus", fmu_dir)[0] == 0
    s = json.loads((out / results.SUMMARY).read_text())
    assert s["stop_time"] == 20.0 and s["rows"] == 101 and "adaptive_stop" not in s


@pytest.mark.parametrize("args, message", [
    (["--max-stop-time", "50"], "--max-stop-time 50.0 needs --adaptive-stop"),
    (["--adaptive-stop", "--max-stop-time", "-1"], "--max-stop-time -1.0 must be in (0, 1e6) s"),
])
def test_adaptive_stop_bad_options_exit_2_one_line(args, message, tmp_path, fmu_dir, capsys):
    out = tmp_path / "out"
    code, _, stderr = run(capsys, "run", *args, "--no-plots", "--out", out, "--fmus", fmu_dir)
    assert code == 2 and message in assert_one_line_error(stderr) and not out.exists()
