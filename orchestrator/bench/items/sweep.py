"""Item 6, sweep throughput (cells/s): 1 against 2 workers, instance reuse against re-instantiation;
and the big map (``scara-cosim sweep --grid controller.Ts=0.005:0.2:40 --grid controller.lambda=1:60:40
--log controller.Ts --setup thesis``, 1,600 cells) with 2 workers and with 1, as the CLI runs it."""
from __future__ import annotations

import json
import os
import resource
import tempfile
import time
from pathlib import Path
from typing import Any, Dict, List

from scara_cosim.bench.common import TITLES, Config, alternate, default_scenario, median, stats, table


def item_sweep(cfg: Config) -> Dict[str, Any]:
    from scara_cosim.studies import grid, sweep

    stop = cfg.pick(4.0, 0.5)
    repeats = cfg.pick(5, 1)
    grids = cfg.pick(["controller.lambda=3:7:4", "controller.alpha=0.3:0.7:4"],
                     ["controller.lambda=3:7:2", "controller.alpha=0.3:0.7:2"])
    sc = default_scenario([f"experiment.stop_time={stop!r}"])
    base = json.loads(json.dumps(sc.as_dict()))
    cells = grid.make_cells([grid.parse_grid(g) for g in grids])
    paths = cfg.paths
    fmus = (str(paths["ScaraPlant"]), str(paths["DsmcController"]))
    statuses: Dict[str, set] = {}

    def config(workers: int, reuse: bool):
        key = f"{workers} worker{'s' if workers > 1 else ''}, {'reuse' if reuse else 're-instantiate'}"

        def go():
            rows: List[Dict[str, Any]] = []
            t0 = time.perf_counter()
            sweep.run_local(base, cells, fmus, workers, rows.append, reuse=reuse)
            wall = time.perf_counter() - t0
            statuses.setdefault(key, set()).update(r["status"] for r in rows)
            if len(rows) != len(cells):
                raise RuntimeError(f"sweep {key}: {len(rows)} rows for {len(cells)} cells")
            return wall
        return key, go

    contenders = dict(config(w, r) for w, r in ((1, True), (2, True), (1, False), (2, False)))
    times = alternate(contenders, repeats)
    big = big_map(cfg, fmus)
    med = {k: median(v) for k, v in times.items()}
    cps = {k: len(cells) / v for k, v in med.items()}
    k1r, k2r, k1n, k2n = list(contenders)
    par = cps[k2r] / cps[k1r]
    reuse1 = cps[k1r] / cps[k1n]
    reuse2 = cps[k2r] / cps[k2n]
    rows = [[k, med[k], min(times[k]), max(times[k]), cps[k], cps[k] / cps[k1r]] for k in contenders]
    all_done = all(s == {"done"} for s in statuses.values())
    b2, b1 = big["runs"]["2 workers"], big["runs"]["1 worker"]
    par_big = b1["wall_s"] / b2["wall_s"]
    big_rows = [[k, r["wall_s"], r["cpu_s"], r["cells"] / r["wall_s"], b1["wall_s"] / r["wall_s"],
                 r["loadavg_before"]] for k, r in big["runs"].items()]
    fixed = big["fixed_stop"]       # the same map with --no-adaptive-stop (2 workers): not a speed-up
    big_rows.append(["2 workers, --no-adaptive-stop", fixed["wall_s"], fixed["cpu_s"],
                     fixed["cells"] / fixed["wall_s"], None, fixed["loadavg_before"]])
    return {
        "item": "sweep", "title": TITLES["sweep"],
        "headline": {"label": "big map: 2 workers / 1, wall (2 workers)",
                     "value": f"x{par_big:.2f}, {b2['wall_s']:.1f} s; small grid x{par:.2f}",
                     "target": ">= 1.8 (quiet machine), <= 13 s",
                     "met": (par_big >= 1.8 and b2["wall_s"] <= 13.0) if not cfg.quick else None},
        "data": {"cells": len(cells), "stop_time": stop, "grid": grids, "repeats": repeats,
                 "times": {k: stats(v) for k, v in times.items()}, "cells_per_s": cps,
                 "speedup_2_workers": par, "reuse_gain_1": reuse1, "reuse_gain_2": reuse2,
                 "all_done": all_done, "nproc": os.cpu_count(),
                 "big_map": big, "big_map_speedup_2_workers": par_big, "big_map_wall_s": b2["wall_s"],
                 "big_map_no_adaptive_stop_wall_s": fixed["wall_s"]},
        "tables": [table(f"{len(cells)} cells ({' x '.join(grids)}), {stop:g} s each, sweep.run_local "
                          f"(process pool start included); {repeats} repeats, alternating, after a warm-up round",
                          ["configuration", "median s", "min s", "max s", "cells/s", "/ 1 worker reuse"], rows),
                   table(f"the big map: {big['command']} ({big['cells']} cells, {big['outcomes']}); "
                         f"one run each, studies.sweep.sweep as the CLI calls it, into a temporary folder "
                         f"(adaptive stop time, the default; the last row with --no-adaptive-stop: every cell "
                         f"at the scenario's stop time, as when the 13 s target was set)",
                         ["workers", "wall s", "CPU s (all processes)", "cells/s", "speed-up", "load before"],
                         big_rows)],
        "notes": [f"every cell {'done' if all_done else 'NOT all done: ' + repr(statuses)}; "
                  f"this machine has {os.cpu_count()} cores.",
                  f"the small grid's {len(cells)} cells take {1e3 * med[k1r] / len(cells):.0f} ms each (pool "
                  f"start included), so its 2-worker figure is mostly the pool's start-up (fork, a Master per "
                  f"worker); the big map is the realistic case. Other users of the machine show in the load "
                  f"average before each run: the speed-up needs two free cores.",
                  f"the big map with --no-adaptive-stop (every cell at the scenario's stop time, the setting "
                  f"the 13 s target was set for): {fixed['wall_s']:.1f} s wall, {fixed['cpu_s']:.1f} s CPU with "
                  f"2 workers ({fixed['outcomes']}); with the adaptive stop (the default, the headline) "
                  f"{b2['wall_s']:.1f} s wall, {b2['cpu_s']:.1f} s CPU."],
    }


BIG_GRID = ("controller.Ts=0.005:0.2:40", "controller.lambda=1:60:40")
QUICK_GRID = ("controller.Ts=0.02:0.2:4", "controller.lambda=1:60:4")


def big_map(cfg: Config, fmus) -> Dict[str, Any]:
    """The big map (quick: a 4 x 4 corner of it) with 2 workers and then 1, then with 2 workers and
    ``--no-adaptive-stop`` (``fixed_stop``): wall and CPU of each."""
    from scara_cosim.studies import grid, sweep

    grids = cfg.pick(BIG_GRID, QUICK_GRID)
    logs = ["controller.Ts"]
    axes, base = grid.plan(list(grids), logs, None, [], "thesis", 0)
    command = ("scara-cosim sweep " + " ".join(f"--grid {g}" for g in grids)
               + " --log controller.Ts --setup thesis")
    runs: Dict[str, Dict[str, Any]] = {}
    outcomes: Dict[str, int] = {}
    fixed: Dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="scara-bench-bigmap-") as tmp:
        for workers, adaptive in ((2, True), (1, True), (2, False)):
            key = f"{workers} worker{'s' if workers > 1 else ''}" + ("" if adaptive else ", fixed stop")
            load = os.getloadavg()[0]
            c0 = _cpu()
            t0 = time.perf_counter()
            sw = sweep.sweep(Path(tmp) / key.replace(" ", "-").replace(",", ""), axes, base, "thesis", fmus,
                             workers=workers, progress=False, adaptive_stop=adaptive)
            wall = time.perf_counter() - t0
            counts = sw.counts()
            if len(sw.done) != len(grid.make_cells(axes)) or "failed" in counts:
                raise RuntimeError(f"big map with {key}: {counts}")
            run = {"wall_s": wall, "cpu_s": _cpu() - c0, "cells": len(sw.done), "loadavg_before": load}
            if adaptive:
                outcomes = counts
                runs[key] = run
            else:
                fixed = dict(run, outcomes=", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    return {"command": command, "grids": list(grids), "cells": runs["1 worker"]["cells"], "runs": runs,
            "outcomes": ", ".join(f"{v} {k}" for k, v in sorted(outcomes.items())),
            "fixed_stop": dict(fixed, command=command + " --no-adaptive-stop")}


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the pool's workers)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime
