"""Many co-simulations of one base scenario with overrides, measured for the robustness studies.

Each run goes through one engine session (the three FMUs; instances reset between runs) and
the same result table and judge as ``scara-cosim run``.  What a study needs beyond the
summary is measured here from the run's own rows: per-joint tail maxima of |s| and |e|, the
fraction of tail samples outside the boundary layer, sign changes of s per sample, and the
largest acceleration J(q)^-1 d that the disturbance torque d gives over the tail.
Used by ``studies/band.py``, ``studies/chattering.py``, ``studies/encoder_map.py``.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Optional

import numpy as np

from scara_cosim import engines
from scara_cosim.cosim import classify, runner
from scara_cosim.cosim.columns import ColumnStore
from scara_cosim.errors import UserError
from scara_cosim.plant import dynamics, variables as plant_vars
from scara_cosim.system import scenario
from scara_cosim.system.arm import COLUMNS
from scara_cosim.system.scenario import Scenario

C = {name: i for i, name in enumerate(COLUMNS)}


@dataclass
class Measured:
    """What one run gives a study (SI units: rad, rad/s, N.m, rad/s^2)."""

    outcome: str
    completed: bool
    max_s: List[float]            # max |s_i| over the tail, i = 1, 2  [rad/s]
    max_e: List[float]            # max |e_i| over the tail  [rad]
    outside: float                # fraction of tail samples with |s_1| or |s_2| > phi
    sign_rate: float              # sign changes of s per sample over the tail (the larger joint)
    max_delta: List[float]        # max |(J(q)^-1 d)_i| over the tail  [rad/s^2]
    rows: Optional[np.ndarray] = None


class Runner:
    """Runs of scenarios with overrides, one engine session for all of them."""

    def __init__(self, fmu_dir: Path, echo: Callable[[str], None] = lambda line: None) -> None:
        self.session = engines.Session("fmpy", fmu_dir, echo)

    def close(self) -> None:
        self.session.close()

    def __enter__(self) -> "Runner":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self, sc: Scenario, keep_rows: bool = False) -> Measured:
        """Co-simulate ``sc``; the study's measurements of its tail."""
        system = self.session.prepare(sc)
        store = ColumnStore(COLUMNS, runner.rows(system))
        summary = self.session.simulate(system, None, store=store, prepared=True)
        if summary["stop_reason"] == "fmu_error":
            raise UserError(f"a study run failed: {summary['message']}")
        data = np.array(store.table())
        return measure(sc, data, summary["outcome"], summary["stop_reason"] == "completed", keep_rows)


def measure(sc: Scenario, data: np.ndarray, outcome: str, completed: bool, keep_rows: bool = False) -> Measured:
    """The tail measurements of result rows ``data`` (columns COLUMNS) of scenario ``sc``."""
    t = data[:, C["time"]]
    tail = data[t >= (1 - classify.TAIL) * t[-1]]
    phi = sc.controller["phi"]
    s = np.abs(tail[:, [C["s1"], C["s2"]]])
    e = np.abs(tail[:, [C["e1"], C["e2"]]])
    m = sc.experiment["plant_substeps"]
    samples = tail[::m]                       # one row per controller sample
    changes = []
    for name in ("s1", "s2"):
        sg = np.sign(samples[:, C[name]])
        sg = sg[sg != 0]
        changes.append(int(np.count_nonzero(sg[1:] != sg[:-1])) if sg.size else 0)
    k = plant_vars.coefficients(sc.plant)
    delta = np.array([dynamics.forward(k, r[C["q1"]], r[C["q2"]], 0.0, 0.0, r[C["d1"]], r[C["d2"]])
                      for r in tail[:: max(1, len(tail) // 200)]]) if np.any(tail[:, [C["d1"], C["d2"]]]) \
        else np.zeros((1, 2))
    finite = np.all(np.isfinite(s))
    return Measured(outcome=outcome, completed=completed,
                    max_s=[float(v) for v in s.max(axis=0)] if finite else [np.inf, np.inf],
                    max_e=[float(v) for v in e.max(axis=0)] if finite else [np.inf, np.inf],
                    outside=float(np.mean(np.any(s > phi, axis=1))) if finite else 1.0,
                    sign_rate=max(changes) / max(1, len(samples)),
                    max_delta=[float(v) for v in np.abs(delta).max(axis=0)],
                    rows=data if keep_rows else None)


def load(name: str, overrides: Dict[str, Any]) -> Scenario:
    """A shipped scenario with ``overrides`` ("SECTION.KEY" -> value), stop_time rounded up to whole samples."""
    data = dict(overrides)
    if "controller.Ts" not in data or "experiment.stop_time" not in data:
        base = scenario.load(name)
        data.setdefault("controller.Ts", base.Ts)
        data.setdefault("experiment.stop_time", base.experiment["stop_time"])
    data["experiment.stop_time"] = scenario.whole_samples(float(data["experiment.stop_time"]),
                                                          float(data["controller.Ts"]))
    return scenario.load(name, (), data)


def progress_line(quiet: bool) -> Callable[[int, int, str], None]:
    """A progress printer to stderr: ``(done, total, what)``; nothing when ``quiet``."""
    def show(done: int, total: int, what: str) -> None:
        if not quiet:
            print(f"\r[{done}/{total}] {what[:70]:70s}", end="" if done < total else "\n",
                  file=sys.stderr, flush=True)
    return show


def log_grid(spec: str, what: str, minimum_decades: float = 0.0) -> List[float]:
    """``START:STOP:COUNT`` -> COUNT values spaced logarithmically, both ends included."""
    try:
        a, b, c = spec.split(":")
        start, stop, count = float(a), float(b), int(c)
    except ValueError:
        raise UserError(f"{what} {spec!r} must be START:STOP:COUNT with numbers and an integer COUNT, "
                        f"e.g. 0.005:0.1:9") from None
    if not (np.isfinite(start) and np.isfinite(stop) and 0 < start < stop):
        raise UserError(f"{what} {spec!r}: START and STOP must be finite with 0 < START < STOP")
    if not 3 <= count <= 200:
        raise UserError(f"{what} {spec!r}: COUNT = {count} must be in [3, 200]")
    if np.log10(stop / start) < minimum_decades - 1e-12:
        raise UserError(f"{what} {spec!r} spans {np.log10(stop / start):.2f} decades; "
                        f"at least {minimum_decades:g} are needed for a slope")
    return [float(v) for v in np.geomspace(start, stop, count)]


def fit_slope(x: Iterable[float], y: Iterable[float]) -> Dict[str, float]:
    """Least-squares slope of log y against log x, with its standard error and the intercept."""
    X, Y = np.log(np.asarray(list(x), float)), np.log(np.asarray(list(y), float))
    A = np.vstack([X, np.ones_like(X)]).T
    coef, *_ = np.linalg.lstsq(A, Y, rcond=None)
    r = Y - A @ coef
    dof = max(len(X) - 2, 1)
    cov = (r @ r / dof) * np.linalg.inv(A.T @ A)
    return {"slope": float(coef[0]), "stderr": float(np.sqrt(cov[0, 0])), "intercept": float(coef[1]),
            "points": len(X)}


def write_table(out: Path, stem: str, result: Dict[str, Any]) -> None:
    """``stem``.csv (``result["rows"]``) and ``stem``.json (``result``) into ``out``, each written whole."""
    import csv
    import io
    import json

    from scara_cosim import atomic
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(result["rows"][0]), lineterminator="\n")
    w.writeheader()
    w.writerows(result["rows"])
    atomic.write_text(out / f"{stem}.csv", buf.getvalue())
    atomic.write_text(out / f"{stem}.json", json.dumps(result, indent=2, sort_keys=True) + "\n")
