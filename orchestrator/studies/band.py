"""The quasi-sliding band against Ts (``scara-cosim study band``): max |s| over the tail under a
constant disturbance torque, on a log grid of Ts, beside the band derived from the linear model.

Derivation (docs/robustness.md): inside the boundary layer the thesis' law in the Euler model,
with a constant unknown acceleration delta = J(q)^-1 d, gives

    s(k+1) = (1 - beta) s(k) + Ts delta + lambda (Delta^2 e)(k+1),   beta = alpha + gamma / phi,

whose fixed point (Delta^2 e = 0, ev = 0) is s* = Ts delta / beta, e* = s* / lambda.  Outside
the layer (Ts delta / beta > phi) Ts Q sat(s/phi) = alpha s + gamma sgn s, and
s* = (Ts delta - gamma) / alpha.  Both are O(Ts): slope 1 on log-log axes while the band
stays on one side of phi.  The study runs two references: a set point (q_d = (ref_offset1,
ref_offset2), started there: the derivation is exact) and the thesis' moving reference (the
reference's own residual adds to the band), in the thesis (Euler plant) and continuous setups.

Every law runs (``laws``: all by default) under two disturbances: ``constant`` (the step above) and
``slow`` (a sine of the same amplitude at SLOW_HZ, a disturbance of bounded slope).  The estimator
and super-twisting laws cancel the disturbance of the last sample (docs/model.md sections 2.8, 2.9):
their band is Ts times the disturbance's change over one sample, O(Ts^2) (slope 2), and a constant
disturbance at a set point is cancelled exactly (nothing left to fit: the band is at rounding level).
Each fit gives its slope, standard error and the Ts interval of its points (points with a band
below BAND_FLOOR or diverged runs are left out and counted).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

from scara_cosim.cosim import setups
from scara_cosim.errors import UserError
from scara_cosim.studies import robust_runs

DEFAULT_TS = "0.005:0.1:9"
SETUPS = ("thesis", "continuous")
REFERENCES = {
    "setpoint": {"controller.ref_amp1": 0.0, "controller.ref_amp2": 0.0, "controller.ref_omega": 0.0,
                 "plant.q1_0": 0.0, "plant.q2_0": 2.0},
    "moving": {},
}
BASE = "thesis-fig13"
SLOW_HZ = 0.05          # the slowly varying disturbance: A sin(2 pi SLOW_HZ t) [Hz]
DISTURBANCES: Dict[str, Dict[str, Any]] = {
    "constant": {"disturbance.kind": "step"},
    "slow": {"disturbance.kind": "sine", "disturbance.frequency": SLOW_HZ},
}
EXPECTED_SLOPE = {0: 1, 1: 1, 2: 1, 3: 2, 4: 2}     # per law: O(Ts) for 0-2, O(Ts^2) for 3 and 4
BAND_FLOOR = 1e-11      # rad/s (s), rad (e): a smaller band is rounding, not a band


def derived_band(Ts: float, delta: float, c: Dict[str, Any]) -> float:
    """The thesis' law's band |s*| [rad/s] for a constant acceleration |delta| [rad/s^2] (module doc)."""
    alpha, gamma, phi = c["alpha"], c["gamma"], c["phi"]
    beta = alpha + gamma / phi
    inside = Ts * delta / beta
    return inside if inside <= phi else max(phi, (Ts * delta - gamma) / alpha)


def _setup_overrides(setup: str) -> Dict[str, Any]:
    from scara_cosim.system import scenario
    out = {}
    for text in setups.overrides(setup):
        section, key, value = scenario.parse_set(text)
        out[f"{section}.{key}"] = value
    return out


def check_options(ts: str, amplitude: Sequence[float]) -> List[float]:
    """The Ts grid [s]; UserError for a grid of less than a decade or a bad amplitude."""
    grid = robust_runs.log_grid(ts, "--ts", minimum_decades=1.0)
    try:
        amplitude = [float(a) for a in amplitude]
    except (TypeError, ValueError):
        amplitude = []
    if len(amplitude) != 2 or not all(abs(a) < 1e6 for a in amplitude) or not any(amplitude):
        raise UserError(f"--amplitude {','.join(map(str, amplitude))}: give two finite torques A1,A2 [N.m], "
                        f"not both 0")
    return grid


def parse_laws(text: Optional[str]) -> List[Optional[int]]:
    """``--law``: "all" (or None) -> every law of the controller; "0,3" or "thesis,disturbance-estimate" -> those."""
    every = _laws()
    if text is None or text.strip() == "all":
        return every
    from scara_cosim.controller import variables
    out: List[Optional[int]] = []
    for item in (x.strip() for x in text.split(",")):
        code = int(item) if item.isdigit() else (variables.LAWS.index(item) if item in variables.LAWS else None)
        if code is None or code not in every:
            raise UserError(f"--law {text!r}: {item!r} is not a law; allowed: all, or a comma list of "
                            f"{', '.join(f'{i} ({n})' for i, n in enumerate(variables.LAWS))}")
        if code not in out:
            out.append(code)
    return out


def band_study(out: Optional[Path], fmu_dir: Path, ts: str = DEFAULT_TS, amplitude: Tuple[float, float] = (1.0, 1.0),
               stop_time: float = 20.0, quiet: bool = True, laws: Optional[str] = None) -> Dict[str, Any]:
    """Run the band study; write band.csv, band.json (and band.png, band_laws.png) into ``out`` unless None.

    ``ts``: START:STOP:COUNT [s], log-spaced, at least a decade; ``amplitude``: the disturbance torques
    (d1, d2) [N.m] from t = 0 (constant, and the slow sine's amplitude); ``laws``: "all" (None) or a comma
    list.  Returns {"rows": [...], "fits": [...]} (units: s, rad/s, rad, rad/s^2)."""
    grid = check_options(ts, list(amplitude))
    chosen = parse_laws(laws)
    cases = [(law, setup, ref, dist, Ts) for law in chosen for setup in SETUPS for ref in REFERENCES
             for dist in DISTURBANCES for Ts in grid]
    show = robust_runs.progress_line(quiet)
    rows: List[Dict[str, Any]] = []
    with robust_runs.Runner(fmu_dir) as runner:
        for n, (law, setup, ref, dist, Ts) in enumerate(cases, 1):
            over = {**_setup_overrides(setup), **REFERENCES[ref], "controller.Ts": Ts,
                    "experiment.stop_time": stop_time, **DISTURBANCES[dist],
                    "disturbance.amplitude1": float(amplitude[0]), "disturbance.amplitude2": float(amplitude[1])}
            if law is not None:
                over["controller.law"] = law
            sc = robust_runs.load(BASE, over)
            m = runner.run(sc)
            joint = 0 if m.max_s[0] >= m.max_s[1] else 1
            derived = [derived_band(Ts, m.max_delta[i], sc.controller) for i in (0, 1)]
            rows.append({"law": law if law is not None else 0, "setup": setup, "reference": ref,
                         "disturbance": dist, "Ts": Ts,
                         "outcome": m.outcome, "max_abs_s1": m.max_s[0], "max_abs_s2": m.max_s[1],
                         "derived_s1": derived[0], "derived_s2": derived[1], "max_abs_e1": m.max_e[0],
                         "max_abs_e2": m.max_e[1], "delta1": m.max_delta[0], "delta2": m.max_delta[1],
                         "larger_joint": joint + 1})
            show(n, len(cases), f"band: law {law if law is not None else 0}, {setup}, {ref}, {dist}, Ts = {Ts:.4g} s")
    fits = _fits(rows)
    result = {"rows": rows, "fits": fits, "amplitude_N_m": list(amplitude), "base": BASE, "slow_hz": SLOW_HZ,
              "derivation": "s* = Ts delta / beta inside the layer, (Ts delta - gamma) / alpha outside "
                            "(thesis' law, Euler model; delta = J(q)^-1 d)"}
    if out is not None:
        write(Path(out), result)
    return result


def _laws() -> List[Optional[int]]:
    """The control laws of the controller FMU (its ``law`` parameter, if it has one)."""
    from scara_cosim.controller import variables
    from scara_cosim.fmi_runtime import spec
    row = variables.ROWS.get("law")
    if row is None:
        return [None]
    choices = spec.parse_range(row.range)[4]
    return list(choices) if choices else [row.start]


def _fits(rows: List[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """Per law, setup, reference, disturbance and joint: the log-log slopes of max |s| and max |e| against Ts."""
    out = []
    keys = sorted({(r["law"], r["setup"], r["reference"], r["disturbance"]) for r in rows}, key=str)
    for law, setup, ref, dist in keys:
        sel = [r for r in rows if (r["law"], r["setup"], r["reference"], r["disturbance"]) == (law, setup, ref, dist)]
        ok = [r for r in sel if r["outcome"] != "diverged"]
        for j in (1, 2):
            pts = [(r["Ts"], r[f"max_abs_s{j}"], r[f"derived_s{j}"], r[f"max_abs_e{j}"]) for r in ok
                   if r[f"max_abs_s{j}"] > BAND_FLOOR and r[f"max_abs_e{j}"] > BAND_FLOOR]
            entry: Dict[str, Any] = {"law": law, "setup": setup, "reference": ref, "disturbance": dist, "joint": j,
                                     "expected_slope": EXPECTED_SLOPE.get(law), "points": len(pts),
                                     "left_out": len(sel) - len(pts),
                                     "largest_s": max((r[f"max_abs_s{j}"] for r in ok), default=None)}
            if len(pts) < 3:
                entry.update(measured_slope=None, measured_slope_stderr=None, e_slope=None, e_slope_stderr=None,
                             derived_slope=None, ts_interval=None, measured_over_derived_min=None,
                             measured_over_derived_max=None)
                out.append(entry)
                continue
            x = [p[0] for p in pts]
            meas = robust_runs.fit_slope(x, [p[1] for p in pts])
            der = robust_runs.fit_slope(x, [p[2] for p in pts])
            e_fit = robust_runs.fit_slope(x, [p[3] for p in pts])
            ratio = [p[1] / p[2] for p in pts]
            entry.update(measured_slope=meas["slope"], measured_slope_stderr=meas["stderr"],
                         e_slope=e_fit["slope"], e_slope_stderr=e_fit["stderr"], derived_slope=der["slope"],
                         ts_interval=[min(x), max(x)], measured_over_derived_min=min(ratio),
                         measured_over_derived_max=max(ratio))
            out.append(entry)
    return out


def write(out: Path, result: Dict[str, Any]) -> None:
    """band.csv and band.json into ``out`` (each written whole), band.png and band_laws.png."""
    robust_runs.write_table(out, "band", result)
    from scara_cosim.plots import robustness_figures
    robustness_figures.band_figure(result, out / "band.png")
    robustness_figures.band_laws_figure(result, out / "band_laws.png")
