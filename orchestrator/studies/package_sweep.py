"""A map over the sample period (or any parameter) of a loop read from an SSP package: ``scara-cosim sweep
PKG.ssp --grid controller.Ts=0.02:0.3:15``.

The package is read with its system file (``interop/ssp_system.py``): roles name the controller, its step
follows ``sample_period_parameter`` (or ``--grid controller.step=...`` sweeps its step itself), and
``[outcome]`` names the signals the cells are judged on (tracking: converged, chattering, diverged;
without it every cell is completed or failed).  An axis is ``COMPONENT.NAME`` (or ``ROLE.NAME``) of a
parameter or ``.step``; each cell is the package with ``--set AXIS=VALUE``, its stop time rounded up to
whole periods, run by one engine session (the instances reused, reset between cells).

Writes sweep.csv (one row per cell: the axis values, outcome, stop reason, max |e| over the tail, the
time of divergence, the stop time, wall time) and sweep.json (the package, the axes, the overrides);
``plot`` draws map.png.
"""
from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from scara_cosim.errors import UserError

COLUMNS = ("outcome", "stop_reason", "max_abs_e_tail", "t_diverged", "stop_time", "wall_time_s", "message")
COLOURS = {"converged": "#4daf4a", "chattering": "#ff7f00", "diverged": "#e41a1c", "completed": "#377eb8",
           None: "#999999"}


@dataclass(frozen=True)
class Axis:
    """One swept name and its values."""

    name: str
    values: Tuple[float, ...]
    log: bool


def parse_axis(text: str, log_names: Sequence[str]) -> Axis:
    """``controller.Ts=0.02:0.3:15`` -> Axis (both ends included)."""
    name, eq, rhs = text.partition("=")
    parts = rhs.split(":")
    if not eq or "." not in name or len(parts) != 3:
        raise UserError(f"--grid {text!r} must look like COMPONENT.NAME=START:STOP:COUNT, e.g. "
                        f"controller.Ts=0.02:0.3:15")
    try:
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise UserError(f"--grid {text!r}: START and STOP must be numbers and COUNT a whole number") from None
    if count < 1 or not (math.isfinite(start) and math.isfinite(stop)):
        raise UserError(f"--grid {text!r}: COUNT must be >= 1 and START, STOP finite")
    log = name.strip() in log_names
    if log and (start <= 0 or stop <= 0):
        raise UserError(f"--log {name}: a log grid needs START and STOP > 0")
    values = np.geomspace(start, stop, count) if log else np.linspace(start, stop, count)
    return Axis(name.strip(), tuple(float(v) for v in values), log)


def sweep(package: Path, grids: Sequence[str], log_names: Sequence[str] = (), sets: Sequence[str] = (),
          roles: Sequence[str] = (), out: Optional[Path] = None, system_file: Optional[Path] = None,
          progress: bool = False) -> List[Dict[str, Any]]:
    """Every cell of the grid over the package's loop (module docstring); the rows of sweep.csv."""
    from scara_cosim import engines
    from scara_cosim.interop import ssp_system
    if not 1 <= len(grids) <= 2:
        raise UserError(f"give one or two --grid COMPONENT.NAME=START:STOP:COUNT (got {len(grids)})")
    axes = [parse_axis(g, log_names) for g in grids]
    cells = [dict(zip([a.name for a in axes], (float(v) for v in vs))) for vs in
             (np.array(np.meshgrid(*[a.values for a in axes], indexing="ij")).reshape(len(axes), -1).T)]

    def system_of(cell: Dict[str, float]) -> Any:
        texts = list(sets) + [f"{k}={v!r}" for k, v in cell.items()]
        return ssp_system.load(package, texts, system_file=system_file, roles=roles, whole_stop=True)
    for corner in (cells[0], cells[-1]):           # every refusal before anything runs or is written
        system_of(corner)
    rows: List[Dict[str, Any]] = []
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=len(cells), desc="sweep", unit="cell", leave=False)
    with engines.Session("fmpy") as session:
        for cell in cells:
            system = system_of(cell)
            t0 = time.perf_counter()
            s = session.simulate(system, None)
            rows.append({**{k: float(v) for k, v in cell.items()}, "outcome": s["outcome"],
                         "stop_reason": s["stop_reason"], "max_abs_e_tail": s.get("max_abs_e_tail"),
                         "t_diverged": s.get("t_diverged"), "stop_time": system.stop_time,
                         "wall_time_s": time.perf_counter() - t0, "message": s.get("message", "")})
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    if out is not None:
        _write(Path(out), package, axes, sets, roles, rows)
    return rows


def _write(out: Path, package: Path, axes: List[Axis], sets: Sequence[str], roles: Sequence[str],
           rows: List[Dict[str, Any]]) -> None:
    from scara_cosim import atomic
    out.mkdir(parents=True, exist_ok=True)
    names = [a.name for a in axes] + list(COLUMNS)
    import io
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=names, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r[k] is None else r[k]) for k in names})
    atomic.write_text(out / "sweep.csv", buf.getvalue())
    meta = {"package": str(Path(package).resolve()), "axes": [{"name": a.name, "values": list(a.values),
                                                              "log": a.log} for a in axes],
            "sets": list(sets), "roles": list(roles)}
    atomic.write_text(out / "sweep.json", json.dumps(meta, indent=2) + "\n")


def plot(out: Path, rows: List[Dict[str, Any]], axes_names: Sequence[str], title: str = "") -> Path:
    """map.png: the outcome of every cell (one axis: against it, with max |e| over the tail; two: a map)."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    if len(axes_names) == 1:
        x = [r[axes_names[0]] for r in rows]
        e = [r["max_abs_e_tail"] if r["max_abs_e_tail"] not in (None, "") else np.nan for r in rows]
        ax.semilogy(x, np.clip(np.array(e, dtype=float), 1e-16, None), color="0.6", lw=1)
        for xi, ei, r in zip(x, e, rows):
            ax.scatter([xi], [max(ei, 1e-16) if np.isfinite(ei) else 1.0], color=COLOURS.get(r["outcome"], "#999999"),
                       zorder=3, label=r["outcome"])
        ax.set_xlabel(axes_names[0])
        ax.set_ylabel("max |e| over the tail")
    else:
        for r in rows:
            ax.scatter([r[axes_names[0]]], [r[axes_names[1]]], color=COLOURS.get(r["outcome"], "#999999"),
                       marker="s", s=60, label=r["outcome"])
        ax.set_xlabel(axes_names[0])
        ax.set_ylabel(axes_names[1])
    handles, labels = ax.get_legend_handles_labels()
    seen = dict(zip(labels, handles))
    ax.legend(seen.values(), seen.keys(), fontsize=8)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(out) / "map.png"
    fig.savefig(path, dpi=110)
    return path
