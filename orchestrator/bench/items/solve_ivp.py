"""Item 3, what a researcher writes by hand: a scipy solve_ivp sampled-data loop, at equal accuracy.

One ``solve_ivp`` call per sample, the torque held (law and dynamics from the
controller and plant packages), at a tolerance whose max joint-angle error
against a tight reference is no larger than ours.
"""
from __future__ import annotations

import math
import time
from typing import Any, Dict

from scara_cosim.bench.common import (
    TITLES,
    Config,
    alternate,
    default_scenario,
    median,
    n_samples,
    session,
    stats,
    table,
)


def solve_ivp_loop(sc, method: str, rtol: float, atol: float, max_step: float = math.inf):
    """The closed loop as a researcher writes it: one ``scipy.integrate.solve_ivp`` call per sample,
    the torque held over it, the law from controller/laws/dsmc.py and the dynamics from plant/dynamics.py
    (viscous friction included; Coulomb friction is not modelled here).  Returns (states at t_k,
    k = 0..N, as an (N+1, 4) array; derivative evaluations)."""
    import numpy as np
    from scipy.integrate import solve_ivp

    from scara_cosim.cosim import direct
    from scara_cosim.errors import UserError
    from scara_cosim.plant import dynamics, variables as plant_vars

    p, c = sc.plant, sc.controller
    if p["fc1"] or p["fc2"]:
        raise UserError("the solve_ivp loop has no Coulomb friction: use fc1 = fc2 = 0")
    k = plant_vars.coefficients(p)
    b1, b2 = p["b1"], p["b2"]
    law = direct.make_law(c)
    Ts = c["Ts"]
    n = n_samples(sc)
    delayed = c["computation_delay"] or sc.master["algorithm"] == "jacobi"
    y = np.array([p["q1_0"], p["q2_0"], p["qd1_0"], p["qd2_0"]], dtype=float)
    forward = dynamics.forward

    def rhs(t, y, u1, u2):
        q1, q2, v1, v2 = y
        a1, a2 = forward(k, q1, q2, v1, v2, u1 - b1 * v1, u2 - b2 * v2)
        return [v1, v2, a1, a2]

    out = np.empty((n + 1, 4))
    out[0] = y
    nfev = 0
    held = (0.0, 0.0)
    for i in range(n):
        s = law.compute(i, *y)
        law.commit(s)
        if not delayed:
            held = (s.tau1, s.tau2)
        sol = solve_ivp(rhs, (i * Ts, (i + 1) * Ts), y, method=method, rtol=rtol, atol=atol,
                        max_step=max_step, args=held)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed at sample {i}: {sol.message}")
        nfev += sol.nfev
        y = sol.y[:, -1]
        out[i + 1] = y
        if delayed:
            held = (s.tau1, s.tau2)
    return out, nfev


SCAN = (("RK45", 1e-6), ("RK45", 1e-8), ("RK45", 1e-9), ("RK45", 1e-10), ("RK45", 1e-11), ("RK45", 1e-12),
        ("DOP853", 1e-6), ("DOP853", 1e-8), ("DOP853", 1e-10), ("DOP853", 1e-12))
ATOL_FACTOR = 1e-2          # atol = rtol * ATOL_FACTOR (angles are of order 1 rad)
REF = ("DOP853", 1e-12, 1e-14)


def item_solve_ivp(cfg: Config) -> Dict[str, Any]:
    import numpy as np

    from scara_cosim.cosim import runner
    from scara_cosim.cosim.columns import ColumnStore
    from scara_cosim.fmutools import extras
    from scara_cosim.system.arm import COLUMNS

    if "scipy" in extras.missing("bench"):
        why = f"the solve_ivp loop needs scipy, which is not installed: {extras.install_line('bench')}"
        return {"item": "solve_ivp", "title": TITLES["solve_ivp"], "skipped": why,
                "headline": {"label": "solve_ivp / ours", "value": None, "target": ">= 5", "met": None},
                "tables": [], "notes": [f"skipped: {why}"], "data": {}}
    stop = cfg.pick(20.0, 2.0)
    repeats = cfg.pick(5, 1)
    sc = default_scenario([f"experiment.stop_time={stop!r}"])
    n = n_samples(sc)
    m = sc.experiment["plant_substeps"]

    t0 = time.perf_counter()
    ref, ref_nfev = solve_ivp_loop(sc, REF[0], REF[1], REF[2])
    ref_wall = time.perf_counter() - t0
    # the reference's own error: a tighter run with another step sequence (at least 4 steps per sample)
    check, _ = solve_ivp_loop(sc, "DOP853", 1e-13, 1e-15, max_step=sc.Ts / 4)
    ref_err = float(np.max(np.abs(check[:, :2] - ref[:, :2])))

    master = session(cfg)
    try:
        store = ColumnStore(COLUMNS, runner.rows(master.prepare(sc)))
        s = master.simulate(sc, None, store=store)
        assert s["complete"], s["message"]
        ours_q = store.table()[::m, 1:3]            # rows at t_k: q1, q2
        ours_err = float(np.max(np.abs(ours_q - ref[:, :2])))

        scan = []
        for method, rtol in SCAN:
            atol = rtol * ATOL_FACTOR
            t0 = time.perf_counter()
            q, nfev = solve_ivp_loop(sc, method, rtol, atol)
            wall = time.perf_counter() - t0
            err = float(np.max(np.abs(q[:, :2] - ref[:, :2])))
            scan.append({"method": method, "rtol": rtol, "atol": atol, "error": err, "wall_s": wall,
                         "nfev_per_sample": nfev / n, "as_accurate": err <= ours_err})
        # per method, the loosest tolerance at least as accurate as ours
        chosen = []
        for method in dict.fromkeys(mm for mm, _ in SCAN):
            ok = [s for s in scan if s["method"] == method and s["as_accurate"]]
            if ok:
                chosen.append(max(ok, key=lambda s: s["rtol"]))

        def ours():
            t0 = time.perf_counter()
            s = master.simulate(sc, None)
            assert s["complete"], s["message"]
            return time.perf_counter() - t0

        def ivp(s):
            def go():
                t0 = time.perf_counter()
                solve_ivp_loop(sc, s["method"], s["rtol"], s["atol"])
                return time.perf_counter() - t0
            return go

        contenders = {"ours (co-simulation)": ours}
        for s in chosen:
            contenders[f"solve_ivp {s['method']} rtol {s['rtol']:g}"] = ivp(s)
        times = alternate(contenders, repeats)
    finally:
        master.close()
    med = {k: median(v) for k, v in times.items()}
    base = med["ours (co-simulation)"]
    ivp_names = [k for k in med if k.startswith("solve_ivp")]
    best = min(ivp_names, key=lambda k: med[k]) if ivp_names else None
    head = med[best] / base if best else None
    scan_rows = [[s["method"], s["rtol"], s["atol"], s["error"], s["nfev_per_sample"], s["wall_s"],
                  s["as_accurate"]] for s in scan]
    rows = [[k, med[k], min(v), max(v), med[k] / base] for k, v in times.items()]
    notes = [f"reference: the same loop with {REF[0]} rtol {REF[1]:g} atol {REF[2]:g} ({ref_wall:.2f} s, "
             f"{ref_nfev / n:.1f} evaluations/sample); its own error, against DOP853 rtol 1e-13 atol 1e-15 "
             f"with at least 4 steps per sample: {ref_err:.1e} rad (errors near that are at the reference's floor).",
             f"ours: the co-simulation (adaptive DP5(4) plant, rtol {sc.plant['rtol']:g}, atol "
             f"{sc.plant['atol']:g}); max joint-angle error over the run {ours_err:.2e} rad.",
             f"atol = rtol x {ATOL_FACTOR:g} throughout; timed: the loosest tolerance of each method whose "
             f"error is <= ours; the ratio uses the faster of them"
             + (f" ({best})." if best else "; NONE of the tolerances tried is as accurate as ours.")]
    return {
        "item": "solve_ivp", "title": TITLES["solve_ivp"],
        "headline": {"label": "solve_ivp / ours", "value": head, "target": ">= 5",
                     "met": (head >= 5.0) if head is not None else None},
        "data": {"stop_time": stop, "samples": n, "repeats": repeats, "ours_error": ours_err,
                 "reference": {"method": REF[0], "rtol": REF[1], "atol": REF[2], "wall_s": ref_wall,
                               "self_error": ref_err},
                 "scan": scan, "chosen": chosen, "best": best,
                 "best_error": next((s["error"] for s in chosen
                                     if best == f"solve_ivp {s['method']} rtol {s['rtol']:g}"), None),
                 "times": {k: stats(v) for k, v in times.items()}},
        "tables": [table(f"max joint-angle error over {stop:g} s against the reference (ours: {ours_err:.2e} rad)",
                          ["method", "rtol", "atol", "max error rad", "evals/sample", "wall s (1 run)",
                           "<= ours"], scan_rows),
                   table(f"timed side by side: {repeats} repeats, alternating, after a warm-up round",
                          ["contender", "median s", "min s", "max s", "/ ours"], rows)],
        "notes": notes,
    }

