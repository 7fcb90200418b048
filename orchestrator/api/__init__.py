"""The Python API of scara-cosim: what ``import scara_cosim`` offers (the package's ``__init__``
exports these lazily), and what every command of the CLI calls.

    import scara_cosim
    res = scara_cosim.simulate("thesis-fig13", overrides={"controller.lambda": 10})
    res.data["q1"], res.units["q1"], res.summary["outcome"], res.plot("tracking")

* ``runs.py``     load_scenario, load_package, simulate, build, available_scenarios;
* ``studies.py``  analyze, sweep, reproduce;
* ``result.py``   Result (what simulate returns), SimulationError;
* ``reports.py``  the typed reports and tables (AnalysisReport, SweepTable, ReproduceTable, BuiltFmus);
* ``robustness.py`` study_band, study_chattering, study_encoder, study_estimators, study_chart
  (docs/robustness.md), study_delay (docs/analysis.md);
* ``interop.py``  ssp_parameter_set (docs/interop.md);
* ``identification.py`` identify and its IdentifyReport (docs/identification.md).

Every function refuses bad input with ``ScenarioError`` carrying the same one-line message that
the command line prints after ``scara-cosim CMD: error:``, before anything is written.
"""
from __future__ import annotations

from scara_cosim.api.identification import IdentifyReport, identify
from scara_cosim.api.interop import ssp_parameter_set
from scara_cosim.api.reports import AnalysisReport, BuiltFmus, ReproduceRow, ReproduceTable, SweepTable
from scara_cosim.api.result import Result, SimulationError
from scara_cosim.api.robustness import (
    study_band,
    study_chart,
    study_chattering,
    study_delay,
    study_encoder,
    study_estimators,
)
from scara_cosim.api.runs import ScenarioWarning, available_scenarios, build, load_package, load_scenario, simulate
from scara_cosim.api.studies import analyze, reproduce, sweep
from scara_cosim.errors import ScenarioError
from scara_cosim.system.scenario import Scenario

__all__ = ["Scenario", "ScenarioError", "ScenarioWarning", "Result", "SimulationError", "AnalysisReport",
           "SweepTable", "ReproduceTable", "ReproduceRow", "BuiltFmus", "load_scenario", "load_package",
           "available_scenarios", "simulate", "analyze", "sweep", "reproduce", "build", "ssp_parameter_set",
           "study_band", "study_chattering", "study_encoder", "study_delay", "study_estimators", "study_chart",
           "identify", "IdentifyReport"]
