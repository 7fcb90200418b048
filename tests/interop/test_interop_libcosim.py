"""libcosim as a second master: what it does with each controller variant, measured against ours.

Facts pinned here (docs/model.md section 5, controller/fmu.py):

* computation_delay = true: libcosim's rows equal our Gauss-Seidel and our
  Jacobi rows (which are identical to each other) to 1e-9.
* computation_delay = false: libcosim is Jacobi-style.  Its rows equal our
  Jacobi rows and our computation_delay = true rows to 1e-9, and differ from
  our Gauss-Seidel rows: the first torque reaches the plant one sample later.

The differences that remain (about 1e-10 in tau, 1e-15 in q) come from the
communication times: libcosim counts integer nanoseconds and hands the FMUs
t = n_ns / 1e9, our master k * Ts.
"""
from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from interop_helpers import col, libcosim, load, max_diff, ours, system
from scara_cosim import cli
from scara_cosim.cosim import results
from scara_cosim.errors import UserError
from scara_cosim.interop import libcosim_engine, ssp
from scara_cosim.system.arm import COLUMNS

TOL = 1e-9
# every parameter type, values away from the defaults, so that a parameter libcosim failed to
# pass on would show up as a difference from our master
MODIFIED = ["controller.lambda=8.0", "controller.alpha=0.7", "controller.phi=0.03", "controller.M2=0.6",
            "plant.M2=0.7", "plant.q1_0=0.2", "plant.b1=0.3", "plant.fc2=0.2", "plant.integrator=1",
            "controller.ref_omega=1.5"]
CASES = {"thesis-fig13": [], "modified": MODIFIED, "fig19": ["controller.Ts=0.05"]}

pytestmark = pytest.mark.usefixtures("need_libcosim")


@pytest.fixture(scope="module")
def runs(fmu_dir):
    """Rows of every run compared below: (case, delay) -> {run name: rows}."""
    out = {}
    for case, sets in CASES.items():
        for delay in (False, True):
            sc = load(sets + [f"controller.computation_delay={str(delay).lower()}"], stop_time=3.0)
            out[case, delay] = {
                "gauss-seidel": ours(fmu_dir, sc, "gauss-seidel"),
                "jacobi": ours(fmu_dir, sc, "jacobi"),
                "libcosim-ssp": libcosim(fmu_dir, sc, "ssp"),
                "libcosim-manual": libcosim(fmu_dir, sc, "manual"),
            }
    return out


@pytest.mark.parametrize("case", CASES)
def test_delayed_controller_libcosim_equals_ours(runs, case):
    r = runs[case, True]
    assert np.array_equal(r["gauss-seidel"], r["jacobi"])       # delayed: the ordering does not matter
    for name in ("libcosim-ssp", "libcosim-manual"):
        d, where = max_diff(r[name], r["gauss-seidel"])
        print(f"{case}, computation_delay = true: {name} vs ours: max |diff| = {d:.3g} ({where})")
        assert d <= TOL, (name, where, d)


@pytest.mark.parametrize("case", CASES)
def test_zero_delay_controller_libcosim_is_jacobi(runs, case):
    r, delayed = runs[case, False], runs[case, True]
    for name in ("libcosim-ssp", "libcosim-manual"):
        for ref_name, ref in (("jacobi", r["jacobi"]), ("delay=true", delayed["gauss-seidel"])):
            d, where = max_diff(r[name], ref)
            print(f"{case}, computation_delay = false: {name} vs ours {ref_name}: max |diff| = {d:.3g} ({where})")
            assert d <= TOL, (name, ref_name, where, d)


@pytest.mark.parametrize("case", CASES)
def test_zero_delay_controller_libcosim_differs_from_gauss_seidel_by_one_sample(runs, case):
    r = runs[case, False]
    lc, gs = r["libcosim-ssp"], r["gauss-seidel"]
    tau = [col("tau1"), col("tau2")]
    # Gauss-Seidel applies sample 0 at t_0; libcosim holds zero torque until t_1 and applies
    # the same sample 0 (the same state at t_0) there
    assert np.all(lc[0, tau] == 0.0) and np.all(np.abs(gs[0, tau]) > 1.0)
    np.testing.assert_allclose(lc[1, tau], gs[0, tau], rtol=0, atol=TOL)
    # from then on the loops differ (the delayed loop is another closed loop)
    d, where = max_diff(lc, gs, COLUMNS)
    dq = np.abs(lc[:, col("q1")] - gs[:, col("q1")]).max()
    print(f"{case}, computation_delay = false: libcosim vs ours Gauss-Seidel: max |diff| = {d:.3g} ({where}), "
          f"max |q1 diff| = {dq:.3g} rad")
    assert dq > 1e-4


@pytest.mark.parametrize("case", CASES)
def test_ssp_wiring_and_hand_wiring_are_the_same_execution(runs, case):
    for delay in (False, True):
        r = runs[case, delay]
        assert np.array_equal(r["libcosim-ssp"], r["libcosim-manual"])


@pytest.mark.parametrize("delay", [False, True])
def test_plant_substeps_through_the_ssp_step_hints(fmu_dir, delay):
    sc = load(MODIFIED + ["experiment.plant_substeps=4", f"controller.computation_delay={str(delay).lower()}"],
              stop_time=2.0)
    lc, jac = libcosim(fmu_dir, sc, "ssp"), ours(fmu_dir, sc, "jacobi")
    assert len(lc) == 2.0 / 0.01 * 4 + 1
    d, where = max_diff(lc, jac)
    print(f"plant_substeps = 4, computation_delay = {delay}: libcosim vs ours Jacobi: {d:.3g} ({where})")
    assert d <= TOL


def test_a_step_that_plain_decimals_would_miss(fmu_dir):
    """Ts = 0.0157 s: libcosim would truncate 0.0157 to 15699999 ns (see ssp.osp_seconds)."""
    sc = load(["controller.Ts=0.0157", "controller.computation_delay=true"], stop_time=0.0157 * 100)
    d, where = max_diff(libcosim(fmu_dir, sc, "ssp"), ours(fmu_dir, sc, "jacobi"))
    assert d <= TOL, (where, d)


def test_hand_wiring_refuses_substeps(fmu_dir):
    with pytest.raises(UserError, match=r"^controller takes 1 step per period and the fastest component 2: the "
                                        r"hand-wired libcosim system .* or experiment.plant_substeps = 1$"):
        libcosim_engine.wire_by_hand(system(load(["experiment.plant_substeps=2"]), fmu_dir, "libcosim"))


def test_the_exported_package_runs_in_libcosim(fmu_dir, tmp_path):
    """export-ssp's file, loaded with CosimExecution.from_ssp_file, gives the engine's rows."""
    out = tmp_path / "system.ssp"
    assert cli.main(["export-ssp", "--set", "controller.lambda=8", "--set", "experiment.stop_time=2",
                     "--fmus", str(fmu_dir), "--out", str(out), "--quiet"]) == 0
    sc = load(["controller.lambda=8"], stop_time=2.0)
    s = system(sc, fmu_dir, "libcosim")
    ex = libcosim_engine.open_ssp(out)
    rows = []
    info = libcosim_engine.record(ex, s, ssp.timing(s), lambda t, row: rows.append((t, *row)) or True)
    ex.close()
    assert info.completed
    assert np.array_equal(np.array(rows), libcosim(fmu_dir, sc, "ssp"))
    d, _ = max_diff(np.array(rows), ours(fmu_dir, sc, "jacobi"))
    assert d <= TOL


def test_libcosim_reads_the_parameters_we_wrote(fmu_dir):
    """A changed parameter changes libcosim's run (it is not silently dropped)."""
    a = libcosim(fmu_dir, load(["controller.computation_delay=true"], stop_time=1.0))
    b = libcosim(fmu_dir, load(["controller.computation_delay=true", "plant.M2=0.7"], stop_time=1.0))
    assert np.abs(a[:, col("q1")] - b[:, col("q1")]).max() > 1e-6


def test_divergence_stops_the_run_like_ours(fmu_dir, tmp_path):
    """thesis-fig25 diverges; libcosim's run stops at the same row as our Jacobi master's."""
    summaries = {}
    for engine in ("fmpy", "libcosim"):
        out = tmp_path / engine
        code = cli.main(["run", "thesis-fig25", "--engine", engine, "--set", "master.algorithm=jacobi",
                         "--fmus", str(fmu_dir), "--out", str(out), "--no-plots", "--quiet"])
        assert code == 0
        summaries[engine] = json.loads((out / results.SUMMARY).read_text())
    # the same rows, and no plant step more than ours (the same number of derivative evaluations)
    for key in ("outcome", "stop_reason", "t_diverged", "rows", "complete", "plant_derivative_evaluations"):
        assert summaries["libcosim"][key] == summaries["fmpy"][key], key
    assert summaries["libcosim"]["stop_reason"] == "diverged"


def test_an_fmu_failure_is_reported_not_raised(fmu_dir):
    """The controller refuses a step that crosses its sample instant: a clean fmu_error RunInfo."""
    s = system(load([], stop_time=1.0), fmu_dir, "libcosim")
    ex = libcosim_engine.wire_by_hand(s)
    # libcosim steps 0.01 s, the controller is told to sample every 0.015 s
    assert ex.execution.real_initial_value(ex.slaves["controller"], ex.variables["controller"]["Ts"], 0.015)
    rows = []
    info = libcosim_engine.record(ex, s, ssp.timing(s), lambda t, row: rows.append(t) or True)
    ex.close()
    assert not info.completed and info.stop_reason == "fmu_error"
    assert "libcosim" in info.message and info.t_end < 1.0
    assert rows and rows[-1] <= info.t_end + 1e-12


# -- the command -----------------------------------------------------------------

def _run(fmu_dir, out, *extra, quiet=True):
    return cli.main(["run", "--fmus", str(fmu_dir), "--out", str(out), "--no-plots",
                     "--set", "experiment.stop_time=2", *extra] + (["--quiet"] if quiet else []))


def test_run_engine_libcosim_writes_the_same_result_folder(fmu_dir, tmp_path, capsys):
    assert _run(fmu_dir, tmp_path / "lc", "--engine", "libcosim", quiet=False) == 0
    err = capsys.readouterr().err
    assert 'libcosim\'s fixed-step master is Jacobi-style' in err         # the default scenario is Gauss-Seidel
    assert _run(fmu_dir, tmp_path / "jac", "--set", "master.algorithm=jacobi") == 0
    lc, jac = tmp_path / "lc", tmp_path / "jac"
    assert sorted(p.name for p in lc.iterdir()) == sorted(p.name for p in jac.iterdir()) == [
        "result.csv", "scenario.toml", "summary.json", "units.json"]
    assert (lc / "units.json").read_text() == (jac / "units.json").read_text()
    assert (lc / "scenario.toml").read_text() == (jac / "scenario.toml").read_text()   # records "jacobi"
    header_lc = (lc / "result.csv").read_text().splitlines()[0]
    assert header_lc == (jac / "result.csv").read_text().splitlines()[0] == ",".join(COLUMNS)
    a = np.loadtxt(lc / "result.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(jac / "result.csv", delimiter=",", skiprows=1)
    d, where = max_diff(a, b)
    assert d <= TOL, (where, d)
    s_lc, s_jac = (json.loads((f / "summary.json").read_text()) for f in (lc, jac))
    assert s_lc["engine"]["name"] == "libcosim" and s_lc["engine"]["libcosim"].count(".") == 2
    assert "engine" not in s_jac
    for key in ("outcome", "complete", "stop_reason", "rows", "algorithm", "fmu_guids", "t_end"):
        assert s_lc[key] == s_jac[key], key
    assert s_lc["plant_derivative_evaluations"] == s_jac["plant_derivative_evaluations"] > 0


def test_run_engine_libcosim_with_substeps(fmu_dir, tmp_path):
    assert _run(fmu_dir, tmp_path / "lc", "--engine", "libcosim", "--set", "experiment.plant_substeps=2") == 0
    assert _run(fmu_dir, tmp_path / "jac", "--set", "experiment.plant_substeps=2",
                "--set", "master.algorithm=jacobi") == 0
    a = np.loadtxt(tmp_path / "lc" / "result.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(tmp_path / "jac" / "result.csv", delimiter=",", skiprows=1)
    assert a.shape == b.shape == (401, len(COLUMNS))
    assert max_diff(a, b)[0] <= TOL


@pytest.mark.parametrize("extra, message", [
    (["--set", "experiment.plant_substeps=3"], "plant_substeps = 3 is not a whole number of nanoseconds"),
    (["--set", "controller.Ts=1.5e-9", "--set", "experiment.stop_time=3e-9"],
     "controller.Ts = 1.5e-09 s is not a whole number of nanoseconds"),
])
def test_run_engine_libcosim_refuses_before_writing(fmu_dir, tmp_path, capsys, extra, message):
    out = tmp_path / "never"
    code = cli.main(["run", "--engine", "libcosim", "--fmus", str(fmu_dir), "--out", str(out),
                     "--no-plots", "--quiet", *extra])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and message in lines[0]
    assert not out.exists()


def test_run_engine_choices_in_help(capsys):
    with pytest.raises(SystemExit):
        cli.main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--engine {fmpy,libcosim,model-exchange}" in text and "Jacobi-style" in text


def test_bad_engine_is_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["run", "--engine", "openmodelica"])
    assert exc.value.code == 2
    assert "invalid choice: 'openmodelica'" in capsys.readouterr().err


def test_package_used_by_the_engine_is_the_exported_one(fmu_dir, tmp_path):
    """LibcosimMaster's SSP wiring loads what export writes (same bytes as export-ssp's file)."""
    s = system(load(["controller.lambda=8"], stop_time=2.0), fmu_dir, "libcosim")
    m = libcosim_engine.LibcosimMaster(s)
    m.execution(s, tmp_path).close()
    made = tmp_path / f"{s.name}.ssp"
    again = ssp.export(s, tmp_path / "again.ssp")
    assert made.read_bytes() == again.read_bytes()
    with zipfile.ZipFile(made) as zf:
        assert ssp.schema_problems(zf.read(ssp.SSD_NAME)) == []


@pytest.mark.parametrize("comp, name, value, rename, message", [
    ("plant", "M1", "-1.0", None, "plant.M1 = -1.0 is outside [0, inf)"),
    ("controller", "alpha", "2.5", None, "controller.alpha = 2.5 is outside (0, 2)"),
    ("plant", "integrator", "7", None, "plant.integrator = 7 is not one of {0, 1}"),
    ("controller", "computation_delay", "maybe", None, "controller.computation_delay = 'maybe' is not a Boolean"),
    ("plant", "J1", None, "J9", "plant has no parameter 'J9'"),
])
def test_a_hand_edited_package_is_checked_before_libcosim_sees_it(fmu_dir, tmp_path, comp, name, value,
                                                                    rename, message):
    """libcosim 0.11.2 aborts the process (std::terminate) when an FMU refuses its parameters in
    fmi2ExitInitializationMode, so open_ssp checks the package's values first."""
    from lxml import etree

    good = ssp.export(system(load(), fmu_dir), tmp_path / "good.ssp")
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(bad, "w") as zout:
        for entry in zin.namelist():
            data = zin.read(entry)
            if entry == ssp.SSD_NAME:
                root = etree.fromstring(data)
                (param,) = root.xpath(f".//ssd:Component[@name='{comp}']//ssv:Parameter[@name='{name}']",
                                      namespaces=ssp.NS)
                if value is not None:
                    param[0].set("value", value)
                if rename is not None:
                    param.set("name", rename)
                data = etree.tostring(root)
            zout.writestr(entry, data)
    with pytest.raises(UserError) as exc:
        libcosim_engine.open_ssp(bad)
    assert message in str(exc.value) and str(bad) in str(exc.value)
    libcosim_engine.open_ssp(good).close()          # the unedited package passes the same check


@pytest.mark.parametrize("law", [1, 2])
@pytest.mark.parametrize("how", ["computation_delay=true", "delay_fraction=1.0"])
def test_other_laws_with_a_whole_sample_of_delay_libcosim_equals_ours(fmu_dir, law, how):
    """Issue 15: the implicit and the predictor laws with d = 1 (outputs independent of the current
    inputs) give libcosim (SSP wiring) our Gauss-Seidel rows; the law is a parameter like any other."""
    sc = load([f"controller.law={law}", f"controller.{how}", "controller.Ts=0.02"], stop_time=3.0)
    a, b = ours(fmu_dir, sc, "gauss-seidel"), libcosim(fmu_dir, sc, "ssp")
    d, where = max_diff(a, b)
    assert a.shape == b.shape and d <= TOL, (where, d)
    other = ours(fmu_dir, load(["controller.law=0", f"controller.{how}", "controller.Ts=0.02"], stop_time=3.0),
                 "gauss-seidel")
    assert max_diff(a, other)[0] > 1e-3       # the law was applied: not the thesis' rows
