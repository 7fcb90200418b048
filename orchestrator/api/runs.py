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
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

from scara_cosim.api import folders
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
    """Names of the shipped scenarios.

    Returns:
        The names ``load_scenario`` and ``simulate`` take, e.g. "thesis-fig13", "robust-payload".
    """
    return scenarios.available()


def load_scenario(name_or_path: ScenarioLike = None, overrides: Overrides = None, *,
                  controller_fmu: Optional[PathLike] = None, plant_fmu: Optional[PathLike] = None) -> Scenario:
    """A validated scenario, every value a run uses (defaults included).

    Args:
        name_or_path: a shipped scenario's name (``"thesis-fig25"``; ``available_scenarios()``), a .toml
            file, an SSP package (.ssp), a ``Scenario`` (checked again, e.g. after editing its dicts), or
            None (thesis-fig13).
        overrides: values by ``"SECTION.KEY"``, e.g. ``{"controller.lambda": 10, "plant.integrator": 1}``
            (or the ``--set`` texts ``["controller.lambda=10"]``), checked exactly as ``--set`` is; in the
            FMUs' units (Ts [s], lambda [1/s], angles [rad]).
        controller_fmu: an FMU of another tool as the controller (FMI 1.0, 2.0 or 3.0 Co-Simulation; a
            relative path is relative to the working folder); the section's values are checked against its model
            description (docs/foreign.md).
        plant_fmu: the same for the plant.

    Returns:
        The resolved ``Scenario`` (``sc.controller["Ts"]``, ``sc.as_dict()``, ``sc.to_toml()``).

    Raises:
        ScenarioError: one line naming the key, the value and what is allowed; an SSP package of another
            tool, which is a system of its own (``load_package`` reads it, ``simulate`` runs it).
    """
    sc = load(name_or_path, overrides, controller_fmu=controller_fmu, plant_fmu=plant_fmu)
    if not isinstance(sc, Scenario):
        raise ScenarioError(f"{name_or_path}: an SSP package of another tool is a system, not a scenario "
                            f"of the arm: read it with load_package, or run it with simulate")
    return sc


def load(name_or_path: ScenarioLike = None, overrides: Overrides = None, *,
         controller_fmu: Optional[PathLike] = None, plant_fmu: Optional[PathLike] = None,
         roles: Sequence[str] = ()) -> Any:
    """What ``run`` runs: a scenario (as ``load_scenario``), or the ``System`` of another tool's SSP package (a
    .ssp archive, a package folder, a .ssd file, or a system file whose ``package`` names one; ``roles``:
    ``["controller=NAME", ...]``, as ``load_package``)."""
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
    package = _package(name_or_path)
    if package is not None:
        if plant_fmu is not None or controller_fmu is not None:
            raise ScenarioError("an SSP package brings its own FMUs: swap one in the package, or run a scenario "
                                "with --plant-fmu/--controller-fmu")
        return _load_package(package[0], sets, values, package[1], roles)
    return scenarios.load(None if name_or_path is None else os.fspath(name_or_path), sets, values,
                          plant_fmu=None if plant_fmu is None else os.fspath(plant_fmu),
                          controller_fmu=None if controller_fmu is None else os.fspath(controller_fmu))


def _package(name_or_path: Any) -> Optional[Tuple[Path, Optional[Path]]]:
    """(package, system file) when ``name_or_path`` names an SSP package or a system file of one, else None."""
    from scara_cosim.interop import ssp_system
    if not isinstance(name_or_path, (str, os.PathLike)):
        return None
    p = Path(os.fspath(name_or_path))
    if ssp_system.is_package(p):
        return p, None
    if p.suffix.lower() == ".toml" and p.is_file():
        import tomllib
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):      # UnicodeDecodeError, TOMLDecodeError, too many digits
            return None                     # scenario.load says what is wrong with it
        if isinstance(data.get("package"), str):
            return (p.parent / data["package"]), p
    return None


def _toml_keys(path: Path) -> List[str]:
    import tomllib
    try:
        return list(tomllib.loads(path.read_text(encoding="utf-8")))
    except (OSError, ValueError):
        return ["?"]                       # not a roles file: the system file's reader says what is wrong


def load_package(path: PathLike, overrides: Overrides = None, *, system_file: Optional[PathLike] = None,
                 roles: Sequence[str] = ()) -> Any:
    """An SSP package as what runs it (``simulate`` takes either).

    Args:
        path: a .ssp archive, an unzipped package folder, or a .ssd file.
        overrides: values by ``"COMPONENT.VARIABLE"`` (or ``"steps.COMPONENT"`` [s], ``"experiment.stop_time"``
            [s]), or the ``--set`` texts; for a package of our arm, by ``"SECTION.KEY"`` as for ``load_scenario``.
        system_file: a system.toml with roles, steps, connections and the outcome (default: the one beside the
            package, if any; docs/interop.md).
        roles: ``["controller=NAME", ...]``, as ``--role``.

    Returns:
        A package of our arm (one of this project's models in it): the ``Scenario`` that exported it (bit for
        bit). Any other: its ``System``, read directly (nested systems, any number of components, no roles
        needed): ``system.components``, ``system.links``, ``system.period`` [s], ``system.stop_time`` [s].

    Raises:
        ScenarioError: one line naming what the package holds that cannot run, and the remedy.
    """
    sets, values = _split(overrides)
    return _load_package(path, sets, values, system_file, roles)


def _load_package(path: PathLike, sets: Sequence[str] = (), values: Optional[Mapping[str, Any]] = None,
                  system_file: Optional[PathLike] = None, roles: Sequence[str] = ()) -> Any:
    """``load_package`` with the overrides split into ``--set`` texts and values."""
    from scara_cosim.interop import ssp_options, ssp_scenario, ssp_system
    p = Path(os.fspath(path))
    beside = ssp_options.beside(p)
    keys = set(_toml_keys(beside)) if beside.is_file() else set()
    more = ssp_options.is_system_file(beside) and keys - {"roles"}   # a system file, not our arm's roles file
    if p.suffix.lower() == ".ssp" and system_file is None and not roles and not more and \
            ssp_system.has_our_models(p):
        return ssp_scenario.load(p, sets, values)[0]
    return ssp_system.load(p, sets, values, None if system_file is None else Path(os.fspath(system_file)), roles)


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


def check_early_stop(early_stop: Any, seconds: bool) -> None:
    """ScenarioError (one line) unless ``early_stop`` is True or False (or, with ``seconds``, a time
    T > 0 [s] whose tail decides)."""
    if isinstance(early_stop, bool):
        return
    if seconds and isinstance(early_stop, (int, float)) and 0 < early_stop < 1e6:
        return
    allowed = "True, False or a time T in (0, 1e6) s" if seconds else "True or False"
    raise ScenarioError(f"early_stop={early_stop!r}: must be {allowed}")


def simulate(scenario: ScenarioLike = None, *, overrides: Overrides = None, out: Optional[PathLike] = None,
             engine: str = "fmpy", progress: bool = False, fmus: Optional[PathLike] = None,
             plots: bool = False, echo: Optional[Echo] = None, adaptive_stop: bool = False,
             max_stop_time: Optional[float] = None, controller_fmu: Optional[PathLike] = None,
             plant_fmu: Optional[PathLike] = None, early_stop: Union[bool, float] = False) -> Result:
    """Co-simulate one scenario (what ``scara-cosim run`` does) and return its ``Result``.

    Args:
        scenario: a shipped name, a .toml path, an SSP package, a ``Scenario``, or None (thesis-fig13).
        overrides: values by ``"SECTION.KEY"``, as for ``load_scenario``.
        out: the result folder to write (result.csv, units.json, scenario.toml, summary.json), or None:
            nothing is written and the columns are kept in memory (8 bytes x 20 columns a row: 2001 rows
            for 20 s at Ts = 0.01 s; a very long run is better streamed to a folder). A folder that holds
            another kind of result is refused (docs/guide/run.md, "Where results go").
        engine: "fmpy" (this project's master), "libcosim" (needs the extra ``interop``; Jacobi-style) or
            "model-exchange" (the Model Exchange plant integrated by scipy between the samples; needs the
            extra ``model-exchange``).
        progress: a tqdm.auto progress bar (it renders in Jupyter too), and a note when the FMUs are
            (re)built.
        fmus: a folder with ScaraPlant.fmu and DsmcController.fmu (default: the project's, built when
            missing or older than their sources).
        plots: also write the thesis' six figures into ``out`` (``Result.figures``).
        echo: gets scenario warnings ("warning: ...") and FMU messages, one line each (default:
            ``warnings.warn(ScenarioWarning)`` and the "scara_cosim" logger).
        adaptive_stop: run at least the scenario's stop time, longer where its predicted loop is slow
            (the sweep's rule, studies/adaptive_stop.py); summary.json's ``adaptive_stop`` records it.
        max_stop_time: with ``adaptive_stop``, the longest stop time [s] (default: 10 x the stop time or
            20000 samples, the longer).
        controller_fmu: an FMU of another tool as the controller (as ``load_scenario``).
        plant_fmu: an FMU of another tool as the plant.
        early_stop: the run ends as soon as its outcome is decided (the sweep's early decisions,
            cosim/decide.py): ``stop_reason`` "decided", and summary.json's ``early_stop`` says by which
            rule (``decided_by``) and when (``t_decided`` [s]); a time T [s] instead of True: decided on
            the tail of a run of T. False (the default): the run goes to its stop time.

    Returns:
        The run's ``Result``: ``data`` (every column by FMI name), ``units``, ``summary``, ``plot()``.

    Raises:
        ScenarioError: bad input (one line), before anything is written.
        SimulationError: an FMU call failed; its ``result`` holds what ran (the folder has
            result.partial.csv). Ctrl-C (KeyboardInterrupt) leaves result.partial.csv and a summary
            with "complete": false.
    """
    from scara_cosim import engines
    from scara_cosim.cosim import results
    from scara_cosim.system.model import System
    check_early_stop(early_stop, seconds=True)
    sc = scenario if isinstance(scenario, System) and overrides is None else load(
        scenario, overrides, controller_fmu=controller_fmu, plant_fmu=plant_fmu)
    if isinstance(sc, System):
        if adaptive_stop:
            raise ScenarioError(f"{sc.name}: adaptive_stop predicts our arm's loop; this system is read from an "
                                f"SSP package: give its stop time (experiment.stop_time)")
        stop_rule = None
    else:
        sc, stop_rule = _adaptive(sc, adaptive_stop, max_stop_time, _echo(echo))
    folder = None if out is None else Path(out)
    if plots and folder is None:
        raise ScenarioError("plots=True writes the figures into the result folder: give out=DIR "
                            "(or draw them with Result.plot)")
    store = _store(sc) if folder is None else None
    if engine == "model-exchange":
        from scara_cosim.fmutools import extras
        extras.require("model-exchange", "the engine 'model-exchange'")
    kind = folders.run_kind(sc, engine)
    if folder is not None:
        folders.check_run_folder(folder, kind)
    fmu_dir = getattr(sc, "fmu_dir", None)
    if fmu_dir is not None and fmus is not None:
        raise ScenarioError(f"fmus={os.fspath(fmus)!r}: the SSP package {sc.source} brings its own FMUs")
    summary = engines.simulate(sc, folder, engine, Path(fmu_dir) if fmu_dir else None if fmus is None
                               else Path(fmus), echo=_echo(echo),
                               progress_bar=progress, quiet=not progress, store=store, early_stop=early_stop)
    if stop_rule is not None:
        summary["adaptive_stop"] = stop_rule
    if kind != folders.plain_kind(sc.name):       # what the run (and its folder) is the result of, where it is
        summary[folders.KIND_KEY] = kind          # not our FMUs through our master (their summary stays as it was)
    if folder is not None and (folder / results.SUMMARY).is_file() and (stop_rule is not None or
                                                                        folders.KIND_KEY in summary):
        results.write_json(folder / results.SUMMARY, summary)
    figures: List[Path] = []
    if plots and folder is not None and summary["rows"] > 1 and not isinstance(sc, System):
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
    """Build ScaraPlant.fmu and DsmcController.fmu (``scara-cosim build``), TorqueDisturbance.fmu beside them.

    Args:
        out: the folder (default: the checkout's fmus/, or the user cache outside a checkout); the same
            sources always give the same FMUs, byte for byte.
        standalone_host: Linux: FMUs loadable by hosts that are not Python (docs/interop.md; needs gcc
            and patchelf).
        fmi_version: "2" (FMI 2.0, pythonfmu) or "3" (FMI 3.0, pythonfmu3: the extra ``fmi3``).
        verbose: print each FMU built, with its GUID.
        interface: "co-simulation" (default) or "model-exchange": ScaraPlant as an FMI 3.0 Model Exchange
            FMU (fmi_version "3"), beside the FMI 3.0 Co-Simulation controller and disturbance.

    Returns:
        The paths of the plant and the controller FMU (``BuiltFmus``).

    Raises:
        ScenarioError: a bad option, or a build that cannot be done here (one line).
    """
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
