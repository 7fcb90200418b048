"""Item 2, a peer master: our master against libcosim on the same two FMUs and step.

computation_delay = true, so both masters compute the same trajectory (checked to
1e-9 before anything is timed).
"""
from __future__ import annotations

import time
from typing import Any, Dict

from scara_cosim.bench.common import (
    TITLES,
    Config,
    Recorder,
    alternate,
    default_scenario,
    median,
    n_samples,
    quiet,
    session,
    stats,
    table,
)
from scara_cosim.bench.items.overhead import fmu_call_split


def item_libcosim(cfg: Config) -> Dict[str, Any]:
    import numpy as np

    from scara_cosim.cosim import runner
    from scara_cosim.cosim.master import Master
    from scara_cosim.interop import libcosim_engine as le, ssp

    why = le.available()
    if why:
        return {"item": "libcosim", "title": TITLES["libcosim"], "skipped": why,
                "headline": {"label": "libcosim / ours", "value": None, "target": ">= 3", "met": None},
                "tables": [], "notes": [f"skipped: {why}"], "data": {}}
    stop = cfg.pick(20.0, 2.0)
    repeats = cfg.pick(5, 2)
    sc = default_scenario([f"experiment.stop_time={stop!r}", "controller.computation_delay=true"])
    n = n_samples(sc)
    with session(cfg) as s:                  # the systems as each engine runs them, our FMUs filled in
        system = s.prepare(sc)
    with session(cfg, "libcosim") as s:
        lsys = s.prepare(sc)                 # Jacobi (what libcosim's fixed-step algorithm does)

    # the two masters must compute the same trajectory before anything is timed
    rec = {}
    with Master(system, echo=quiet) as m:
        r = Recorder()
        info = m.run(system, r)
        assert info.completed, info.message
        rec["ours"] = r.array()
    for wiring in ("ssp", "manual"):
        r = Recorder()
        with le.LibcosimMaster(lsys, wiring=wiring, echo=quiet) as lm:
            info = lm.run(lsys, r)
        assert info.completed, info.message
        rec[wiring] = r.array()
    diffs = {}
    for wiring in ("ssp", "manual"):
        a, b = rec["ours"], rec[wiring]
        diffs[wiring] = float(np.max(np.abs(a - b))) if a.shape == b.shape else float("inf")
    agree = all(d <= 1e-9 for d in diffs.values())
    if not agree:
        return {"item": "libcosim", "title": TITLES["libcosim"],
                "headline": {"label": "libcosim / ours", "value": None, "target": ">= 3", "met": False},
                "data": {"max_abs_diff": diffs, "agree": False}, "tables": [],
                "notes": [f"NOT TIMED: the trajectories differ (max |diff| {diffs}) - fix that first"]}

    reused = session(cfg)

    def ours_fresh():
        t0 = time.perf_counter()
        with session(cfg) as m:
            s = m.simulate(sc, None)
        assert s["complete"], s["message"]
        return time.perf_counter() - t0

    def libcosim_ssp():                      # as run --engine libcosim: a session of that engine
        t0 = time.perf_counter()
        with session(cfg, "libcosim") as m:
            s = m.simulate(sc, None)
        assert s["complete"], s["message"]
        return time.perf_counter() - t0

    def libcosim_manual():
        t0 = time.perf_counter()
        with le.LibcosimMaster(lsys, wiring="manual", echo=quiet) as m:
            s = runner.simulate(lsys, None, m)
        assert s["complete"], s["message"]
        return time.perf_counter() - t0

    timing = ssp.timing(lsys)

    def libcosim_bare():
        sysm = le.wire_by_hand(lsys)
        try:
            t0 = time.perf_counter()
            ok = sysm.execution.step(timing.n_steps)
            wall = time.perf_counter() - t0
        finally:
            sysm.close()
        assert ok, "libcosim step failed"
        return wall

    evals = set()

    def ours_reused():
        t0 = time.perf_counter()
        s = reused.simulate(sc, None)
        assert s["complete"], s["message"]
        evals.add(s["plant_derivative_evaluations"])
        return time.perf_counter() - t0

    try:
        times = alternate({"ours (fresh instances per run)": ours_fresh,
                           "ours (instances reused)": ours_reused,
                           "libcosim (ssp, as run --engine libcosim)": libcosim_ssp,
                           "libcosim (manual wiring)": libcosim_manual,
                           "libcosim bare step() (no observer, no rows)": libcosim_bare}, repeats)
        inside, _calls, _wall = fmu_call_split(reused, sc)
    finally:
        reused.close()
    in_fmu = sum(inside.values())
    med = {k: median(v) for k, v in times.items()}
    base = med["ours (fresh instances per run)"]
    head = med["libcosim (ssp, as run --engine libcosim)"] / base
    rows = [[k, med[k], min(v), max(v), 1e6 * med[k] / n, med[k] / base, med[k] - in_fmu]
            for k, v in times.items()]
    vers = le.versions()
    return {
        "item": "libcosim", "title": TITLES["libcosim"],
        "headline": {"label": "libcosim / ours", "value": head, "target": ">= 3", "met": head >= 3.0},
        "data": {"stop_time": stop, "samples": n, "repeats": repeats, "max_abs_diff": diffs, "agree": agree,
                 "times": {k: stats(v) for k, v in times.items()}, "versions": vers,
                 "ratio_manual": med["libcosim (manual wiring)"] / base,
                 "ratio_bare_vs_fresh": med["libcosim bare step() (no observer, no rows)"] / base,
                 "ratio_ssp_vs_reused":
                     med["libcosim (ssp, as run --engine libcosim)"] / med["ours (instances reused)"],
                 "deriv_evals": sorted(evals), "inside_fmu_calls_s": in_fmu,
                 "outside_fmu_s": {k: med[k] - in_fmu for k in med}},
        "tables": [table(f"thesis-fig13 with computation_delay = true, Ts = {sc.Ts} s, {stop:g} s, {n} steps; "
                          f"libcosim {vers['libcosim']} (libcosimpy {vers['libcosimpy']}); {repeats} repeats, "
                          f"alternating, after a warm-up round",
                          ["contender", "median s", "min s", "max s", "us/step", "/ ours fresh",
                           "s outside FMU code (approx.)"], rows)],
        "notes": [f"trajectories agree before timing: max |ours - libcosim| over every column and row = "
                  f"{diffs['ssp']:.2e} (ssp), {diffs['manual']:.2e} (manual wiring); bound 1e-9.",
                  "ours fresh / libcosim: a new session (master) from the FMU files for every run (FMUs read, "
                  "instantiated, run, freed), rows into the same ResultSink, no result folder. "
                  "'bare step()' is libcosim's stepping alone, no observer and no rows: a lower bound of its cost.",
                  f"the FMU calls themselves take {in_fmu:.3f} s of a run (timers around every call of our master, "
                  f"one untimed run; {'/'.join(f'{e / n:.2f}' for e in sorted(evals))} derivative evaluations per "
                  f"step); 's outside FMU code' = median - that: the master's own cost, approximately (libcosim "
                  f"may make more getReal calls than ours)."],
    }

