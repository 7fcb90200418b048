"""The samples that identification uses, read from a logged run (docs/identification.md).

A run's ``result.csv`` holds the plant's *true* angles and rates (``q1``, ``q2``, ``qd1``, ...): a
real arm gives none of them.  What its controller saw is in the controller's outputs: every row
shows one sample, its error ``e_i = q^_i(t_k) - q_d,i(t_k)`` and its reference ``q_d,i(t_k)``, so

    q^_i(k) = e_i + q_d,i        (the encoder's angle: noise and quantisation included)

is the measured angle of sample k, taken at t_k = k Ts and shown from t_k + d Ts on (d: the
loop's delay; 1 under a Jacobi master without delay).  The torque ``tau_i`` of a row is the one
applied from that row's time to the next (it is held).  Identification uses these columns only:
``time, tau1, tau2, e1, e2, q1_d, q2_d``.  An unknown disturbance (``d1``, ``d2``) is not used,
as a real arm's log would not have it.
"""
from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any, Dict, List, NamedTuple, Optional

import numpy as np

from scara_cosim.controller import variables as controller_vars
from scara_cosim.cosim import results
from scara_cosim.errors import UserError
from scara_cosim.system import scenario as scenario_mod

COLUMNS = ("time", "tau1", "tau2", "e1", "e2", "q1_d", "q2_d")
_TIME_TOL = 1e-6      # relative to Ts: how close a row's time must be to the instant it stands for


class Log(NamedTuple):
    """A logged run as identification sees it.

    ``q``: measured angles [rad], shape (N + 1, 2), sample k at t_k = k Ts; ``tau_tri``: the
    torque [N.m] averaged over [t_(k-1), t_(k+1)] with the triangle weight 1 - |t - t_k| / Ts,
    shape (N - 1, 2), for k = 1 .. N - 1 (what the central second difference of the angle sees);
    ``q_ref``: the reference q_d at the same samples [rad]; ``Ts`` [s]; ``delay``: the loop delay d [-];
    ``scenario``: the run's scenario (None for a bare CSV); ``source``: what was read."""

    q: np.ndarray
    q_ref: np.ndarray
    tau_tri: np.ndarray
    Ts: float
    delay: float
    scenario: Optional[scenario_mod.Scenario]
    source: str


def read_log(source: Path) -> Log:
    """The measured samples of a result folder (result.csv and scenario.toml) or a bare CSV.

    A bare CSV must have one row per sample (uniform time steps, Ts = the step, no delay)."""
    source = Path(source)
    sc: Optional[scenario_mod.Scenario] = None
    if source.is_dir():
        csv = source / results.RESULT
        if not csv.is_file():
            csv = source / results.PARTIAL
        if not csv.is_file():
            raise UserError(f"{source} holds no {results.RESULT}: give a result folder of 'scara-cosim run' "
                            f"or a CSV file")
        toml = source / results.SCENARIO
        if toml.is_file():
            sc = scenario_mod.load(str(toml))
    elif source.is_file():
        csv = source
        if (source.parent / results.SCENARIO).is_file() and source.name in (results.RESULT, results.PARTIAL):
            sc = scenario_mod.load(str(source.parent / results.SCENARIO))
    else:
        raise UserError(f"{source} does not exist: give a result folder of 'scara-cosim run' or a CSV file")
    data = _columns(csv)
    return _samples(data, sc, csv)


def _columns(csv: Path) -> Dict[str, np.ndarray]:
    try:
        with open(csv, encoding="ascii") as fh:
            header = fh.readline().strip().split(",")
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read {csv}: {exc}") from None
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise UserError(f"{csv} has no column {', '.join(missing)}: identification needs "
                        f"{', '.join(COLUMNS)} (the measured angle is e + q_d, the controller's outputs)")
    try:
        data = _read_csv(csv, header)
    except ValueError as exc:
        raise UserError(f"{csv} cannot be read as numbers: {' '.join(str(exc).split())}") from None
    return data


def _read_csv(csv: Path, header: List[str]) -> Dict[str, np.ndarray]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # numpy's "input contained no data": too few rows, refused later
        arr = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    if arr.shape[1] != len(header):
        raise ValueError(f"{arr.shape[1]} columns but {len(header)} names in its header")
    return {name: arr[:, i] for i, name in enumerate(header)}


def _loop_delay(sc: Optional[scenario_mod.Scenario]) -> float:
    """d [-]: a sample taken at t_k is at the outputs (and its torque at the plant) from t_k + d Ts."""
    if sc is None:
        return 0.0
    d = controller_vars.delay_fraction(sc.controller)
    return 1.0 if d == 0.0 and sc.master["algorithm"] == "jacobi" else d


def _samples(data: Dict[str, np.ndarray], sc: Optional[scenario_mod.Scenario], csv: Path) -> Log:
    t = data["time"]
    if t.size < 3:
        raise UserError(f"{csv} holds {t.size} rows: too few samples to identify anything")
    bad = ~np.isfinite(np.column_stack([data[c] for c in COLUMNS]))
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise UserError(f"{csv} row {row + 1} (t = {t[row]:.6g} s): {COLUMNS[col]} is "
                        f"{float(data[COLUMNS[col]][row])!r}; identification needs finite values (a diverged run "
                        f"cannot be used)")
    if sc is not None:
        Ts = float(sc.Ts)
    else:
        steps = np.diff(t)
        Ts = float(np.median(steps))
        if not Ts > 0 or np.max(np.abs(steps - Ts)) > _TIME_TOL * Ts:
            raise UserError(f"{csv}: the rows are not uniformly spaced in time; a bare CSV must hold one row "
                            f"per sample (give the result folder, whose scenario.toml says Ts)")
    d = _loop_delay(sc)
    n = int(math.floor((t[-1] - d * Ts) / Ts * (1 + 1e-12) + 1e-9))     # last sample shown in the log
    k = np.arange(n + 1)
    rows = np.searchsorted(t, (k + d) * Ts - _TIME_TOL * Ts)
    if n < 2 or rows[-1] >= t.size or np.max(np.abs(t[rows] - (k + d) * Ts)) > _TIME_TOL * Ts:
        raise UserError(f"{csv}: no row at every sample instant k Ts + d Ts (Ts = {Ts!r} s, d = {d!r}); "
                        f"a log needs one row per sample at least")
    q = np.column_stack([data["e1"][rows] + data["q1_d"][rows], data["e2"][rows] + data["q2_d"][rows]])
    q_ref = np.column_stack([data["q1_d"][rows], data["q2_d"][rows]])
    tau = np.column_stack([data["tau1"], data["tau2"]])
    centre = k[1:-1] * Ts
    return Log(q, q_ref, triangle_average(t, tau, centre, Ts), Ts, d, sc, str(csv))


def triangle_average(t: np.ndarray, tau: np.ndarray, centre: np.ndarray, Ts: float) -> np.ndarray:
    """The mean [N.m] of the held torque over [c - Ts, c + Ts] with weight 1 - |t - c| / Ts, per centre c.

    ``tau[i]`` acts from ``t[i]`` to ``t[i + 1]``.  With G the torque's double integral,
    the mean is (G(c + Ts) - 2 G(c) + G(c - Ts)) / Ts^2: for a held acceleration this is exactly
    (q(c + Ts) - 2 q(c) + q(c - Ts)) / Ts^2, the central second difference."""
    dt = np.diff(t)[:, None]
    f1 = np.vstack([np.zeros((1, tau.shape[1])), np.cumsum(tau[:-1] * dt, axis=0)])     # F(t_i)
    f2 = np.vstack([np.zeros((1, tau.shape[1])), np.cumsum(f1[:-1] * dt + tau[:-1] * dt * dt / 2, axis=0)])

    def G(x: np.ndarray) -> np.ndarray:
        i = np.clip(np.searchsorted(t, x, side="right") - 1, 0, t.size - 1)
        h = (x - t[i])[:, None]
        return f2[i] + f1[i] * h + tau[i] * h * h / 2

    out: Any = (G(centre + Ts) - 2.0 * G(centre) + G(centre - Ts)) / (Ts * Ts)
    return np.asarray(out)
