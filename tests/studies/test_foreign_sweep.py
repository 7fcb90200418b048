"""``sweep`` with a foreign controller: a Ts x gain map of the C PD and of the degree PD, through the
CLI and the API, locally and on Dask, interrupted and resumed; Integer and Boolean axes; a native
FMU that crashes the worker (SIGSEGV) costing its cells, never the sweep.

The FMUs come from tests/foreign_fmus.py (written without scara_cosim, built at test time).  What
is asserted: every cell equals the single ``simulate`` run of its values (outcome and
max_abs_e_tail, bit for bit: one loop, two routes); the degree PD's map, its gains converted from
the C PD's, is the C PD's map (two controllers, one loop); the zero-torque cells of the Boolean
axis hold the error of an arm at rest (e = -q_d, computed here); the cells a crash does not reach
are the healthy PD's loop.  Every sweep uses the test FMUs (never the project's fmus/) and at most
2 local workers.
"""
from __future__ import annotations

import json
import logging
import math
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Dict, List, Sequence

import foreign_fmus as F
import numpy as np
import pytest
import sync_helpers as S

import orch_helpers as H
import scara_cosim
from scara_cosim import cli
from scara_cosim.cosim import setups
from scara_cosim.studies import sweep

needs_gcc = pytest.mark.skipif(F.gcc() is None, reason="gcc is not installed: the C FMUs cannot be compiled")
pytestmark = needs_gcc

PNG = b"\x89PNG\r\n\x1a\n"
STOP = 2.0                                        # s: each cell's stop time (rounded up to whole samples)
# the Ts x gain map: Ts = 0.2 s is past the sampled PD's limit (it diverges), 0.01 and 0.105 s converge
PD_GRID = ["controller.sample_period=0.01:0.2:3", "controller.kp1=100:400:2"]
PD_SETS = ["controller.sample_period_parameter=\"Ts\"", f"experiment.stop_time={STOP}"]
N_PD = 6
SAME = ("outcome", "max_abs_e_tail", "t_diverged", "stop_time", "status")
DEG_CONNECTIONS = {"controller.angle1": "plant.q1", "controller.angle2": "plant.q2",
                   "controller.rate1": "plant.qd1", "controller.rate2": "plant.qd2",
                   "plant.tau1": "controller.torque1", "plant.tau2": "controller.torque2"}


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


@pytest.fixture(scope="module")
def foreign(tmp_path_factory):
    d = tmp_path_factory.mktemp("foreign")
    return {"pd": F.c_pd_controller(d / "pd"), "deg": F.py_pd_controller_deg(d / "deg"),
            "crash": F.bad_controller(d / "crash", "crash")}


@pytest.fixture(scope="module")
def deg_toml(tmp_path_factory, foreign):
    """A scenario file for the degree PD: its FMU beside it (a relative path), its period parameter
    named, its connections with unit conversion."""
    d = tmp_path_factory.mktemp("deg_scenario")
    (d / "DegPd.fmu").write_bytes(foreign["deg"].read_bytes())
    lines = [f"[experiment]\nstop_time = {STOP}\n[controller]\nfmu = \"DegPd.fmu\"\n"
             "sample_period_parameter = \"period\"\n[connections]\n"]
    lines += [f"\"{k}\" = \"{v}\"\n" for k, v in DEG_CONNECTIONS.items()]
    path = d / "deg.toml"
    path.write_text("".join(lines))
    return path


def argv(out: Path, fmu_dir: Path, grids: Sequence[str], sets: Sequence[str], *extra: str,
         workers: int = 2) -> List[str]:
    a = ["sweep"]
    for g in grids:
        a += ["--grid", g]
    for s in sets:
        a += ["--set", s]
    a += ["--out", str(out), "--fmus", str(fmu_dir), "--quiet"]
    if workers:
        a += ["--workers", str(workers)]
    return a + list(extra)


def run_cli(capsys, args: Sequence[str]):
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def rows_of(folder: Path) -> Dict[int, Dict]:
    """sweep.csv's rows by id; every id exactly once."""
    text = (folder / sweep.SWEEP_CSV).read_text()
    ids = [int(line.split(",", 1)[0]) for line in text.splitlines()[1:]]
    assert len(ids) == len(set(ids)), ids
    rows = sweep.read_rows(folder / sweep.SWEEP_CSV)
    assert sorted(rows) == sorted(ids)
    return rows


def same(row: Dict) -> tuple:
    return tuple(row[k] for k in SAME)


def assert_same_table(a: Dict[int, Dict], b: Dict[int, Dict]) -> None:
    assert sorted(a) == sorted(b)
    bad = [(i, same(a[i]), same(b[i])) for i in sorted(a) if same(a[i]) != same(b[i])]
    assert not bad, bad


def setup_sets(foreign_roles: Sequence[str] = ("controller",)) -> Dict[str, object]:
    """The continuous setup's values for the roles our FMUs fill (as the sweep applies them)."""
    out: Dict[str, object] = {}
    for text in setups.overrides("continuous"):
        key, value = text.split("=", 1)
        if key.split(".", 1)[0] not in foreign_roles:
            out[key] = value if not value.lstrip("-").isdigit() else int(value)
    return out


def single(fmu_dir: Path, values: Dict[str, object], scenario=None, **fmus):
    """The summary of one ``simulate`` run of ``values`` (in memory, nothing written)."""
    res = scara_cosim.simulate(scenario, overrides={**setup_sets(), **values}, fmus=fmu_dir,
                               echo=lambda line: None, **fmus)
    return res.summary


def data_lines(path: Path) -> int:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return 0
    return max(0, text.count("\n") - 1)


@pytest.fixture(scope="module")
def pd_map(tmp_path_factory, fmu_dir, foreign):
    """The C PD's Ts x kp1 map swept through the CLI on 2 local workers, every cell for the scenario's
    stop time (--no-early-stop): (folder, rows by id)."""
    out = tmp_path_factory.mktemp("pd_map") / "sweep"
    args = argv(out, fmu_dir, PD_GRID, PD_SETS, "--controller-fmu", foreign["pd"], "--no-early-stop")
    code = cli.main([str(a) for a in args])
    assert code == 0
    return out, rows_of(out)


# -- the Ts x gain map: every cell is the single run -----------------------------------------------

def test_c_pd_ts_gain_map_through_the_cli_equals_single_runs(pd_map, fmu_dir, foreign):
    """Every cell of the C PD's map (sample_period tied to its parameter Ts, kp1 in N.m/rad) equals
    one ``simulate`` of the same values; the map is not uniform (Ts = 0.2 s diverges)."""
    out, rows = pd_map
    assert sorted(rows) == list(range(N_PD))
    header = (out / sweep.SWEEP_CSV).read_text().splitlines()[0].split(",")
    assert header == ["id", "controller.sample_period", "controller.kp1", *sweep.RESULT_FIELDS]
    assert (out / "map.png").read_bytes()[:8] == PNG
    meta = json.loads((out / sweep.SWEEP_META).read_text())
    ctrl = meta["scenario"]["controller"]
    assert ctrl["fmu"] == str(foreign["pd"]) and ctrl["fmu_sha256"] == F_sha(foreign["pd"])
    assert ctrl["sample_period_parameter"] == "Ts"
    outcomes = {r["outcome"] for r in rows.values()}
    assert outcomes == {"converged", "diverged"}, outcomes
    for i, row in sorted(rows.items()):
        ts, kp1 = row["controller.sample_period"], row["controller.kp1"]
        assert row["status"] == "done" and row["attempts"] == 1 and row["error"] is None
        assert row["max_abs_s_tail"] is None                      # no s: the tracking rule decided
        assert row["stop_time"] == pytest.approx(math.ceil(STOP / ts - 1e-9) * ts, rel=1e-12)
        s = single(fmu_dir, {"controller.sample_period": ts, "controller.sample_period_parameter": "Ts",
                             "controller.kp1": kp1, "experiment.stop_time": row["stop_time"]},
                   controller_fmu=foreign["pd"])
        assert s["sample_period"] == ts and s["sample_period_source"] == "controller.sample_period"
        assert (row["outcome"], row["max_abs_e_tail"], row["t_diverged"]) == \
            (s["outcome"], s["max_abs_e_tail"], s["t_diverged"]), (i, ts, kp1)
        assert (row["outcome"] == "diverged") == (ts == 0.2)


def F_sha(path: Path) -> str:
    import hashlib
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def test_degree_pd_map_through_the_api_is_the_c_pd_map(pd_map, fmu_dir, deg_toml, tmp_path):
    """``scara_cosim.sweep`` of the degree PD (scenario file with [connections]; its own period
    parameter swept; kp1 in kN.m/deg): every cell equals its single run, and the map is the C PD's
    (kp1 converted from N.m/rad: x pi/180 / 1000): the same outcomes, the same tail errors to the
    rounding of the unit conversions."""
    kp = [100.0 * F.DEG / 1000.0, 400.0 * F.DEG / 1000.0]     # kN.m/deg
    table = scara_cosim.sweep(deg_toml, grid={"controller.period": (0.01, 0.2, 3), "controller.kp1": (kp[0], kp[1], 2)},
                              out=tmp_path / "deg", workers=2, fmus=fmu_dir, early_stop=False)
    assert [r["id"] for r in table] == list(range(N_PD)) and table.folder == tmp_path / "deg"
    assert table.columns[:3] == ["id", "controller.period", "controller.kp1"]
    assert table.grid("outcome").shape == (3, 2)
    assert (tmp_path / "deg" / "map.png").exists() is False          # the API draws no map
    ref = pd_map[1]
    for row in table:
        i = row["id"]
        assert row["status"] == "done"
        s = single(fmu_dir, {"controller.period": row["controller.period"], "controller.kp1": row["controller.kp1"],
                             "experiment.stop_time": row["stop_time"]}, scenario=deg_toml)
        assert s["sample_period_source"] == "controller.period (sample_period_parameter)"
        assert (row["outcome"], row["max_abs_e_tail"], row["t_diverged"]) == \
            (s["outcome"], s["max_abs_e_tail"], s["t_diverged"]), i
        # the C PD's cell of the same Ts and gain
        assert row["controller.period"] == ref[i]["controller.sample_period"]
        assert row["outcome"] == ref[i]["outcome"] and row["stop_time"] == ref[i]["stop_time"]
        assert row["max_abs_e_tail"] == pytest.approx(ref[i]["max_abs_e_tail"], rel=1e-9)
        assert row["t_diverged"] == ref[i]["t_diverged"]
    assert table.counts == {"converged": 4, "diverged": 2}


# -- interrupt and --resume -----------------------------------------------------------------------

def test_interrupted_foreign_sweep_resumes_to_the_uninterrupted_table(pd_map, fmu_dir, foreign, tmp_path, capsys):
    """Ctrl-C once cells 0-2 are done and cells 3 and 4 are held in the workers (the test hold,
    never a sleep): exit 130, the finished cells kept; --resume completes the table, equal to the
    uninterrupted map."""
    out = tmp_path / "sweep"
    args = [str(a) for a in argv(out, fmu_dir, PD_GRID, PD_SETS, "--controller-fmu", foreign["pd"], "--no-plots",
                                 "--no-early-stop")]
    hold = S.Hold(tmp_path / "hold", [f"cell-{i}" for i in range(3, N_PD)], sweep.HOLD_HOOK)
    proc = subprocess.Popen([sys.executable, "-m", "scara_cosim.cli", *args], cwd=str(H.ROOT), env=hold.env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    csv_path = out / sweep.SWEEP_CSV
    err, out_lines = S.Lines(proc.stderr), S.Lines(proc.stdout)
    try:
        S.wait_for(lambda: data_lines(csv_path) == 3 and hold.inside("cell-3") and hold.inside("cell-4"),
                   "3 cells done and 2 held", proc, err=err)
        os.killpg(proc.pid, signal.SIGINT)
        err.wait_line("the interrupted message")
        hold.release()
        stderr = "\n".join(err.rest())
        stdout = "\n".join(out_lines.rest())
        proc.wait(timeout=S.HANG)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    assert stdout == "" and "Traceback" not in stderr
    assert stderr.splitlines() == [f"scara-cosim sweep: interrupted; every finished cell is in {out}/sweep.csv: "
                                   f"complete it with the same command and --resume"], stderr
    before = rows_of(out)
    assert sorted(before) == [0, 1, 2]
    assert_same_table(before, {i: pd_map[1][i] for i in before})
    code, stdout, stderr = run_cli(capsys, args + ["--resume"])
    assert code == 0, stderr
    assert stdout.startswith(f"{N_PD} cells: ")
    after = rows_of(out)
    assert [int(line.split(",", 1)[0]) for line in csv_path.read_text().splitlines()[1:]] == list(range(N_PD))
    assert_same_table(after, pd_map[1])
    for i in before:                                   # the finished cells were not run again
        assert after[i]["wall_time_s"] == before[i]["wall_time_s"]


# -- Integer and Boolean axes ----------------------------------------------------------------------

def test_integer_and_boolean_axes(fmu_dir, foreign, tmp_path, capsys):
    """controller.mode (Integer 0/1) x controller.enabled (Boolean): each cell equals the single run
    with the typed values; enabled = false is zero torque, so the arm (no gravity, at rest) stays
    at q = 0 and the tail error is max |q_d(t_k)| over the tail, whatever the mode."""
    out = tmp_path / "sweep"
    code, stdout, err = run_cli(capsys, argv(out, fmu_dir, ["controller.mode=0:1:2", "controller.enabled=0:1:2"],
                                             ["experiment.stop_time=1"], "--controller-fmu", foreign["pd"],
                                             "--no-plots", "--no-early-stop"))
    assert code == 0, err
    rows = rows_of(out)
    assert [(r["controller.mode"], r["controller.enabled"]) for _, r in sorted(rows.items())] == \
        [(0, 0), (0, 1), (1, 0), (1, 1)]
    t = np.arange(0, 101) * 0.01
    tail = t[t >= 0.8 * t[-1]]
    rest = max(np.max(np.abs(0.0 - np.cos(tail))), np.max(np.abs(2.0 - np.cos(tail))))   # the reference's
    for i, row in sorted(rows.items()):
        mode, enabled = int(row["controller.mode"]), bool(row["controller.enabled"])
        assert row["status"] == "done"
        s = single(fmu_dir, {"controller.mode": mode, "controller.enabled": enabled, "experiment.stop_time": 1.0},
                   controller_fmu=foreign["pd"])
        assert (row["outcome"], row["max_abs_e_tail"]) == (s["outcome"], s["max_abs_e_tail"]), i
        if not enabled:
            assert s["max_abs_tau"] == 0.0
            assert row["max_abs_e_tail"] == pytest.approx(rest, rel=1e-15)
    assert rows[1]["max_abs_e_tail"] != rows[3]["max_abs_e_tail"]        # the mode reached the FMU


@pytest.mark.parametrize("extra,pattern", [
    (["--grid", "controller.mode=0:1:3"], r"--grid 'controller\.mode=0:1:3': controller\.mode is Integer, but "
                                          r"START:STOP:COUNT gives values that are not whole numbers "
                                          r"\(0, 0\.5, 1\.\.\.\)$"),
    (["--grid", "controller.enabled=0:1:3"], r"controller\.enabled is Boolean, but START:STOP:COUNT gives values "
                                             r"that are not whole numbers"),
    (["--grid", "controller.enabled=0:2:3"], r"controller\.enabled is Boolean: sweep it as 0:1:2 \(false, true\)$"),
    (["--grid", "controller.mode=0:2:3"], r"controller\.mode = 2 is outside \[0, 1\] \(min and max of mode in "
                                          r"PdController\.fmu\)$"),
    (["--grid", "controller.mode=1:1:1", "--log", "controller.mode"],
     r"--log controller\.mode: mode is Integer; a log grid is for Real parameters$"),
    (["--grid", "controller.kp=1:2:2"], r"unknown key controller\.kp \(did you mean 'kp\d'\?\); parameters of "
                                        r"PdController\.fmu: "),
    (["--grid", "controller.tau1=1:2:2"], r"tau1 is an output of PdController\.fmu, not a parameter"),
])
def test_bad_foreign_axes_exit_2_one_line_nothing_written(fmu_dir, foreign, tmp_path, capsys, monkeypatch,
                                                          extra, pattern):
    import re
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    code, stdout, err = run_cli(capsys, ["sweep", *extra, "--controller-fmu", foreign["pd"], "--out", out,
                                         "--fmus", fmu_dir, "--quiet"])
    assert code == 2 and stdout == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("scara-cosim sweep: error: "), err
    assert re.search(pattern, lines[0]), lines[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []


# -- Dask: the foreign FMU travels with the tasks -----------------------------------------------------

def test_dask_sweep_of_a_foreign_controller_gives_the_local_table(pd_map, fmu_dir, foreign, tmp_path, capsys,
                                                                   monkeypatch):
    distributed = pytest.importorskip("distributed")
    cache = tmp_path / "worker-cache"
    monkeypatch.setenv("SCARA_COSIM_CACHE", str(cache))          # the workers' cache: where the FMUs arrive
    out = tmp_path / "sweep"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        code, stdout, err = run_cli(capsys, argv(out, fmu_dir, PD_GRID, PD_SETS, "--controller-fmu", foreign["pd"],
                                                 "--no-plots", "--no-early-stop", "--scheduler",
                                                 cluster.scheduler_address, workers=0))
    assert code == 0, err
    rows = rows_of(out)
    assert all(r["status"] == "done" for r in rows.values())
    assert_same_table(rows, pd_map[1])
    sent = sorted((cache / "sent").glob("foreign-controller-*.fmu"))
    assert len(sent) == 1 and sent[0].read_bytes() == foreign["pd"].read_bytes()
    ours = {p.name.split("-")[0] for p in (cache / "sent").glob("*.fmu") if not p.name.startswith("foreign-")}
    assert ours == {"ScaraPlant", "DsmcController"}


# -- a native FMU that crashes its worker --------------------------------------------------------------

@pytest.fixture
def no_faulthandler():
    """pytest's faulthandler, inherited by the forked workers, would print the test process's stack
    for each worker that dies of SIGSEGV: off while the crash FMU runs (on again after)."""
    import faulthandler
    was = faulthandler.is_enabled()
    faulthandler.disable()
    yield
    if was:
        faulthandler.enable()


@pytest.mark.usefixtures("no_faulthandler")
def test_a_crashing_native_fmu_costs_its_cells_not_the_sweep(fmu_dir, foreign, tmp_path, capsys):
    """BadController_crash dereferences NULL in fmi2DoStep from t >= crash_time: the cells with
    crash_time < stop_time (1 s) kill their worker, are retried once alone and marked failed; the
    others complete, and are the healthy PD's loop (the crash FMU is the C PD plus the fault)."""
    out = tmp_path / "sweep"
    code, stdout, err = run_cli(capsys, argv(out, fmu_dir, ["controller.crash_time=0.25:1.75:4"],
                                             ["experiment.stop_time=1"], "--controller-fmu", foreign["crash"],
                                             "--no-early-stop"))
    assert code == 0, err
    assert stdout.startswith("4 cells: 2 converged, 2 failed; ")
    assert (out / "map.png").read_bytes()[:8] == PNG
    rows = rows_of(out)
    healthy = single(fmu_dir, {"experiment.stop_time": 1.0}, controller_fmu=foreign["pd"])
    for row in rows.values():
        if row["controller.crash_time"] < 1.0:
            assert row["status"] == "failed" and row["attempts"] == 2 and row["outcome"] is None
            assert row["error"] == "the worker process died running this cell, twice"
        else:
            assert row["status"] == "done" and row["attempts"] in (1, 2)   # in flight beside a crash: retried
            assert (row["outcome"], row["max_abs_e_tail"]) == (healthy["outcome"], healthy["max_abs_e_tail"])
    assert [rows[i]["status"] for i in range(4)] == ["failed", "failed", "done", "done"]


def test_a_foreign_map_near_its_limit_is_judged_on_its_decided_outcome(fmu_dir, foreign, tmp_path, capsys):
    """Ts = 0.14 s is just past the sampled C PD's limit (kp1 = 100): it diverges slowly, and its
    scenario's 2 s show no growth yet (--no-early-stop: converged).  No model of ours describes this
    loop, so with early decisions (the default) each cell gets 10 x its stop time as its budget and ends
    once its outcome is decided: the cell is the single run of that budget (diverged, at the same bound
    crossing), never the fixed stop time's verdict; the converging cell (Ts = 0.01 s) ends long before."""
    from scara_cosim.cosim import decide
    from scara_cosim.studies import adaptive_stop
    grid = ["controller.sample_period=0.01:0.14:2"]
    sets = PD_SETS + ["controller.kp1=100"]
    maps = {}
    for flag in ((), ("--no-early-stop",)):
        out = tmp_path / ("full" if flag else "early")
        code, _, err = run_cli(capsys, argv(out, fmu_dir, grid, sets, "--controller-fmu", foreign["pd"], "--no-plots",
                                            *flag))
        assert code == 0, err
        maps[bool(flag)] = rows_of(out)
    early, full = maps[False], maps[True]
    assert [full[i]["outcome"] for i in (0, 1)] == ["converged", "converged"]       # what 2 s show
    assert full[1]["stop_time"] == pytest.approx(2.1)                             # 15 samples of 0.14 s
    near = early[1]
    assert near["budget"] == pytest.approx(adaptive_stop.CAP * full[1]["stop_time"])
    assert near["outcome"] == "diverged" and near["decided_by"] == "bound"
    assert 2.1 < near["stop_time"] == near["t_diverged"] < near["budget"]
    long = single(fmu_dir, {"controller.sample_period_parameter": "Ts", "controller.sample_period": 0.14,
                            "controller.kp1": 100.0, "experiment.stop_time": near["budget"]},
                  controller_fmu=foreign["pd"])
    assert (long["outcome"], long["t_diverged"]) == (near["outcome"], near["t_diverged"])
    far = early[0]
    assert far["outcome"] == "converged" and far["decided_by"] in decide.REASONS
    assert decide.OUTCOME_OF[far["decided_by"]] == "converged" and far["stop_time"] < 0.5 * far["budget"]
