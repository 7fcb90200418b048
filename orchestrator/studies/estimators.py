"""Which rate estimator a 12-bit arm should use (``scara-cosim study estimators``; docs/robustness.md).

Every run: a 12-bit encoder (4096 counts per revolution), angle noise 1e-4 rad (seed 1), the
estimators at their controller defaults (controller/variables.py). Five rate sources:
measured rates (0, the reference an encoder cannot give), backward difference (1), sliding-mode
observer (2), linear observer (3), Levant's differentiator (4). Three parts:

* designs: the thesis' five designs, thesis (Euler plant) and continuous setups: the verdict
  (``chattering.verdict``: thesis-like chattering = over half the tail outside the layer), the
  thesis' own outcome and the measured-rate run's;
* band: thesis-fig13 on the accurate plant, Ts on a log grid, in two conditions: the nominal model
  exact, and a step torque d = (1, 1) N.m from t = 0 that the model does not know: max |s| over the
  tail (the band), max |e| and the rate error (RMS of the estimate minus the plant's rate at the
  samples, the estimate read back as v^ = s - lambda e + v_d);
* map: Ts x lambda (log grids) of the thesis-fig13 design on the accurate plant, the verdict per cell.

"Enough" at a Ts of the band grid (per condition): the verdict of the measured-rate run, and a band (max |s|) and a
tracking error (max |e|) each at most twice the measured-rate run's (fixed before the study's runs).
Each estimator's answer is the largest Ts up to which every Ts of the grid is enough; the
recommendation is the estimator with the largest such Ts, ties broken by the smaller median rate error,
then by the simpler estimator (difference, linear observer, sliding-mode observer, Levant).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from scara_cosim.cosim import classify
from scara_cosim.studies import chattering, robust_runs

ESTIMATORS: Tuple[Tuple[str, int], ...] = (("measured", 0), ("difference", 1), ("sliding-mode observer", 2),
                                          ("linear observer", 3), ("Levant", 4))
SENSOR = {"controller.encoder_counts": 4096, "controller.noise_q": 1e-4, "controller.noise_seed": 1}
BASE = "thesis-fig13"
BAND_TORQUE = (1.0, 1.0)            # N.m, step from t = 0
CONDITIONS: Dict[str, Dict[str, Any]] = {
    "exact model": {},
    "unknown step": {"disturbance.kind": "step", "disturbance.amplitude1": BAND_TORQUE[0],
                     "disturbance.amplitude2": BAND_TORQUE[1]},
}
BAND_FACTOR = 2.0                   # "enough": max |s| and max |e| at most this many times the measured rates
DEFAULT_TS, DEFAULT_LAMBDA = "0.005:0.2:9", "1:60:8"
SIMPLER_FIRST = (1, 3, 2, 4)        # ties: difference, linear observer, sliding-mode observer, Levant


def rate_error(sc: Any, rows: np.ndarray) -> float:
    """RMS over the tail and the larger joint of (estimated - true) rate at the samples [rad/s]
    (inf for a run with non-finite values)."""
    C = robust_runs.C
    c = sc.controller
    m = sc.experiment["plant_substeps"]
    k = rows[:-1:m]
    t = k[:, C["time"]]
    k = k[t >= (1 - classify.TAIL) * t[-1]]
    t = k[:, C["time"]]
    out = 0.0
    for i in (1, 2):
        vd = c[f"ref_amp{i}"] * c["ref_omega"] * np.sin(c["ref_omega"] * t)
        est = k[:, C[f"s{i}"]] - c["lambda"] * k[:, C[f"e{i}"]] + vd
        err = est - k[:, C[f"qd{i}"]]
        if not np.all(np.isfinite(err)):
            return math.inf
        out = max(out, float(np.sqrt(np.mean(err * err))))
    return out


def _run(runner: robust_runs.Runner, design: str, over: Dict[str, Any]) -> Tuple[Any, robust_runs.Measured]:
    sc = robust_runs.load(design, {**SENSOR, **over})
    return sc, runner.run(sc, keep_rows=True)


def study(out: Optional[Path], fmu_dir: Path, ts: str = DEFAULT_TS, lam: str = DEFAULT_LAMBDA,
          stop_time: float = 20.0, quiet: bool = True) -> Dict[str, Any]:
    """Run the three parts; write estimators.json, estimators_*.csv, estimators.md and the figures into
    ``out`` unless None. ``ts``, ``lam``: START:STOP:COUNT [s], [1/s], log-spaced."""
    from scara_cosim.system import scenario
    ts_grid = robust_runs.log_grid(ts, "--ts")
    lam_grid = robust_runs.log_grid(lam, "--lambda")
    show = robust_runs.progress_line(quiet)
    total = len(ESTIMATORS) * (len(chattering.DESIGNS) * len(chattering.SETUPS) + len(CONDITIONS) * len(ts_grid)
                               + len(ts_grid) * len(lam_grid))
    done = 0
    designs: List[Dict[str, Any]] = []
    band: List[Dict[str, Any]] = []
    cells: List[Dict[str, Any]] = []
    with robust_runs.Runner(fmu_dir) as runner:
        for name, rate in ESTIMATORS:
            for setup in chattering.SETUPS:
                for design in chattering.DESIGNS:
                    sc, m = _run(runner, design, {**chattering.SETUPS[setup], "controller.rate_source": rate,
                                                  "experiment.stop_time": stop_time})
                    assert m.rows is not None
                    designs.append({"estimator": name, "rate_source": rate, "setup": setup, "design": design,
                                    "outcome": m.outcome, "verdict": chattering.verdict(m.outcome, m.outside),
                                    "outside_fraction": m.outside,
                                    "max_abs_s_over_phi": max(m.max_s) / sc.controller["phi"],
                                    "max_abs_e": max(m.max_e), "rate_error_rms": rate_error(sc, m.rows),
                                    "thesis_reports": scenario.load(design).experiment["thesis_outcome"]})
                    done += 1
                    show(done, total, f"estimators: {name}, {setup}, {design}")
            for cond, Ts in [(c, t) for c in CONDITIONS for t in ts_grid]:
                sc, m = _run(runner, BASE, {"plant.integrator": 0, "controller.rate_source": rate, "controller.Ts": Ts,
                                            "experiment.stop_time": stop_time, **CONDITIONS[cond]})
                assert m.rows is not None
                band.append({"estimator": name, "rate_source": rate, "condition": cond, "Ts": Ts,
                             "outcome": m.outcome,
                             "verdict": chattering.verdict(m.outcome, m.outside), "outside_fraction": m.outside,
                             "max_abs_s": max(m.max_s), "max_abs_e": max(m.max_e),
                             "rate_error_rms": rate_error(sc, m.rows)})
                done += 1
                show(done, total, f"estimators band: {name}, {cond}, Ts = {Ts:.4g} s")
            for Ts in ts_grid:
                for la in lam_grid:
                    sc, m = _run(runner, BASE, {"plant.integrator": 0, "controller.rate_source": rate,
                                                "controller.Ts": Ts, "controller.lambda": la,
                                                "experiment.stop_time": stop_time})
                    cells.append({"estimator": name, "rate_source": rate, "Ts": Ts, "lambda": la,
                                  "outcome": m.outcome, "verdict": chattering.verdict(m.outcome, m.outside),
                                  "outside_fraction": m.outside, "max_abs_e": max(m.max_e)})
                    done += 1
                    show(done, total, f"estimators map: {name}, Ts = {Ts:.4g} s, lambda = {la:.4g}")
    summary = summarise(designs, band, cells)
    result: Dict[str, Any] = {"designs": designs, "band": band, "map": cells, "summary": summary,
              "sensor": {k.split(".")[1]: v for k, v in SENSOR.items()}, "base": BASE,
              "band_torque_N_m": list(BAND_TORQUE), "band_factor": BAND_FACTOR}
    result["answer"] = answer(summary)
    if out is not None:
        write(Path(out), result)
    return result


def summarise(designs: List[Dict[str, Any]], band: List[Dict[str, Any]],
              cells: List[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """Per estimator: thesis outcomes kept, outcomes of the measured rates kept, the Ts up to which it is
    enough, the band's slope, the median rate error, the share of map cells with the measured verdict."""
    out = []
    ref = {(r["setup"], r["design"]): r["verdict"] for r in designs if r["rate_source"] == 0}
    ref_band = {(r["condition"], r["Ts"]): r for r in band if r["rate_source"] == 0}
    ref_map = {(r["Ts"], r["lambda"]): r["verdict"] for r in cells if r["rate_source"] == 0}
    for name, rate in ESTIMATORS:
        mine = [r for r in designs if r["rate_source"] == rate]
        kept = {setup: [r["design"] for r in mine if r["setup"] == setup and r["verdict"] == r["thesis_reports"]]
                for setup in chattering.SETUPS}
        same = {setup: [r["design"] for r in mine if r["setup"] == setup and r["verdict"] == ref[(setup, r["design"])]]
                for setup in chattering.SETUPS}
        per: Dict[str, Dict[str, Any]] = {}
        for cond in CONDITIONS:
            rows = sorted((r for r in band if r["rate_source"] == rate and r["condition"] == cond),
                          key=lambda r: r["Ts"])
            per[cond] = _enough(rows, ref_band, cond)
        map_rows = [r for r in cells if r["rate_source"] == rate]
        agree = sum(r["verdict"] == ref_map[(r["Ts"], r["lambda"])] for r in map_rows)
        pred = predicted(rate, [r["Ts"] * r["lambda"] for r in map_rows])
        out.append({"estimator": name, "rate_source": rate,
                    "thesis_outcomes_kept": {s: len(v) for s, v in kept.items()},
                    "measured_outcomes_kept": {s: len(v) for s, v in same.items()},
                    "conditions": per, "map_cells_as_measured": agree, "map_cells": len(map_rows),
                    "map_cells_as_predicted": None if pred is None else
                    sum(p == r["verdict"] for p, r in zip(pred, map_rows))})
    return out


def predicted(rate: int, lam_ts: List[float]) -> Optional[List[str]]:
    """The linear analysis' outcome (model zoh, the base design's alpha, gamma, phi, the estimator's
    defaults) at each lambda Ts [-]; None for the nonlinear estimators (2, 4)."""
    if rate in (2, 4):
        return None
    from scara_cosim.analysis import estimator_loop, laws, linear
    from scara_cosim.controller import variables
    from scara_cosim.fmi_runtime import spec
    from scara_cosim.system import scenario
    c = scenario.load(BASE).controller
    x = np.asarray(lam_ts, float)
    if rate == 0:
        codes = laws.outcome_grid("thesis", "zoh", x, c["alpha"], c["gamma"], c["phi"])
    else:
        l1, l2 = (0.0, 0.0) if rate == 1 else estimator_loop.gains_of(rate, spec.defaults(variables.TABLE))
        codes = estimator_loop.outcome_grid("thesis", "zoh", x, c["alpha"], c["gamma"], c["phi"], 0.0, rate, l1, l2)
    return [linear.OUTCOMES[int(k)] for k in np.atleast_1d(codes)]


def _enough(rows: List[Dict[str, Any]], ref: Dict[Tuple[str, float], Dict[str, Any]], cond: str) -> Dict[str, Any]:
    """One estimator in one condition: up to which Ts it is enough (module doc), the band's slope, the
    median rate error [rad/s]."""
    enough_to: Optional[float] = None
    fails_at: Optional[float] = None
    for r in rows:
        m = ref[(cond, r["Ts"])]
        if (r["verdict"] == m["verdict"] and r["max_abs_s"] <= BAND_FACTOR * m["max_abs_s"]
                and r["max_abs_e"] <= BAND_FACTOR * m["max_abs_e"]):
            enough_to = r["Ts"]
        else:
            fails_at = r["Ts"]
            break
    fin = [r for r in rows if r["verdict"] != "diverged" and math.isfinite(r["max_abs_s"]) and r["max_abs_s"] > 0]
    slope = robust_runs.fit_slope([r["Ts"] for r in fin], [r["max_abs_s"] for r in fin]) if len(fin) >= 3 else None
    errs = [r["rate_error_rms"] for r in rows]
    return {"enough_up_to_Ts": enough_to, "not_enough_at_Ts": fails_at,
            "band_slope": None if slope is None else slope["slope"],
            "band_slope_stderr": None if slope is None else slope["stderr"],
            "median_rate_error_rms": float(np.median(errs)) if errs else None}


def answer(summary: List[Dict[str, Any]]) -> Dict[str, Any]:
    """Per condition: the recommended estimator (not the measured rates, which an encoder cannot give) and
    where it stops being enough."""
    order = {rate: i for i, rate in enumerate(SIMPLER_FIRST)}
    cands = sorted((s for s in summary if s["rate_source"] != 0), key=lambda s: order[s["rate_source"]])
    out: Dict[str, Any] = {}
    for cond in CONDITIONS:
        def key(s, cond=cond):
            c = s["conditions"][cond]
            return (c["enough_up_to_Ts"] or 0.0, -(c["median_rate_error_rms"] or math.inf))
        best = max(cands, key=key)          # the first of equals: the simpler
        out[cond] = dict(best["conditions"][cond], estimator=best["estimator"], rate_source=best["rate_source"],
                         equal=[s["estimator"] for s in cands if s is not best and key(s) == key(best)])
    return out


def write(out: Path, result: Dict[str, Any]) -> None:
    """estimators.json, estimators_designs.csv, estimators_band.csv, estimators_map.csv, estimators.md and
    the figures estimators_band.png, estimators_map.png (each written whole)."""
    import json

    from scara_cosim import atomic
    from scara_cosim.plots import estimator_figures
    for part in ("designs", "band", "map"):
        robust_runs.write_table(out, f"estimators_{part}", {"rows": result[part]})
        (out / f"estimators_{part}.json").unlink()
    atomic.write_text(out / "estimators.json", json.dumps(result, indent=2, sort_keys=True) + "\n")
    atomic.write_text(out / "estimators.md", markdown(result))
    estimator_figures.band_figure(result, out / "estimators_band.png")
    estimator_figures.map_figure(result, out / "estimators_map.png")


def _g(x: Optional[float]) -> str:
    return "-" if x is None else f"{x:.3g}"


def markdown(result: Dict[str, Any]) -> str:
    """The tables of docs/robustness.md: designs, the summary, and the answer."""
    short = {"converged": "conv", "chattering": "**CHAT**", "diverged": "div", "lost": "lost"}
    lines = ["| estimator | setup | " + " | ".join(d.replace("thesis-", "") for d in chattering.DESIGNS)
             + " | thesis kept | as measured |", "|---|---|" + "---|" * len(chattering.DESIGNS) + "---|---|"]
    by = {(r["estimator"], r["setup"], r["design"]): r for r in result["designs"]}
    summ = {s["estimator"]: s for s in result["summary"]}
    for name, _ in ESTIMATORS:
        for setup in chattering.SETUPS:
            cells = []
            for d in chattering.DESIGNS:
                r = by[(name, setup, d)]
                cells.append(short[r["verdict"]] + ("" if r["verdict"] == "diverged" else
                                                    f" {r['max_abs_s_over_phi']:.2g}phi e {r['max_abs_e']:.1e}"))
            s = summ[name]
            lines.append(f"| {name} | {setup} | " + " | ".join(cells) + f" | {s['thesis_outcomes_kept'][setup]}/5 | "
                         f"{s['measured_outcomes_kept'][setup]}/5 |")
    lines += ["", "| estimator | condition | enough up to Ts [s] | not enough at Ts [s] | band slope | median rate "
                  "error [rad/s] | map cells as measured | as predicted |", "|---|---|---|---|---|---|---|---|"]
    for s in result["summary"]:
        for cond, c in s["conditions"].items():
            slope = "-" if c["band_slope"] is None else f"{c['band_slope']:.2f} +- {c['band_slope_stderr']:.2f}"
            lines.append(f"| {s['estimator']} | {cond} | {_g(c['enough_up_to_Ts'])} | {_g(c['not_enough_at_Ts'])} | "
                         f"{slope} | {_g(c['median_rate_error_rms'])} | "
                         f"{s['map_cells_as_measured']}/{s['map_cells']} | "
                         f"{'-' if s['map_cells_as_predicted'] is None else s['map_cells_as_predicted']} |")
    lines.append("")
    for cond, a in result["answer"].items():
        same = f" (the same numbers: {', '.join(a['equal'])})" if a["equal"] else ""
        lines.append(f"Answer ({cond}): the {a['estimator']} (rate_source {a['rate_source']}){same}, enough up to "
                     f"Ts = {_g(a['enough_up_to_Ts'])} s, not enough at Ts = {_g(a['not_enough_at_Ts'])} s.")
    return "\n".join(lines) + "\n"
