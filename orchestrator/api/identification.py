"""The API's identification (docs/identification.md): ``identify`` (``scara-cosim identify``)."""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, NotRequired, Optional, TypedDict, Union, cast


class BaseParameter(TypedDict):
    """One base parameter: its expression in the physical parameters, unit, estimate and standard
    error; the nominal model's value and, for a simulated run, the plant's, the error, the error in
    standard errors and whether it meets the target (within 1 % or 3 standard errors)."""

    name: str
    expression: str
    unit: str
    estimate: float
    std_error: float
    nominal: Optional[float]
    plant: Optional[float]
    error: Optional[float]
    rel_error: Optional[float]
    n_se: Optional[float]
    within_target: Optional[bool]


class PayloadEstimate(TypedDict):
    """The tip mass [kg] that, with the nominal model's links, explains a, b, d; its standard error,
    the nominal model's payload, the chi-square (2 degrees of freedom) of what it leaves, and for a
    simulated run the plant's payload [kg]."""

    estimate: float
    std_error: float
    nominal: float
    chi2: float
    dof: int
    plant: NotRequired[float]


class Identifiability(TypedDict):
    """The physical parameters identifiable one by one, and for the others the base parameters
    they enter (only their combinations are identifiable)."""

    identifiable: List[str]
    only_in_combination: Dict[str, List[str]]


class IdentifyReport(TypedDict):
    """``scara-cosim identify --json``: Ts [s], the loop delay [-], samples used, the start left out [s], the smoother's
    window [samples, s] and degree, the base parameters, identifiability, the payload, the estimates'
    correlation matrix [-] (in the order of ``base``), the residual
    RMS per joint [N.m], the regressor's condition number, the identified nominal model (controller
    parameter values) and the scenario written (None: none)."""

    source: str
    Ts: float
    loop_delay: float
    samples: int
    skipped_s: float
    window_samples: int
    window_s: float
    order: int
    angles: str
    base: List[BaseParameter]
    individual: Identifiability
    payload: PayloadEstimate
    correlation: List[List[float]]
    residual_rms: List[float]
    condition: float
    nominal_model: Dict[str, float]
    scenario: Optional[str]


def identify(source: Union[str, Path], out: Union[str, Path, None] = None, *, base: Optional[str] = None,
             window: float = 0.2, skip: float = 1.0) -> IdentifyReport:
    """The arm's base parameters, with standard errors, from a logged run (``scara-cosim identify``).

    Args:
        source: a result folder of ``simulate``/``run`` (result.csv, scenario.toml) or a CSV with one row
            per sample.
        out: the scenario (TOML) to write, whose controller nominal model is the identified one (None:
            nothing written).
        base: the scenario it starts from (default: the logged run's; its plant is the logged run's).
        window: the smoother's window [s].
        skip: the start of the log left out [s] (the reaching phase from rest).

    Returns:
        The ``IdentifyReport``: the base parameters a, b, d and the friction with standard errors, the
        payload estimate [kg], the residuals [N.m] and the scenario written.

    Raises:
        ScenarioError: too few samples, a parameter the run does not excite, missing columns or NaN
            (one line), before anything is written.
    """
    from scara_cosim.studies import identify as identify_mod
    rep = identify_mod.identify(Path(source), None if out is None else Path(out), base, window, skip)
    return cast(IdentifyReport, rep)
