"""Item 4, cost growth: wall time per sample and peak RSS of runs of growing length, each in a child process.

stop_time 20, 200, 2000 s (Ts = 0.01 s) and 20, 200 s (Ts = 1 ms), results
streamed to a result folder.  The child is ``python -m scara_cosim.bench
--growth-child ...`` (``growth_child``).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Dict, List, Sequence, Tuple

from scara_cosim.bench.common import (
    TITLES,
    Config,
    default_scenario,
    median,
    n_samples,
    say,
    session,
    stats,
    table,
    vm_rss_kb,
)


def growth_child(Ts: float, stop: float, fmu_dir: Path, folder: Path, out: Path) -> None:
    """One run in this (child) process: write wall time, rows and RSS to ``out`` (JSON)."""
    import resource

    from scara_cosim.cosim import runner

    sc = default_scenario([f"controller.Ts={Ts!r}", f"experiment.stop_time={stop!r}"])
    marks: List[Tuple[float, float, float]] = []      # (simulated t, wall, CPU) about 200 times per run

    class _Marks:                                      # stands in for runner's tqdm bar
        n = 0.0

        def update(self, dt):
            self.n += dt
            marks.append((self.n, time.perf_counter(), time.process_time()))

        def close(self):
            pass

    hook = hasattr(runner, "_progress")
    if hook:
        runner._progress = lambda stop, name: _Marks()
    with session(Config(False, fmu_dir)) as master:
        system = master.prepare(sc)
        master._open(system)                           # instantiated before the RSS is read, as the sweep's probe
        rss0 = vm_rss_kb()
        c0, t0 = time.process_time(), time.perf_counter()
        s = master.simulate(system, folder, progress_bar=hook, prepared=True)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    tenths = None
    if len(marks) >= 20:
        # CPU time per sample over the first and over the last tenth of the run
        def rate(a, b):
            return 1e6 * (b[2] - a[2]) / max((b[0] - a[0]) / Ts, 1)
        first = next(m for m in marks if m[0] >= 0.1 * stop)
        last = [m for m in marks if m[0] <= 0.9 * stop][-1]
        tenths = (rate(marks[0], first), rate(last, marks[-1]))
    csv = folder / "result.csv"
    res = {"wall_s": wall, "cpu_s": cpu, "rows": s["rows"], "complete": s["complete"], "samples": n_samples(sc),
           "rss_before_kb": rss0, "maxrss_self_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
           "csv_bytes": csv.stat().st_size if csv.is_file() else 0,
           "deriv_evals": s["plant_derivative_evaluations"], "cpu_us_per_sample_tenths": tenths}
    out.write_text(json.dumps(res))


def _run_growth(Ts: float, stop: float, fmu_dir: Path, tmp: Path) -> Dict[str, Any]:
    import shutil
    folder = tmp / f"run-{Ts:g}-{stop:g}"
    out = tmp / "growth.json"
    out.unlink(missing_ok=True)
    cmd = [sys.executable, "-m", "scara_cosim.bench", "--growth-child", repr(Ts), repr(stop),
           str(fmu_dir), str(folder), str(out)]
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    process_wall = time.perf_counter() - t0
    shutil.rmtree(folder, ignore_errors=True)
    if p.returncode != 0 or not out.is_file():
        raise RuntimeError(f"growth child (Ts {Ts}, stop {stop}) failed with exit code {p.returncode}")
    res = json.loads(out.read_text())
    res.update(process_wall_s=process_wall, maxrss_kb=ru.ru_maxrss)
    return res


def item_growth(cfg: Config) -> Dict[str, Any]:
    runs = cfg.pick([(0.01, 20.0), (0.01, 200.0), (0.01, 2000.0), (0.001, 2.0), (0.001, 20.0), (0.001, 200.0)],
                    [(0.01, 1.0), (0.01, 5.0), (0.001, 0.5), (0.001, 1.0)])
    repeats = cfg.pick(3, 1)
    long_repeats = cfg.pick(2, 1)        # runs of 2e5 samples: two each (about a minute together)
    res: Dict[Tuple[float, float], List[Dict[str, Any]]] = {r: [] for r in runs}
    with tempfile.TemporaryDirectory(prefix="scara-bench-growth-") as tmp:
        for rnd in range(repeats):
            order = runs if rnd % 2 == 0 else list(reversed(runs))
            for Ts, stop in order:
                if rnd >= long_repeats and stop / Ts > 50000:
                    continue
                r = _run_growth(Ts, stop, cfg.fmu_dir, Path(tmp))
                if not r["complete"]:
                    raise RuntimeError(f"growth run Ts {Ts} stop {stop} did not complete")
                res[(Ts, stop)].append(r)
                say(f"  growth: Ts {Ts:g} s, {stop:g} s: {r['wall_s']:.2f} s, "
                     f"peak RSS {r['maxrss_kb'] / 1024:.1f} MB")
    rows, summary = [], []
    for (Ts, stop), rs in res.items():
        walls = [r["wall_s"] for r in rs]
        cpus = [r["cpu_s"] for r in rs]
        w, c = median(walls), median(cpus)
        ns = rs[0]["samples"]
        peak = median([r["maxrss_kb"] for r in rs]) / 1024
        before = median([r["rss_before_kb"] for r in rs]) / 1024
        entry = {"Ts": Ts, "stop_time": stop, "samples": ns, "rows": rs[0]["rows"], "runs": len(rs),
                 "wall_s": stats(walls), "cpu_s": stats(cpus), "us_per_sample": 1e6 * w / ns,
                 "cpu_us_per_sample": 1e6 * c / ns, "peak_rss_mb": peak,
                 "rss_before_run_mb": before, "csv_mb": rs[0]["csv_bytes"] / 2 ** 20,
                 "deriv_evals_per_sample": rs[0]["deriv_evals"] / ns,
                 "process_wall_s": median([r["process_wall_s"] for r in rs])}
        summary.append(entry)
        tn = [r["cpu_us_per_sample_tenths"] for r in rs if r.get("cpu_us_per_sample_tenths")]
        entry["cpu_us_per_sample_first_tenth"] = median([t[0] for t in tn]) if tn else None
        entry["cpu_us_per_sample_last_tenth"] = median([t[1] for t in tn]) if tn else None
        rows.append([f"{Ts:g}", f"{stop:g}", ns, len(rs), w, entry["us_per_sample"], c, entry["cpu_us_per_sample"],
                     entry["cpu_us_per_sample_first_tenth"], entry["cpu_us_per_sample_last_tenth"],
                     entry["deriv_evals_per_sample"], before, peak, peak - before, entry["csv_mb"]])
    verdicts = {}
    for Ts in dict.fromkeys(e["Ts"] for e in summary):
        es = [e for e in summary if e["Ts"] == Ts]
        ns = [e["samples"] for e in es]
        ws = [e["cpu_s"]["median"] for e in es]          # CPU time: what other users of the machine disturb least
        fixed, per = _line_fit(ns, ws)
        resid = [abs(w - (fixed + per * n)) for n, w in zip(ns, ws)]
        verdicts[f"{Ts:g}"] = {
            "fixed_s": fixed, "us_per_sample_fit": 1e6 * per,
            "max_residual_s": max(resid), "max_residual_share": max(r / w for r, w in zip(resid, ws)),
            "cpu_us_per_sample_ratio_longest_shortest": es[-1]["cpu_us_per_sample"] / es[0]["cpu_us_per_sample"],
            "within_fit_10pct": all(r <= max(0.1 * w, 0.05) for r, w in zip(resid, ws)),
            "us_per_sample_ratio_longest_shortest": es[-1]["us_per_sample"] / es[0]["us_per_sample"],
            "peak_rss_growth_mb": es[-1]["peak_rss_mb"] - es[0]["peak_rss_mb"],
            "samples": (es[0]["samples"], es[-1]["samples"])}
    for v in verdicts.values():
        v["linear"] = v["cpu_us_per_sample_ratio_longest_shortest"] <= 1.10
    lin = all(v["linear"] for v in verdicts.values())
    flat = all(v["peak_rss_growth_mb"] <= 5.0 for v in verdicts.values())
    text = "; ".join(f"Ts {k}: CPU us/sample x{v['cpu_us_per_sample_ratio_longest_shortest']:.2f}, "
                     f"RSS {v['peak_rss_growth_mb']:+.1f} MB ({v['samples'][0]} -> {v['samples'][1]} samples)"
                     for k, v in verdicts.items())
    fit_rows = [[k, f"{v['samples'][0]}..{v['samples'][1]}", v["cpu_us_per_sample_ratio_longest_shortest"],
                 v["linear"], v["fixed_s"], v["us_per_sample_fit"], v["max_residual_s"], v["max_residual_share"],
                 v["peak_rss_growth_mb"], v["peak_rss_growth_mb"] <= 5.0] for k, v in verdicts.items()]
    return {
        "item": "growth", "title": TITLES["growth"],
        "headline": {"label": "longest/shortest run", "value": text,
                     "target": "us/sample x<=1.10, RSS +<=5 MB", "met": lin and flat,
                     "linear": lin, "flat": flat},
        "data": {"runs": summary, "verdicts": verdicts, "repeats": repeats},
        "tables": [table("each run in a child process (default scenario, result folder written and deleted); "
                          "wall = session.simulate; peak RSS = the child's ru_maxrss (os.wait4); "
                          "RSS before = VmRSS after imports and instantiation",
                          ["Ts s", "stop s", "samples", "runs", "wall s (median)", "wall us/sample",
                           "CPU s (median)", "CPU us/sample", "first tenth", "last tenth", "deriv evals/sample",
                           "RSS before MB", "peak RSS MB", "growth MB", "CSV MB"], rows),
                   table("per Ts: CPU us/sample of the longest run / the shortest's; and the least-squares "
                          "line CPU time = fixed + per-sample x samples",
                          ["Ts s", "samples", "CPU us/sample longest/shortest", "linear", "fit: fixed s",
                           "fit: CPU us/sample", "max resid s", "max resid share",
                           "RSS longest - shortest MB", "flat"], fit_rows)],
        "notes": ["criteria: time linear = the CPU time per sample does not grow with the run's length: "
                  "that of the longest run at most 1.10 x that of the shortest at the same Ts (CPU time, not "
                  "wall: these runs are sequential, so other users of the machine would bend wall time; a fixed "
                  "cost per run only makes short runs dearer per sample); 'first/last tenth' = CPU us/sample over "
                  "the first and the last tenth of the run, from runner's progress hook; memory flat = peak RSS of "
                  "the longest run at most 5 MB above the shortest's at the same Ts."],
    }


def _line_fit(xs: Sequence[float], ys: Sequence[float]) -> Tuple[float, float]:
    """(intercept, slope) of the least-squares line through (xs, ys)."""
    n = len(xs)
    if n < 2:
        return 0.0, ys[0] / xs[0]
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx
    return my - slope * mx, slope

