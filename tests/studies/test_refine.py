"""``sweep --refine LEVELS`` (studies/refine.py): the rule on maps given as functions (brute force known
exactly, any finishing order, the constructed island it misses), then co-simulated: a refined map
against the brute-force sweep of the same grid, Ctrl-C and --resume, Dask, map.png, map_agreement,
bad input.  The speed and the 160 x 160 maps are ``scara-cosim bench --only refine``'s.
"""
from __future__ import annotations

import json
import logging
import math
import random
from pathlib import Path
from typing import Callable, Dict, List, Optional

import numpy as np
import pytest

import orch_helpers as H
from scara_cosim import api, cli
from scara_cosim.errors import UserError
from scara_cosim.studies import map_agreement, refine, sweep, sweep_map

# -- the rule, on maps given as functions -------------------------------------------------------


def bands(n: int) -> Callable[[int, int], str]:
    """Three regions bounded by hyperbolas lambda Ts = 0.5, 0.6 on a log-Ts x lambda grid (the shape of
    the thesis' map: a thin chattering band between converged and diverged)."""
    def f(i: int, j: int) -> str:
        x = 0.005 * 40 ** (i / (n - 1)) * (1 + 59 * j / (n - 1))
        return "converged" if x < 0.5 else "chattering" if x < 0.6 else "diverged"
    return f


def brute(nx: int, ny: int, f: Callable[[int, int], str]) -> List[str]:
    return [f(*divmod(c, ny)) for c in range(nx * ny)]


def in_any_order(nx: int, ny: int, levels: int, f, seed: int, inflight: int = 4):
    """The refinement with up to ``inflight`` cells running at once, finishing in a random order."""
    rng = random.Random(seed)
    ref = refine.Refinement(nx, ny, levels)
    running: List[int] = []
    while True:
        while len(running) < inflight:
            cid = ref.take()
            if cid is None:
                break
            running.append(cid)
        if not running:
            break
        cid = running.pop(rng.randrange(len(running)))
        ref.add(cid, f(*ref.ij(cid)))
    assert ref.finished()
    return ref


@pytest.mark.parametrize("nx, ny, levels", [(65, 65, 5), (40, 40, 3), (50, 33, 4), (7, 3, 3)])
def test_refined_map_equals_brute_force_and_runs_fewer_cells(nx, ny, levels):
    f = bands(max(nx, ny))
    ref, m = refine.refine_map(nx, ny, levels, f)
    assert m == brute(nx, ny, f)
    if nx * ny > 100:
        assert len(ref.known) < 0.6 * nx * ny
    # every cell that differs from a neighbour was co-simulated, and so were its neighbours
    for c in range(nx * ny):
        i, j = divmod(c, ny)
        for a, b in ((i + 1, j), (i, j + 1)):
            if a < nx and b < ny and f(i, j) != f(a, b):
                assert c in ref.known and a * ny + b in ref.known


def test_coarse_points_ends_and_guard_cells_are_always_run():
    nx, ny, levels = 40, 23, 3
    ref, _ = refine.refine_map(nx, ny, levels, lambda i, j: "converged")      # one region: nothing refined
    xs, ys = refine.coarse_indices(nx, levels), refine.coarse_indices(ny, levels)
    assert xs == [0, 8, 16, 24, 32, 39] and ys == [0, 8, 16, 22]
    guard = {i * ny + j for i in xs for j in refine.guard_indices(ny)} | \
            {i * ny + j for j in ys for i in refine.guard_indices(nx)}
    assert set(ref.known) == guard


@pytest.mark.parametrize("seed", range(6))
def test_cells_run_and_map_do_not_depend_on_the_finishing_order(seed):
    """The rule is monotone: any order of finishing (any workers, Dask, a resume) gives the same."""
    n, levels = 48, 4
    f = bands(n)
    ref0, m0 = refine.refine_map(n, n, levels, f)
    ref = in_any_order(n, n, levels, f, seed)
    assert set(ref.known) == set(ref0.known)
    fill = ref.inferred()
    assert [ref.known.get(c) or fill[c][0] for c in range(n * n)] == m0


def test_inferred_cells_name_co_simulated_corners_of_their_outcome():
    n = 33
    f = bands(n)
    ref, m = refine.refine_map(n, n, 4, f)
    fill = ref.inferred()
    assert len(fill) + len(ref.known) == n * n and not set(fill) & set(ref.known)
    for cid, (key, corners) in fill.items():
        assert len(corners) == 4 and all(ref.known[c] == key for c in corners)
        (i0, j0), (i1, j1) = ref.ij(corners[0]), ref.ij(corners[3])
        i, j = ref.ij(cid)
        assert i0 <= i <= i1 and j0 <= j <= j1


def island(center, half):
    def f(i, j):
        return "diverged" if abs(i - center[0]) <= half and abs(j - center[1]) <= half else "converged"
    return f


def test_the_constructed_island_the_guard_misses_and_the_one_it_finds():
    """The module docstring's example: a 5 x 5 island centred in a coarse block of a 65 x 65 grid at
    LEVELS = 5 touches no guard cell, so it is filled over; moved onto the line i = 32 it is found whole."""
    n, levels = 65, 5
    hidden = island((16, 16), 2)
    ref, m = refine.refine_map(n, n, levels, hidden)
    assert "diverged" not in m and brute(n, n, hidden).count("diverged") == 25
    found = island((32, 16), 2)                  # crosses the coarse line i = 32 over 5 cells
    ref, m = refine.refine_map(n, n, levels, found)
    assert m == brute(n, n, found)
    thin = island((32, 17), 0)                   # one cell on the line, between two guard cells
    assert 32 * n + 17 not in refine.Refinement(n, n, levels).wanted
    assert "diverged" not in refine.refine_map(n, n, levels, thin)[1]


@pytest.mark.parametrize("levels, counts, message", [
    (0, [9, 9], "--refine 0: LEVELS must be an integer from 1 to 16"),
    (17, [9, 9], "--refine 17: LEVELS must be an integer from 1 to 16"),
    (2.5, [9, 9], "--refine 2.5: LEVELS must be an integer from 1 to 16"),
    (2, [9], "--refine needs a grid of two axes (two --grid), not 1"),
    (2, [9, 1], "--refine needs at least 2 points on each axis (got 9 x 1)"),
])
def test_check_levels_one_line(levels, counts, message):
    with pytest.raises(UserError) as exc:
        refine.check_levels(levels, counts)
    assert str(exc.value) == message


# -- co-simulated -----------------------------------------------------------------------------

GRID = ["controller.Ts=0.02:0.2:9", "controller.lambda=1:60:9"]
LOG = ["controller.Ts"]
SETS = ["experiment.stop_time=2"]
LEVELS = 2


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


def api_sweep(out: Optional[Path], fmu_dir: Path, refine_levels: Optional[int] = LEVELS, **kw):
    return api.sweep(None, grid=GRID, log=LOG, overrides=SETS, setup="thesis", out=out, workers=kw.pop("workers", 2),
                     fmus=fmu_dir, refine=refine_levels, **kw)


def key(row: Dict) -> str:
    return refine.outcome_key(row) if row["status"] != "inferred" else (row["outcome"] or "failed")


SAME = ("outcome", "max_abs_e_tail", "max_abs_s_tail", "t_diverged", "stop_time", "status")


@pytest.fixture(scope="module")
def brute_rows(tmp_path_factory, fmu_dir):
    out = tmp_path_factory.mktemp("brute") / "sweep"
    api_sweep(out, fmu_dir, None)
    return sweep.read_rows(out / sweep.SWEEP_CSV)


@pytest.fixture(scope="module")
def refined(tmp_path_factory, fmu_dir):
    out = tmp_path_factory.mktemp("refined") / "sweep"
    table = api_sweep(out, fmu_dir)
    return out, table


def test_refined_sweep_against_brute_force(refined, brute_rows):
    out, table = refined
    rows = sweep.read_rows(out / sweep.SWEEP_CSV)
    assert sorted(rows) == list(range(81)) and [r["id"] for r in table] == list(range(81))
    ran = [i for i, r in rows.items() if r["cell"] == "ran"]
    assert 0 < len(ran) < 81 and {r["status"] for i, r in rows.items() if i not in ran} == {"inferred"}
    for i in ran:                                # a co-simulated cell is the brute-force sweep's run
        assert tuple(rows[i][k] for k in SAME) == tuple(brute_rows[i][k] for k in SAME)
    assert [key(rows[i]) for i in range(81)] == [key(brute_rows[i]) for i in range(81)]
    assert len({key(r) for r in rows.values()}) >= 2           # the map has a boundary to refine
    for r in rows.values():
        if r["cell"] == "inferred":
            corners = [int(c) for c in r["inferred_from"].split()]
            assert len(corners) == 4 and all(rows[c]["cell"] == "ran" and key(rows[c]) == key(r) for c in corners)
    meta = json.loads((out / sweep.SWEEP_META).read_text())
    assert meta["refine"] == {"levels": LEVELS, "guard": refine.GUARD}
    # the same cells run as the rule says on the brute-force outcomes
    ref, _ = refine.refine_map(9, 9, LEVELS, lambda i, j: key(brute_rows[i * 9 + j]))
    assert sorted(ref.known) == sorted(ran)


@pytest.mark.parametrize("early", [True, False], ids=["early", "no-early-stop"])
def test_plain_sweep_keeps_its_columns_and_meta(brute_rows, tmp_path, fmu_dir, early):
    """Without refine a sweep writes what it always wrote: no new column, no new key, every cell run
    (with early decisions, the default, only their two columns: decided_by and budget)."""
    assert all("cell" not in r and "inferred_from" not in r and r["status"] == "done" for r in brute_rows.values())
    out = tmp_path / "plain"
    api_sweep(out, fmu_dir, None, workers=1, early_stop=early)
    meta = json.loads((out / sweep.SWEEP_META).read_text())
    assert "refine" not in meta and ("early_stop" in meta["stop_rule"]) == early
    header = (out / sweep.SWEEP_CSV).read_text().splitlines()[0]
    assert header == ",".join(["id", "controller.Ts", "controller.lambda"] + list(sweep.RESULT_FIELDS)
                              + (list(sweep.EARLY_FIELDS) if early else []))


def test_interrupted_refined_sweep_resumes_to_the_same_map(refined, tmp_path, fmu_dir, monkeypatch):
    """Ctrl-C (KeyboardInterrupt in the parent) after 20 co-simulated cells; --resume completes it to
    the uninterrupted map, running only cells not yet run."""
    out = tmp_path / "sweep"
    add = sweep.Sweep.add
    seen = []

    def interrupting(self, row):
        add(self, row)
        seen.append(row["id"])
        if len(seen) == 20:
            raise KeyboardInterrupt
    monkeypatch.setattr(sweep.Sweep, "add", interrupting)
    with pytest.raises(KeyboardInterrupt):
        api_sweep(out, fmu_dir)
    monkeypatch.setattr(sweep.Sweep, "add", add)
    partial = sweep.read_rows(out / sweep.SWEEP_CSV)
    assert sorted(partial) == sorted(seen) and all(r["cell"] == "ran" for r in partial.values())
    ran_again = []
    monkeypatch.setattr(sweep.Sweep, "add", lambda self, row: (ran_again.append(row["id"]), add(self, row)))
    api_sweep(out, fmu_dir, resume=True)
    assert not set(ran_again) & set(partial)
    full = sweep.read_rows(refined[0] / sweep.SWEEP_CSV)
    again = sweep.read_rows(out / sweep.SWEEP_CSV)
    assert [(key(again[i]), again[i]["cell"], again[i]["inferred_from"]) for i in range(81)] == \
           [(key(full[i]), full[i]["cell"], full[i]["inferred_from"]) for i in range(81)]
    text = (out / sweep.SWEEP_CSV).read_text()
    api_sweep(out, fmu_dir, resume=True)        # a complete refined sweep resumed: nothing runs, same file
    assert (out / sweep.SWEEP_CSV).read_text() == text
    with pytest.raises(UserError, match="another grid"):
        api_sweep(out, fmu_dir, LEVELS + 1, resume=True)


def test_dask_gives_the_local_refined_map(refined, tmp_path, fmu_dir, monkeypatch):
    distributed = pytest.importorskip("distributed")
    monkeypatch.setenv("SCARA_COSIM_CACHE", str(tmp_path / "worker-cache"))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        table = api_sweep(tmp_path / "sweep", fmu_dir, workers=0, scheduler=cluster.scheduler_address)
    local = sweep.read_rows(refined[0] / sweep.SWEEP_CSV)
    assert [(key(r), r["cell"], r["inferred_from"] or None) for r in table] == \
           [(key(local[i]), local[i]["cell"], local[i]["inferred_from"]) for i in range(81)]


def test_map_agreement_over_co_simulated_and_all_cells(refined):
    out, table = refined
    both = map_agreement.agreement_both(out)
    ran = [r for r in table if r["cell"] == "ran" and r["status"] == "done"]
    assert both["cosimulated"]["cells"] == len(ran) and both["all"]["cells"] == 81
    assert both["cosimulated"] == map_agreement.agreement(out)
    inferred_agree = both["all"]["agree"] - both["cosimulated"]["agree"]
    assert 0 <= inferred_agree <= 81 - len(ran)
    assert math.isclose(both["all"]["fraction"], both["all"]["agree"] / 81)


def test_map_draws_inferred_cells_lighter_and_marks_co_simulated_ones(refined, tmp_path):
    import matplotlib.image as mpimg
    out, _ = refined

    def colours(path: Path) -> Dict[str, int]:
        img = mpimg.imread(str(path))[:, :, :3]
        return {c: int(np.all(np.abs(img - np.array([int(c[k:k + 2], 16) for k in (1, 3, 5)]) / 255) < 0.01,
                              axis=2).sum()) for c in sweep_map.COLORS[:3] + sweep_map.LIGHT[:3]}
    plain = colours(sweep_map.plot_map(out))
    assert plain[sweep_map.LIGHT[0]] > 1000 and plain[sweep_map.LIGHT[2]] > 1000      # inferred: lighter
    assert plain[sweep_map.COLORS[0]] > 1000 and plain[sweep_map.COLORS[2]] > 1000    # co-simulated: full
    dotted = colours(sweep_map.plot_map(out, show_cosimulated=True))
    assert dotted[sweep_map.COLORS[0]] < plain[sweep_map.COLORS[0]]        # dots cover co-simulated cells...
    assert dotted[sweep_map.LIGHT[0]] >= plain[sweep_map.LIGHT[0]] - 50    # ...not the inferred ones


@pytest.mark.parametrize("grids, levels, message", [
    (GRID, "0", "--refine 0: LEVELS must be an integer from 1 to 16"),
    (GRID[:1], "2", "--refine needs a grid of two axes (two --grid), not 1"),
])
def test_bad_refine_is_one_line_exit_2_nothing_written(tmp_path, fmu_dir, capsys, grids, levels, message):
    out = tmp_path / "sweep"
    args = ["sweep", *sum((["--grid", g] for g in grids), []), "--out", str(out), "--fmus", str(fmu_dir),
            "--quiet", "--refine", levels]
    code = cli.main(args)
    err = capsys.readouterr().err
    assert code == 2 and err.strip() == f"scara-cosim sweep: error: {message}" and len(err.splitlines()) == 1
    assert not out.exists()
