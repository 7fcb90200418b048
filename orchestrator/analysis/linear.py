"""Linear stability analysis of the DSMC error loop (docs/model.md sections 2 and 3; derivation in docs/analysis.md).

Per joint, after exact feedback linearisation, the tracking error is a double
integrator driven by the error acceleration a_err(k) = a(k) - Dvd(k)/Ts [rad/s^2].
Inside the boundary layer the law is

    Ts a_err(k) = -lambda De(k) - g s(k),   s = ev + lambda e,   De(k) = e(k) - e(k-1)

with the loop gain g = beta = alpha + gamma/phi; outside the layer the same loop
has g = alpha plus the bounded forcing -gamma sgn(s) (the "reaching" loop).
Three models of the sampled plant:

    euler      e(k+1) = e + Ts ev,                 ev(k+1) = ev + Ts a_err(k)       (thesis)
    zoh        e(k+1) = e + Ts ev + Ts^2/2 a_err(k), ev(k+1) = ev + Ts a_err(k)      (exact, held torque)
    zoh_delay  as zoh with a_err(k-1): the torque applied one sample late

Units: lambda [1/s], Ts [s], phi and gamma [rad/s] (in s), alpha, beta [-].
The closed-loop poles depend on lambda and Ts only through the product
x = lambda Ts [-] (and on g), so stability limits are found in x.

Stability limits are exact: the characteristic polynomial is affine in x,
p(z; x) = p0(z) + x p1(z); a pole crosses the unit circle only at an x where
p0(z) + x p1(z) = 0 for some |z| = 1, i.e. at a unit-circle root z of
p0(z) p1*(z) - p0*(z) p1(z) (the * marks the reciprocal polynomial), x = -p0(z)/p1(z).
Between consecutive crossings the stability cannot change, so one test point per
piece decides it: no stable island can be missed. Each boundary is confirmed or
refined by bisection to a relative accuracy far below 1e-4.
"""
from __future__ import annotations

import functools
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union, cast

import numpy as np

MODELS: Tuple[str, ...] = ("euler", "zoh", "zoh_delay")
OUTCOMES: Tuple[str, ...] = ("converged", "chattering", "diverged")
ORDER = {"euler": 3, "zoh": 3, "zoh_delay": 4}
STATES = {
    "euler": ("e(k) [rad]", "ev(k) [rad/s]", "e(k-1) [rad]"),
    "zoh": ("e(k) [rad]", "ev(k) [rad/s]", "e(k-1) [rad]"),
    "zoh_delay": ("e(k) [rad]", "ev(k) [rad/s]", "e(k-1) [rad]", "a_err(k-1) [rad/s^2]"),
}
DESCRIPTIONS = {
    "euler": "thesis' forward-Euler plant model",
    "zoh": "exact zero-order hold of the double integrator",
    "zoh_delay": "exact zero-order hold, torque applied one sample late",
}
_UNIT_TOL = 1e-6      # |z| within this of 1 counts as a unit-circle root of the crossing polynomial
_REL_TOL = 1e-10      # relative accuracy of a refined stability limit in x = lambda Ts
X_MIN = 1e-9          # crossings below this x are the trivial one at x = 0 (p0(1) = 0: the integrator pole)
Interval = Tuple[float, float]


# --------------------------------------------------------------------------- the models

def state_matrix(model: str, lam: Any, ts: Any, gain: Any) -> np.ndarray:
    """Closed-loop state matrix A, x(k+1) = A x(k), of ``model`` (states: ``STATES[model]``).

    lam [1/s], ts [s], gain (beta inside the layer, alpha outside) [-]; arrays broadcast,
    the result has shape (..., n, n).
    """
    lam, ts, g = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (lam, ts, gain)))
    # the law as a row over (e, ev, e_prev): u = Ts a_err = u_e e + u_v ev + u_p e_prev   [rad/s]
    u_e, u_v, u_p = -(1.0 + g) * lam, -g, lam
    one, zero = np.ones_like(lam), np.zeros_like(lam)
    if model == "euler":
        rows = [[one, ts, zero],
                [u_e, 1.0 + u_v, u_p],
                [one, zero, zero]]
    elif model == "zoh":
        rows = [[1.0 + ts / 2 * u_e, ts + ts / 2 * u_v, ts / 2 * u_p],
                [u_e, 1.0 + u_v, u_p],
                [one, zero, zero]]
    elif model == "zoh_delay":
        rows = [[one, ts, zero, ts ** 2 / 2],
                [zero, one, zero, ts],
                [one, zero, zero, zero],
                [u_e / ts, u_v / ts, u_p / ts, zero]]
    else:
        raise ValueError(f"model {model!r} is not one of {', '.join(MODELS)}")
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def charpoly(a: np.ndarray) -> np.ndarray:
    """Characteristic polynomial det(zI - A) of a square matrix, highest power first (Faddeev-LeVerrier)."""
    a = np.asarray(a, dtype=float)
    n = a.shape[0]
    coeffs = [1.0]
    m = np.zeros_like(a)
    for k in range(1, n + 1):
        m = a @ m + coeffs[-1] * np.eye(n)
        coeffs.append(-np.trace(a @ m) / k)
    return np.array(coeffs)


def thesis_polynomial(lam_ts: float, beta: float) -> np.ndarray:
    """The thesis' polynomial z^3 - (2 - beta) z^2 + (1 - beta + x (1 + beta)) z - x, x = lambda Ts [-]."""
    x = lam_ts
    return np.array([1.0, -(2.0 - beta), 1.0 - beta + x * (1.0 + beta), -x])


def model_polynomial(model: str, lam_ts: float, gain: float) -> np.ndarray:
    """Characteristic polynomial of ``model``'s state matrix at x = lambda Ts [-] (Ts = 1 s, lambda = x)."""
    return charpoly(state_matrix(model, lam_ts, 1.0, gain))


def affine_parts(model: str, gain: float) -> Tuple[np.ndarray, np.ndarray]:
    """(p0, p1) with det(zI - A) = p0(z) + x p1(z), x = lambda Ts; p1 is padded to p0's length."""
    p0 = model_polynomial(model, 0.0, gain)
    p1 = model_polynomial(model, 1.0, gain) - p0
    return p0, p1


def poles(model: str, lam: float, ts: float, gain: float) -> np.ndarray:
    """Closed-loop poles (complex, largest modulus first) at lambda [1/s], Ts [s], loop gain [-]."""
    z = np.linalg.eigvals(state_matrix(model, lam, ts, gain))
    return z[np.lexsort((-z.imag, -np.abs(z)))]


def spectral_radius(model: str, lam_ts: Any, gain: Any) -> np.ndarray:
    """Largest pole modulus [-] at x = lambda Ts and loop gain (arrays broadcast)."""
    return np.abs(np.linalg.eigvals(state_matrix(model, lam_ts, 1.0, gain))).max(axis=-1)


# --------------------------------------------------------------------------- exact stable sets

def _poly_stable(p: np.ndarray) -> bool:
    """All roots strictly inside the unit circle."""
    return bool(np.max(np.abs(np.roots(p))) < 1.0)


def crossings(p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Every x > X_MIN at which a root of p0(z) + x p1(z) lies on the unit circle (sorted)."""
    g: np.ndarray = np.polysub(np.polymul(p0, p1[::-1]), np.polymul(p0[::-1], p1))
    g = np.trim_zeros(g, "f")
    if g.size < 2:
        return np.array([])
    z = np.roots(g)
    z = z[np.abs(np.abs(z) - 1.0) < _UNIT_TOL]
    d = np.polyval(p1, z)
    keep = np.abs(d) > 1e-12 * np.max(np.abs(p1))
    x = np.real(-np.polyval(p0, z[keep]) / d[keep])
    x = np.sort(x[np.isfinite(x) & (x > X_MIN)])
    if x.size:
        x = x[np.r_[True, np.diff(x) > 1e-12 * x[1:]]]
    return x


def _refine(p0: np.ndarray, p1: np.ndarray, guess: float, lo: float, hi: float) -> float:
    """The stability boundary between test points lo and hi (stabilities differ), near ``guess``."""
    lo, hi = min(lo, hi), max(lo, hi)
    s_lo = _poly_stable(p0 + lo * p1)
    eps = 1e-8 * guess
    if lo < guess - eps and guess + eps < hi and \
            _poly_stable(p0 + (guess - eps) * p1) == s_lo != _poly_stable(p0 + (guess + eps) * p1):
        return float(guess)
    while hi - lo > _REL_TOL * hi:
        mid = 0.5 * (lo + hi)
        if _poly_stable(p0 + mid * p1) == s_lo:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def stable_intervals(p0: np.ndarray, p1: np.ndarray) -> List[Interval]:
    """The set of x > 0 where p0 + x p1 is Schur stable, as disjoint open intervals (hi may be inf)."""
    c = list(crossings(p0, p1))
    edges = [0.0] + c + [math.inf]
    tests = [(a + b) / 2 if math.isfinite(b) else (2 * a + 1.0) for a, b in zip(edges[:-1], edges[1:])]
    flags = [_poly_stable(p0 + t * p1) for t in tests]
    out: List[Interval] = []
    start: Optional[float] = 0.0 if flags[0] else None
    for i in range(1, len(flags)):
        if flags[i] == flags[i - 1]:
            continue
        b = _refine(p0, p1, edges[i], tests[i - 1], tests[i])
        if flags[i]:
            start = b
        else:
            out.append((cast(float, start), b))    # set when the stable run began
            start = None
    if start is not None:
        out.append((start, math.inf))
    return out


@functools.lru_cache(maxsize=4096)
def stable_set(model: str, gain: float) -> Tuple[Interval, ...]:
    """Stable x = lambda Ts [-] of ``model`` at loop gain ``gain`` [-]: disjoint open intervals, ascending."""
    p0, p1 = affine_parts(model, gain)
    return tuple(stable_intervals(p0, p1))


def main_interval(intervals: Sequence[Interval]) -> Optional[Interval]:
    """The interval that contains small x (starts at 0), else the lowest one, else None (empty)."""
    return intervals[0] if intervals else None


def max_stable_ts(intervals: Sequence[Interval], lam: float) -> Optional[float]:
    """Largest Ts [s] with every Ts' in (0, Ts) stable: the upper end of the interval from x = 0, / lambda.

    None when even a tiny Ts is unstable; inf when no upper limit exists.
    """
    if not intervals or intervals[0][0] > 0.0:
        return None
    return intervals[0][1] / lam


def predict(inside_stable: bool, reaching_stable: bool) -> str:
    """docs/model.md section 3: converged (inside loop stable), chattering (only the reaching loop stable), diverged."""
    if inside_stable:
        return "converged"
    return "chattering" if reaching_stable else "diverged"


def model_for(computation_delay: bool, algorithm: str, plant_integrator_euler: bool = False,
              plant_substeps: int = 1) -> Optional[str]:
    """The model that describes a co-simulation setup, or None when none of the three does.

    Gauss-Seidel with a zero-delay controller: ``zoh`` (``euler`` when the plant itself takes one
    forward-Euler step per sample); a delayed controller, or a Jacobi master, which hands the plant
    the torque of the previous sample: ``zoh_delay`` (None with the forward-Euler plant).  The
    forward-Euler plant with ``plant_substeps`` m > 1 takes m Euler steps per sample, which is not
    the thesis' difference model: None (docs/model.md section 1.5).
    """
    if plant_integrator_euler and plant_substeps != 1:
        return None
    delayed = computation_delay or algorithm == "jacobi"
    if delayed:
        return None if plant_integrator_euler else "zoh_delay"
    return "euler" if plant_integrator_euler else "zoh"


# --------------------------------------------------------------------------- the report

def check_design(lam: float, ts: float, alpha: float, gamma: float, phi: float) -> Optional[str]:
    """One line naming the first design value outside its range (the controller FMU's ranges), or None."""
    from scara_cosim.controller import variables as cv
    from scara_cosim.fmi_runtime import spec
    for name, value in (("lambda", lam), ("Ts", ts), ("alpha", alpha), ("gamma", gamma), ("phi", phi)):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = float(value)
        msg = spec.problem("controller", cv.ROWS[name], value)
        if msg:
            return msg
    return None


def _num(x: float) -> Optional[float]:
    return float(x) if math.isfinite(x) else None


def loop_report(model: str, lam: float, ts: float, gain: float) -> Dict[str, Any]:
    """Poles, spectral radius, stability, max stable Ts and the stable lambda Ts interval of one loop."""
    z = poles(model, lam, ts, gain)
    rho = float(np.max(np.abs(z)))
    intervals = stable_set(model, float(gain))
    main = main_interval(intervals)
    mts = max_stable_ts(intervals, lam)
    return {
        "poles": [[float(p.real), float(p.imag)] for p in z],
        "spectral_radius": rho,
        "stable": rho < 1.0,
        "max_stable_ts": None if mts is None else _num(mts),
        "stable_lambda_ts": None if main is None else [main[0], _num(main[1])],
        "gain": float(gain),
        "stable_lambda_ts_all": [[a, _num(b)] for a, b in intervals],
    }


def _loop_warnings(model: str, which: str, gain_name: str, gain: float, rep: Dict[str, Any],
                   lam_ts: float) -> List[str]:
    where = f"{model}, {which} loop ({gain_name} = {gain:.6g})"
    iv = rep["stable_lambda_ts_all"]
    out = []
    if not iv:
        out.append(f"{where}: no lambda*Ts > 0 is stable (the stable interval is empty)")
    elif len(iv) > 1 or iv[0][0] > 0:
        text = ", ".join(f"({a:.6g}, {b if b is None else format(b, '.6g')})" for a, b in iv)
        out.append(f"{where}: the stable set of lambda*Ts is not one interval from 0: {text}; "
                   f"stable_lambda_ts reports the lowest")
        if rep["stable"] and not (iv[0][0] < lam_ts < (iv[0][1] or math.inf)):
            out.append(f"{where}: lambda*Ts = {lam_ts:.6g} is stable on an island above the main interval")
    if rep["stable_lambda_ts"] and rep["stable_lambda_ts"][1] is None:
        out.append(f"{where}: every lambda*Ts above {iv[-1][0]:.6g} is stable (no upper limit)")
    return out


def conditions(lam: float, ts: float, alpha: float, gamma: float, phi: float) -> Dict[str, Dict[str, Any]]:
    """The thesis' design conditions, each with ``met`` and a one-line ``text``."""
    beta = alpha + gamma / phi
    half = phi / 2
    return {
        "reaching": {"met": 0.0 < alpha < 2.0, "text": f"reaching phase 0 < alpha < 2: alpha = {alpha:g}"},
        "phi_gt_gamma": {"met": phi > gamma, "text": f"phi > gamma: phi = {phi:g}, gamma = {gamma:g}"},
        "beta_in_0_2": {"met": 0.0 < beta < 2.0, "text": f"boundary layer 0 < beta < 2: beta = {beta:g}"},
        # the thesis' own good case (Fig. 13, Ts = 0.01, phi = 0.02) sits exactly on Ts = phi/2
        "rule_of_thumb": {"met": ts <= half, "text": f"rule of thumb Ts <= phi/2: Ts = {ts:g} s, "
                                                     f"phi/2 = {half:g} (numerically, s vs rad/s)"},
    }


def analyze(lam: float, ts: float, alpha: float, gamma: float, phi: float) -> Dict[str, Any]:
    """The whole analysis as a JSON-ready dict (the ``analyze --json`` interface).

    lam [1/s], ts [s], alpha [-], gamma and phi [rad/s]. Raises ``UserError`` for a value out of range.
    """
    from scara_cosim.errors import UserError
    msg = check_design(lam, ts, alpha, gamma, phi)
    if msg:
        raise UserError(msg)
    lam, ts, alpha, gamma, phi = (float(v) for v in (lam, ts, alpha, gamma, phi))
    beta = alpha + gamma / phi
    x = lam * ts
    reach = (f"lambda = {lam:g} 1/s, Ts = {ts:g} s, gamma = {gamma:g} rad/s, phi = {phi:g} rad/s give "
             f"lambda*Ts = {x:g}, lambda/Ts = {lam / ts:g} 1/s^2, beta = alpha + gamma/phi = {beta:g}: "
             f"the loop matrices overflow double precision; allowed: values for which these are finite "
             f"and the poles computable (any practical design)")
    if not all(math.isfinite(v) for v in (x, lam / ts, beta)):
        raise UserError(reach)
    models: Dict[str, Any] = {}
    warnings: List[str] = []
    for model in MODELS:
        try:
            with np.errstate(all="ignore"):
                inside = loop_report(model, lam, ts, beta)
                reaching = loop_report(model, lam, ts, alpha)
        except (np.linalg.LinAlgError, ValueError, OverflowError, ZeroDivisionError):
            raise UserError(reach) from None
        if not all(math.isfinite(r["spectral_radius"]) for r in (inside, reaching)):
            raise UserError(reach)
        entry = dict(inside)
        entry["reaching"] = reaching
        entry["prediction"] = predict(inside["stable"], reaching["stable"])
        models[model] = entry
        warnings += _loop_warnings(model, "inside", "beta", beta, inside, x)
        warnings += _loop_warnings(model, "reaching", "alpha", alpha, reaching, x)
        if inside["stable"] and not reaching["stable"]:
            warnings.append(f"{model}: the inside loop is stable but the reaching loop (alpha) is not: "
                            f"a start far outside the layer may grow before it reaches the layer")
    conds = conditions(lam, ts, alpha, gamma, phi)
    warnings += [f"not met: {c['text']}" for c in conds.values() if not c["met"]]
    return {"beta": beta, "lambda_ts": x,
            "inputs": {"lambda": lam, "Ts": ts, "alpha": alpha, "gamma": gamma, "phi": phi},
            "models": models, "conditions": conds, "warnings": warnings}


# --------------------------------------------------------------------------- grids for the figures

def radius_grid(model: str, lam_ts: np.ndarray, gain: Union[np.ndarray, float]) -> np.ndarray:
    """Spectral radius on a grid (broadcast of lam_ts [-] and gain [-])."""
    return spectral_radius(model, lam_ts, gain)


def outcome_codes(inside_radius: np.ndarray, reaching_radius: np.ndarray) -> np.ndarray:
    """``predict`` on arrays of spectral radii: index into OUTCOMES (0 converged, 1 chattering, 2 diverged)."""
    inside, reaching = np.broadcast_arrays(np.asarray(inside_radius) < 1.0, np.asarray(reaching_radius) < 1.0)
    return np.where(inside, 0, np.where(reaching, 1, 2))


def outcome_grid(model: str, lam_ts: np.ndarray, beta: np.ndarray, alpha: Union[float, np.ndarray]) -> np.ndarray:
    """Predicted outcome code (index into OUTCOMES) on a grid of lambda Ts [-] and beta [-] at ``alpha``."""
    return outcome_codes(radius_grid(model, lam_ts, beta), radius_grid(model, lam_ts, alpha))


def root_locus(model: str, gain: float, lam_ts: np.ndarray) -> np.ndarray:
    """Poles over a vector of lambda Ts [-] at a loop gain: shape (len(lam_ts), n), complex."""
    return np.linalg.eigvals(state_matrix(model, np.asarray(lam_ts, float), 1.0, gain))
