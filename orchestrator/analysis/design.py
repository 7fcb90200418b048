"""The design that the analysis looks at, and its ``analyze --json`` result.

The five values (lambda [1/s], Ts [s], alpha [-], gamma [rad/s], phi [rad/s])
come from the controller's defaults (the thesis' Fig. 13 design), or from a
scenario with its overrides; values given explicitly win.  A scenario also says
which model its setup is (``linear.model_for``): its master, computation delay
and plant integrator.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Dict, List, Mapping, Optional, Sequence

from scara_cosim.analysis import laws, linear
from scara_cosim.controller import variables as controller_vars
from scara_cosim.errors import UserError
from scara_cosim.fmi_runtime import spec

if TYPE_CHECKING:
    from scara_cosim.system.scenario import Scenario

KEYS = ("lambda", "Ts", "alpha", "gamma", "phi")     # controller parameters the analysis uses


@dataclass
class Design:
    """The five design values by controller key, the scenario's warnings, and the model its setup is."""

    values: Dict[str, float]
    warnings: List[str] = field(default_factory=list)
    applies: Optional[str] = None          # model name, or None (also for no scenario)
    from_scenario: bool = False
    law: str = "thesis"                    # the controller's law by name (laws.LAWS)
    delay_fraction: float = 0.0            # the computation delay d [-] (zoh_fractional is analysed at d)


def design(name: Optional[str] = None, sets: Sequence[str] = (), given: Optional[Mapping[str, Optional[float]]] = None,
           overrides: Optional[Mapping[str, Any]] = None, law: Any = None,
           delay_fraction: Optional[float] = None) -> Design:
    """The design of scenario ``name`` with ``sets``/``overrides`` (when any of the three is given; None
    alone: the defaults), then the ``given`` values by controller key (None: not given), each checked;
    ``law`` (name or its number) and ``delay_fraction`` [-], when given, replace the scenario's."""
    if name is not None or sets or overrides:
        from scara_cosim.system import scenario
        return of_scenario(scenario.load(name, sets, overrides), given, law, delay_fraction)
    d = Design({key: controller_vars.ROWS[key].start for key in KEYS})
    return _given(d, given, law, delay_fraction)


def of_scenario(sc: "Scenario", given: Optional[Mapping[str, Optional[float]]] = None, law: Any = None,
                delay_fraction: Optional[float] = None) -> Design:
    """The design of a loaded scenario, then the ``given`` values by controller key, ``law`` and
    ``delay_fraction`` [-], each checked.  A foreign controller has none of our law's design values:
    refused; with a foreign plant our law is analysed on its own models (a warning says so)."""
    from scara_cosim.errors import UserError
    from scara_cosim.plant import variables as plant_vars
    if "controller" in sc.foreign:
        raise UserError(f"analyze is the linear analysis of our DSMC law; the controller of {sc.name} is the foreign "
                        f"FMU {sc.foreign['controller'].path.name}, which it cannot describe: map that loop by "
                        f"co-simulation with 'scara-cosim sweep' instead")
    if "plant" in sc.foreign:
        sc = _with_our_plant(sc)
    euler, algorithm = sc.plant["integrator"] == plant_vars.EULER, sc.master["algorithm"]
    m = sc.experiment["plant_substeps"]
    warnings = list(sc.warnings)
    if euler and m != 1:
        warnings.append(f"plant.integrator = 1 (forward Euler) with experiment.plant_substeps = {m}: the plant takes "
                        f"{m} Euler steps per sample, which no analysis model describes (model euler is the thesis' "
                        f"difference model, plant_substeps = 1); the predictions below are not this setup's")
    d = Design({key: sc.controller[key] for key in KEYS}, warnings,
               linear.model_for(sc.controller["computation_delay"], algorithm, euler, m), True,
               laws.LAWS[sc.controller["law"]], controller_vars.delay_fraction(sc.controller))
    d = _given(d, given, law, delay_fraction)
    d.applies = laws.model_for(d.delay_fraction, algorithm, euler, m)
    return d


def _given(d: Design, given: Optional[Mapping[str, Optional[float]]], law: Any = None,
           delay_fraction: Optional[float] = None) -> Design:
    """``d`` with the ``given`` controller values, ``law`` (name or its number) and ``delay_fraction``, each checked."""
    for key, value in (given or {}).items():
        if value is not None:
            msg = spec.problem("controller", controller_vars.ROWS[key], value)
            if msg:
                raise UserError(msg)
            d.values[key] = value
    if law is not None:
        try:
            d.law = laws.law_name(int(law) if isinstance(law, str) and law.isdigit() else law)
        except ValueError:
            raise UserError(f"--law {law!r} is not one of {', '.join(laws.LAWS)} or "
                            f"{', '.join(map(str, range(len(laws.LAWS))))}") from None
    if delay_fraction is not None:
        msg = spec.problem("controller", controller_vars.ROWS["delay_fraction"], delay_fraction)
        if msg:
            raise UserError(msg)
        d.delay_fraction = float(delay_fraction)
    return d


def analyze(d: Design) -> Dict[str, Any]:
    """``linear.analyze`` of the design, with the scenario's warnings first and, for a scenario, ``applies``."""
    v = d.values
    result = laws.analyze(v["lambda"], v["Ts"], v["alpha"], v["gamma"], v["phi"], d.law, d.delay_fraction)
    result["warnings"] = d.warnings + [w for w in result["warnings"] if w not in d.warnings]
    if d.from_scenario:
        result["applies"] = d.applies
    return result


def _with_our_plant(sc: "Scenario") -> "Scenario":
    """``sc`` with our plant's default values in place of a foreign plant's (the models describe our law
    with the controller's nominal arm; which plant the loop has does not enter them), and a warning."""
    import dataclasses

    from scara_cosim.fmi_runtime import spec
    from scara_cosim.plant import variables as plant_vars
    name = sc.foreign["plant"].path.name
    return dataclasses.replace(sc, plant=spec.defaults(plant_vars.TABLE), foreign={},
                               warnings=list(sc.warnings) + [
                                   f"the plant is the foreign FMU {name}: the analysis describes our law on the "
                                   f"models of section 4 (the controller's nominal arm, an accurate plant), not "
                                   f"{name}"])
