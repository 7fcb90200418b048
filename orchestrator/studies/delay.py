"""``scara-cosim study delay``: how far each law's stability limit in lambda Ts falls with the delay d Ts.

Figure 1 (delay_limits.png): the largest lambda Ts at which the inside loop is stable (the
converged region, from lambda Ts = 0 up), against d in [0, 1], one curve per law, at the
scenario's alpha, gamma, phi (analysis/laws.py, model zoh_fractional: d = 0 is zoh, d = 1
zoh_delay).  Points: co-simulations of the accurate arm (setup continuous, the delay as
controller.delay_fraction) that bisect Ts at the scenario's lambda on the outcome "converged",
each run as long as studies/adaptive_stop.py says (at least the scenario's stop time).

Figure 2 (delay_maps.png): the sweep's stability map (Ts log x lambda) of each law in the
delayed setup (d = 1), side by side, each a sweep folder under maps/<law>/.

Written: delay.json (curves, points, counts of the maps) and delay.csv (the points).
"""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from scara_cosim import atomic
from scara_cosim.analysis import laws
from scara_cosim.errors import UserError
from scara_cosim.studies import adaptive_stop
from scara_cosim.system import scenario

DEFAULT_D = (0.0, 0.25, 0.5, 0.75, 1.0)
CURVE_POINTS = 201
X_TOP = 8.0                 # a limit above this (or none) is drawn at the top of Figure 1
BRACKET = (0.6, 1.6)        # the bisection starts between these multiples of the predicted limit
START_UNANALYSED = 1.0      # a law without an analysed limit starts its bracket about lambda Ts = 1
MAP_GRID = ("controller.Ts=0.005:0.2:{n}", "controller.lambda=1:60:{n}")


def parse_fractions(text: str) -> List[float]:
    """``"0,0.25,1"`` -> delay fractions in [0, 1] (UserError otherwise)."""
    try:
        out = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UserError(f"--d {text!r} must be comma-separated numbers in [0, 1], e.g. 0,0.5,1") from None
    if not out or not all(0.0 <= d <= 1.0 for d in out):
        raise UserError(f"--d {text!r} must be comma-separated numbers in [0, 1], e.g. 0,0.5,1")
    return sorted(set(out))


def inside_limit(law: str, d: float, alpha: float, gamma: float, phi: float) -> Optional[float]:
    """The upper end [-] of the stable lambda Ts from 0 of the inside loop (None: none, inf: no limit);
    None for a law that is not linear (super-twisting: co-simulated only)."""
    if law not in laws.LINEAR:
        return None
    iv = laws.stable_set(law, laws.FRACTIONAL, laws.gains(law, alpha, gamma, phi)[0], d)
    return None if not iv or iv[0][0] > 0.0 else iv[0][1]


def curves(alpha: float, gamma: float, phi: float, n: int = CURVE_POINTS) -> Dict[str, Any]:
    """{"d": [...], law: [limit or None (none) or inf]} on n points of d in [0, 1]."""
    ds = np.linspace(0.0, 1.0, n)
    out: Dict[str, Any] = {"d": ds.tolist()}
    for law in laws.LINEAR:
        out[law] = [inside_limit(law, float(d), alpha, gamma, phi) for d in ds]
    return out


def _scenario(base: Dict[str, Dict[str, Any]], law: str, d: float, ts: float) -> scenario.Scenario:
    data = json.loads(json.dumps(base))
    c = data["controller"]
    c.update(law=laws.LAWS.index(law), delay_fraction=d, computation_delay=False, Ts=ts)
    data["experiment"]["stop_time"] = scenario.whole_samples(data["experiment"]["stop_time"], ts)
    sc = scenario.resolve(data)
    sc.experiment["stop_time"] = adaptive_stop.stop_time(sc)
    return sc


def bisect(run: Callable[[scenario.Scenario], str], base: Dict[str, Dict[str, Any]], law: str, d: float,
           predicted: Optional[float], steps: int, start: Optional[float] = None) -> Dict[str, Any]:
    """Bisect lambda Ts (in log) on "converged" by co-simulation; the row for delay.csv.  ``start``: where
    a law without a prediction (super-twisting) begins its bracket [-]."""
    lam = base["controller"]["lambda"]
    row: Dict[str, Any] = {"law": law, "d": d, "predicted": _code(predicted), "lo": None, "hi": None, "runs": 0,
                           "note": ""}

    def converged(x: float) -> bool:
        row["runs"] += 1
        return run(_scenario(base, law, d, x / lam)) == "converged"

    if predicted is None and start is not None:     # not analysed: search from ``start``
        predicted = start
    if predicted is None:                       # no stable lambda Ts: the smallest one tried is not
        x = 0.02
        row.update(hi=x, note="converged" if converged(x) else f"not converged at lambda Ts = {x}")
        return row
    if math.isinf(predicted) or predicted > X_TOP:
        x = X_TOP
        ok = converged(x)
        row.update(lo=x if ok else None, hi=None if ok else x,
                   note=f"{'converged' if ok else 'not converged'} at lambda Ts = {x}")
        return row
    lo, hi = BRACKET[0] * predicted, BRACKET[1] * predicted
    while not converged(lo):                  # widen the bracket until it holds the co-simulated limit
        hi, lo = lo, lo / 2.0
        if lo < 1e-3:
            row.update(hi=hi, note="not converged down to lambda Ts = 1e-3")
            return row
    while converged(hi):
        lo, hi = hi, 2.0 * hi
        if hi > X_TOP:
            row.update(lo=lo, note=f"converged up to lambda Ts = {lo:.4g}")
            return row
    for _ in range(steps):
        mid = math.sqrt(lo * hi)
        if converged(mid):
            lo = mid
        else:
            hi = mid
    row.update(lo=lo, hi=hi, note="bisected")
    return row


def limit_points(fmu_dir: Path, base_sc: scenario.Scenario, fractions: Sequence[float], steps: int,
                 progress: Callable[[str], None], law_names: Sequence[str] = laws.LAWS) -> List[Dict[str, Any]]:
    """Every law of ``law_names`` (default: all) at every d of ``fractions``: the bisection rows."""
    from scara_cosim import engines

    base = json.loads(json.dumps(base_sc.as_dict()))
    base["plant"]["integrator"] = 0                 # the continuous setup, Gauss-Seidel
    base["master"]["algorithm"] = "gauss-seidel"
    c = base["controller"]
    rows = []
    with engines.Session("fmpy", fmu_dir) as session:
        def run(sc):
            s = session.simulate(sc, None)
            if not s["complete"] and s["stop_reason"] == "fmu_error":
                return "failed"
            return s["outcome"]
        for law in law_names:
            for d in fractions:
                pred = inside_limit(law, d, c["alpha"], c["gamma"], c["phi"])
                start = None if law in laws.LINEAR else START_UNANALYSED
                rows.append(bisect(run, base, law, d, pred, steps, start))
                progress(f"{law} d = {d:g}: {rows[-1]['note']} ({rows[-1]['runs']} runs)")
    return rows


def maps(out: Path, fmu_dir: Path, base_sc: scenario.Scenario, cells: int, workers: int,
         progress: bool, name: Optional[str] = None) -> Dict[str, Any]:
    """The three laws' sweeps in the delayed setup into out/maps/<law>/; their outcome counts."""
    from scara_cosim.studies import grid, sweep
    fmus = (str(fmu_dir / "ScaraPlant.fmu"), str(fmu_dir / "DsmcController.fmu"))
    counts = {}
    for law in laws.LAWS:
        axes, base = grid.plan([g.format(n=cells) for g in MAP_GRID], ["controller.Ts"], name,
                               [f"{k}={v!r}" if not isinstance(v, bool) else f"{k}={str(v).lower()}"
                                for k, v in _controller_sets(base_sc)] + [f"controller.law={laws.LAWS.index(law)}"],
                               "delayed", workers)
        sw = sweep.sweep(out / "maps" / law, axes, base, "delayed", fmus, workers=workers, progress=progress,
                         resume=(out / "maps" / law / sweep.SWEEP_META).exists())
        counts[law] = sw.counts()
    return counts


def _controller_sets(sc: scenario.Scenario) -> List[Tuple[str, Any]]:
    """The scenario's design values that the maps keep (alpha, gamma, phi)."""
    return [(f"controller.{k}", sc.controller[k]) for k in ("alpha", "gamma", "phi")]


def write_tables(out: Path, result: Dict[str, Any]) -> None:
    """delay.json and delay.csv (the points), each written whole."""
    atomic.write_text(out / "delay.json", json.dumps(result, indent=2, default=_json_default) + "\n")
    buf = io.StringIO()
    cols = ["law", "d", "predicted", "lo", "hi", "runs", "note"]
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in result["points"]:
        w.writerow({k: ("" if r[k] is None else r[k]) for k in cols})
    atomic.write_text(out / "delay.csv", buf.getvalue())


def _json_default(x):
    return None


def _code(v: Optional[float]) -> Any:
    """A limit for JSON: the number, "inf" (no limit) or None (no stable lambda Ts)."""
    return None if v is None else ("inf" if math.isinf(v) else v)


def study(out: Optional[Path], fmu_dir: Path, base_sc: scenario.Scenario, fractions: Sequence[float] = DEFAULT_D,
          steps: int = 6, map_cells: int = 16, workers: int = 0, with_maps: bool = True,
          quiet: bool = True, name: Optional[str] = None, law_names: Sequence[str] = laws.LAWS) -> Dict[str, Any]:
    """Run the study; write its tables and figures into ``out`` (None: nothing written, no maps).
    ``law_names``: the laws whose limits are co-simulated (default: all; the curves are every linear law's)."""
    from scara_cosim.studies import delay_figures

    c = base_sc.controller
    say = (lambda text: None) if quiet else (lambda text: print(f"study delay: {text}", flush=True))
    curve = curves(c["alpha"], c["gamma"], c["phi"])
    points = limit_points(fmu_dir, base_sc, fractions, steps, say, law_names)
    result: Dict[str, Any] = {
        "lambda": c["lambda"], "alpha": c["alpha"], "gamma": c["gamma"], "phi": c["phi"],
        "beta": c["alpha"] + c["gamma"] / c["phi"],
        "curves": {k: [v if k == "d" else _code(v) for v in vals] for k, vals in curve.items()},
        "points": points,
        "limits_at": {law: {f"{d:g}": _code(inside_limit(law, d, c["alpha"], c["gamma"], c["phi"]))
                            if law in laws.LINEAR else "co-simulated" for d in fractions} for law in laws.LAWS},
    }
    if out is None:
        return result
    if with_maps:
        result["maps"] = maps(out, fmu_dir, base_sc, map_cells, workers, not quiet, name)
    write_tables(out, result)
    result["figures"] = [str(delay_figures.limits_figure(out / "delay_limits.png", curve, points, result, X_TOP))]
    if with_maps:
        result["figures"].append(str(delay_figures.maps_figure(out / "delay_maps.png",
                                                               [out / "maps" / law for law in laws.LAWS])))
    return result
