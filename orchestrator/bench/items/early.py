"""Item `early`: maps at the speed of their decisions (``sweep`` with early decisions against ``--no-early-stop``).

Side by side in one run, each map swept twice into temporary folders, with early decisions (the CLI's
default: a cell ends once its outcome is decided, cosim/decide.py) and without (every cell to its stop
time), the order alternating from map to map:

* the brute-force 40 x 40 thesis map (``sweep --grid controller.Ts=0.005:0.2:40 --grid
  controller.lambda=1:60:40 --log controller.Ts --setup thesis``, 2 workers);
* the refined 160 x 160 thesis map (the same ranges at 160 points, ``--refine 5``), whose every cell,
  inferred ones too, is compared.

For each: wall time, the workers' CPU time per co-simulated cell (time.process_time in each cell: the
figure other users of the machine disturb least), cells per second, and the agreement of the two maps
cell by cell, every disagreeing cell listed.  Headline: the 40 x 40 map's wall time and cells per second
with early decisions over without; target <= 13 s, the refined map <= 30 s, agreement >= 99.9 %.

The agreement of any map, cell by cell, with its report: ``sweep ... --compare-full``
(studies/early_compare.py).
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any, Dict, Optional, Sequence, Tuple

from scara_cosim.bench.common import TITLES, Config, table

TS_RANGE, LAMBDA_RANGE = (0.005, 0.2), (1.0, 60.0)
QUICK_SETS = ["experiment.stop_time=2"]
AGREEMENT_TARGET = 0.999
AXES = ("controller.Ts", "controller.lambda")


def grids(n: int) -> Tuple[str, str]:
    """The map's two --grid texts at n x n."""
    return (f"controller.Ts={TS_RANGE[0]}:{TS_RANGE[1]}:{n}", f"controller.lambda={LAMBDA_RANGE[0]:g}:"
            f"{LAMBDA_RANGE[1]:g}:{n}")


def command(n: int, setup: str, refine: Optional[int]) -> str:
    return ("scara-cosim sweep " + " ".join(f"--grid {g}" for g in grids(n)) + f" --log controller.Ts --setup {setup}"
            + (f" --refine {refine}" if refine is not None else ""))


def sweep_map(folder: Path, n: int, setup: str, fmus: Tuple[str, str], early: bool, refine: Optional[int] = None,
              sets: Sequence[str] = (), workers: int = 2, resume: bool = False) -> Dict[str, Any]:
    """One map into ``folder`` as the CLI sweeps it (early decisions or not): wall [s], the workers' CPU [s],
    the load average before, the rows by id."""
    from scara_cosim.studies import grid, sweep
    axes, base = grid.plan(list(grids(n)), ["controller.Ts"], None, list(sets), setup, 0)
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    sw = sweep.sweep(folder, axes, base, setup, fmus, workers=workers, progress=False, refine=refine,
                     early_stop=early, resume=resume)
    wall = time.perf_counter() - t0
    rows = sw.done
    ran = [r for r in rows.values() if r.get("status") != "inferred"]
    return {"wall_s": wall, "cpu_s": sum(r.get("cpu_s", 0.0) for r in ran), "cells": len(rows), "ran": len(ran),
            "loadavg_before": load, "rows": rows, "counts": sw.counts()}


def agreement(early: Dict[int, Dict[str, Any]], full: Dict[int, Dict[str, Any]]) -> Dict[str, Any]:
    """Cell by cell: how many outcomes agree, and every cell that does not (studies/early_compare.py)."""
    from scara_cosim.studies import early_compare
    return early_compare.compare(early, full, AXES)


def decided_by(rows: Dict[int, Dict[str, Any]]) -> Dict[str, int]:
    out: Dict[str, int] = {}
    for r in rows.values():
        if r.get("status") == "done":
            k = str(r.get("decided_by") or "")
            out[k] = out.get(k, 0) + 1
    return dict(sorted(out.items()))


def pair(tmp: Path, name: str, n: int, setup: str, fmus: Tuple[str, str], refine: Optional[int], early_first: bool,
         sets: Sequence[str]) -> Dict[str, Any]:
    """The map both ways (the order given), their figures and agreement."""
    runs: Dict[str, Dict[str, Any]] = {}
    for early in ((True, False) if early_first else (False, True)):
        key = "early" if early else "full"
        runs[key] = sweep_map(tmp / f"{name}-{key}", n, setup, fmus, early, refine, sets)
    agree = agreement(runs["early"]["rows"], runs["full"]["rows"])
    out: Dict[str, Any] = {"command": command(n, setup, refine), "n": n, "setup": setup, "refine": refine,
                           "agreement": agree, "decided_by": decided_by(runs["early"]["rows"]),
                           "order": "early first" if early_first else "full first"}
    for key, r in runs.items():
        out[key] = {k: v for k, v in r.items() if k != "rows"}
        out[key]["cells_per_s"] = r["ran"] / r["wall_s"]
        out[key]["cpu_ms_per_cell"] = 1e3 * r["cpu_s"] / max(r["ran"], 1)
    return out


def item_early(cfg: Config) -> Dict[str, Any]:
    paths = cfg.paths
    fmus = (str(paths["ScaraPlant"]), str(paths["DsmcController"]))
    sets = cfg.pick([], QUICK_SETS)
    n40, (n_ref, levels) = cfg.pick((40, (160, 5)), (6, (12, 2)))
    with tempfile.TemporaryDirectory(prefix="scara-bench-early-") as tmpname:
        tmp = Path(tmpname)
        big = pair(tmp, "brute", n40, "thesis", fmus, None, True, sets)
        ref = pair(tmp, "refined", n_ref, "thesis", fmus, levels, False, sets)
    e, f = big["early"], big["full"]
    speed = e["cells_per_s"] / f["cells_per_s"]
    worst = min(big["agreement"]["fraction"], ref["agreement"]["fraction"])
    met = e["wall_s"] <= 13.0 and ref["early"]["wall_s"] <= 30.0 and worst >= AGREEMENT_TARGET
    rows = []
    for label, p in ((f"{n40} x {n40} brute force", big), (f"{n_ref} x {n_ref} refined ({levels})", ref)):
        for key in ("early", "full"):
            r = p[key]
            rows.append([label, "early decisions" if key == "early" else "--no-early-stop", r["ran"], r["wall_s"],
                         r["cells_per_s"], r["cpu_s"], r["cpu_ms_per_cell"], r["loadavg_before"]])
    ratio_rows = [[label, p["early"]["cells_per_s"] / p["full"]["cells_per_s"],
                   p["full"]["cpu_s"] / max(p["early"]["cpu_s"], 1e-9), p["agreement"]["agree"],
                   p["agreement"]["cells"],
                   100 * p["agreement"]["fraction"], ", ".join(f"{k} {v}" for k, v in p["decided_by"].items())]
                  for label, p in ((f"{n40} x {n40}", big), (f"{n_ref} x {n_ref} refined", ref))]
    miss_rows = [[label, d["id"], d["controller.Ts"], d["controller.lambda"], d["full"], d["early"], d["decided_by"],
                  d["stop_time"], d["budget"], d.get("cell")]
                 for label, p in ((f"{n40} x {n40}", big), (f"{n_ref} x {n_ref} refined", ref))
                 for d in p["agreement"]["disagreeing"]]
    return {
        "item": "early", "title": TITLES["early"],
        "headline": {"label": f"{n40}x{n40} wall with early decisions, cells/s early / full; refined {n_ref}x{n_ref} "
                              f"wall; agreement (worst)",
                     "value": f"{e['wall_s']:.1f} s, x{speed:.2f}; {ref['early']['wall_s']:.1f} s; "
                              f"{100 * worst:.3f} %",
                     "target": "<= 13 s; <= 30 s; >= 99.9 %", "met": met if not cfg.quick else None},
        "data": {"brute": big, "refined": ref, "speedup_cells_per_s": speed, "worst_agreement": worst,
                 "nproc": os.cpu_count()},
        "tables": [table("each map with early decisions (the default) and with --no-early-stop, side by side "
                         "(studies.sweep.sweep as the CLI calls it, 2 workers, into temporary folders); CPU = the "
                         "workers' time.process_time summed over the co-simulated cells",
                         ["map", "cells end", "cells run", "wall s", "cells/s", "CPU s", "CPU ms/cell",
                          "load before"], rows),
                   table("early / full: cells per second (wall) and CPU; agreement cell by cell (a refined map's "
                         "inferred cells too); what ended the early cells",
                         ["map", "cells/s x", "CPU x", "agree", "cells", "% agree", "decided by"], ratio_rows),
                   table("every cell whose early outcome differs from the full-length one",
                         ["map", "id", "Ts", "lambda", "full", "early", "decided by", "stopped at s", "budget s",
                          "cell"], miss_rows)],
        "notes": [f"commands: {big['command']} and {ref['command']}, each with and without --no-early-stop; "
                  f"order: the brute-force map {big['order']}, the refined one {ref['order']}.",
                  "wall times need two free cores; the load average before each run says whether it had them. "
                  "CPU per cell is the steadier figure on a shared machine."],
    }
