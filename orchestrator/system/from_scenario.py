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
controller's, the disturbance torques d1, d2 (0 without a disturbance); otherwise every output of every
component (``loop_columns``: its Real outputs, then its Integer, Boolean and Enumeration ones), and, under
a controller of another tool, the reference and the tracking error it is judged on (q1_d, q2_d, e1, e2).
"""
from __future__ import annotations

from typing import Any, Dict, List, Sequence, Tuple

from scara_cosim.fmutools.foreign import to_si
from scara_cosim.system import ours
from scara_cosim.system.model import Column, Component, Outcome, Reference, Signal, System, default_order

ROLES = ("plant", "controller", "disturbance")
MASTER_KEYS = ("sample_period", "sample_period_parameter")      # a controller section's keys for the master
REFERENCE_COLUMNS = ("q1_d", "q2_d", "e1", "e2")


def _steps(sc: Any) -> Dict[str, float]:
    """Each component's communication step [s]: the plant's and the disturbance's Ts / plant_substeps, the
    controller's Ts, another component's its ``step`` (default: the plant's)."""
    m = int(sc.experiment["plant_substeps"])
    Ts = float(sc.Ts)
    out = {"plant": Ts / m, "controller": Ts}
    if sc.disturbance is not None:
        out["disturbance"] = Ts / m
    for name in sc.components:
        out[name] = sc.steps.get(name, Ts / m)
    return out


def period(Ts: float, steps: Dict[str, float]) -> Tuple[float, Dict[str, int]]:
    """(the period [s] of the schedule, each component's steps per period): the shortest common multiple of
    every step (Ts when every step divides it); UserError when the steps have none up to 1000 Ts."""
    from scara_cosim.errors import UserError

    def whole(x: float) -> bool:
        return abs(x - round(x)) <= 1e-9 * max(1.0, abs(x)) and round(x) >= 1

    longest = max(steps.values())
    for n in range(1, 1001):
        P = Ts if n == 1 and longest <= Ts else n * longest
        if all(whole(P / h) for h in steps.values()):
            return P, {name: int(round(P / h)) for name, h in steps.items()}
    raise UserError(f"the components' steps ({', '.join(f'{k} {v!r} s' for k, v in steps.items())}) have no common "
                    f"multiple up to 1000 times the longest: give steps that divide one another")


def _components(sc: Any) -> List[Component]:
    from scara_cosim.controller import variables as controller_vars
    out = []
    _, N = period(float(sc.Ts), _steps(sc))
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
        comp.steps = N[role]
        if role == "controller" and comp.ours:
            d = controller_vars.delay_fraction(values)
            comp.delay = d if 0.0 < d < 1.0 else 0.0
        out.append(comp)
    for name, values in sc.components.items():
        info = sc.fmus.get(name) or sc.foreign[name]
        mine = name in sc.fmus
        desc = ours.describe(info.model_name, info.path) if mine else info
        out.append(Component(name, desc, dict(values), info.path, None, steps=N[name], ours=mine))
    return out


def _columns(sc: Any, comps: List[Component], outcome: Outcome) -> Tuple[Column, ...]:
    by = {c.name: c for c in comps}
    units = {c.name: {n: (v.unit.name if v.unit is not None else "") for n, v in c.info.variables.items()}
             for c in comps}
    if _arm(sc, comps):                                     # our arm: its table, always with d1, d2
        cols = [Column(n, "output", c.name, n, units[c.name][n]) for c in comps[:2] for n in c.output_names()]
        dist = ours.describe("TorqueDisturbance")
        for n in dist.names("output"):
            unit = dist.variables[n].unit
            cols.append(Column(n, "output", "disturbance", n, unit.name if unit else "") if "disturbance" in by
                        else Column(n, "constant", None, None, unit.name if unit else "", 0.0))
        return tuple(cols)
    cols = list(loop_columns(comps))
    if outcome.rule == "tracking":
        taken = {col.name for col in cols}
        if sc.outcome is not None and sc.outcome.get("tracked"):
            names = [t.split(".", 1)[1] for t in sc.outcome["tracked"]]
            refs = [f"{n}_ref" for n in names]
            errs = [f"{n}_error" for n in names]
            units_of = [units[t.split(".", 1)[0]][n] for t, n in zip(sc.outcome["tracked"], names)]
        else:
            refs, errs, units_of = list(REFERENCE_COLUMNS[:2]), list(REFERENCE_COLUMNS[2:]), ["rad", "rad"]
        for q, name in enumerate(refs):
            cols.append(Column(name if name not in taken else f"reference.{name}", "reference", None, None,
                               units_of[q], index=q))
        for q, name in enumerate(errs):
            cols.append(Column(name if name not in taken else f"reference.{name}", "error", None, None,
                               units_of[q], index=q))
    return tuple(cols)


def loop_columns(comps: Sequence[Component]) -> Tuple[Column, ...]:
    """The output columns of a loop: of each component, in order, its Real outputs, then its Integer, Boolean
    and Enumeration outputs (recorded as doubles), each named ``variable`` or, where two components share the
    name, ``component.variable``.  Our plant's derivative counter (``ours.counter``) is no signal: it is
    summary.json's ``n_deriv``, not a column."""
    outs = []
    for c in comps:
        skip = ours.counter(c.info.model_name) if c.ours else None
        outs += [(c, n) for n in c.output_names() + c.other_output_names() if n != skip]
    count: Dict[str, int] = {}
    for _, n in outs:
        count[n] = count.get(n, 0) + 1
    out = []
    for c, n in outs:
        unit = c.info.variables[n].unit
        out.append(Column(f"{c.name}.{n}" if count[n] > 1 else n, "output", c.name, n, unit.name if unit else ""))
    return tuple(out)


def _arm(sc: Any, comps: List[Component]) -> bool:
    """Our arm: our plant under our controller (with our disturbance or none), nothing else."""
    by = {c.name: c for c in comps}
    return by["plant"].ours and by["controller"].ours and not sc.components and (
        "disturbance" not in by or by["disturbance"].ours) and sc.outcome is None


def _signal(text: str, comps: List[Component]) -> Signal:
    comp, var = text.split(".", 1)
    unit = next(c for c in comps if c.name == comp).info.variables[var].unit
    a, b = to_si(unit)
    return Signal(comp, var, a, b)


def _outcome(sc: Any, comps: List[Component]) -> Outcome:
    by = {c.name: c for c in comps}
    ctrl = by["controller"]
    w = sc.wiring
    given = sc.outcome or {}
    rule = given.get("rule", "sliding" if ctrl.ours else "tracking")
    tracked = (tuple(_signal(t, comps) for t in given["tracked"]) if given.get("tracked")
               else tuple(Signal("plant", n, a, b) for n, a, b in w.angles))
    commands = (tuple(_signal(t, comps) for t in given["commands"]) if given.get("commands")
                else tuple(Signal("controller", n, a, b) for n, a, b in w.torques))
    bound = float(given.get("bound", Outcome.bound))
    if rule == "none":
        return Outcome("none", tracked=tracked, commands=commands, bound=bound)
    if rule == "sliding":
        if not ctrl.ours:
            from scara_cosim.errors import UserError
            raise UserError(f"outcome.rule = 'sliding' needs our controller (its sliding variables s1, s2); the "
                            f"controller FMU {ctrl.info.path.name} has none: use 'tracking'")
        return Outcome("sliding", tracked=tracked, sliding=(Signal("controller", "s1"), Signal("controller", "s2")),
                       errors=(Signal("controller", "e1"), Signal("controller", "e2")),
                       commands=(Signal("controller", "tau1"), Signal("controller", "tau2")),
                       phi=float(ctrl.values["phi"]), omega=float(ctrl.values["ref_omega"]), bound=bound)
    ref = sc.reference or {"offset1": 0.0, "amp1": 0.0, "offset2": 0.0, "amp2": 0.0, "omega": 0.0}
    if "reference" in given:
        refs = []
        for r in given["reference"]:
            if isinstance(r, str):
                refs.append(Reference(0.0, 0.0, 0.0, _signal(r, comps)))
            elif isinstance(r, dict):
                refs.append(Reference(r["offset"], r["amp"], r["omega"]))
            else:
                refs.append(Reference(float(r), 0.0, 0.0))
    else:
        cosines = [Reference(ref["offset1"], ref["amp1"], ref["omega"]), Reference(ref["offset2"], ref["amp2"],
                                                                                   ref["omega"])]
        refs = [cosines[q] if q < 2 else Reference(0.0, 0.0, 0.0) for q in range(len(tracked))]
    omega = max((abs(r.omega) for r in refs), default=0.0)
    return Outcome("tracking", tracked=tracked, references=tuple(refs), commands=commands, omega=omega, bound=bound)


def from_scenario(sc: Any) -> System:
    """The system that the scenario ``sc`` describes (its FMUs of our models left to the engine: ``with_fmus``)."""
    comps = _components(sc)
    links = tuple(sc.wiring.links)
    order = default_order(tuple(comps), links)
    # initialisation and steps: the components without inputs, the plant, then the others in exchange order
    sources = [c.name for c in comps if not c.info.names("input") and c.role != "plant"]
    init = tuple(sources + ["plant"] + [n for n in order if n not in sources and n != "plant"])
    outcome = _outcome(sc, comps)
    P, _ = period(float(sc.Ts), _steps(sc))
    stop = float(sc.experiment["stop_time"])
    n = stop / P
    if abs(n - round(n)) > 1e-6 * max(1.0, n):
        from scara_cosim.errors import UserError
        raise UserError(f"experiment.stop_time = {stop!r} is not a whole number of the loop's period {P!r} s "
                        f"(the shortest common multiple of its components' steps)")
    return System(sc.name, tuple(comps), links, P, stop, sc.master["algorithm"], order, init,
                  _columns(sc, comps, outcome), outcome, sc.Ts_source, "arm" if _arm(sc, comps) else "loop",
                  list(sc.warnings), list(sc.notes), sc)
