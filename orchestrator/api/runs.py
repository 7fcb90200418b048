"""The API's scenarios and single runs: ``load_scenario``, ``simulate``, ``build``.

``overrides`` is everywhere a dict ``{"controller.lambda": 10}`` or the ``--set`` texts
``["controller.lambda=10"]``, checked exactly as ``--set`` is; units are the FMUs' (plant/variables.py,
controller/variables.py).  Bad input raises ``ScenarioError`` with the CLI's one line, before anything
is written.
"""
from __future__ import annotations

import logging
import os
import warnings
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union, cast

from scara_cosim.api.reports import BuiltFmus
from scara_cosim.api.result import Result, SimulationError
from scara_cosim.errors import ScenarioError
from scara_cosim.system import scenario as scenarios
from scara_cosim.system.scenario import Scenario

PathLike = Union[str, "os.PathLike[str]"]
ScenarioLike = Union[Scenario, str, "os.PathLike[str]", None]
Overrides = Union[Mapping[str, Any], Sequence[str], None]
Echo = Callable[[str], None]
log = logging.getLogger("scara_cosim")


class ScenarioWarning(UserWarning):
    """A scenario value that is allowed but probably not meant (the CLI prints it as 'warning: ...')."""


def _split(overrides: Overrides) -> Tuple[List[str], Optional[Mapping[str, Any]]]:
    """(--set texts, dict of values) of ``overrides``."""
    if overrides is None:
        return [], None
    if isinstance(overrides, str):
        return [overrides], None
    if isinstance(overrides, Mapping):
        return [], overrides
    texts = list(overrides)
    for t in texts:
        if not isinstance(t, str):
            raise ScenarioError(f"override {t!r} must be a text SECTION.KEY=VALUE (or give a dict)")
    return texts, None


def available_scenarios() -> List[str]:
    """Names of the shipped scenarios (``load_scenario`` and ``simulate`` take them)."""
    return scenarios.available()


def load_scenario(name_or_path: ScenarioLike = None, overrides: Overrides = None, *,
                  controller_fmu: Optional[PathLike] = None, plant_fmu: Optional[PathLike] = None) -> Scenario:
    """A validated scenario: a shipped name (``"thesis-fig25"``, see ``available_scenarios()``), a path
    to a .toml file, None (thesis-fig13), or a Scenario (checked again, e.g. after editing its dicts).

    ``overrides`` maps ``"SECTION.KEY"`` to a value, e.g. ``{"controller.lambda": 10,
    "plant.integrator": 1}``, checked exactly as ``--set`` is (or give the ``--set`` texts); units are
    the FMUs' (Ts in s, lambda in 1/s, angles in rad).  Raises ``ScenarioError`` (one line naming the
    key, the value and what is allowed).

    ``controller_fmu``, ``plant_fmu``: an FMU this project did not build in that role (FMI 2.0 or 3.0
    Co-Simulation; a relative path is relative to the working folder); its section's values are
    checked against its model description (README, "Foreign FMUs")."""
    sets, values = _split(overrides)
    if isinstance(name_or_path, Scenario):
        data = name_or_path.as_dict()
        scenarios.apply_overrides(data, sets, values)
        for role, given in (("plant", plant_fmu), ("controller", controller_fmu)):
            if given is not None:
                data.setdefault(role, {})["fmu"] = str(Path(os.fspath(given)).resolve())
        sc = scenarios.resolve(data, source=name_or_path.source)
        sc.fmu_dir = name_or_path.fmu_dir
        return sc
    from scara_cosim.interop import ssp_scenario
    if ssp_scenario.is_package(name_or_path):
        if plant_fmu is not None or controller_fmu is not None:
            raise ScenarioError("an SSP package brings its own FMUs: swap one in the package, or run a scenario "
                                "with --plant-fmu/--controller-fmu")
        return ssp_scenario.load(Path(os.fspath(cast(PathLike, name_or_path))), sets, values)[0]
    return scenarios.load(None if name_or_path is None else os.fspath(name_or_path), sets, values,
                          plant_fmu=None if plant_fmu is None else os.fspath(plant_fmu),
                          controller_fmu=None if controller_fmu is None else os.fspath(controller_fmu))


# ------------------------------------------------------------------------------------------ simulate

def _echo(echo: Optional[Echo]) -> Echo:
    """Where scenario warnings and FMU messages go: ``echo``, else ``warnings.warn`` / the logger."""
    if echo is not None:
        return echo

    def default(line: str) -> None:
        if line.startswith("warning: "):
            warnings.warn(line[len("warning: "):], ScenarioWarning, stacklevel=4)
        else:
            log.warning(line)
    return default


def simulate(scenario: ScenarioLike = None, *, overrides: Overrides = None, out: Optional[PathLike] = None,
             engine: str = "fmpy", progress: bool = False, fmus: Optional[PathLike] = None,
             plots: bool = False, echo: Optional[Echo] = None, adaptive_stop: bool = False,
             max_stop_time: Optional[float] = None, controller_fmu: Optional[PathLike] = None,
             plant_fmu: Optional[PathLike] = None, early_stop: Union[bool, float] = False) -> Result:
    """Co-simulate one scenario (what ``scara-cosim run`` does) and return its ``Result``.

    scenario   a shipped name, a .toml path, a Scenario, or None (thesis-fig13), with ``overrides``
               as for ``load_scenario``;
    out        the result folder to write (result.csv, units.json, scenario.toml, summary.json), or
               None: nothing is written and the columns are kept in memory as the run goes
               (8 bytes x 20 columns per row: 2001 rows for 20 s at Ts = 0.01 s; a very long run is
               better streamed to a folder, whose result.csv ``Result.data`` then reads when asked);
    engine     "fmpy" (this project's master) or "libcosim" (needs libcosimpy; Jacobi-style; it
               writes its SSP package into a temporary folder, removed after the run) or
               "model-exchange" (the Model Exchange plant integrated by the master's own solver;
               ``fmus``: a folder of ``build(fmi_version="3", interface="model-exchange")``);
    progress   a tqdm.auto progress bar, and a note when the FMUs are (re)built;
    fmus       a folder with ScaraPlant.fmu and DsmcController.fmu (default: the project's, built
               when missing or older than their sources);
    plots      also write the thesis' figures into ``out`` (``Result.figures``);
    echo       gets scenario warnings ("warning: ...") and FMU messages, one line each (default:
               ``warnings.warn(ScenarioWarning)`` and the "scara_cosim" logger);
    adaptive_stop  run at least the scenario's stop time, longer where its predicted loop is slow,
               up to ``max_stop_time`` [s] (default: 10 x the stop time or 20000 samples, the
               longer): the sweep's rule (studies/adaptive_stop.py).  The run is the scenario with
               that experiment.stop_time (scenario.toml, ``Result.scenario``); summary.json's
               ``adaptive_stop`` records the rule, the scenario's and the used stop time [s];
    controller_fmu, plant_fmu  an FMU of another tool in that role (as ``load_scenario``);
    early_stop the run ends as soon as its outcome is decided (the sweep's early decisions,
               cosim/decide.py): ``stop_reason`` "decided", and summary.json's ``early_stop`` says by
               which rule (``decided_by``) and when (``t_decided`` [s]).

    Raises ScenarioError for bad input (nothing written), SimulationError when an FMU call failed
    (its ``result`` holds what ran; the folder has result.partial.csv); Ctrl-C (KeyboardInterrupt)
    leaves result.partial.csv and a summary with "complete": false."""
    from scara_cosim import engines
    from scara_cosim.cosim import results

    sc = load_scenario(scenario, overrides, controller_fmu=controller_fmu, plant_fmu=plant_fmu)
    sc, stop_rule = _adaptive(sc, adaptive_stop, max_stop_time, _echo(echo))
    folder = None if out is None else Path(out)
    if plots and folder is None:
        raise ScenarioError("plots=True writes the figures into the result folder: give out=DIR "
                            "(or draw them with Result.plot)")
    store = _store(sc) if folder is None else None
    if sc.fmu_dir is not None and fmus is not None:
        raise ScenarioError(f"fmus={os.fspath(fmus)!r}: the SSP package {sc.source} brings its own FMUs")
    summary = engines.simulate(sc, folder, engine, Path(sc.fmu_dir) if sc.fmu_dir else None if fmus is None
                               else Path(fmus), echo=_echo(echo),
                               progress_bar=progress, quiet=not progress, store=store, early_stop=early_stop)
    if stop_rule is not None:
        summary["adaptive_stop"] = stop_rule
        if folder is not None:
            results.write_json(folder / results.SUMMARY, summary)
    figures: List[Path] = []
    if plots and folder is not None and summary["rows"] > 1:
        from scara_cosim.plots import run_figures
        figures = run_figures.plot_folder(folder)
    ran = engines.ran(engine, sc)
    unit_table = results.units(engines.system_of(sc))
    res = Result(ran, results.as_json(summary), unit_table, folder,
                 store.columns() if store is not None else None, figures, raw_summary=summary)
    if summary["stop_reason"] == "fmu_error":
        raise SimulationError(f"{sc.name}: the co-simulation failed: {summary['message']}", res)
    return res


def _adaptive(sc: Scenario, adaptive_stop: bool, max_stop_time: Optional[float],
              echo: Echo) -> Tuple[Scenario, Optional[Dict[str, Any]]]:
    """(the scenario to run, the adaptive-stop record for summary.json or None)."""
    from scara_cosim.studies import adaptive_stop as adaptive

    if max_stop_time is not None:
        if not adaptive_stop:
            raise ScenarioError(f"--max-stop-time {max_stop_time!r} needs --adaptive-stop "
                                f"(max_stop_time needs adaptive_stop=True)")
        if not (max_stop_time > 0 and max_stop_time < 1e6):
            raise ScenarioError(f"--max-stop-time {max_stop_time!r} must be in (0, 1e6) s")
    if not adaptive_stop:
        return sc, None
    base = sc.experiment["stop_time"]
    stop = adaptive.stop_time(sc, max_stop=max_stop_time)
    rule = {"adaptive": True, "factor": adaptive.FACTOR, "min_samples": adaptive.MIN_SAMPLES,
            "max_stop_time": max_stop_time if max_stop_time is not None else adaptive.default_cap(base, sc.Ts),
            "scenario_stop_time": base, "stop_time": stop}
    if stop != base:
        echo(f"adaptive stop: experiment.stop_time = {base!r} s -> {stop!r} s (the slowest mode of the "
             f"predicted loop, or the classifier's {adaptive.MIN_SAMPLES} samples)")
        sc = load_scenario(sc, {"experiment.stop_time": stop})
    return sc, rule


def _store(sc: Scenario) -> Any:
    from scara_cosim import engines
    from scara_cosim.cosim import runner
    from scara_cosim.cosim.columns import ColumnStore
    system = engines.system_of(sc)
    COLUMNS = ("time",) + tuple(c.name for c in system.columns)
    rows = runner.rows(system)
    try:
        return ColumnStore(COLUMNS, rows)
    except MemoryError:
        raise ScenarioError(f"{sc.name}: {rows:.3g} rows kept in memory need {rows * len(COLUMNS) * 8 / 1e9:.3g} GB: "
                            f"give out=DIR to stream them to result.csv instead") from None


# ------------------------------------------------------------------------------------------ build

def build(out: Optional[PathLike] = None, *, standalone_host: bool = False, fmi_version: str = "2",
          verbose: bool = False, interface: str = "co-simulation") -> BuiltFmus:
    """Build ScaraPlant.fmu and DsmcController.fmu (``scara-cosim build``) and return their two paths
    (TorqueDisturbance.fmu is written beside them).

    out        the folder (default: the checkout's fmus/, or the user cache outside a checkout);
               the same sources always give the same FMUs, byte for byte;
    standalone_host  Linux: loadable by hosts that are not Python (docs/interop.md);
    fmi_version  "2" (FMI 2.0, pythonfmu) or "3" (FMI 3.0, needs pythonfmu3: the extra ``fmi3``);
    verbose    print each FMU built, with its GUID;
    interface  "co-simulation" (default) or "model-exchange": ScaraPlant as an FMI 3.0 Model Exchange FMU
               (fmi_version "3"), beside the FMI 3.0 Co-Simulation controller and disturbance."""
    from scara_cosim.fmutools import build as fmu_build, native_host

    if fmi_version not in ("2", "3"):
        raise ScenarioError(f"fmi_version {fmi_version!r} is not one of '2', '3'")
    if interface not in ("co-simulation", "model-exchange"):
        raise ScenarioError(f"interface {interface!r} is not one of 'co-simulation', 'model-exchange'")
    if interface == "model-exchange" and fmi_version != "3":
        raise ScenarioError("interface 'model-exchange' needs fmi_version '3' (FMI 3.0, pythonfmu3): "
                            "pythonfmu (FMI 2.0) builds Co-Simulation FMUs only")
    lib = None
    try:
        if standalone_host:
            lib = native_host.check()        # refuse before anything is built
        post = native_host.make_standalone if lib else None
        folder = None if out is None else Path(out)
        if interface == "model-exchange":
            from scara_cosim.fmutools import build_fmi3, build_me
            build_fmi3._pythonfmu3()          # refuse before anything is built
            built = build_me.main(folder, quiet=not verbose, postprocess=post)
        elif fmi_version == "3":
            from scara_cosim.fmutools import build_fmi3
            build_fmi3._pythonfmu3()          # refuse before anything is built
            built = build_fmi3.main(folder, quiet=not verbose, postprocess=post)
        else:
            built = fmu_build.main(folder, quiet=not verbose, postprocess=post)
    except (fmu_build.BuildError, native_host.NativeHostError) as exc:
        raise ScenarioError(str(exc)) from None
    if lib is not None and verbose:
        print(f"standalone host: each FMU binary {native_host.describe(lib)}")
    paths = {b.model: Path(b.path) for b in built}
    return BuiltFmus(plant=paths["ScaraPlant"], controller=paths["DsmcController"])
