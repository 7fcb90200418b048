"""``Result``: what ``scara_cosim.simulate`` returns (the columns, units, summary of one co-simulation)."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Sequence, Union

import numpy as np

from scara_cosim.errors import ScenarioError
from scara_cosim.system.scenario import Scenario

if TYPE_CHECKING:
    import pandas
    from matplotlib.figure import Figure

# the thesis' figure set (plots/run_figures.py), by the name Result.plot takes
FIGURE_NAMES = ("tracking", "errors", "sliding", "torques", "phase", "arm")


class Result:
    """One co-simulation (what ``simulate`` returns): every column of result.csv, the units, the summary.

    Without a folder the columns were kept in memory as the run went; with one they were streamed to
    result.csv (memory stays flat however long the run) and ``data`` reads that file the first time it
    is asked for.

    Attributes:
        data: every column by FMI name ("time" [s], "q1" [rad], "tau1" [N.m], ...), one value per plant
            communication point (the plant rate, Ts / plant_substeps), as numpy arrays.
        units: the unit of every column (= units.json).
        summary: the outcome, tail errors, wall time, GUIDs, versions (= summary.json).
        scenario: every value the run used (a ``Scenario``).
        folder: the result folder, or None.
        figures: the figures written with ``plots=True``.
        outcome: "converged", "chattering", "diverged", or None for a run that did not finish.
        complete: True when the run reached its stop time or stopped at a divergence bound.
    """

    def __init__(self, scenario: Scenario, summary: Dict[str, Any], units: Dict[str, str],
                 folder: Optional[Path] = None, columns: Optional[Dict[str, np.ndarray]] = None,
                 figures: Sequence[Path] = (), raw_summary: Optional[Dict[str, Any]] = None) -> None:
        self.scenario = scenario
        self.summary = summary
        self.units = units
        self.folder = folder
        self.figures: List[Path] = list(figures)
        self._columns = columns
        self._raw = raw_summary if raw_summary is not None else summary

    @property
    def data(self) -> Dict[str, np.ndarray]:
        """Every result column by FMI name, as 1-D float arrays of equal length (units: ``units``)."""
        if self._columns is None:
            if self.folder is None:
                raise ScenarioError("this result has no columns (the run kept none)")
            from scara_cosim.cosim import results
            self._columns = results.read_result(self.folder)
        return self._columns

    @property
    def outcome(self) -> Optional[str]:
        """"converged", "chattering", "diverged", or None for a run that did not finish."""
        outcome: Optional[str] = self.summary["outcome"]
        return outcome

    @property
    def complete(self) -> bool:
        """True when the run reached stop_time, stopped at a divergence bound, or had its outcome decided
        early (``early_stop``)."""
        return bool(self.summary["complete"])

    def __repr__(self) -> str:
        rows = self.summary.get("rows")
        where = f", folder={str(self.folder)!r}" if self.folder is not None else ""
        state = self.outcome or self.summary.get("stop_reason")
        return f"<Result {self.summary.get('scenario')}: {state}, {rows} rows{where}>"

    def describe(self) -> str:
        """One line: the outcome and the figures a user looks at first (what ``run`` prints)."""
        s = self._raw
        if "max_abs_e_tail" not in s:           # no loop's outcome (rule none): completed or failed
            text = f"{s['scenario']}: {s['outcome'] or s['stop_reason']}  {s['rows']} rows to t = {_g(s['t_end'])} s"
            if s.get("failure"):
                text += f" ({s['message']})"
        elif s.get("max_abs_s_tail") is None:     # a foreign controller: no s (the tracking rule)
            text = (f"{s['scenario']}: {s['outcome']}  max|e| = {_g(s['max_abs_e_tail'])} rad over the last 20 %, "
                    f"max|tau| = {_g(s['max_abs_tau'])} N.m (outcome from the tracking error and the torque)")
        else:
            text = (f"{s['scenario']}: {s['outcome']}  max|e| = {s['max_abs_e_tail']:.3g} rad, "
                    f"max|s| = {s['max_abs_s_tail']:.3g} rad/s over the last 20 %, "
                    f"max|tau| = {s['max_abs_tau']:.3g} N.m")
        if s.get("t_diverged") is not None:
            text += f"; diverged at t = {s['t_diverged']:.4g} s"
        early = s.get("early_stop") or {}
        if s.get("stop_reason") == "decided":
            text += f"; decided at t = {s['t_end']:.4g} s of {s['stop_time']:.4g} ({early.get('why')})"
        rtf = s.get("real_time_factor")
        text += f"  ({s['wall_time_s']:.2f} s wall" + (f", {rtf:.0f}x real time)" if rtf else ")")
        return text

    def to_pandas(self) -> "pandas.DataFrame":
        """The columns as a pandas DataFrame indexed by time [s].

        Returns:
            The DataFrame; the units are in ``DataFrame.attrs["units"]``.

        Raises:
            ImportError: pandas is not installed (the extra ``pandas``: ``pip install 'scara-cosim[pandas]'``).
        """
        try:
            import pandas
        except ImportError:
            from scara_cosim.fmutools import extras
            raise ImportError(f"Result.to_pandas needs pandas: {extras.install_line('pandas')}") from None
        data = self.data
        frame = pandas.DataFrame({k: v for k, v in data.items() if k != "time"},
                                 index=pandas.Index(data["time"], name="time"))
        frame.attrs["units"] = dict(self.units)
        return frame

    def plot(self, name: Union[str, Sequence[str]] = "tracking") -> "Figure":
        """A matplotlib Figure of one of the thesis' figures, or of columns against time.

        The figure is not attached to pyplot (no window, no global state): in Jupyter it shows as the
        cell's value; elsewhere ``fig.savefig("x.png")``.

        Args:
            name: one of ``FIGURE_NAMES`` ("tracking", "errors", "sliding", "torques", "phase", "arm", as
                ``run`` writes them), or one or more columns, e.g. ``"q1"`` or ``["tau1", "tau2"]``.

        Returns:
            The matplotlib ``Figure``.

        Raises:
            ScenarioError: a name that is neither a figure nor a column (one line listing both).
        """
        names = [name] if isinstance(name, str) else list(name)
        if len(names) == 1 and names[0] in FIGURE_NAMES:
            return self._thesis_figure(names[0])
        unknown = [n for n in names if n not in self.data]
        if unknown or not names:
            raise ScenarioError(f"Result.plot({name!r}): {', '.join(map(repr, unknown)) or 'no name'} is not one of "
                            f"the figures {', '.join(FIGURE_NAMES)} or a column: {', '.join(self.data)}")
        from matplotlib.figure import Figure
        fig = Figure(figsize=(8, 3.2 * len(names)))
        axes = np.atleast_1d(fig.subplots(len(names), 1, sharex=True))
        t = self.data["time"]
        for ax, n in zip(axes, names):
            ax.plot(t, self.data[n], lw=1)
            unit = self.units.get(n, "")
            ax.set_ylabel(f"{n} [{unit}]" if unit else n)
            ax.grid(alpha=0.3)
        axes[-1].set_xlabel("time [s]")
        fig.suptitle(self._title(), fontsize=10)
        fig.tight_layout()
        return fig

    def _title(self) -> str:
        c = self.scenario.controller
        return (f"{self.scenario.name}: {self.outcome}  "
                f"(Ts = {c.get('Ts')} s, lambda = {c.get('lambda')}, phi = {c.get('phi')})")

    def _thesis_figure(self, name: str) -> "Figure":
        from scara_cosim.plots import run_figures
        return run_figures.figure(name, self.data, self.scenario.controller, self.scenario.plant, self._title())


class SimulationError(RuntimeError):
    """The co-simulation failed (an FMU call returned an error); ``result`` holds what ran
    (``result.summary["message"]`` says why, ``result.folder`` has result.partial.csv)."""

    def __init__(self, message: str, result: Result) -> None:
        super().__init__(message)
        self.result = result



def _g(x: Any) -> str:
    return "n/a" if x is None else f"{x:.3g}"
