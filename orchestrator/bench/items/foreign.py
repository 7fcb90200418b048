"""Item `foreign`: a loop with another tool's controller runs at the speed of ours.

One master serves every loop, so the loop with another tool's controller must cost no more per
controller sample than our own.  Side by side in this process, alternating round by round, each
contender an engine session of its own (instances reused, no result folder), the default scenario
(thesis-fig13) is run:

* ours: our plant and our controller (DsmcController), as ``scara-cosim run`` runs it;
* foreign: our plant and a native C PD controller (bench/native_pd.py, compiled at bench time with
  gcc; no Python in it), given by path like any other tool's FMU;
* ours by path: our DsmcController.fmu given by path, recognised as ours from its model description
  (its rows checked to be ours bit for bit before anything is timed).

With them, the floor of one FMI call (floor.py's trivial pythonfmu FMU, each call timed alone).
Headline: wall time per controller sample, foreign / ours (target <= 1.15).  Also each loop in units
of its calls at the floor: us per sample / (FMI calls per sample x floor per call).
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any, Dict, List

from scara_cosim.bench.common import TITLES, Config, alternate, median, n_samples, session, stats, table

TARGET = 1.15
OURS, FOREIGN, BY_PATH = "ours", "foreign (native C PD)", "ours by path (DsmcController.fmu)"


def _skipped(why: str) -> Dict[str, Any]:
    return {"item": "foreign", "title": TITLES["foreign"], "skipped": why,
            "headline": {"label": "foreign / ours per sample", "value": None, "target": f"<= {TARGET}",
                         "met": None},
            "tables": [], "notes": [f"skipped: {why}"], "data": {}}


def item_foreign(cfg: Config) -> Dict[str, Any]:
    import numpy as np
    import pythonfmu  # noqa: F401  (the installed one before any FMU is loaded: see fmu_files.open_fmu)

    from scara_cosim.bench import native_pd
    from scara_cosim.bench.items.floor import Probe, build_probe
    from scara_cosim.bench.items.overhead import fmu_call_split
    from scara_cosim.cosim import runner
    from scara_cosim.cosim.columns import ColumnStore
    from scara_cosim.system import scenario
    from scara_cosim.system.arm import COLUMNS

    why = native_pd.why_not()
    if why:
        return _skipped(why)
    stop = cfg.pick(20.0, 2.0)
    repeats = cfg.pick(7, 2)
    n_calls = cfg.pick(20000, 2000)
    sets = [f"experiment.stop_time={stop!r}"]
    with tempfile.TemporaryDirectory(prefix="scara-bench-foreign-") as tmpname:
        tmp = Path(tmpname)
        pd = native_pd.build(tmp / "pd")
        scs = {OURS: scenario.load(None, sets),
               FOREIGN: scenario.load(None, sets + ['controller.sample_period_parameter="Ts"'], controller_fmu=pd),
               BY_PATH: scenario.load(None, sets, controller_fmu=cfg.paths["DsmcController"])}
        n = n_samples(scs[OURS])
        sessions = {k: session(cfg) for k in scs}
        probe = Probe(build_probe(tmp / "floor", "overridden"), tmp / "floor-x")
        try:
            # before anything is timed: our controller by path is ours (its rows ours, bit for bit), and the
            # foreign loop runs to the end
            tables, summaries, systems = {}, {}, {}
            for k in (OURS, BY_PATH, FOREIGN):
                system = systems[k] = sessions[k].prepare(scs[k])
                store = ColumnStore(("time",) + tuple(c.name for c in system.columns), runner.rows(system))
                summaries[k] = sessions[k].simulate(scs[k], None, store=store)
                if not summaries[k]["complete"]:
                    raise RuntimeError(f"{k}: the run did not complete: {summaries[k]['message']}")
                tables[k] = np.array(store.table())
            identical = (tables[BY_PATH].shape == tables[OURS].shape
                         and bool(np.array_equal(tables[BY_PATH], tables[OURS])))
            recognised = systems[BY_PATH].record == "arm" and all(c.ours for c in systems[BY_PATH].components)
            if tables[OURS].shape[1] != len(COLUMNS):
                raise RuntimeError("our arm's rows do not have the columns of system.arm.COLUMNS")

            floor_runs: List[Dict[str, float]] = []

            def floor_round() -> float:
                t0 = time.perf_counter()
                floor_runs.append(probe.calls(n_calls))
                return time.perf_counter() - t0

            def run(k: str):
                def go() -> float:
                    t0 = time.perf_counter()
                    s = sessions[k].simulate(scs[k], None)
                    wall = time.perf_counter() - t0
                    if not (s["complete"] and s["stop_reason"] == "completed"):
                        raise RuntimeError(f"{k}: the run did not complete: {s['message']}")
                    return wall
                return go

            times = alternate({OURS: run(OURS), FOREIGN: run(FOREIGN), BY_PATH: run(BY_PATH),
                               "floor": floor_round}, repeats)
            split = {k: fmu_call_split(sessions[k], scs[k]) for k in scs}     # untimed, instrumented runs
        finally:
            probe.close()
            for s in sessions.values():
                s.close()
    kept = floor_runs[-repeats:]                # the warm-up round's floor figures dropped like its times
    floor = {c: median([r[c] for r in kept]) for c in kept[0]}
    floor_call = sum(floor.values()) / len(floor)
    per = {k: median(times[k]) / n for k in scs}
    calls = {k: sum(split[k][1].values()) / n for k in scs}
    inside = {k: sum(split[k][0].values()) / n for k in scs}
    outside = {k: split[k][2] / n - inside[k] for k in scs}
    over_floor = {k: per[k] / (calls[k] * floor_call) for k in scs}
    head = per[FOREIGN] / per[OURS]
    rows = [[k, 1e6 * per[k], 1e6 * min(times[k]) / n, 1e6 * max(times[k]) / n, per[k] / per[OURS], calls[k],
             over_floor[k], 1e6 * inside[k], 1e6 * outside[k]] for k in scs]
    call_rows = [[k, c, split[k][1][c] / n, 1e6 * v / max(split[k][1][c], 1)]
                 for k in scs for c, v in sorted(split[k][0].items())]
    return {
        "item": "foreign", "title": TITLES["foreign"],
        "headline": {"label": "foreign / ours per sample", "value": head, "target": f"<= {TARGET}",
                     "met": head <= TARGET},
        "data": {"scenario": scs[OURS].name, "stop_time": stop, "samples": n, "repeats": repeats,
                 "n_calls": n_calls, "times": {k: stats(v) for k, v in times.items()},
                 "us_per_sample": {k: 1e6 * v for k, v in per.items()},
                 "ratio_foreign_ours": head, "ratio_by_path_ours": per[BY_PATH] / per[OURS],
                 "floor_us": {c: 1e6 * v for c, v in floor.items()}, "floor_per_call_us": 1e6 * floor_call,
                 "calls_per_sample": calls, "loop_over_floor": over_floor,
                 "inside_fmu_us_per_sample": {k: 1e6 * v for k, v in inside.items()},
                 "outside_fmu_us_per_sample": {k: 1e6 * v for k, v in outside.items()},
                 "ratio_outside_fmu_foreign_ours": outside[FOREIGN] / outside[OURS],
                 "by_path_identical": identical, "by_path_recognised": recognised,
                 "outcomes": {k: s.get("outcome") for k, s in summaries.items()},
                 "fmu_calls": {k: split[k][1] for k in scs}},
        "tables": [
            table(f"{scs[OURS].name}, Ts = {scs[OURS].Ts} s, {stop:g} s, {n} controller samples; {repeats} rounds, "
                  f"alternating with the floor ({n_calls} calls of each per round), after a warm-up round",
                  ["loop", "us/sample", "min", "max", "/ ours", "FMI calls/sample", "/ (calls x floor)",
                   "us in FMU calls (timed run)", "us outside them"], rows),
            table("each loop's FMI calls (timers around every call, one untimed run each)",
                  ["loop", "call", "calls/sample", "us per call"], call_rows),
        ],
        "notes": [f"one session per loop, instances reused, no result folder (session.simulate(sc, None)); the "
                  f"foreign controller is a native C PD compiled at bench time (gcc, fmpy's FMI 2.0 headers), "
                  f"given by path with controller.sample_period_parameter = \"Ts\"; its outcome "
                  f"{summaries[FOREIGN].get('outcome')!r}.",
                  f"our DsmcController.fmu given by path: recognised as ours "
                  f"{'yes' if recognised else 'NO'}, its rows "
                  f"{'identical to ours bit for bit' if identical else 'DIFFER from ours'} ({len(tables[OURS])} rows).",
                  f"floor = mean of fmi2SetReal, fmi2DoStep, fmi2GetReal into a trivial pythonfmu FMU "
                  f"({1e6 * floor_call:.2f} us per call); '/ (calls x floor)' = us per sample over its FMI calls "
                  f"per sample at the floor. The plant (ours, pythonfmu) is the same in every loop: the loops "
                  f"differ by the controller's own cost and by the master's work per sample "
                  f"('us outside them', from the instrumented run: foreign / ours = "
                  f"{outside[FOREIGN] / outside[OURS]:.2f})."],
    }
