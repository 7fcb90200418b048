"""The typed values the API returns besides ``Result``: the analysis report, the sweep and
reproduce tables, the built FMUs.  Reports are plain dicts (TypedDict: typed for mypy and IDEs,
``json.dumps`` gives what the CLI prints); tables are lists of row dicts."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Mapping, NamedTuple, NotRequired, Optional, Sequence, TypedDict

if TYPE_CHECKING:
    import pandas

    from scara_cosim.studies.grid import Axis


class LoopReport(TypedDict):
    """One loop of one model: poles [re, im], spectral radius [-], stable, largest stable Ts [s]
    (None: none; inf is None in JSON), the stable interval of lambda Ts [-] from 0 and all of them."""

    poles: List[List[float]]
    spectral_radius: float
    stable: bool
    max_stable_ts: Optional[float]
    stable_lambda_ts: Optional[List[Optional[float]]]
    gain: float
    stable_lambda_ts_all: List[List[Optional[float]]]


class ModelReport(LoopReport):
    """The inside-layer loop (gain beta) of one model, its reaching loop (gain alpha), the prediction."""

    reaching: LoopReport
    prediction: str


class Condition(TypedDict):
    """One of the thesis' design conditions."""

    met: bool
    text: str


# "lambda" is a Python keyword: the functional form
AnalysisInputs = TypedDict("AnalysisInputs", {"lambda": float, "Ts": float, "alpha": float,
                                              "gamma": float, "phi": float})
"""The design analysed: lambda [1/s], Ts [s], alpha [-], gamma [rad/s], phi [rad/s]."""


class AnalysisReport(TypedDict):
    """``scara-cosim analyze --json``.

    Attributes:
        beta: the inside-layer gain alpha + gamma / phi [-].
        lambda_ts: lambda Ts [-].
        inputs: the design analysed (``AnalysisInputs``: lambda [1/s], Ts [s], alpha [-], gamma, phi [rad/s]).
        models: per model ("euler", "zoh", "zoh_delay"; "zoh_fractional" at a delay fraction) its inside
            loop (poles, spectral radius [-], stable, largest stable Ts [s]), its reaching loop and the
            prediction (converged, chattering or diverged).
        conditions: the thesis' design conditions, each met or not, with its text.
        warnings: what the design does that the analysis does not cover.
        applies: with a scenario: the model its setup is (None: none of the three).
        figures: with ``plots=DIR``: the files written.
    """

    beta: float
    lambda_ts: float
    inputs: AnalysisInputs
    models: Dict[str, ModelReport]
    conditions: Dict[str, Condition]
    warnings: List[str]
    applies: NotRequired[Optional[str]]
    figures: NotRequired[List[str]]


ReproduceRow = TypedDict("ReproduceRow", {
    "scenario": str, "setup": str, "Ts": float, "lambda": float, "phi": float, "lambda_Ts": float,
    "beta": float, "outcome": str, "max_abs_e_tail": Optional[float], "max_abs_s_tail": Optional[float],
    "t_diverged": Optional[float], "model": str, "prediction": str, "thesis_outcome": str,
    "thesis_reports": str, "agrees_with_prediction": bool, "agrees_with_thesis": Optional[bool],
    "folder": str})
"""One row of the thesis' table (table.json): the scenario, its setup (thesis, continuous, delayed), Ts [s],
lambda [1/s], phi [rad/s], lambda Ts [-], beta [-], the co-simulated outcome, max |e| [rad] and max |s|
[rad/s] over the tail, the time of divergence [s] (None: none), the model of the setup and its prediction,
what the thesis reports and whether the run agrees with the prediction and with the thesis, and the run's
folder."""


def _frame(rows: Sequence[Mapping[str, object]], columns: Sequence[str]) -> "pandas.DataFrame":
    try:
        import pandas
    except ImportError:
        from scara_cosim.fmutools import extras
        raise ImportError(f"to_pandas needs pandas: {extras.install_line('pandas')}") from None
    return pandas.DataFrame([dict(r) for r in rows], columns=list(columns))


class ReproduceTable(List[ReproduceRow]):
    """The 15 rows of table.json (5 thesis scenarios x 3 setups), plus the Fig. 11 energy check
    (``energy``) and the report folder (``folder``; None when none was kept)."""

    def __init__(self, rows: Sequence[ReproduceRow], energy: Dict[str, Any], folder: Optional[Path]) -> None:
        super().__init__(rows)
        self.energy = energy
        self.folder = folder

    def to_pandas(self) -> "pandas.DataFrame":
        """The rows as a DataFrame (needs pandas)."""
        from scara_cosim.studies.reproduce_report import TABLE_FIELDS
        return _frame(self, TABLE_FIELDS)


class SweepTable(List[Dict[str, Any]]):
    """Every cell of a sweep, in cell order, as sweep.csv holds it; ``.grid(field)`` shapes a field like the
    grid, ``.counts`` has the cells per outcome, ``.axes`` the grid, ``.folder`` the sweep folder (or None).

    Each row: ``id``, the swept parameters by
    SECTION.KEY, outcome, max_abs_e_tail [rad], max_abs_s_tail [rad/s], t_diverged [s], wall_time_s [s],
    stop_time [s], status ("done", "failed", or "inferred": a cell a refined sweep did not co-simulate),
    attempts, error (None where empty)."""

    def __init__(self, rows: Sequence[Dict[str, Any]], columns: Sequence[str], axes: Sequence["Axis"],
                 setup: str, folder: Optional[Path], counts: Mapping[str, int]) -> None:
        super().__init__(rows)
        self.counts = dict(counts)          # cells per outcome (or status, for a failed cell)
        self.columns = list(columns)
        self.axes = list(axes)
        self.setup = setup
        self.folder = folder

    def grid(self, field: str = "outcome") -> Any:
        """``field`` of every cell as a numpy array shaped like the grid (axis 0 = the first parameter)."""
        import numpy as np
        shape = tuple(len(a.values) for a in self.axes)
        return np.array([r.get(field) for r in self], dtype=object).reshape(shape)

    def to_pandas(self) -> "pandas.DataFrame":
        """The rows as a DataFrame (needs pandas)."""
        return _frame(self, self.columns)


class BuiltFmus(NamedTuple):
    """The two FMUs ``build`` wrote (TorqueDisturbance.fmu is beside them); unpack it as
    ``plant, controller = scara_cosim.build()``.

    Attributes:
        plant: the path of ScaraPlant.fmu.
        controller: the path of DsmcController.fmu.
    """

    plant: Path
    controller: Path
