"""map.png of a sweep folder: outcomes as a heat map, the analytic boundary over it, the thesis' scenarios marked.

Reads sweep.csv and sweep.json only; the analytic boundary is the prediction
of the setup's model (orchestrator/analysis/linear.py) evaluated on a fine grid of the
same axes, drawn as the contours between its predicted regions.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from scara_cosim.cosim import setups
from scara_cosim.errors import UserError
from scara_cosim.plots.common import pyplot, save
from scara_cosim.studies import sweep

CODES = {"converged": 0, "chattering": 1, "diverged": 2, "failed": 3}
COLORS = ["#4caf50", "#ffb300", "#e53935", "#9e9e9e"]
LIGHT = ["#b7dfb9", "#ffe099", "#f4afae", "#d8d8d8"]    # the same, for cells a refined sweep inferred
ANALYSED = {"controller.Ts", "controller.lambda", "controller.alpha", "controller.gamma", "controller.phi"}


def no_prediction(base: Dict, axes: List[Dict]) -> Optional[str]:
    """Why map.png of a sweep of ``base`` over ``axes`` has no predicted boundary (None: it has one)."""
    from scara_cosim.analysis import laws
    if "fmu" in base.get("controller", {}):        # a foreign controller: no analysis of ours describes it
        return "a foreign controller: no analysis of ours describes it"
    law = base["controller"].get("law", 0)
    if laws.law_name(law) not in laws.LINEAR:
        return f"law {laws.law_name(law)} is not linear: no predicted boundary"
    if any(a["name"] in ("controller.law", "controller.delay_fraction", "controller.computation_delay")
           for a in axes):
        return "the law or the delay is an axis: no one model's boundary"
    if not any(a["name"] in ANALYSED for a in axes):
        return "no swept parameter enters the linear models"
    return None


def _predicted(model: str, base: Dict, axes: List[Dict], mesh: Sequence[np.ndarray]) -> Optional[np.ndarray]:
    """Predicted outcome codes of ``model`` on the mesh, or None where ``no_prediction`` says why not."""
    from scara_cosim.analysis import laws
    from scara_cosim.controller import variables as controller_vars
    if no_prediction(base, axes) is not None:
        return None
    c = base["controller"]
    law, d = c.get("law", 0), controller_vars.delay_fraction({"delay_fraction": 0.0, **c})
    p = {k: np.full(mesh[0].shape, float(c[k])) for k in ("lambda", "Ts", "alpha", "gamma", "phi")}
    for a, m in zip(axes, mesh):
        section, key = a["name"].split(".", 1)
        if section == "controller" and key in p:
            p[key] = np.asarray(m, float)
    codes = laws.outcome_grid(law, model, p["lambda"] * p["Ts"], p["alpha"], p["gamma"], p["phi"], d).astype(float)
    bad = ((p["Ts"] <= 0) | (p["alpha"] <= 0) | (p["alpha"] >= 2) | (p["phi"] <= 0) | (p["gamma"] < 0)
           | (p["lambda"] <= 0))
    codes[bad] = np.nan
    return codes


def plot_map(folder: Path, show_cosimulated: bool = False) -> Path:
    """Draw ``folder``/map.png from its sweep.csv and sweep.json; returns the path.

    Inferred cells (a refined sweep's) are drawn in lighter colours; ``show_cosimulated`` marks
    every co-simulated cell with a dot."""
    plt = pyplot()
    folder = Path(folder)
    fig, ax = plt.subplots(figsize=(8, 6))
    draw(ax, folder, show_cosimulated=show_cosimulated)
    fig.tight_layout()
    path = folder / "map.png"
    save(fig, path)
    plt.close(fig)
    return path


def draw(ax, folder: Path, legend: bool = True, title: Optional[str] = None, show_cosimulated: bool = False) -> None:
    """Draw the map of the sweep in ``folder`` into the matplotlib axes ``ax`` (inferred cells lighter,
    co-simulated ones dotted if ``show_cosimulated``)."""
    plt = pyplot()
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from scara_cosim.system import scenario

    folder = Path(folder)
    try:
        meta = json.loads((folder / sweep.SWEEP_META).read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"{folder} is not a sweep folder ({sweep.SWEEP_META}: {exc})") from None
    rows = sweep.read_rows(folder / sweep.SWEEP_CSV)
    axes = meta["grid"]
    model = setups.MODEL_OF_SETUP[meta["setup"]]
    c = meta["scenario"]["controller"]
    if 0.0 < c.get("delay_fraction", 0.0) < 1.0 and not c.get("computation_delay"):
        model = "zoh_fractional"
    shape = [len(a["values"]) for a in axes]
    codes = np.full(int(np.prod(shape)), np.nan)
    inferred = np.zeros(int(np.prod(shape)), bool)
    for i, r in rows.items():
        codes[i] = CODES.get(r.get("outcome") or "failed", 3) if r.get("status") in ("done", "inferred") else 3
        inferred[i] = r.get("status") == "inferred"
    codes, inferred = codes.reshape(shape), inferred.reshape(shape)
    cmap = ListedColormap(COLORS)
    why_not = no_prediction(meta["scenario"], axes)
    lines = f"lines: model {model}" if why_not is None else "no predicted lines"
    title = title or f"{meta['scenario']['experiment']['name']}, setup {meta['setup']}, law " \
            f"{c.get('law', 0)}, d = {c.get('delay_fraction', 0.0):g}: co-simulation outcomes; {lines}"
    ax.set_title(title, fontsize=9)
    x = np.array(axes[0]["values"])
    if len(axes) == 1:
        y = np.array([0.0, 1.0])
        grid = np.vstack([codes, codes]).T
        ax.set_yticks([])
    else:
        y = np.array(axes[1]["values"])
        grid = codes
    ran = grid.copy()
    inf2 = inferred if len(axes) > 1 else np.vstack([inferred, inferred]).T
    ran[inf2] = np.nan
    ex, ey = _edges(x, axes[0]["log"]), _edges(y, len(axes) > 1 and axes[1]["log"])
    ax.pcolormesh(ex, ey, np.ma.masked_invalid(ran).T, cmap=cmap, vmin=-0.5, vmax=3.5, shading="flat")
    if inferred.any():
        ax.pcolormesh(ex, ey, np.ma.masked_invalid(np.where(inf2, grid, np.nan)).T, cmap=ListedColormap(LIGHT),
                      vmin=-0.5, vmax=3.5, shading="flat")
    if show_cosimulated and len(axes) > 1:
        ii, jj = np.nonzero(~inferred & np.isfinite(codes))
        ax.plot(x[ii], y[jj], "k.", ms=1.5, alpha=0.6, label="co-simulated")
    # 1-D: the boundary is drawn as vertical lines, so resolve it finely (a 60-point grid put
    # the lines up to 1/60 of the axis past the analytic limit)
    fine_x = _fine(x, axes[0]["log"], 60 if len(axes) > 1 else 4001)
    fine_y = _fine(y, len(axes) > 1 and axes[1]["log"]) if len(axes) > 1 else None
    mesh = np.meshgrid(fine_x, fine_y, indexing="ij") if fine_y is not None else [fine_x[:, None]]
    pred = _predicted(model, meta["scenario"], axes, mesh)
    if pred is not None:
        if fine_y is not None:
            ax.contour(fine_x, fine_y, pred.T, levels=[0.5, 1.5], colors=["k", "k"],
                       linestyles=["--", "-"], linewidths=1.5)
        else:
            p = pred[:, 0]
            lo, hi = np.fmin(p[:-1], p[1:]), np.fmax(p[:-1], p[1:])
            mid = np.sqrt(fine_x[:-1] * fine_x[1:]) if axes[0]["log"] else (fine_x[:-1] + fine_x[1:]) / 2
            # the same levels and styles as the 2-D contours: 0.5 converged | not (dashed),
            # 1.5 chattering | diverged (solid); NaN (outside the models' range) crosses neither
            for level, ls in ((0.5, "--"), (1.5, "-")):
                for xb in mid[(lo < level) & (level < hi)]:
                    ax.axvline(xb, color="k", ls=ls, lw=1.5)
    base = meta["scenario"]
    foreign = [s for s in ("plant", "controller") if "fmu" in base.get(s, {})]
    for name in () if any(a["name"].split(".", 1)[0] in foreign for a in axes) else setups.THESIS_SCENARIOS:
        try:
            sc = scenario.load(name)
        except UserError:
            continue
        vals = []
        for a in axes:
            section, key = a["name"].split(".", 1)
            vals.append(getattr(sc, section)[key])
        py = vals[1] if len(axes) > 1 else 0.5
        ax.plot(vals[0], py, "k*", ms=10)
        ax.annotate(name.replace("thesis-", ""), (vals[0], py), textcoords="offset points", xytext=(5, 5),
                    fontsize=8)
    if axes[0]["log"]:
        ax.set_xscale("log")
    if len(axes) > 1 and axes[1]["log"]:
        ax.set_yscale("log")
    ax.set_xlim(_edges(x, axes[0]["log"])[[0, -1]])
    if len(axes) > 1:
        ax.set_ylim(_edges(y, axes[1]["log"])[[0, -1]])
    ax.set_xlabel(_label(axes[0]["name"], base))
    if len(axes) > 1:
        ax.set_ylabel(_label(axes[1]["name"], base))
    handles = [Patch(color=c, label=n) for n, c in zip(CODES, COLORS)]
    if inferred.any():
        handles += [Patch(color=LIGHT[0], label="lighter: inferred (not co-simulated)")]
    if show_cosimulated and len(axes) > 1:
        handles += [plt.Line2D([], [], color="k", marker=".", ls="", label="co-simulated cell")]
    if pred is not None:
        handles += [plt.Line2D([], [], color="k", ls="--", label=f"{model}: converged | not"),
                    plt.Line2D([], [], color="k", ls="-", label=f"{model}: chattering | diverged")]
    elif why_not is not None and "not linear" in why_not:     # said on the figure itself, legend or not
        ax.text(0.02, 0.02, why_not + " (co-simulation only)", transform=ax.transAxes, fontsize=8,
                bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "0.6"})
    if not foreign:
        handles += [plt.Line2D([], [], color="k", marker="*", ls="", label="thesis scenarios")]
    if legend:
        ax.legend(handles=handles, fontsize=7, loc="best", framealpha=0.9)


def _label(name: str, base: Optional[Dict] = None) -> str:
    """Axis label with the parameter's unit from its FMU's variable table (a foreign FMU's model description)."""
    from scara_cosim.system.sections import FMU_TABLES
    section, key = name.split(".", 1)
    fmu = (base or {}).get(section, {}).get("fmu")
    if fmu is not None:
        from scara_cosim.fmutools import foreign
        var = foreign.describe(Path(fmu), section).variables.get(key) if Path(fmu).is_file() else None
        unit = "s" if key == "sample_period" else var.unit.name if var is not None and var.unit else ""
        return f"{name} [{unit}]" if unit else name
    unit = FMU_TABLES[section].ROWS[key].unit
    return f"{name} [{unit}]" if unit else name


def _edges(v: np.ndarray, log: bool) -> np.ndarray:
    if len(v) == 1:
        return np.array([v[0] * 0.9, v[0] * 1.1]) if v[0] else np.array([-0.5, 0.5])
    w = np.log(v) if log else v
    mid = (w[1:] + w[:-1]) / 2
    e = np.concatenate(([w[0] - (mid[0] - w[0])], mid, [w[-1] + (w[-1] - mid[-1])]))
    return np.exp(e) if log else e


def _fine(v: np.ndarray, log: bool, n: int = 60) -> np.ndarray:
    lo, hi = _edges(v, log)[[0, -1]]
    return np.geomspace(lo, hi, n) if log else np.linspace(lo, hi, n)
