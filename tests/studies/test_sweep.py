"""``scara-cosim sweep`` (issue 7): cells equal single runs, the thesis-setup boundary against the
analytic ``euler`` limits, interrupt and --resume, the Dask path, a worker killed mid-cell, bad input,
sweep.csv's columns and map.png.

Every sweep here uses ``--fmus`` with FMUs built for the tests (never the project's fmus/) and
at most 2 local workers (the machine has 2 cores).
"""
from __future__ import annotations

import csv
import json
import logging
import math
import multiprocessing
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Dict, List, Sequence

import numpy as np
import pytest
import sync_helpers as S

import orch_helpers as H
import scara_cosim
from scara_cosim import cli
from scara_cosim.analysis import linear
from scara_cosim.cosim import setups
from scara_cosim.fmutools.fmu_files import default_paths
from scara_cosim.studies import early_compare, grid, sweep, sweep_map
from scara_cosim.system import scenario

PNG = b"\x89PNG\r\n\x1a\n"
RESULT_COLUMNS = ["outcome", "max_abs_e_tail", "max_abs_s_tail", "t_diverged", "wall_time_s",
                  "stop_time", "status", "attempts", "error"]
EARLY_COLUMNS = ["decided_by", "budget"]         # with early decisions (the default)
# what must be identical between two computations of the same cell (wall time and attempts may differ)
SAME = ("outcome", "max_abs_e_tail", "max_abs_s_tail", "t_diverged", "stop_time", "status")

# grid A (2-D, continuous setup, 2 s): equal to single runs; mixed outcomes (2 of 16 diverge)
GRID_A = ["controller.Ts=0.01:0.2:4", "controller.lambda=2:20:4"]
SETS_A = ["experiment.stop_time=2"]
# grid B (2-D, log Ts, 30 s): slow enough to be interrupted; the small-Ts cells recur in every
# lambda row, so the sweep stays busy to its end; shared by the interrupt, Dask and kill tests
GRID_B = ["controller.lambda=2:14:3", "controller.Ts=0.005:0.13:5"]
LOG_B = ["controller.Ts"]
SETS_B = ["experiment.stop_time=30"]
N_B = 15
# the boundary sweep: thesis setup, lambda = 5, beta = alpha + gamma/phi = 1 (thesis-fig13's values),
# Ts in steps of 0.008 s across both euler limits (0.1236 s inside, 0.1414 s reaching).  At 120 s
# the slowest divergence near the limit is over (the first diverged cell passes the bound at 72 s);
# the tail (24 s) still holds fewer than 10 sign changes of the 2 pi-periodic tracking residual, which
# the classifier would call chattering from a stop time of about 160 s on.
GRID_BOUNDARY = "controller.Ts=0.08:0.2:16"
STOP_BOUNDARY = 120


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


def argv(out: Path, fmu_dir: Path, grids: Sequence[str], log: Sequence[str] = (), sets: Sequence[str] = (),
         *extra: str, workers: int = 2) -> List[str]:
    """``sweep`` arguments (quiet, the test FMUs); ``workers=0``: no --workers (e.g. with --scheduler)."""
    a = ["sweep"]
    for g in grids:
        a += ["--grid", g]
    for name in log:
        a += ["--log", name]
    for s in sets:
        a += ["--set", s]
    a += ["--out", str(out), "--fmus", str(fmu_dir), "--quiet"]
    if workers:
        a += ["--workers", str(workers)]
    return a + list(extra)


def run_cli(capsys, args: Sequence[str]):
    """(exit code, stdout, stderr) of ``scara-cosim ARGS`` in this process."""
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str) -> str:
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("scara-cosim sweep: error: "), lines[0]
    return lines[0]


def raw_rows(path: Path) -> List[Dict[str, str]]:
    """Every data line of a sweep.csv as written (no de-duplication by id)."""
    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def header(path: Path) -> List[str]:
    with open(path, encoding="utf-8", newline="") as fh:
        return next(csv.reader(fh))


def parsed(path: Path) -> Dict[int, Dict]:
    """Rows by id, numbers parsed; every id exactly once (asserted)."""
    raw = raw_rows(path)
    ids = [int(r["id"]) for r in raw]
    assert len(ids) == len(set(ids)), f"duplicate cell ids in {path}: {sorted(ids)}"
    rows = sweep.read_rows(path)
    assert sorted(rows) == sorted(ids)
    return rows


def same(row: Dict) -> tuple:
    return tuple(row[k] for k in SAME)


def assert_same_table(a: Dict[int, Dict], b: Dict[int, Dict]) -> None:
    assert sorted(a) == sorted(b)
    bad = [(i, same(a[i]), same(b[i])) for i in sorted(a) if same(a[i]) != same(b[i])]
    assert not bad, bad


def files(folder: Path) -> Dict[str, tuple]:
    """name -> (bytes, mtime_ns) of every file in ``folder``."""
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(Path(folder).iterdir())}


def data_lines(path: Path) -> int:
    """Complete data lines in a sweep.csv being written (0 while it does not exist)."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return 0
    return max(0, text.count("\n") - 1)


@pytest.fixture(scope="module")
def reference_b(tmp_path_factory, fmu_dir):
    """Grid B swept uninterrupted on the local pool (2 workers): rows by id."""
    out = tmp_path_factory.mktemp("ref_b") / "sweep"
    assert cli.main(argv(out, fmu_dir, GRID_B, LOG_B, SETS_B, "--no-plots")) == 0
    rows = parsed(out / sweep.SWEEP_CSV)
    assert len(rows) == N_B
    assert all(r["status"] == "done" and r["attempts"] == 1 for r in rows.values())
    return rows


# -- (1) every cell is the single run --------------------------------------------------------

@pytest.mark.parametrize("early", [True, False], ids=["early", "no-early-stop"])
def test_4x4_grid_equals_16_single_runs(tmp_path, fmu_dir, capsys, early):
    """Every cell is the single run of its values and stop time: with early decisions (the default)
    ``run --early-stop`` of the cell's budget, ending where the cell ended; with --no-early-stop the
    whole run, as every sweep was before early decisions."""
    out = tmp_path / "sweep"
    code, stdout, stderr = run_cli(capsys, argv(out, fmu_dir, GRID_A, (), SETS_A,
                                                *([] if early else ["--no-early-stop"])))
    assert code == 0, stderr
    assert stdout.startswith("16 cells: ") and f"results in {out}/ (sweep.csv, map.png)" in stdout
    rows = parsed(out / sweep.SWEEP_CSV)
    assert sorted(rows) == list(range(16))
    assert sorted(r["id"] for r in grid.make_cells([grid.parse_grid(g) for g in GRID_A])) == list(range(16))
    outcomes = {r["outcome"] for r in rows.values()}
    assert "converged" in outcomes and "diverged" in outcomes, outcomes      # not a uniform grid
    assert header(out / sweep.SWEEP_CSV)[3:] == RESULT_COLUMNS + (EARLY_COLUMNS if early else [])
    for i, row in sorted(rows.items()):
        ts, lam = row["controller.Ts"], row["controller.lambda"]
        # the cell's stop time: whole samples, at least the scenario's (adaptive: longer near a limit)
        stop = row["budget"] if early else row["stop_time"]
        assert stop >= math.ceil(2.0 / ts - 1e-9) * ts and abs(stop / ts - round(stop / ts)) < 1e-9
        single = tmp_path / f"run{i}"
        code, _, err = run_cli(capsys, ["run", "--set", f"controller.Ts={ts!r}", "--set", f"controller.lambda={lam!r}",
                                        "--set", f"experiment.stop_time={stop!r}",
                                        *sum((["--set", s] for s in setups.overrides("continuous")), []),
                                        "--fmus", fmu_dir, "--out", single, "--no-plots", "--quiet",
                                        *(["--early-stop"] if early else [])])
        assert code == 0, err
        s = json.loads((single / "summary.json").read_text())
        assert s["stop_time"] == stop
        assert (row["outcome"], row["max_abs_e_tail"], row["max_abs_s_tail"], row["t_diverged"]) == \
            (s["outcome"], s["max_abs_e_tail"], s["max_abs_s_tail"], s["t_diverged"]), (i, ts, lam)
        assert row["status"] == "done" and row["attempts"] == 1 and row["error"] is None
        if early:           # when and why the cell stopped: where the single run stopped, and why
            assert row["stop_time"] == s["t_end"] <= stop
            assert row["decided_by"] == s["early_stop"]["decided_by"]
            assert (s["stop_reason"] == "decided") == (row["decided_by"] not in ("bound", "tail"))
        else:
            assert "early_stop" not in s


def test_compare_full_lists_every_cell_whose_early_outcome_differs(tmp_path, fmu_dir, capsys):
    """--compare-full: the map with early decisions in DIR, every cell to its stop time in DIR/full-length
    (sweep.csv as before early decisions), and agreement.csv, every cell whose outcomes differ, checked
    here against the two tables read back."""
    out = tmp_path / "sweep"
    code, stdout, err = run_cli(capsys, argv(out, fmu_dir, GRID_A, (), SETS_A, "--no-plots", "--compare-full"))
    assert code == 0, err
    early, full = parsed(out / sweep.SWEEP_CSV), parsed(out / early_compare.FULL_DIR / sweep.SWEEP_CSV)
    assert header(out / sweep.SWEEP_CSV)[3:] == RESULT_COLUMNS + EARLY_COLUMNS
    assert header(out / early_compare.FULL_DIR / sweep.SWEEP_CSV)[3:] == RESULT_COLUMNS
    assert sorted(early) == sorted(full) == list(range(16))
    for i, e in early.items():          # one budget both ways; an early cell never runs past it
        assert e["budget"] == full[i]["stop_time"] and e["stop_time"] <= e["budget"]
        if e["decided_by"] == "bound":  # the same run to the same bound crossing
            assert e["t_diverged"] == full[i]["t_diverged"] == e["stop_time"]
        if e["decided_by"] == "tail":   # undecided: it ran its whole stop time: the full-length cell
            keys = ("outcome", "max_abs_e_tail", "max_abs_s_tail", "t_diverged")
            assert [e[k] for k in keys] == [full[i][k] for k in keys]
            assert e["stop_time"] == pytest.approx(e["budget"], rel=1e-12)
    differ = [i for i in range(16) if early[i]["outcome"] != full[i]["outcome"]]
    listed = raw_rows(out / early_compare.REPORT)
    assert [int(r["id"]) for r in listed] == differ
    assert all(r["full"] == full[int(r["id"])]["outcome"] and r["early"] == early[int(r["id"])]["outcome"]
               for r in listed)
    assert header(out / early_compare.REPORT) == ["id", "controller.Ts", "controller.lambda", "full", "early",
                                                  "decided_by", "stop_time", "budget", "cell"]
    assert stdout.splitlines()[-1] == (f"early decisions against full-length cells: {16 - len(differ)}/16 outcomes "
                                       f"agree ({100 * (16 - len(differ)) / 16:.3f} %); {len(differ)} disagreeing "
                                       f"cell(s) listed in {out / early_compare.REPORT}")


def test_agreement_report_names_each_disagreeing_cell_with_why_it_stopped():
    full = {i: {"id": i, "status": "done", "outcome": o, "controller.Ts": 0.01 * (i + 1)}
            for i, o in enumerate(["converged", "chattering", "diverged", "converged"])}
    early = {i: {**r, "decided_by": "tail", "stop_time": 2.0, "budget": 2.0} for i, r in full.items()}
    early[1].update(outcome="converged", decided_by="smooth", stop_time=0.75)
    early[3].update(status="failed", outcome="")
    del early[2]
    res = early_compare.compare(early, full, ["controller.Ts"])
    assert (res["cells"], res["agree"], res["fraction"]) == (4, 1, 0.25)
    assert early_compare.report_text(res, ["controller.Ts"]).splitlines() == [
        "id,controller.Ts,full,early,decided_by,stop_time,budget,cell",
        "1,0.02,chattering,converged,smooth,0.75,2.0,",
        "2,0.03,diverged,missing,,,,",
        "3,0.04,converged,failed,tail,2.0,2.0,"]
    assert early_compare.compare(full, full)["disagreeing"] == [] and early_compare.compare({}, {})["cells"] == 0


@pytest.mark.parametrize("bad", ["yes", 1.5, None])
def test_api_sweep_early_stop_must_be_true_or_false(tmp_path, bad):
    with pytest.raises(scara_cosim.ScenarioError) as exc:
        scara_cosim.sweep(grid={"controller.Ts": (0.01, 0.02, 2)}, out=tmp_path / "s", early_stop=bad)
    assert str(exc.value) == f"early_stop={bad!r}: must be True or False"
    assert not (tmp_path / "s").exists()


def test_no_reuse_reinstantiates_and_gives_the_same_cells(tmp_path, fmu_dir, capsys, monkeypatch):
    seen = []
    original = sweep.run_local

    def spy(*args, **kwargs):
        seen.append(kwargs.get("reuse", args[5] if len(args) > 5 else True))
        return original(*args, **kwargs)

    monkeypatch.setattr(sweep, "run_local", spy)
    reuse, fresh = tmp_path / "reuse", tmp_path / "fresh"
    assert run_cli(capsys, argv(reuse, fmu_dir, GRID_A, (), SETS_A, "--no-plots"))[0] == 0
    assert run_cli(capsys, argv(fresh, fmu_dir, GRID_A, (), SETS_A, "--no-plots", "--no-reuse"))[0] == 0
    assert seen == [True, False]
    assert_same_table(parsed(reuse / sweep.SWEEP_CSV), parsed(fresh / sweep.SWEEP_CSV))


# -- (2) the thesis-setup boundary vs the analytic euler limits -----------------------------

@pytest.fixture(scope="module")
def boundary_sweep(tmp_path_factory, fmu_dir):
    out = tmp_path_factory.mktemp("boundary") / "sweep"
    assert cli.main(argv(out, fmu_dir, [GRID_BOUNDARY], (), [f"experiment.stop_time={STOP_BOUNDARY}"],
                         "--setup", "thesis")) == 0
    return out


def euler_limits():
    """(lambda, inside limit Ts, divergence limit Ts) [1/s, s, s] of thesis-fig13 under the euler model."""
    c = scenario.load("thesis-fig13").controller
    lam, beta, alpha = c["lambda"], c["alpha"] + c["gamma"] / c["phi"], c["alpha"]
    inside, reaching = linear.stable_set("euler", beta), linear.stable_set("euler", alpha)
    # each stable set one interval from 0: above both limits both loops are unstable (diverged)
    assert len(inside) == 1 and len(reaching) == 1 and inside[0][0] == 0 and reaching[0][0] == 0
    ts_in, ts_re = linear.max_stable_ts(inside, lam), linear.max_stable_ts(reaching, lam)
    return lam, ts_in, max(ts_in, ts_re)


def test_thesis_boundary_matches_the_euler_limit(boundary_sweep):
    lam, ts_in, ts_div = euler_limits()
    assert lam == 5.0
    assert lam * ts_in == pytest.approx((math.sqrt(5) - 1) / 2, rel=1e-9)   # the thesis' beta = 1 limit
    rows = parsed(boundary_sweep / sweep.SWEEP_CSV)
    ts = np.array([rows[i]["controller.Ts"] for i in sorted(rows)])
    outcome = [rows[i]["outcome"] for i in sorted(rows)]
    step = ts[1] - ts[0]
    assert np.allclose(np.diff(ts), step)
    assert all(rows[i]["status"] == "done" for i in rows)
    print(f"\nthesis setup, lambda = {lam}: " + " ".join(f"{t:.3f}:{o[:4]}" for t, o in zip(ts, outcome)))

    def boundary(is_past):
        """Midpoint between the last cell before and the first past a boundary; one transition only."""
        flags = [is_past(o) for o in outcome]
        k = flags.index(True)
        assert k > 0 and all(flags[k:]) and not any(flags[:k]), list(zip(ts.round(4), outcome))
        return (ts[k - 1] + ts[k]) / 2

    b_div = boundary(lambda o: o == "diverged")
    b_in = boundary(lambda o: o != "converged")
    print(f"diverged from: co-simulated {b_div:.4f} s, analytic {ts_div:.4f} s; "
          f"not converged from: co-simulated {b_in:.4f} s, analytic {ts_in:.4f} s; grid step {step:.4f} s")
    assert abs(b_div - ts_div) <= step
    assert abs(b_in - ts_in) <= step
    # the band between the two limits is co-simulated as chattering (bounded), not as divergence
    assert "chattering" in outcome
    for r in rows.values():
        if r["outcome"] == "diverged" and r["t_diverged"] is not None:
            assert 0 < r["t_diverged"] < r["budget"] and r["stop_time"] == r["t_diverged"]   # stopped there
            assert r["decided_by"] == "bound"
        else:
            assert r["t_diverged"] is None


# -- (3) interrupt and --resume ----------------------------------------------------------------

def test_interrupted_sweep_resumes_to_the_uninterrupted_table(tmp_path, fmu_dir, reference_b, capsys):
    """Interrupted partway (cells 0-2 done, cells 3 and 4 in flight, held there by the workers' test
    hold), --resume completes the table; cells 3 on are held, so the sweep cannot end first."""
    out = tmp_path / "sweep"
    args = argv(out, fmu_dir, GRID_B, LOG_B, SETS_B, "--no-plots")
    hold = S.Hold(tmp_path / "hold", [f"cell-{i}" for i in range(3, N_B)], sweep.HOLD_HOOK)
    proc = subprocess.Popen([sys.executable, "-m", "scara_cosim.cli", *args], cwd=str(H.ROOT), env=hold.env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    csv_path = out / sweep.SWEEP_CSV
    err, out_lines = S.Lines(proc.stderr), S.Lines(proc.stdout)
    try:
        # 2 workers: cells 0, 1 and 2 run to their end, then both workers wait in cells 3 and 4
        S.wait_for(lambda: data_lines(csv_path) == 3 and hold.inside("cell-3") and hold.inside("cell-4"),
                   "3 cells done and 2 held", proc, err=err)
        os.killpg(proc.pid, signal.SIGINT)         # Ctrl-C in a terminal: the whole process group
        err.wait_line("the interrupted message")   # the sweep is over: the held cells count for nothing
        hold.release()                             # the pool waits for its workers' cells before it exits
        stderr = "\n".join(err.rest())
        stdout = "\n".join(out_lines.rest())
        proc.wait(timeout=S.HANG)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and stdout == ""
    lines = stderr.splitlines()
    assert lines == [f"scara-cosim sweep: interrupted; every finished cell is in {out}/sweep.csv: "
                     f"complete it with the same command and --resume"], stderr
    before = parsed(csv_path)
    assert 2 <= len(before) < N_B, f"{len(before)} of {N_B} cells done: not interrupted partway"
    assert sorted(before) == [0, 1, 2]              # the held cells' rows, computed after Ctrl-C, were not kept
    kept = {int(r["id"]): r for r in raw_rows(csv_path)}
    assert_same_table(before, {i: reference_b[i] for i in before})

    # the same command without --resume is refused, and writes nothing
    snapshot = files(out)
    code, _, err = run_cli(capsys, args)
    assert code == 2 and f"{out} already holds this sweep: add --resume to complete it" in one_line_error(err)
    assert files(out) == snapshot

    # --resume with another grid is refused, and writes nothing
    other = argv(out, fmu_dir, ["controller.lambda=2:14:4", GRID_B[1]], LOG_B, SETS_B, "--no-plots", "--resume")
    code, _, err = run_cli(capsys, other)
    assert code == 2
    assert one_line_error(err) == (f"scara-cosim sweep: error: {out} holds a sweep with another grid, setup or "
                                   f"scenario: give this sweep another folder, e.g. --out {out}-2 (--resume "
                                   f"completes only the same sweep)")
    assert files(out) == snapshot

    code, stdout, err = run_cli(capsys, args + ["--resume"])
    assert code == 0, err
    assert stdout.startswith(f"{N_B} cells: ")
    raw = raw_rows(csv_path)
    assert [int(r["id"]) for r in raw] == list(range(N_B))          # each cell once, in cell order
    after = parsed(csv_path)
    assert_same_table(after, reference_b)
    for i, r in kept.items():                                        # finished cells were not run again
        assert raw[i] == r

    # resuming a complete sweep runs nothing and changes no row
    table = csv_path.read_text()
    code, stdout, err = run_cli(capsys, args + ["--resume"])
    assert code == 0, err
    assert csv_path.read_text() == table


def children(pid: int) -> List[int]:
    """Child process ids of ``pid`` (Linux /proc)."""
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(x) for x in text.split()]


def alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_ctrl_c_with_an_idle_worker_is_one_line_and_leaves_no_worker(tmp_path, fmu_dir):
    """Ctrl-C reaches every process of the group: an idle pool worker (3 workers, 2 cells) must not
    print a KeyboardInterrupt traceback of its own, and no worker outlives the sweep.

    Both cells are held at their start by the workers' test hold (sweep._test_hold_hook), so the
    Ctrl-C lands while two workers are in a cell and the third waits for work, on any machine."""
    out = tmp_path / "sweep"
    args = argv(out, fmu_dir, ["controller.Ts=0.005:0.006:2"], (), ["experiment.stop_time=1"], "--no-plots",
                workers=3)
    hold = S.Hold(tmp_path / "hold", ["cell-0", "cell-1"], sweep.HOLD_HOOK)
    proc = subprocess.Popen([sys.executable, "-m", "scara_cosim.cli", *args], cwd=str(H.ROOT), env=hold.env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    err, out_lines = S.Lines(proc.stderr), S.Lines(proc.stdout)
    try:
        S.wait_for(lambda: len(children(proc.pid)) >= 3 and hold.inside("cell-0") and hold.inside("cell-1"),
                   "two of the pool's 3 workers inside a cell", proc, err=err)
        workers = children(proc.pid)
        assert len(workers) == 3
        assert data_lines(out / sweep.SWEEP_CSV) == 0 and proc.poll() is None
        os.killpg(proc.pid, signal.SIGINT)
        err.wait_line("the interrupted message")
        hold.release()                          # the pool waits for the cells in flight before it exits
        stderr = "\n".join(err.rest())
        stdout = "\n".join(out_lines.rest())
        proc.wait(timeout=S.HANG)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130 and stdout == ""
    assert stderr.splitlines() == [f"scara-cosim sweep: interrupted; every finished cell is in {out}/sweep.csv: "
                                   f"complete it with the same command and --resume"], stderr
    # the held cells' rows, finished after Ctrl-C, are not written
    assert data_lines(out / sweep.SWEEP_CSV) == 0
    # the pool joins its workers before the sweep exits; the deadline only turns a stray worker into a failure
    S.wait_for(lambda: not [w for w in workers if alive(w)], "every worker gone")


# -- (4) the Dask path -------------------------------------------------------------------------

def test_dask_cluster_gives_the_local_table(tmp_path, fmu_dir, reference_b, capsys, monkeypatch):
    distributed = pytest.importorskip("distributed")
    cache = tmp_path / "worker-cache"                  # the workers' cache: where the FMUs arrive
    monkeypatch.setenv("SCARA_COSIM_CACHE", str(cache))
    out = tmp_path / "sweep"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        code, stdout, err = run_cli(capsys, argv(out, fmu_dir, GRID_B, LOG_B, SETS_B, "--no-plots",
                                                 "--scheduler", cluster.scheduler_address, workers=0))
    assert code == 0, err
    rows = parsed(out / sweep.SWEEP_CSV)
    assert len(rows) == N_B
    assert all(r["status"] == "done" and r["attempts"] == 1 for r in rows.values())
    assert_same_table(rows, reference_b)
    print(f"\nDask (2 worker processes) vs local pool: {sum(same(rows[i]) == same(reference_b[i]) for i in rows)}"
          f"/{N_B} cells identical in {', '.join(SAME)}")
    # the FMUs travelled as bytes: the workers wrote them into their cache (and extracted them there)
    sent = {p.name.split("-")[0]: p.read_bytes() for p in (cache / "sent").glob("*.fmu")}
    assert sent == {m: (fmu_dir / f"{m}.fmu").read_bytes() for m in ("ScaraPlant", "DsmcController")}
    assert len(list(cache.glob("ScaraPlant-*/modelDescription.xml"))) == 1


@pytest.mark.parametrize("n_workers", [1, 2])
def test_dask_worker_killed_mid_cell_costs_the_cell_not_the_sweep(tmp_path, fmu_dir, capsys, monkeypatch,
                                                                   n_workers):
    """On Dask the scheduler itself re-runs a task whose worker died (the nanny restarts the worker).
    The row's ``attempts`` cannot see that re-run (it reads 1), so only the outcome is checked.
    With one worker, the killed worker holds the only copy of the FMU bytes, every time: the case in
    which scattered bytes were lost for good ("caused the cluster to lose scattered data", every
    cell after it failed); with two, where the copies are is up to Dask's memory manager."""
    distributed = pytest.importorskip("distributed")
    monkeypatch.setenv("SCARA_COSIM_CACHE", str(tmp_path / "worker-cache"))
    marker = tmp_path / "killed"
    monkeypatch.setenv(sweep.KILL_HOOK, f"3:{marker}")        # set before the workers start: inherited
    grid, sets = ["controller.Ts=0.01:0.05:6"], ["experiment.stop_time=2"]
    local = tmp_path / "local"
    out = tmp_path / "dask"
    with distributed.LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        code, _, err = run_cli(capsys, argv(out, fmu_dir, grid, (), sets, "--no-plots",
                                            "--scheduler", cluster.scheduler_address, workers=0))
    assert code == 0, err
    assert marker.is_file()
    rows = parsed(out / sweep.SWEEP_CSV)
    assert sorted(rows) == list(range(6)) and all(r["status"] == "done" for r in rows.values())
    monkeypatch.delenv(sweep.KILL_HOOK)
    assert run_cli(capsys, argv(local, fmu_dir, grid, (), sets, "--no-plots"))[0] == 0
    assert_same_table(rows, parsed(local / sweep.SWEEP_CSV))


# -- (5) a worker that dies mid-cell -----------------------------------------------------------

def test_killed_worker_costs_one_retry(tmp_path, fmu_dir, reference_b, capsys, monkeypatch):
    victim = 7                                        # lambda = 8, Ts = 0.0255: mid-sweep
    marker = tmp_path / "killed"
    monkeypatch.setenv(sweep.KILL_HOOK, f"{victim}:{marker}")
    out = tmp_path / "sweep"
    code, stdout, err = run_cli(capsys, argv(out, fmu_dir, GRID_B, LOG_B, SETS_B, "--no-plots"))
    assert code == 0, err
    assert marker.is_file()                           # the worker did die on that cell
    rows = parsed(out / sweep.SWEEP_CSV)
    assert sorted(rows) == list(range(N_B))
    assert all(r["status"] == "done" for r in rows.values())
    assert rows[victim]["attempts"] == 2
    retried = [i for i, r in rows.items() if r["attempts"] == 2]
    # the pool cannot tell which worker died: at most the cells in flight (2 workers) are run again
    assert victim in retried and len(retried) <= 2, retried
    assert all(r["attempts"] in (1, 2) for r in rows.values())
    assert_same_table(rows, reference_b)


def test_cell_that_kills_every_worker_is_failed_and_the_sweep_goes_on(fmu_dir, monkeypatch):
    if multiprocessing.get_start_method() != "fork":
        pytest.skip("the always-kill hook is patched in this process and reaches workers only by fork")
    victim = 2
    monkeypatch.setattr(sweep, "_test_kill_hook", lambda cid: os._exit(17) if cid == victim else None)
    axes = [grid.parse_grid("controller.Ts=0.01:0.05:6")]
    base = sweep._jsonable(H.load(stop_time=1.0).as_dict())
    paths = default_paths(fmu_dir)
    got: List[Dict] = []
    sweep.run_local(base, grid.make_cells(axes), (str(paths["ScaraPlant"]), str(paths["DsmcController"])),
                    2, got.append)
    ids = [r["id"] for r in got]
    assert sorted(ids) == list(range(6))
    bad = next(r for r in got if r["id"] == victim)
    assert bad["status"] == "failed" and bad["attempts"] == 2 and "died" in bad["error"]
    assert all(r["status"] == "done" and r["outcome"] == "converged" for r in got if r["id"] != victim)


# -- (6) bad input: exit 2, one line, nothing written ----------------------------------------

TS = "controller.Ts=0.01:0.2:4"
BAD = [
    (["--grid", "controller.Ts=0.01:0.2"], ["START:STOP:COUNT"]),
    (["--grid", "controller.Ts=0.01:0.2:4:5"], ["START:STOP:COUNT"]),
    (["--grid", "controller.Ts=fast:0.2:4"], ["START:STOP:COUNT"]),
    (["--grid", "controller.Ts=0.01:0.2:4.5"], ["START:STOP:COUNT", "integer COUNT"]),
    (["--grid", "Ts=0.01:0.2:4"], ["must look like SECTION.KEY=START:STOP:COUNT"]),
    (["--grid", "controller.lamda=1:60:4"], ["unknown key controller.lamda", "did you mean 'lambda'"]),
    (["--grid", "plant.grv=0:9.81:3"], ["unknown key plant.grv", "did you mean 'grav'"]),
    (["--grid", "experiment.stop_time=1:2:3"], ["only plant, controller and disturbance parameters"]),
    (["--grid", "controller.computation_delay=0:1:2"], ["only Real parameters"]),
    (["--grid", "controller.Ts=0.01:0.2:0"], ["COUNT >= 1"]),
    (["--grid", "controller.Ts=0.01:0.2:-3"], ["COUNT >= 1"]),
    (["--grid", "controller.Ts=0.01:inf:4"], ["finite"]),
    (["--grid", "controller.gamma=0:0.01:4", "--log", "controller.gamma"], ["a log grid needs START and STOP > 0"]),
    (["--grid", "controller.Ts=-0.01:0.2:4", "--log", "controller.Ts"], ["a log grid needs START and STOP > 0"]),
    (["--grid", "controller.Ts=0:0.2:4"], ["controller.Ts = 0"]),
    (["--grid", "controller.alpha=0.5:2.5:3"], ["controller.alpha = 2.5 is outside (0, 2)"]),
    (["--grid", TS, "--grid", "controller.lambda=1:60:4", "--grid", "controller.phi=0.01:0.1:3"],
     ["give one or two --grid", "(got 3)"]),
    ([], ["give one or two --grid", "(got 0)"]),
    (["--grid", TS, "--grid", "controller.Ts=0.02:0.1:3"], ["must differ"]),
    (["--grid", TS, "--log", "controller.lambda"], ["--log controller.lambda: not a swept parameter"]),
    (["--grid", TS, "--set", "controller.lamda=3"], ["did you mean 'lambda'"]),
    (["--grid", TS, "thesis-fig99"], ["no scenario named 'thesis-fig99'"]),
    (["--grid", TS, "--workers", "-1"], ["--workers -1 must be >= 1"]),
    (["--grid", TS, "--fmus", "{missing}"], ["does not exist"]),
    (["--grid", TS, "--compare-full", "--no-early-stop"], ["--compare-full", "cannot go with --no-early-stop"]),
]


@pytest.mark.parametrize("extra,fragments", BAD, ids=[f"{i:02d}" for i in range(len(BAD))])
def test_bad_input_exit_2_one_line_nothing_written(tmp_path, fmu_dir, capsys, monkeypatch, extra, fragments):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)                  # a default results/ folder would show up here
    out = tmp_path / "out"
    extra = [a.replace("{missing}", str(tmp_path / "no-fmus")) for a in extra]
    args = ["sweep", *extra, "--out", str(out), "--quiet"]
    if "--fmus" not in extra:
        args += ["--fmus", str(fmu_dir)]
    code, stdout, err = run_cli(capsys, args)
    assert code == 2
    line = one_line_error(err)
    for frag in fragments:
        assert frag in line, line
    assert stdout == ""
    assert not out.exists() and list(cwd.iterdir()) == []


def test_existing_sweep_folder_is_refused_with_a_remedy_that_works(tmp_path, fmu_dir, capsys):
    out = tmp_path / "sweep"
    args = argv(out, fmu_dir, ["controller.Ts=0.01:0.02:2"], (), ["experiment.stop_time=0.5"], "--no-plots")
    assert run_cli(capsys, args)[0] == 0
    snapshot = files(out)
    code, stdout, err = run_cli(capsys, args)                       # the same sweep again
    assert code == 2 and stdout == "" and files(out) == snapshot
    assert one_line_error(err) == (f"scara-cosim sweep: error: {out} already holds this sweep: add --resume to "
                                   f"complete it, or give another folder to run it again, e.g. --out {out}-2")
    assert run_cli(capsys, args + ["--resume"])[0] == 0                # the first remedy: --resume
    snapshot = files(out)
    other = ["controller.lambda=1:2:2"]
    code, stdout, err = run_cli(capsys, argv(out, fmu_dir, other, (), ["experiment.stop_time=0.5"], "--no-plots"))
    assert code == 2 and stdout == "" and files(out) == snapshot
    assert one_line_error(err) == (f"scara-cosim sweep: error: {out} holds a sweep with another grid, setup or "
                                   f"scenario: give this sweep another folder, e.g. --out {out}-2")
    code, stdout, _ = run_cli(capsys, argv(tmp_path / "sweep-2", fmu_dir, other, (), ["experiment.stop_time=0.5"],
                                           "--no-plots"))                  # the remedy it gave
    assert code == 0 and "2 cells: 2 converged" in stdout


def test_a_sweep_into_a_run_folder_is_refused(tmp_path, fmu_dir, capsys):
    run_dir = tmp_path / "run"
    assert run_cli(capsys, ["run", "--out", str(run_dir), "--fmus", str(fmu_dir), "--stop-time", "0.5", "--quiet",
                            "--no-plots"])[0] == 0
    snapshot = files(run_dir)
    code, _, err = run_cli(capsys, argv(run_dir, fmu_dir, ["controller.Ts=0.01:0.02:2"], (), (), "--no-plots"))
    assert code == 2 and files(run_dir) == snapshot
    assert one_line_error(err) == (f"scara-cosim sweep: error: {run_dir} holds a run's result (summary.json), not a "
                                   f"sweep: give the sweep another folder, e.g. --out {run_dir}-2")


# -- (7) sweep.csv's columns, the log grid, map.png -------------------------------------------

def test_sweep_csv_columns_and_log_grid(reference_b):
    rows = reference_b
    ts = sorted({r["controller.Ts"] for r in rows.values()})
    lam = sorted({r["controller.lambda"] for r in rows.values()})
    assert ts == list(np.geomspace(0.005, 0.13, 5)) and lam == [2.0, 8.0, 14.0]
    # cell order: the first --grid outermost
    assert [(rows[i]["controller.lambda"], rows[i]["controller.Ts"]) for i in range(N_B)] == \
        [(a, b) for a in lam for b in ts]
    for r in rows.values():
        assert r["outcome"] in ("converged", "chattering", "diverged")
        assert r["wall_time_s"] > 0 and r["max_abs_e_tail"] >= 0 and r["max_abs_s_tail"] >= 0
        assert (r["t_diverged"] is not None) <= (r["outcome"] == "diverged")


@pytest.mark.parametrize("early", [True, False], ids=["early", "no-early-stop"])
def test_csv_header_json_and_map_of_a_2d_sweep(tmp_path, fmu_dir, capsys, early):
    out = tmp_path / "sweep"
    assert run_cli(capsys, argv(out, fmu_dir, GRID_A, (), SETS_A, "--setup", "delayed",
                                *([] if early else ["--no-early-stop"])))[0] == 0
    assert header(out / sweep.SWEEP_CSV) == ["id", "controller.Ts", "controller.lambda"] + RESULT_COLUMNS + (
        EARLY_COLUMNS if early else [])
    meta = json.loads((out / sweep.SWEEP_META).read_text())
    assert ("early_stop" in meta["stop_rule"]) == early
    assert meta["setup"] == "delayed" and [g["name"] for g in meta["grid"]] == ["controller.Ts", "controller.lambda"]
    assert meta["scenario"]["controller"]["computation_delay"] is True
    png = (out / "map.png").read_bytes()
    assert png[:8] == PNG and len(png) > 20000
    assert sorted(p.name for p in out.iterdir()) == ["map.png", "sweep.csv", "sweep.json"]


def _map_pixels(path: Path, present: Sequence[str]):
    """(image [h, w, 3] in 0..1, outcome masks by name, bounding box (r0, r1, c0, c1) of the heat map
    drawn in the colours of the ``present`` outcomes).  The box counts only rows and columns with
    more than 20 such pixels: anti-aliased text has stray pixels of the grey of "failed"."""
    import matplotlib.image as mpimg
    img = mpimg.imread(str(path))[:, :, :3]
    rgb = {n: np.array([int(c[i:i + 2], 16) for i in (1, 3, 5)]) / 255.0
           for n, c in zip(sweep_map.CODES, sweep_map.COLORS)}
    masks = {n: np.all(np.abs(img - v) < 0.01, axis=2) for n, v in rgb.items()}
    heat = np.any(np.stack([masks[n] for n in present]), axis=0)
    r, c = np.where(heat.sum(axis=1) > 20)[0], np.where(heat.sum(axis=0) > 20)[0]
    return img, masks, (r[0], r[-1], c[0], c[-1])


def test_1d_map_shows_the_cells_and_the_analytic_limits(boundary_sweep):
    """map.png read back pixel by pixel: the cells' colours in order and at their places, the
    dashed converged | not line at the euler inside limit, the solid chattering | diverged line at
    the divergence limit."""
    _, ts_in, ts_div = euler_limits()
    rows = parsed(boundary_sweep / sweep.SWEEP_CSV)
    ts = np.array([rows[i]["controller.Ts"] for i in sorted(rows)])
    outcome = [rows[i]["outcome"] for i in sorted(rows)]
    img, masks, (r0, r1, c0, c1) = _map_pixels(boundary_sweep / "map.png", sorted(set(outcome)))
    height = r1 - r0 + 1
    edges = sweep_map._edges(ts, False)                   # the x limits of the axes
    px = (c1 - c0 + 1) / (edges[-1] - edges[0])             # pixels per second of Ts
    to_col = lambda x: c0 + (x - edges[0]) * px           # noqa: E731

    # each column's dominant outcome colour (columns under a line have none)
    dominant = []
    for c in range(c0, c1 + 1):
        counts = {n: int(m[r0:r1 + 1, c].sum()) for n, m in masks.items()}
        name = max(counts, key=counts.get)
        dominant.append(name if counts[name] > 0.5 * height else None)
    runs = []                                               # (outcome, first col, last col)
    for k, name in enumerate(dominant):
        if name is None:
            continue
        if runs and runs[-1][0] == name:
            runs[-1][2] = c0 + k
        else:
            runs.append([name, c0 + k, c0 + k])
    expected = [o for k, o in enumerate(outcome) if k == 0 or o != outcome[k - 1]]
    assert [r[0] for r in runs] == expected
    # each colour change sits at the cell edge between the two cells (3 px: line width and rounding)
    changes = [k for k in range(1, len(outcome)) if outcome[k] != outcome[k - 1]]
    for (_, _, last), (_, first, _), k in zip(runs[:-1], runs[1:], changes):
        assert abs((last + first + 1) / 2 - to_col((ts[k - 1] + ts[k]) / 2)) <= 3

    # the boundary lines: columns that are dark over much of the height
    dark = np.all(img[r0:r1 + 1, c0:c1 + 1] < 0.3, axis=2)
    frac = dark.mean(axis=0)
    cols = np.where(frac > 0.25)[0]
    groups = np.split(cols, np.where(np.diff(cols) > 1)[0] + 1) if cols.size else []
    lines = []
    for g in groups:
        centre = c0 + float(np.average(g, weights=frac[g])) + 0.5
        best = g[np.argmax(frac[g])]
        column = dark[:, best].astype(int)
        pieces = int(np.count_nonzero(np.diff(column) == 1) + column[0])
        lines.append((centre, pieces))
    assert len(lines) == 2, lines
    (x_dash, dashes), (x_solid, pieces) = sorted(lines)
    # a line within 3 px (about 0.5 ms of Ts here) of the analytic limit; the old 60-point grid put
    # the divergence line 2 ms (13 px) to the right of it
    assert abs(x_dash - to_col(ts_in)) <= 3, (x_dash, to_col(ts_in))
    assert abs(x_solid - to_col(ts_div)) <= 3, (x_solid, to_col(ts_div))
    assert dashes >= 10, dashes                             # dashed: converged | not
    assert pieces <= 3, pieces                              # solid: chattering | diverged
