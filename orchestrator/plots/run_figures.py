"""The thesis' figure set for one result folder (reads results; never recomputes physics).

tracking.png  q1 against q1_d, q2 against q2_d
errors.png    tracking errors e1, e2 (linear, and |e| on a log scale)
sliding.png   s1, s2 with the +-phi boundary layer
torques.png   tau1, tau2 drawn as steps (the zero-order hold is visible), and d1, d2 of a disturbance
phase.png     phase portrait of each joint's error (e, ev = s - lambda e) with the sliding line
arm.png       a sketch of the arm at a few instants
"""
from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, List, Mapping

import numpy as np

from scara_cosim.cosim import results
from scara_cosim.errors import UserError
from scara_cosim.plots.common import pyplot

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FIGURES = results.FIGURES
_NEEDED = ("time", "q1", "q2", "q1_d", "q2_d", "e1", "e2", "s1", "s2", "tau1", "tau2", "x_tip", "y_tip")
# what a loop with a foreign FMU must have: its figures draw what exists (no sliding figure without s)
_NEEDED_FOREIGN = ("time",)
# the columns each figure draws
_USES = {"tracking.png": ("q1", "q2", "q1_d", "q2_d"), "errors.png": ("e1", "e2"), "sliding.png": ("s1", "s2"),
         "torques.png": ("tau1", "tau2"), "phase.png": ("e1", "e2", "s1", "s2"), "arm.png": ("q1", "x_tip", "y_tip")}


def load_folder(folder: Path):
    """(columns, summary, scenario dict) of a result folder, with clear errors for anything else."""
    import tomllib

    from scara_cosim.system import scenario

    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"{folder} is not a result folder "
                        f"({'a file, not a folder' if folder.exists() else 'no such folder'})")
    try:
        summary = json.loads((folder / results.SUMMARY).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{folder} is not a result folder: {results.SUMMARY} is missing") from None
    except OSError as exc:
        raise UserError(f"{folder / results.SUMMARY} cannot be read: {exc.strerror}") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise UserError(f"{folder / results.SUMMARY} is not valid JSON: {exc}") from None
    version = summary.get("format_version") if isinstance(summary, dict) else None
    if version != results.FORMAT_VERSION:
        raise UserError(f"{folder} was written by another version of scara-cosim (result format "
                        f"{version!r}; this version reads format {results.FORMAT_VERSION}): re-run it")
    try:
        sc = tomllib.loads((folder / results.SCENARIO).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise UserError(f"{folder / results.SCENARIO} cannot be read: {exc}") from None
    try:
        sc = scenario.resolve(sc).as_dict()     # the values the figures use are checked too
    except UserError as exc:
        raise UserError(f"{folder / results.SCENARIO} is not a scenario this version wrote: {exc}") from None
    try:
        cols = results.read_result(folder)
    except (OSError, ValueError) as exc:
        raise UserError(f"{folder} has no readable result.csv: {exc}") from None
    if "components" in summary:        # a loop with a foreign FMU: torques by the names that drive the plant
        for i in (1, 2):
            src = str(summary.get("connections", {}).get(f"plant.tau{i}", "")).split(" ")[0]
            if f"tau{i}" not in cols and src.startswith("controller.") and src[len("controller."):] in cols:
                cols[f"tau{i}"] = cols[src[len("controller."):]]
    missing = [c for c in (_NEEDED_FOREIGN if "components" in summary else _NEEDED) if c not in cols]
    if missing:
        raise UserError(f"{folder}/result.csv lacks the columns {', '.join(missing)}")
    return cols, summary, sc


def plot_folder(folder: Path) -> List[Path]:
    """Write the figure set into ``folder``; returns the paths written."""
    plt = pyplot()

    folder = Path(folder)
    c, summary, sc = load_folder(folder)
    ctrl = sc.get("controller", {})
    plant = sc.get("plant", {})
    phi, lam = ctrl.get("phi", np.nan), ctrl.get("lambda", np.nan)
    title = f"{summary.get('scenario', folder.name)}: {summary.get('outcome')}  " \
            f"(Ts = {ctrl.get('Ts')} s, lambda = {lam}, phi = {phi})"
    if "components" in summary and "lambda" not in ctrl:     # a foreign controller: its sample period only
        title = (f"{summary.get('scenario', folder.name)}: {summary.get('outcome')}  "
                 f"(Ts = {summary.get('sample_period')} s)")
    t = c["time"]
    written = []
    # the set is written whole: every figure to a temporary file, all renamed at the end
    # (a failure, e.g. a full disk, leaves the folder's figures as they were)
    stack = contextlib.ExitStack()

    def new(rows=2, **kw):
        fig, axes = plt.subplots(rows, 1, figsize=(8, 2.8 * rows), sharex=kw.pop("sharex", True), **kw)
        fig.suptitle(title, fontsize=10)
        return fig, np.atleast_1d(axes)

    def done(fig, name):
        fixed_layout(fig)
        tmp = stack.enter_context(results.atomic_path(folder / name, suffix=".png"))
        try:
            fig.savefig(tmp, dpi=110)
        finally:
            plt.close(fig)
        written.append(folder / name)

    with stack:
        _draw(plt, c, t, lam, phi, plant, title, new, done)
    return written


def figure(name: str, columns: Mapping[str, np.ndarray], controller: Mapping[str, Any],
           plant: Mapping[str, Any], title: str) -> "Figure":
    """One figure of the set (``name`` without .png, e.g. "tracking") drawn from ``columns`` on a
    matplotlib Figure of its own, not attached to pyplot (what ``Result.plot`` returns)."""
    from matplotlib.figure import Figure

    if f"{name}.png" not in FIGURES:
        raise ValueError(f"{name!r} is not one of {', '.join(f[:-4] for f in FIGURES)}")
    if f"{name}.png" not in drawable(columns):
        lacking = [n for n in _USES[f"{name}.png"] if n not in columns]
        raise UserError(f"the {name} figure needs the columns {', '.join(lacking)}, which this loop's result has "
                        f"not (its controller or plant is a foreign FMU); figures it has: "
                        f"{', '.join(f[:-4] for f in drawable(columns)) or 'none'}")
    kept: List[Figure] = []

    class _Figures:                  # the part of pyplot that _draw uses, making detached Figures
        @staticmethod
        def subplots(rows: int = 1, cols: int = 1, figsize: Any = None, **kw: Any) -> Any:
            fig = Figure(figsize=figsize)
            return fig, fig.subplots(rows, cols, **kw)

    def new(rows: int = 2, **kw: Any) -> Any:
        fig, axes = _Figures.subplots(rows, 1, figsize=(8, 2.8 * rows), sharex=kw.pop("sharex", True), **kw)
        fig.suptitle(title, fontsize=10)
        return fig, np.atleast_1d(axes)

    def done(fig: "Figure", file: str) -> None:
        if file == f"{name}.png":
            fixed_layout(fig)
            kept.append(fig)

    _draw(_Figures, columns, columns["time"], controller.get("lambda", np.nan), controller.get("phi", np.nan),
          plant, title, new, done)
    return kept[0]


# margins of the figure set, in inches: the y labels and tick labels on the left, the suptitle on top, the
# x label below, and between the axes their x tick labels (rows) or y labels (columns)
_MARGIN = {"left": 0.95, "right": 0.2, "top": 0.5, "bottom": 0.6, "between_rows": 0.55, "between_cols": 1.05}


def fixed_layout(fig: "Figure") -> None:
    """Place the axes of one of the set's figures with fixed margins [in] (the same on every figure of a
    kind, so the set's figures line up): what tight_layout gives these figures, at half the drawing cost
    (tight_layout lays out every tick label once more before the figure is drawn)."""
    w, h = fig.get_size_inches()
    spec = fig.axes[0].get_subplotspec() if fig.axes else None
    rows, cols = spec.get_gridspec().get_geometry() if spec is not None else (1, 1)
    m = _MARGIN
    ax_h = (h - m["top"] - m["bottom"] - (rows - 1) * m["between_rows"]) / rows
    ax_w = (w - m["left"] - m["right"] - (cols - 1) * m["between_cols"]) / cols
    fig.subplots_adjust(left=m["left"] / w, right=1 - m["right"] / w, top=1 - m["top"] / h,
                        bottom=m["bottom"] / h, hspace=m["between_rows"] / ax_h, wspace=m["between_cols"] / ax_w)


def drawable(columns: Mapping[str, Any]) -> List[str]:
    """The figures of the set whose columns ``columns`` has."""
    return [f for f in FIGURES if all(n in columns for n in _USES[f])]


def _draw(plt, c, t, lam, phi, plant, title, new, done) -> None:
    can = set(drawable(c))          # a loop with a foreign FMU: only the figures whose columns exist
    if "tracking.png" in can:
        fig, ax = new()
        for a, i in zip(ax, (1, 2)):
            a.plot(t, c[f"q{i}_d"], "k--", lw=1, label=f"q{i}_d (reference)")
            a.plot(t, c[f"q{i}"], lw=1.2, label=f"q{i} (arm)")
            a.set_ylabel(f"q{i} [rad]")
            a.legend(loc="best", fontsize=8)
            a.grid(alpha=0.3)
        ax[-1].set_xlabel("time [s]")
        done(fig, "tracking.png")

    if "errors.png" in can:
        fig, ax = new()
        for i in (1, 2):
            ax[0].plot(t, c[f"e{i}"], lw=1, label=f"e{i}")
            ax[1].semilogy(t, np.maximum(np.abs(c[f"e{i}"]), 1e-16), lw=1, label=f"|e{i}|")
        ax[0].set_ylabel("e [rad]")
        ax[1].set_ylabel("|e| [rad]")
        for a in ax:
            a.legend(fontsize=8)
            a.grid(alpha=0.3)
        ax[-1].set_xlabel("time [s]")
        done(fig, "errors.png")

    if "sliding.png" in can:
        fig, ax = new()
        for a, i in zip(ax, (1, 2)):
            a.axhspan(-phi, phi, color="tab:green", alpha=0.15, label="boundary layer |s| <= phi")
            a.plot(t, c[f"s{i}"], lw=1, label=f"s{i}")
            a.set_ylabel(f"s{i} [rad/s]")
            lim = np.nanmax(np.abs(c[f"s{i}"][len(t) // 5:])) if len(t) > 5 else phi
            a.set_ylim(-max(3 * phi, 1.2 * lim), max(3 * phi, 1.2 * lim))
            a.legend(fontsize=8, loc="upper right")
            a.grid(alpha=0.3)
        ax[-1].set_xlabel("time [s]  (the first 20 % may leave the axes: the reaching phase)")
        done(fig, "sliding.png")

    if "torques.png" in can:
        fig, ax = new()
        disturbed = any(f"d{i}" in c and np.any(c[f"d{i}"] != 0) for i in (1, 2))
        for a, i in zip(ax, (1, 2)):
            a.step(t, c[f"tau{i}"], where="post", lw=1, label=f"tau{i} (controller)")
            if disturbed:          # the TorqueDisturbance's d_i, held over each plant step
                a.step(t, c[f"d{i}"], where="post", lw=1, color="tab:red", label=f"d{i} (disturbance)")
                a.legend(fontsize=8, loc="upper right")
            a.set_ylabel(f"tau{i} [N.m]")
            a.grid(alpha=0.3)
        ax[-1].set_xlabel("time [s]  (held between samples: zero-order hold)")
        done(fig, "torques.png")

    if "phase.png" in can:
        fig, ax = plt.subplots(1, 2, figsize=(10, 4.2))
        fig.suptitle(title, fontsize=10)
        for a, i in zip(ax, (1, 2)):
            e, s = c[f"e{i}"], c[f"s{i}"]
            ev = s - lam * e
            a.plot(e, ev, lw=0.8)
            a.plot(e[:1], ev[:1], "go", label="start")
            a.plot(e[-1:], ev[-1:], "rs", label="end")
            lim = np.nanmax(np.abs(e)) if np.isfinite(e).any() else 1.0
            xs = np.linspace(-lim, lim, 3)
            a.plot(xs, -lam * xs, "k--", lw=1, label="sliding line s = 0")
            a.fill_between(xs, -lam * xs - phi, -lam * xs + phi, color="tab:green", alpha=0.15,
                           label="|s| <= phi")
            a.set_xlabel(f"e{i} [rad]")
            a.set_ylabel(f"ev{i} = s{i} - lambda e{i} [rad/s]")
            a.legend(fontsize=8)
            a.grid(alpha=0.3)
        done(fig, "phase.png")

    if "arm.png" in can:
        fig, a = plt.subplots(figsize=(6, 6))
        fig.suptitle(title, fontsize=10)
        L1 = plant.get("L1", 1.0)
        n = len(t)
        picks = sorted(set(int(x) for x in np.linspace(0, n - 1, 6)))
        for j, idx in enumerate(picks):
            elbow = (L1 * np.sin(c["q1"][idx]), -L1 * np.cos(c["q1"][idx]))
            tip = (c["x_tip"][idx], c["y_tip"][idx])
            shade = 0.25 + 0.75 * j / max(1, len(picks) - 1)
            a.plot([0, elbow[0], tip[0]], [0, elbow[1], tip[1]], "o-", color=(0.1, 0.3, 0.8, shade),
                   label=f"t = {t[idx]:.2f} s")
        a.plot(c["x_tip"], c["y_tip"], "-", color="0.6", lw=0.6, label="tip path")
        a.plot([0], [0], "ks", ms=8)
        a.set_aspect("equal")
        a.set_xlabel("x [m]")
        a.set_ylabel("y [m]")
        a.legend(fontsize=7, loc="best")
        a.grid(alpha=0.3)
        done(fig, "arm.png")
