"""A scenario (cosim/scenario.py ``Scenario``: a scenario file with its overrides, checked) as a ``System``.

The components are the scenario's sections: ``plant``, ``controller`` and, with a [disturbance] section,
``disturbance``, each our own model (described by its variable table) or the FMU its section names.  The
plant and the disturbance take ``experiment.plant_substeps`` steps per sample, the controller one; our
controller's fractional delay (0 < controller.delay_fraction < 1) puts t_k + d Ts on the grid.  The links
are the scenario's connections (by name, or [connections], with unit conversions: system/wiring.py).
A section may name our model's FMU by its file (``fmu = PATH``): the component is then ours, from that file.

Initialisation and steps go disturbance, plant, controller; under Gauss-Seidel the controller takes the
plant's outputs at a sample instant before the plant takes its torques.

The columns: for our arm (our plant under our controller) the arm's table, time, the plant's outputs, the
controller's, the disturbance torques d1, d2 (0 without a disturbance); otherwise every Real output of
every component (``component.name`` where two share a name), and, under a controller of another tool, the
reference and the tracking error it is judged on (q1_d, q2_d, e1, e2).
"""
from __future__ import annotations

from typing import Any, Dict, List, Tuple

from scara_cosim.system import ours
from scara_cosim.system.model import Column, Component, Outcome, Reference, Signal, System

ROLES = ("plant", "controller", "disturbance")
MASTER_KEYS = ("sample_period", "sample_period_parameter")      # a controller section's keys for the master
REFERENCE_COLUMNS = ("q1_d", "q2_d", "e1", "e2")


def _components(sc: Any) -> List[Component]:
    from scara_cosim.controller import variables as controller_vars
    out = []
    m = int(sc.experiment["plant_substeps"])
    for role in ROLES:
        values = getattr(sc, role)
        if values is None:
            continue
        foreign = sc.foreign.get(role)
        if foreign is None:
            given = sc.fmus.get(role)          # our model from a file the scenario names, else the engine's
            info = ours.describe(ours.ROLE_MODEL[role], None if given is None else given.path)
            comp = Component(role, info, dict(values), None if given is None else given.path, role, ours=True)
        else:
            kept = {k: v for k, v in values.items() if k not in MASTER_KEYS and k in foreign.variables
                    and foreign.variables[k].causality == "parameter"}
            comp = Component(role, foreign, kept, foreign.path, role, ours=False)
        comp.steps = 1 if role == "controller" else m
        if role == "controller" and comp.ours:
            d = controller_vars.delay_fraction(values)
            comp.delay = d if 0.0 < d < 1.0 else 0.0
        out.append(comp)
    return out


def _columns(sc: Any, comps: List[Component]) -> Tuple[Column, ...]:
    by = {c.name: c for c in comps}
    units = {c.name: {n: (v.unit.name if v.unit is not None else "") for n, v in c.info.variables.items()}
             for c in comps}
    if by["plant"].ours and by["controller"].ours:          # our arm: its table, always with d1, d2
        cols = [Column(n, "output", c.name, n, units[c.name][n]) for c in comps[:2] for n in c.output_names()]
        dist = ours.describe("TorqueDisturbance")
        for n in dist.names("output"):
            unit = dist.variables[n].unit
            cols.append(Column(n, "output", "disturbance", n, unit.name if unit else "") if "disturbance" in by
                        else Column(n, "constant", None, None, unit.name if unit else "", 0.0))
        return tuple(cols)
    outs = [(c.name, n) for c in comps for n in c.output_names()]
    count: Dict[str, int] = {}
    for _, n in outs:
        count[n] = count.get(n, 0) + 1
    cols = [Column(f"{c}.{n}" if count[n] > 1 else n, "output", c, n, units[c][n]) for c, n in outs]
    if not by["controller"].ours:
        taken = {col.name for col in cols}
        for q, name in enumerate(REFERENCE_COLUMNS):
            kind, index = ("reference", q) if q < 2 else ("error", q - 2)
            cols.append(Column(name if name not in taken else f"reference.{name}", kind, None, None, "rad",
                               index=index))
    return tuple(cols)


def _outcome(sc: Any, comps: List[Component]) -> Outcome:
    by = {c.name: c for c in comps}
    ctrl = by["controller"]
    w = sc.wiring
    angles = tuple(Signal("plant", n, a, b) for n, a, b in w.angles)
    if ctrl.ours:
        return Outcome("sliding", tracked=angles, sliding=(Signal("controller", "s1"), Signal("controller", "s2")),
                       errors=(Signal("controller", "e1"), Signal("controller", "e2")),
                       commands=(Signal("controller", "tau1"), Signal("controller", "tau2")),
                       phi=float(ctrl.values["phi"]), omega=float(ctrl.values["ref_omega"]))
    ref = sc.reference
    refs = (Reference(ref["offset1"], ref["amp1"], ref["omega"]), Reference(ref["offset2"], ref["amp2"], ref["omega"]))
    return Outcome("tracking", tracked=angles, references=refs,
                   commands=tuple(Signal("controller", n, a, b) for n, a, b in w.torques), omega=float(ref["omega"]))


def from_scenario(sc: Any) -> System:
    """The system that the scenario ``sc`` describes (its FMUs of our models left to the engine: ``with_fmus``)."""
    comps = _components(sc)
    names = [c.name for c in comps]
    order = tuple(n for n in ("controller", "plant", "disturbance") if n in names)
    init = tuple(n for n in ("disturbance", "plant", "controller") if n in names)
    arm = comps[0].ours and comps[1].ours
    return System(sc.name, tuple(comps), tuple(sc.wiring.links), float(sc.Ts), float(sc.experiment["stop_time"]),
                  sc.master["algorithm"], order, init, _columns(sc, comps), _outcome(sc, comps),
                  sc.Ts_source, "arm" if arm else "loop", list(sc.warnings), list(sc.notes), sc)
