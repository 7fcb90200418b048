"""scara-cosim: FMI 2.0 co-simulation of a two-link SCARA arm under discrete-time sliding mode control.

The public API (``scara_cosim.api``) is imported on first use, so that
``import scara_cosim`` (and every FMU runtime module below it) stays cheap:

    import scara_cosim
    sc = scara_cosim.load_scenario("thesis-fig25", {"controller.lambda": 10})
    res = scara_cosim.simulate(sc)            # res.data, res.units, res.summary, res.plot("tracking")

The code's rooms are described in docs/architecture.md.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, List

if TYPE_CHECKING:      # what type checkers and IDEs see; at run time __getattr__ imports them on first use
    from scara_cosim.api import (
        AnalysisReport as AnalysisReport,
        BuiltFmus as BuiltFmus,
        IdentifyReport as IdentifyReport,
        ReproduceRow as ReproduceRow,
        ReproduceTable as ReproduceTable,
        Result as Result,
        Scenario as Scenario,
        ScenarioError as ScenarioError,
        ScenarioWarning as ScenarioWarning,
        SimulationError as SimulationError,
        SweepTable as SweepTable,
        analyze as analyze,
        available_scenarios as available_scenarios,
        build as build,
        identify as identify,
        load_package as load_package,
        load_scenario as load_scenario,
        reproduce as reproduce,
        simulate as simulate,
        ssp_parameter_set as ssp_parameter_set,
        study_band as study_band,
        study_chart as study_chart,
        study_chattering as study_chattering,
        study_delay as study_delay,
        study_encoder as study_encoder,
        study_estimators as study_estimators,
        sweep as sweep,
    )

_API = ("Scenario", "ScenarioError", "ScenarioWarning", "Result", "SimulationError", "AnalysisReport",
        "SweepTable", "ReproduceTable", "ReproduceRow", "BuiltFmus", "load_scenario", "load_package",
        "available_scenarios", "simulate", "analyze", "sweep", "reproduce", "build", "ssp_parameter_set",
        "study_band", "study_chattering", "study_encoder", "study_delay", "study_estimators", "study_chart",
        "identify", "IdentifyReport")

__all__ = list(_API) + ["__version__"]


def __getattr__(name: str) -> Any:
    if name in _API:
        from scara_cosim import api
        value = getattr(api, name)
        globals()[name] = value         # found at once next time
        return value
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version
        try:
            return version("scara-cosim")
        except PackageNotFoundError:
            return "unknown"
    raise AttributeError(f"module 'scara_cosim' has no attribute {name!r}")


def __dir__() -> List[str]:
    return sorted(list(globals()) + __all__)
