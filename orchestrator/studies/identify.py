"""``scara-cosim identify``: the arm's parameters from a logged run, and a scenario on the identified
model (docs/identification.md).

identify_data reads the measured samples, identify_fit estimates the base parameters; this
module says what they tell about the individual parameters, finds a payload, compares with the
plant when the log is a simulation, and writes the scenario whose controller nominal model is the
identified one.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from scara_cosim import atomic
from scara_cosim.controller import variables as controller_vars
from scara_cosim.errors import UserError
from scara_cosim.plant import variables as plant_vars
from scara_cosim.studies import identify_data, identify_fit
from scara_cosim.system import scenario as scenario_mod

WINDOW_S = 0.2      # s: the smoother's window (2M + 1 samples over about this long)
SKIP_S = 1.0        # s: the start left out (the reaching phase from rest: a one-sample torque kick)
ORDER = 2           # degree of the smoother's polynomial
TARGET_REL = 0.01   # within 1 % of the plant's value, or within 3 standard errors where larger
TARGET_SE = 3.0
# which base parameters each physical parameter enters (grav: the gravity ones only)
ENTERS = {"J1": ("a",), "J2": ("a", "d"), "M1": ("a", "g1c"), "M2": ("a", "b", "d", "g1c", "g2c"),
          "L1": ("a", "b", "g1c"), "l1": ("a", "g1c"), "l2": ("a", "b", "d", "g2c"),
          "L2": ("a", "b", "d", "g2c"), "payload": ("a", "b", "d", "g1c", "g2c")}
LINKS = ("J1", "J2", "M1", "M2", "L1", "l1", "l2", "L2")


def window_samples(window_s: float, Ts: float) -> int:
    """The smoother's window in samples: odd, at least 2 ORDER + 3 (so it smooths at all)."""
    n = int(round(window_s / Ts))
    n += 1 - n % 2
    return max(n, 2 * ORDER + 3)


def base_values(values: Dict[str, Any], gravity: bool, friction: bool) -> Dict[str, float]:
    """The base parameters of a full set of parameter values (plant: with friction; controller: without)."""
    k = (plant_vars if friction else controller_vars).coefficients(values)
    out = {"a": k.a, "b": k.b, "d": k.d}
    for n in identify_fit.FRICTION:
        out[n] = float(values[n]) if friction else 0.0
    if gravity:
        out.update(g1c=k.g1c, g2c=k.g2c)
    return out


def _payload(est: Dict[str, float], cov: np.ndarray, prior: Dict[str, Any]) -> Dict[str, Any]:
    """The tip mass [kg] that, with the nominal model's links, best explains a, b, d (generalised
    least squares with their covariance), and the chi-square of what it leaves (2 degrees of freedom)."""
    L1, L2 = prior["L1"], prior["L2"]
    unloaded = dict(prior, payload=0.0)
    k0 = controller_vars.coefficients(unloaded)
    c = np.array([L1 * L1 + L2 * L2, L1 * L2, L2 * L2])
    r = np.array([est["a"] - k0.a, est["b"] - k0.b, est["d"] - k0.d])
    Ci = np.linalg.inv(cov[:3, :3])
    info = float(c @ Ci @ c)
    m = float(c @ Ci @ r) / info
    e = r - m * c
    return {"estimate": m, "std_error": 1.0 / math.sqrt(info), "nominal": float(prior["payload"]),
            "chi2": float(e @ Ci @ e), "dof": 2}


def nominal_model(est: Dict[str, float], prior: Dict[str, Any], payload: Dict[str, Any]) -> Dict[str, float]:
    """Controller nominal values whose a, b, d (and g1c with gravity) are the identified ones.

    The nominal model's L1, l1, l2, L2, M1, grav are kept; its payload becomes the estimated one when
    that differs from it by more than 3 standard errors (else it is kept); then M2 from b, J2 from d,
    J1 from a (and M1 from g1c with gravity) take the rest, so that the coefficients are exactly the
    identified ones.  Every nominal-model value of the controller, by FMI name."""
    L1, l1, l2, L2 = prior["L1"], prior["l1"], prior["l2"], prior["L2"]
    M1, grav, m = prior["M1"], prior["grav"], prior["payload"]
    if abs(payload["estimate"] - m) > TARGET_SE * payload["std_error"]:
        m = payload["estimate"]
    if not (L1 > 0 and l2 > 0):
        raise UserError(f"the nominal model's L1 = {L1!r}, l2 = {l2!r} m must be > 0 to put b = M2 L1 l2 + "
                        f"payload L1 L2 into M2")
    M2 = (est["b"] - m * L1 * L2) / (L1 * l2)
    if "g1c" in est and grav > 0 and l1 > 0:
        M1 = (est["g1c"] / grav - (M2 + m) * L1) / l1
    J2 = est["d"] - M2 * l2 * l2 - m * L2 * L2
    J1 = est["a"] - J2 - M1 * l1 * l1 - M2 * (L1 * L1 + l2 * l2) - m * (L1 * L1 + L2 * L2)
    out = {"J1": J1, "J2": J2, "M1": M1, "M2": M2}
    bad = [f"{n} = {v:.6g}" for n, v in out.items() if not v >= 0.0]
    if bad:
        raise UserError(f"the identified a = {est['a']:.6g}, b = {est['b']:.6g}, d = {est['d']:.6g} kg.m2 need "
                        f"{', '.join(bad)} < 0 with the nominal L1, l1, l2, L2, M1, payload = "
                        f"{L1!r}, {l1!r}, {l2!r}, {L2!r}, {M1!r}, {m!r}: no scenario can hold them")
    out.update(L1=L1, l1=l1, l2=l2, L2=L2, payload=m, grav=grav)
    return out


def _correlation(cov: np.ndarray) -> List[List[float]]:
    """The estimates' correlation matrix [-], in the order of the base parameters."""
    se = np.sqrt(np.diag(cov))
    out: List[List[float]] = (cov / np.outer(se, se)).tolist()
    return out


def _rows(est: Dict[str, Any], se: Dict[str, float], plant: Optional[Dict[str, float]],
          nominal: Dict[str, float]) -> List[Dict[str, Any]]:
    rows = []
    for n, v in est.items():
        row: Dict[str, Any] = {"name": n, "expression": identify_fit.EXPRESSIONS[n], "unit": identify_fit.UNITS[n],
                               "estimate": v, "std_error": se[n], "nominal": nominal.get(n),
                               "plant": None, "error": None, "rel_error": None, "n_se": None,
                               "within_target": None}
        if plant is not None:
            true = plant[n]
            err = v - true
            row.update(plant=true, error=err, rel_error=err / true if true else None,
                       n_se=abs(err) / se[n] if se[n] > 0 else None,
                       within_target=bool(abs(err) <= max(TARGET_REL * abs(true), TARGET_SE * se[n])))
        rows.append(row)
    return rows


def identify(source: Path, out: Optional[Path], base: Optional[str] = None,
             window_s: float = WINDOW_S, skip_s: float = SKIP_S) -> Dict[str, Any]:
    """Identify the arm of a logged run, its first ``skip_s`` [s] left out, with a smoother of
    ``window_s`` [s]; write the scenario on the identified model to ``out`` (None: nothing written).
    Returns the report (api.identification.IdentifyReport)."""
    if not (isinstance(window_s, (int, float)) and 0 < window_s < 1e4 and math.isfinite(window_s)):
        raise UserError(f"--window {window_s!r} must be a positive number of seconds")
    if not (isinstance(skip_s, (int, float)) and 0 <= skip_s < 1e5 and math.isfinite(skip_s)):
        raise UserError(f"--skip {skip_s!r} must be a number of seconds >= 0")
    if out is not None:
        out = Path(out)
        if out.is_dir() or not out.parent.is_dir():
            raise UserError(f"--out {out}: {'is a folder' if out.is_dir() else 'its folder does not exist'}; "
                            f"give a file name in an existing folder, e.g. identified.toml")
    log = identify_data.read_log(source)
    sc = log.scenario
    prior = dict(sc.controller) if sc is not None else {r.name: r.start for r in controller_vars.TABLE}
    gravity = prior["grav"] > 0
    window = window_samples(window_s, log.Ts)
    skip = int(round(skip_s / log.Ts))
    f = identify_fit.fit(log.q, log.tau_tri, log.Ts, window, ORDER, gravity, log.q_ref, skip)
    pairs = identify_fit.as_dict(f)
    est = {n: v for n, (v, _) in pairs.items()}
    se = {n: s for n, (_, s) in pairs.items()}
    plant = base_values(sc.plant, gravity, True) if sc is not None else None
    nominal = base_values(prior, gravity, False)
    payload = _payload(est, f.cov, prior)
    nominal_new = nominal_model(est, prior, payload)
    if sc is not None:
        payload["plant"] = float(sc.plant["payload"])
    new_sc = _scenario(sc, base, nominal_new, source)
    report: Dict[str, Any] = {
        "source": log.source, "Ts": log.Ts, "loop_delay": log.delay, "samples": f.samples,
        "skipped_s": skip * log.Ts,
        "window_samples": window, "window_s": window * log.Ts, "order": ORDER,
        "angles": "e + q_d (the angle the controller measured: encoder and noise included)",
        "base": _rows(est, se, plant, nominal),
        "individual": {
            "identifiable": list(identify_fit.FRICTION),
            "only_in_combination": {p: [b for b in ENTERS[p] if b in est] for p in ENTERS},
        },
        "payload": payload,
        "correlation": _correlation(f.cov),
        "residual_rms": list(f.residual_rms), "condition": f.condition,
        "nominal_model": nominal_new, "scenario": None,
    }
    if out is not None:
        atomic.write_text(Path(out), new_sc.to_toml())
        report["scenario"] = str(out)
    return report


def _scenario(sc: Optional[scenario_mod.Scenario], base: Optional[str], nominal: Dict[str, float],
              source: Path) -> scenario_mod.Scenario:
    """The scenario to write: ``base`` (default: the logged run's own, else thesis-fig13) with the
    logged run's plant (the arm that was identified) and the identified nominal model."""
    data = (scenario_mod.load(base) if base is not None or sc is None else sc).as_dict()
    if sc is not None:
        data["plant"] = dict(sc.plant)
    data["controller"].update(nominal)
    name = data["experiment"]["name"]
    data["experiment"]["name"] = f"{name}-identified"
    data["experiment"]["description"] = (f"{name} with the controller's nominal model identified from {source} "
                                         f"(scara-cosim identify)")
    return scenario_mod.resolve(data, source=None)
