"""Smoke test of ``scara-cosim bench --quick --json`` (orchestrator/bench/: common, items/, harness, report).

The benchmark is run once, end to end (every item in its own child process, as
the CLI runs it), on FMUs built into a temporary folder.  These tests check that
it runs and that its accuracy figures hold; they never assert on speed (the
ratios are only required to be numbers).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

import orch_helpers
from scara_cosim import cli
from scara_cosim.bench import common, report
from scara_cosim.bench.items import early as early_item
from scara_cosim.cosim import decide

ROOT = orch_helpers.ROOT

ERROR_BOUND = 1e-10        # max joint-angle error [rad] of ours and of the chosen solve_ivp run vs the reference
AGREE = 1e-9               # ours vs libcosim, every column and row


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    fmu_dir = orch_helpers.built_fmus(tmp_path_factory)
    p = subprocess.run([sys.executable, "-m", "scara_cosim.cli", "bench", "--quick", "--json",
                        "--fmus", str(fmu_dir)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    # a progress line per item on stderr, nothing but JSON on stdout
    assert sum("bench: [" in line for line in p.stderr.splitlines()) >= 2 * len(common.ITEMS)
    return json.loads(p.stdout)


def _item(result, name):
    (it,) = [i for i in result["items"] if i["item"] == name]
    assert not it.get("error"), it.get("error")
    return it


def _number(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def test_every_item_ran_and_machine_recorded(result):
    assert [i["item"] for i in result["items"]] == list(common.ITEMS)
    assert result["quick"] is True
    m = result["machine"]
    assert m["nproc"] >= 1 and m["python"] and len(m["loadavg_start"]) == 3
    for it in result["items"]:
        assert not it.get("error"), (it["item"], it.get("error"))
        assert it["headline"]["target"] is not None


def test_overhead_same_work_both_ways(result):
    d = _item(result, "overhead")["data"]
    assert d["deriv_evals_agree"], d["deriv_evals"]        # the FMU and the direct loop integrate alike
    assert _number(_item(result, "overhead")["headline"]["value"])
    assert 0 < d["inside_fmu_share"] <= 1
    assert set(d["profile_cosim"]["parts"])                 # the breakdown was produced


def test_floor_item_reports_the_floor_and_the_ratio(result):
    it = _item(result, "floor")
    d = it["data"]
    calls = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")
    assert set(d["floor_us"]) == set(calls) and all(_number(d["floor_us"][c]) for c in calls)
    assert set(d["pythonfmu_default_us"]) == set(calls)
    assert d["floor_per_call_us"] == pytest.approx(sum(d["floor_us"].values()) / 3)
    # the headline is the overhead per sample in units of six calls at the floor, from the same run
    assert d["overhead_us_per_sample"] == pytest.approx(d["cosim_us_per_sample"] - d["direct_us_per_sample"])
    assert it["headline"]["value"] == pytest.approx(d["overhead_us_per_sample"] / (6 * d["floor_per_call_us"]))
    assert it["headline"]["target"] == "<= 1.5"
    assert sorted(d["our_calls_us"]) == sorted(f"{who} {c}" for who in ("plant", "controller") for c in calls)
    assert set(d["per_value_us"]) == {"1", "2", "4", "8", "11"}


def test_foreign_item_times_the_three_loops_side_by_side(result):
    it = next(i for i in result["items"] if i["item"] == "foreign")
    if it.get("skipped"):
        pytest.skip(it["skipped"])
    assert not it.get("error"), it.get("error")
    d = it["data"]
    ours, foreign, by_path = "ours", "foreign (native C PD)", "ours by path (DsmcController.fmu)"
    assert set(d["us_per_sample"]) == {ours, foreign, by_path}
    assert all(_number(v) for v in d["us_per_sample"].values())
    # the headline is the foreign loop's time per controller sample over ours, from the same rounds
    assert it["headline"]["target"] == "<= 1.15"
    assert it["headline"]["value"] == pytest.approx(d["us_per_sample"][foreign] / d["us_per_sample"][ours])
    assert d["ratio_by_path_ours"] == pytest.approx(d["us_per_sample"][by_path] / d["us_per_sample"][ours])
    assert d["times"][ours]["n"] == d["times"][foreign]["n"] == d["times"]["floor"]["n"] == d["repeats"]
    # our controller by path is ours: recognised, and its rows are ours bit for bit
    assert d["by_path_recognised"] and d["by_path_identical"]
    assert set(d["outcomes"].values()) == {"converged"}
    # one master, one schedule: every loop makes the same FMI calls, kind by kind (6 per sample, and the
    # final point's)
    calls = d["fmu_calls"]
    assert calls[foreign] == calls[ours] == calls[by_path]
    assert sum(calls[ours].values()) == 6 * d["samples"] + 3
    assert set(d["floor_us"]) == {"fmi2SetReal", "fmi2DoStep", "fmi2GetReal"}
    assert d["floor_per_call_us"] == pytest.approx(sum(d["floor_us"].values()) / 3)
    for k, v in d["loop_over_floor"].items():
        assert v == pytest.approx(d["us_per_sample"][k] / (d["calls_per_sample"][k] * d["floor_per_call_us"]))


def test_sweep_item_runs_the_big_map_with_one_and_two_workers(result):
    d = _item(result, "sweep")["data"]
    big = d["big_map"]
    assert set(big["runs"]) == {"1 worker", "2 workers"}
    assert big["command"].startswith("scara-cosim sweep --grid controller.Ts=")
    for r in big["runs"].values():
        assert r["cells"] == big["cells"] > 0 and _number(r["wall_s"])
    assert d["big_map_speedup_2_workers"] == pytest.approx(big["runs"]["1 worker"]["wall_s"]
                                                           / big["runs"]["2 workers"]["wall_s"])
    # the same map with --no-adaptive-stop, 2 workers: its own row, every cell at the scenario's stop time
    fixed = big["fixed_stop"]
    assert fixed["command"] == big["command"] + " --no-adaptive-stop"
    assert fixed["cells"] == big["cells"] and _number(fixed["wall_s"]) and _number(fixed["cpu_s"])
    assert d["big_map_no_adaptive_stop_wall_s"] == fixed["wall_s"]
    assert any(r[0] == "2 workers, --no-adaptive-stop" for t in _item(result, "sweep")["tables"] for r in t["rows"])


def test_solve_ivp_accuracy(result):
    it = _item(result, "solve_ivp")
    d = it["data"]
    assert d["ours_error"] < ERROR_BOUND
    assert d["reference"]["self_error"] < 1e-12
    assert d["best"] is not None and _number(it["headline"]["value"])
    assert d["best_error"] <= d["ours_error"] < ERROR_BOUND  # compared at equal (or better) accuracy
    for s in d["scan"]:
        assert s["as_accurate"] == (s["error"] <= d["ours_error"])


def test_libcosim_same_trajectory(result):
    it = next(i for i in result["items"] if i["item"] == "libcosim")
    if it.get("skipped"):
        pytest.skip(it["skipped"])
    d = it["data"]
    assert d["agree"] and max(d["max_abs_diff"].values()) <= AGREE
    assert _number(it["headline"]["value"])


def test_growth_runs_complete_and_stream(result):
    d = _item(result, "growth")["data"]
    for r in d["runs"]:
        assert r["rows"] == r["samples"] + 1
        assert r["peak_rss_mb"] > 0 and r["csv_mb"] > 0
        assert _number(r["us_per_sample"])


def test_sweep_every_cell_done(result):
    d = _item(result, "sweep")["data"]
    assert d["all_done"] and d["cells"] >= 4
    assert all(_number(v) for v in d["cells_per_s"].values())


def test_refine_item_compares_the_refined_map_with_brute_force(result):
    d = _item(result, "refine")["data"]
    assert list(d["setups"]) == ["thesis"]              # --quick: one setup, a 12 x 12 map
    for c in d["setups"].values():
        assert 0 < c["ran"] <= c["cells"] == d["n"] ** 2
        assert c["disagree"] == len(c["disagreeing"]) and c["disagree_fraction"] == c["disagree"] / c["cells"]
        assert 0 <= c["agreement_cosimulated"] <= 1 and 0 <= c["agreement_all"] <= 1
    assert [g["n"] for g in d["growth"]] == [8, 16] and all(0 < g["ran"] <= g["cells"] for g in d["growth"])


def test_early_item_runs_each_map_both_ways_and_compares_every_cell(result):
    it = _item(result, "early")
    d = it["data"]
    for key, n in (("brute", 6), ("refined", 12)):        # --quick: a 6 x 6 map, a 12 x 12 map refined
        p = d[key]
        a = p["agreement"]
        assert a["cells"] == n * n == p["early"]["cells"] == p["full"]["cells"]
        assert a["agree"] == a["cells"] - len(a["disagreeing"]) and a["fraction"] == a["agree"] / a["cells"]
        # every co-simulated early cell says what ended it; a cell never ends after its budget
        assert sum(p["decided_by"].values()) == p["early"]["ran"]
        assert set(p["decided_by"]) <= {"tail", "bound", *decide.REASONS}
        assert _number(p["early"]["cells_per_s"]) and _number(p["full"]["cells_per_s"])
    assert d["brute"]["early"]["ran"] == d["brute"]["full"]["ran"] == 36       # brute force: every cell both ways
    assert d["worst_agreement"] == min(d["brute"]["agreement"]["fraction"], d["refined"]["agreement"]["fraction"])
    assert it["headline"]["met"] is None                  # --quick: no verdict on the targets


def test_early_agreement_lists_every_disagreeing_cell():
    full = {i: {"status": "done", "outcome": o, "controller.Ts": 0.01 * (i + 1), "controller.lambda": 5.0}
            for i, o in enumerate(["converged", "chattering", "diverged", "converged"])}
    early = {i: dict(r) for i, r in full.items()}
    early[1].update(outcome="converged", decided_by="smooth", stop_time=1.5, budget=20.0)
    early[3].update(status="failed", outcome="")
    a = early_item.agreement(early, full)
    assert (a["cells"], a["agree"], a["fraction"]) == (4, 2, 0.5)
    assert [(m["id"], m["full"], m["early"], m["decided_by"]) for m in a["disagreeing"]] == [
        (1, "chattering", "converged", "smooth"), (3, "converged", "failed", None)]
    assert early_item.agreement(full, full)["disagreeing"] == []


def test_startup_timed(result):
    d = _item(result, "startup")["data"]
    assert all(_number(t["median"]) for t in d["times"].values())
    assert d["imports_help"]["top"]


def test_markdown_block_replaced_in_place(result, tmp_path):
    doc = tmp_path / "benchmarks.md"
    doc.write_text("# Benchmarks\n\nhand-written intro\n\n" + report.MARK_BEGIN + "\nold\n" + report.MARK_END
                   + "\n\nhand-written analysis\n")
    report.write_markdown(result, doc)
    text = doc.read_text()
    assert "hand-written intro" in text and "hand-written analysis" in text and "\nold\n" not in text
    assert text.count(report.MARK_BEGIN) == 1 and text.count(report.MARK_END) == 1
    assert "| 1 | " in text and "nproc" in text
    report.write_markdown(result, doc)                      # idempotent
    assert doc.read_text() == text


def test_text_table_lists_every_item(result):
    out = report.format_text(result)
    for i in range(1, len(common.ITEMS) + 1):
        assert f"\n{i}  " in out


def test_unknown_item_is_bad_input(capsys):
    from scara_cosim.cli import bench
    assert bench.ITEMS == common.ITEMS                 # the CLI's help lists the items without importing the items
    assert cli.main(["bench", "--only", "overhead,nope"]) == 2
    assert "nope" in capsys.readouterr().err
