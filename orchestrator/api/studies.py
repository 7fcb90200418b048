"""The API's analysis and many-run commands: ``analyze`` (the linear analysis), ``sweep`` (a grid of runs),
``reproduce`` (the thesis' table).  Each returns what the CLI command prints or writes (its JSON or CSV), as
Python values; bad input raises ``ScenarioError`` with the CLI's one line, before anything is written.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union, cast

from scara_cosim.api.reports import AnalysisReport, ReproduceRow, ReproduceTable, SweepTable
from scara_cosim.api.runs import Overrides, PathLike, ScenarioLike, _split, check_early_stop, load_scenario
from scara_cosim.errors import ScenarioError

GridSpec = Union[Mapping[str, Union[Tuple[float, float, int], str]], Sequence[str]]


# ------------------------------------------------------------------------------------------ analyze

def analyze(scenario: ScenarioLike = None, *, overrides: Overrides = None, lam: Optional[float] = None,
            ts: Optional[float] = None, alpha: Optional[float] = None, gamma: Optional[float] = None,
            phi: Optional[float] = None, law: Union[str, int, None] = None, delay_fraction: Optional[float] = None,
            plots: Optional[PathLike] = None, rate_source: Optional[int] = None) -> AnalysisReport:
    """Linear stability of the DSMC loop in the three models: the ``scara-cosim analyze --json`` dict.

    The design values come from the arguments, else from ``scenario`` with ``overrides`` (then
    "applies" names the model its setup is), else from the controller's defaults (the thesis' Fig. 13
    design).

    Args:
        scenario: a shipped name, a .toml path, a ``Scenario``, or None.
        overrides: values by ``"SECTION.KEY"``, as for ``load_scenario``.
        lam: lambda [1/s].
        ts: the sampling period Ts [s].
        alpha: the reaching gain alpha [-], in (0, 2).
        gamma: gamma [rad/s].
        phi: the boundary layer phi [rad/s].
        law: "thesis", "implicit", "predictor", "disturbance-estimate" or 0-3 (super-twisting, 4, is not
            linear: refused); default the scenario's.
        delay_fraction: the delay d [-] in [0, 1] of the torque (model zoh_fractional is analysed at d;
            docs/model.md section 2); default the scenario's.
        plots: a folder for outcome_regions.png, root_locus.png and stability_regions.png (listed under
            "figures").
        rate_source: 1 or 3 (2 and 4 in their linear region): that rate estimator in every model's loop,
            its parameters from the scenario (analysis/estimator_loop.py); None or 0: the measured rates.

    Returns:
        The ``AnalysisReport``: per model its poles, spectral radius, stability, largest stable Ts [s] and
        prediction; the thesis' conditions.

    Raises:
        ScenarioError: a bad value or law (one line).
    """
    from scara_cosim.analysis import design, estimator_loop

    given = {"lambda": lam, "Ts": ts, "alpha": alpha, "gamma": gamma, "phi": phi}
    sets, values = _split(overrides)
    controller: Any = None
    if scenario is not None or sets or values:      # --set alone applies to thesis-fig13, as in the CLI
        sc = load_scenario(scenario, overrides)
        controller = sc.controller
        d = design.of_scenario(sc, given, law, delay_fraction)
    else:
        d = design.design(None, (), given, law=law, delay_fraction=delay_fraction)
    result = design.analyze(d)
    if rate_source is not None:
        result = estimator_loop.extend(result, _rate_source(rate_source), controller or _controller_defaults())
    if plots is not None:
        result["figures"] = [str(f) for f in _analysis_figures(Path(plots), d.values)]
    return cast(AnalysisReport, result)


def _rate_source(value: Any) -> int:
    """The controller's rate_source code from ``value``, checked against its row (one line otherwise)."""
    from scara_cosim.controller import variables as cv
    from scara_cosim.fmi_runtime import spec
    v = int(value) if isinstance(value, str) and value.strip().isdigit() else value
    msg = spec.problem("controller", cv.ROWS["rate_source"], v)
    if msg:
        raise ScenarioError(f"--rate-source: {msg}")
    return int(v)


def _controller_defaults() -> Dict[str, Any]:
    from scara_cosim.controller import variables as cv
    from scara_cosim.fmi_runtime import spec
    return spec.defaults(cv.TABLE)


def _analysis_figures(folder: Path, v: Dict[str, float]) -> List[Path]:
    from scara_cosim.plots import analysis_figures
    if folder.exists() and not folder.is_dir():
        raise ScenarioError(f"--plots {folder}: exists and is not a folder")
    try:
        return analysis_figures.write_all(folder, v["lambda"], v["Ts"], v["alpha"], v["gamma"], v["phi"])
    except OSError as exc:
        raise ScenarioError(f"--plots {folder}: cannot write the figures: {exc}") from None


# ------------------------------------------------------------------------------------------ sweep

def _grid_texts(grid: GridSpec) -> List[str]:
    """``{"controller.Ts": (0.005, 0.2, 40)}`` (or ``"0.005:0.2:40"``) -> ``["controller.Ts=0.005:0.2:40"]``."""
    if isinstance(grid, str):
        return [grid]
    if not isinstance(grid, Mapping):
        return [str(g) for g in grid]
    out = []
    for name, spec in grid.items():
        if isinstance(spec, str):
            out.append(f"{name}={spec}")
            continue
        try:
            start, stop, count = spec
        except (TypeError, ValueError):
            raise ScenarioError(f"grid {name!r}: {spec!r} must be (START, STOP, COUNT), "
                                "e.g. (0.005, 0.2, 40)") from None
        out.append(f"{name}={start!r}:{stop!r}:{count!r}")
    return out


def sweep(scenario: Union[str, "os.PathLike[str]", None] = None, *, grid: GridSpec, log: Iterable[str] = (),
          overrides: Overrides = None, setup: str = "continuous", out: Optional[PathLike] = None,
          resume: bool = False, workers: int = 0, scheduler: Optional[str] = None,
          fmus: Optional[PathLike] = None, progress: bool = False, reuse: bool = True,
          adaptive_stop: bool = True, max_stop_time: Optional[float] = None,
          controller_fmu: Optional[PathLike] = None, plant_fmu: Optional[PathLike] = None,
          refine: Optional[int] = None, early_stop: bool = True) -> SweepTable:
    """Co-simulate a grid of one or two plant/controller parameters (``scara-cosim sweep``).

    Args:
        scenario: the base scenario (name or .toml path; None: thesis-fig13).
        grid: per parameter (START, STOP, COUNT), both ends included, in the parameter's unit:
            ``{"controller.Ts": (0.005, 0.2, 40), "controller.lambda": (1, 60, 40)}`` (or the ``--grid`` texts).
        log: the parameters spaced logarithmically.
        overrides: base values by ``"SECTION.KEY"``, as for ``load_scenario``.
        setup: "thesis" | "continuous" | "delayed" (cosim/setups.py).
        out: the sweep folder (sweep.csv, sweep.json), or None: nothing written. A folder that holds
            another sweep or a run is refused with a free folder to give instead.
        resume: complete the interrupted sweep in ``out`` (the same grid, setup and scenario).
        workers: local processes (0: all cores).
        scheduler: a Dask scheduler address (tcp://HOST:PORT; the extra ``dask``) instead of local workers.
        fmus: a folder with ScaraPlant.fmu and DsmcController.fmu (default: the project's, built when
            missing or stale).
        progress: a tqdm.auto progress bar of the cells (it renders in Jupyter too); off by default.
        reuse: keep each worker's FMU instances from cell to cell (False: instantiate them per cell).
        adaptive_stop: each cell runs at least the scenario's stop time, longer where its predicted loop
            is slow (studies/adaptive_stop.py; the stop time used is in each row); False: every cell runs
            the scenario's stop time.
        max_stop_time: the longest adaptive stop time of a cell [s] (default: 10 x the scenario's or
            20000 samples, the longer).
        controller_fmu: an FMU of another tool as the controller (as ``simulate``); its Real, Integer and
            Boolean parameters and ``controller.sample_period`` can be axes.
        plant_fmu: an FMU of another tool as the plant.
        refine: LEVELS: co-simulate a coarse grid (every 2^LEVELS-th point and its lines) and then only
            where co-simulated outcomes differ; the other cells are inferred (studies/refine.py; columns
            ``cell``: ran | inferred, ``inferred_from``). None: every cell.
        early_stop: each cell ends as soon as its outcome is decided (cosim/decide.py); ``stop_time`` is
            then when it stopped [s], ``budget`` the stop time it had [s] and ``decided_by`` the rule that
            ended it; a loop that no model describes (another tool's FMU) gets the longest budget
            (``max_stop_time``) to show its outcome. False: every cell runs its whole stop time, as before
            early decisions (the same outcomes, bit for bit, but the wall times).

    Returns:
        Every cell in cell order, as sweep.csv holds them (``SweepTable``).

    Raises:
        ScenarioError: a bad grid, option or folder (one line), before any cell runs.
    """
    from scara_cosim.cosim import setups
    from scara_cosim.fmutools import build as fmu_build
    from scara_cosim.fmutools.fmu_files import default_paths
    from scara_cosim.studies import grid as grid_mod, sweep as sweep_mod

    if setup not in setups.NAMES:
        raise ScenarioError(f"setup {setup!r} is not one of {', '.join(setups.NAMES)}")
    check_early_stop(early_stop, seconds=False)
    sets, values = _split(overrides)
    name = None if scenario is None else os.fspath(scenario)
    given = {"plant_fmu": plant_fmu, "controller_fmu": controller_fmu}
    axes, base = grid_mod.plan(_grid_texts(grid), list(log), name, sets, setup, workers, values,
                               {k: os.fspath(v) for k, v in given.items() if v is not None})
    if refine is not None:
        from scara_cosim.studies import refine as refine_mod
        refine_mod.check_levels(refine, [len(a.values) for a in axes])
    if out is None and resume:
        raise ScenarioError("resume=True completes the sweep in a folder: give out=DIR")
    if max_stop_time is not None and not (max_stop_time > 0 and max_stop_time < 1e6):
        raise ScenarioError(f"--max-stop-time {max_stop_time!r} must be in (0, 1e6) s")
    if base.fmu_dir is not None:          # an SSP package: its own FMUs
        if fmus is not None:
            raise ScenarioError(f"fmus={os.fspath(fmus)!r}: the SSP package {base.source} brings its own FMUs")
        fmus = base.fmu_dir
    paths = default_paths(fmu_build.ensure_fmus(None if fmus is None else Path(fmus), not progress))
    sw = sweep_mod.sweep(None if out is None else Path(out), axes, base, setup,
                         (str(paths["ScaraPlant"]), str(paths["DsmcController"])), workers=workers,
                         scheduler=scheduler, resume=resume, progress=progress, reuse=reuse,
                         adaptive_stop=adaptive_stop, max_stop_time=max_stop_time, refine=refine,
                         early_stop=early_stop)
    rows = [{c: (None if sw.done[i].get(c) in (None, "") else sw.done[i][c]) for c in sw.columns}
            for i in sorted(sw.done)]
    return SweepTable(rows, sw.columns, axes, setup, None if out is None else Path(out), sw.counts())


# ------------------------------------------------------------------------------------------ reproduce

def reproduce(out: Optional[PathLike] = None, *, stop_time: Optional[float] = None, workers: int = 0,
              progress: bool = False, fmus: Optional[PathLike] = None) -> ReproduceTable:
    """The thesis' simulation table in three setups, with the analysis beside it (``scara-cosim reproduce``).

    Args:
        out: the report folder (report.md, report.html, table.csv, table.json, runs/, figures), or None:
            a temporary folder, removed before this returns.
        stop_time: simulated time of every run [s] (default: each scenario's, 20 s), rounded up to whole
            samples; the table's numbers in README hold for 20 s.
        workers: parallel runs (0: all cores).
        progress: a tqdm.auto bar of the 15 runs.
        fmus: a folder with ScaraPlant.fmu and DsmcController.fmu (default: the project's, built when
            missing or stale).

    Returns:
        The 15 rows of table.json (5 scenarios x 3 setups), with ``.energy`` (the Fig. 11 check).

    Raises:
        ScenarioError: a bad option (one line), before the FMUs are built.
    """
    from scara_cosim.fmutools import build as fmu_build
    from scara_cosim.fmutools.fmu_files import default_paths
    from scara_cosim.studies import reproduce as reproduce_mod, reproduce_report

    reproduce_mod.check_options(stop_time, workers)      # before the FMUs are built
    paths = default_paths(fmu_build.ensure_fmus(None if fmus is None else Path(fmus), not progress))
    with contextlib.ExitStack() as stack:
        folder = Path(out) if out is not None else Path(stack.enter_context(
            tempfile.TemporaryDirectory(prefix="scara_reproduce_"))) / "reproduce"
        res = reproduce_mod.reproduce(folder, stop_time, workers,
                                      (str(paths["ScaraPlant"]), str(paths["DsmcController"])), progress=progress)
    rows = [cast(ReproduceRow, r) for r in reproduce_report.table_rows(res["rows"])]
    return ReproduceTable(rows, res["energy"], None if out is None else Path(out))


