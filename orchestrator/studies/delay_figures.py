"""The delay study's two figures: limit lambda Ts against d per law, and the three laws' maps side by side."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, List, Sequence

import numpy as np

from scara_cosim.plots.common import pyplot, save
from scara_cosim.studies import sweep_map

COLORS = {"thesis": "tab:blue", "implicit": "tab:red", "predictor": "tab:green", "disturbance-estimate": "tab:purple",
          "super-twisting": "tab:orange"}


def limits_figure(path: Path, curve: Dict[str, Any], points: List[Dict[str, Any]], result: Dict[str, Any],
                  x_top: float) -> Path:
    """Figure 1: the inside loop's limit in lambda Ts against the delay fraction d (curves: analysis,
    model zoh_fractional; markers: co-simulated bisection brackets at fixed lambda); a limit above
    ``x_top`` (lambda Ts, or none) is drawn at the top."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5.5))
    d = np.asarray(curve["d"])
    for law, color in COLORS.items():
        if law in curve:                  # super-twisting has no analysed curve: its points only
            y = np.array([np.nan if v is None else min(v, x_top * 1.2) for v in curve[law]], float)
            ax.plot(d, y, color=color, lw=2, ls="--" if law == "disturbance-estimate" else "-",
                    label=f"{law} (analysis)")
        for r in (p for p in points if p["law"] == law):
            lo, hi = r["lo"], r["hi"]
            if lo is not None and hi is not None:
                mid = math.sqrt(lo * hi)
                ax.errorbar([r["d"]], [mid], yerr=[[mid - lo], [hi - mid]], fmt="o", color=color, ms=6,
                            capsize=3, mec="k")
            elif lo is not None:          # converged at the top of the range: the limit is above it
                ax.plot([r["d"]], [min(lo, x_top)], marker="^", color=color, ms=9, mec="k", ls="")
            elif hi is not None:          # not converged even at the smallest lambda Ts tried
                ax.plot([r["d"]], [0.0], marker="v", color=color, ms=9, mec="k", ls="")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.set_ylim(0.0, x_top * 1.3)
    ax.set_xlim(-0.02, 1.02)
    ax.set_xlabel("delay fraction d (torque of sample k acts from t_k + d Ts)")
    ax.set_ylabel("largest stable lambda Ts, inside loop")
    ax.set_title(f"limit of the converged region against the delay, beta = {result['beta']:g}, "
                 f"alpha = {result['alpha']:g}\ncurves: analysis (zoh_fractional); points: co-simulation "
                 f"bisecting Ts at lambda = {result['lambda']:g} (^ converged at the top, v none)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, path)
    plt.close(fig)
    return path


def maps_figure(path: Path, folders: Sequence[Path]) -> Path:
    """Figure 2: the sweep maps of ``folders`` (one per law) side by side."""
    from scara_cosim.analysis import laws

    plt = pyplot()
    fig, axes = plt.subplots(1, len(folders), figsize=(6 * len(folders), 5.5), sharey=True)
    for k, (ax, folder) in enumerate(zip(np.atleast_1d(axes), folders)):
        sweep_map.draw(ax, Path(folder), legend=(k == 0), title=f"law {laws.LAWS[k]}: delayed setup (d = 1)")
    fig.tight_layout()
    save(fig, path)
    plt.close(fig)
    return path
