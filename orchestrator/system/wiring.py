"""The connections of a scenario's loop: who drives which input, with which unit conversion.

By default by name: every controller input takes the plant output of the same name (q1, q2, qd1,
qd2), every plant input the controller output of the same name (tau1, tau2), and a
``[disturbance]``'s d1, d2 drive the plant's tau_dist1, tau_dist2.  A ``[connections]`` table
adds or replaces connections, ``"controller.angle1" = "plant.q1"``: the input on the left, the
output that drives it on the right, each named COMPONENT.VARIABLE (plant, controller, disturbance,
or a component of [components.NAME]: a sensor between the plant and the controller, a second
controller).  Each connection carries the linear map between the two ends' declared units
(``foreign.conversion``).

What the loop requires is checked here, before any FMU is instantiated: every controller input
is driven, a plant input is driven, every name exists with the right causality and type, no input
is driven twice; and, for an outcome judged on the joint angles, the plant's q1, q2.  Each refusal
is one line that lists what the FMU has.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Tuple, cast

from scara_cosim.errors import UserError
from scara_cosim.fmutools.foreign import FmuInfo, Var, conversion, did_you_mean, to_si
from scara_cosim.system.model import KINDS, Link

ROLES = ("plant", "controller", "disturbance")
DIST_LINKS = (("tau_dist1", "d1"), ("tau_dist2", "d2"))      # plant input <- disturbance output
TORQUE_INPUTS = ("tau1", "tau2")      # a plant input of these names must be driven


@dataclass(frozen=True)
class Wiring:
    """The loop's connections and the signals its outcome is judged on (in SI units)."""

    links: Tuple[Link, ...]
    angles: Tuple[Tuple[str, float, float], ...]        # plant outputs of q1, q2: (name, a, b) -> rad
    rates: Tuple[Tuple[str, float, float], ...]         # plant outputs of qd1, qd2 -> rad/s (may be empty)
    torques: Tuple[Tuple[str, float, float], ...]       # controller outputs driving the plant -> N.m
    feedthrough: bool                                   # a controller output depends directly on an input

    def into(self, role: str, src_role: str) -> List[Link]:
        """The links into ``role``'s inputs from ``src_role``'s outputs, in order."""
        return [k for k in self.links if k.dst == role and k.src == src_role]


def _var(info: FmuInfo, role: str, name: str, causality: str) -> Var:
    var = info.variables.get(name)
    have = info.names(causality)
    if var is None:
        raise UserError(f"connection: {role}.{name} does not exist{did_you_mean(name, list(info.variables))}; "
                        f"the {role} FMU {info.path.name} has the {causality}s {', '.join(have) or 'none'}")
    if var.causality != causality:
        raise UserError(f"connection: {role}.{name} is {'an' if var.causality[0] in 'aeiou' else 'a'} "
                        f"{var.causality} of {info.path.name}, it must be {'an' if causality[0] in 'aeiou' else 'a'} "
                        f"{causality}; its {causality}s: {', '.join(have) or 'none'}")
    if var.type not in KINDS:
        raise UserError(f"connection: {role}.{name} is {var.type}; only Real, Integer, Boolean and Enumeration "
                        f"variables are connected")
    return var


def _source(dst: str, value: object, given: Dict[Tuple[str, str], Tuple[float, float]],
            names: Tuple[str, ...] = ROLES) -> str:
    """The output of a [connections] entry: ``"plant.q1"``, or ``{from = "plant.q1", factor = F, offset = O}``
    (dst = F * src + O, in place of the conversion the two units give; what an SSP package's
    ``ssc:LinearTransformation`` says)."""
    if not isinstance(value, dict):
        return str(value) if isinstance(value, str) else cast(str, value)     # a non-text one: _split says so
    extra = set(value) - {"from", "factor", "offset"}
    if "from" not in value or extra:
        raise UserError(f"[connections] {dst!r} = {value!r} must be ROLE.NAME or {{from = ROLE.NAME, factor = F, "
                        f"offset = O}}" + (f" (unknown keys: {', '.join(sorted(extra))})" if extra else ""))
    f, o = value.get("factor", 1.0), value.get("offset", 0.0)
    for x in (f, o):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise UserError(f"[connections] {dst!r}: factor and offset must be finite numbers (got {x!r})")
    given[_split(dst, "input", names)] = (float(f), float(o))
    return str(value["from"])


def _split(text: str, what: str, names: Tuple[str, ...] = ROLES) -> Tuple[str, str]:
    if not isinstance(text, str) or "." not in text:
        raise UserError(f"[connections] {what} {text!r} must be COMPONENT.NAME with COMPONENT one of "
                        f"{', '.join(names)}")
    role, name = text.split(".", 1)
    if role not in names:
        raise UserError(f"[connections] {what} {text!r}: unknown component {role!r}{did_you_mean(role, list(names))}; "
                        f"allowed: {', '.join(names)}")
    return role, name


def wire(fmus: Dict[str, FmuInfo], table: Dict[str, str], angles: bool = True) -> Wiring:
    """The connections of the loop ``fmus`` (component name -> description: plant, controller, an optional
    disturbance, any others) with the ``[connections]`` table applied; UserError in one line for a loop that
    cannot run.  ``angles``: the outcome is judged on the joint angles (the plant must have q1, q2)."""
    plant, ctrl = fmus["plant"], fmus["controller"]
    dist = fmus.get("disturbance")
    names = tuple(fmus)
    chosen: Dict[Tuple[str, str], Tuple[str, str]] = {}      # (dst role, dst) -> (src role, src)
    given_map: Dict[Tuple[str, str], Tuple[float, float]] = {}   # (dst role, dst) -> (factor, offset) given
    table = {k: _source(k, v, given_map, names) for k, v in table.items()}
    p_out, c_out = set(plant.names("output")), set(ctrl.names("output"))
    for name in ctrl.names("input"):
        if name in p_out:
            chosen[("controller", name)] = ("plant", name)
    for name in plant.names("input"):
        if name in c_out:
            chosen[("plant", name)] = ("controller", name)
    if dist is not None:
        p_in = plant.names("input")
        given = {_split(k, "input", names)[1] for k in table if _split(k, "input", names)[0] == "plant"}
        targets = [(i, o) for i, o in DIST_LINKS if i in p_in or i in given]
        if not targets and not any(_split(v, "output", names)[0] == "disturbance" for v in table.values()):
            raise UserError(f"the [disturbance] section needs plant inputs tau_dist1, tau_dist2 for the disturbance "
                            f"torques, but the plant FMU {plant.path.name} has none (its inputs: "
                            f"{', '.join(p_in) or 'none'}); remove [disturbance], or connect them in [connections]")
        for i, o in targets:
            chosen[("plant", i)] = ("disturbance", o)
    for dst_text, src_text in table.items():
        d_role, d_name = _split(dst_text, "input", names)
        s_role, s_name = _split(src_text, "output", names)
        if d_role == "disturbance" and not fmus["disturbance"].names("input"):
            raise UserError(f"[connections] {dst_text!r}: the disturbance FMU has no inputs")
        if s_role == "disturbance" and dist is None:
            raise UserError(f"[connections] {dst_text!r} = {src_text!r}: the scenario has no [disturbance] section")
        if d_role == s_role:
            raise UserError(f"[connections] {dst_text!r} = {src_text!r} connects the {d_role} to itself")
        chosen[(d_role, d_name)] = (s_role, s_name)
    links: List[Link] = []
    for (d_role, d_name), (s_role, s_name) in chosen.items():
        dst = _var(fmus[d_role], d_role, d_name, "input")
        src = _var(fmus[s_role], s_role, s_name, "output")
        a, b = given_map.get((d_role, d_name)) or conversion(src.unit, dst.unit,
                                                             f"connection {d_role}.{d_name} = {s_role}.{s_name}")
        links.append(Link(s_role, s_name, d_role, d_name, a, b))
    for name in ctrl.names("input"):
        if ("controller", name) not in chosen and not table:     # with [connections]: it keeps its start value
            raise UserError(f"the controller input {name} is not connected: no plant output of that name; "
                            f"connect it in [connections], e.g. \"controller.{name}\" = \"plant.q1\" (the plant "
                            f"FMU {plant.path.name} outputs {', '.join(plant.names('output')) or 'nothing'})")
    for name in TORQUE_INPUTS:     # the joint torques must be driven where the plant has them
        if name in plant.names("input") and ("plant", name) not in chosen:
            raise UserError(f"the plant input {name} is not connected: the controller FMU {ctrl.path.name} has no "
                            f"output {name}; connect one in [connections], e.g. \"plant.{name}\" = "
                            f"\"controller.NAME\" (its outputs: {', '.join(ctrl.names('output')) or 'none'})")
    into_plant = [k for k in links if k.dst == "plant" and k.src == "controller"]
    if not any(k.dst == "plant" for k in links):
        raise UserError(f"no controller output drives the plant: the plant FMU {plant.path.name} has the inputs "
                        f"{', '.join(plant.names('input')) or 'none'} and the controller FMU {ctrl.path.name} the "
                        f"outputs {', '.join(ctrl.names('output')) or 'none'}; connect them in [connections], "
                        f"e.g. \"plant.tau1\" = \"controller.{(ctrl.names('output') or ['torque1'])[0]}\"")
    return Wiring(tuple(links), _signals(plant, ("q1", "q2"), "rad", links, "angles") if angles else (),
                  _rates(plant, links) if angles else (), _torques(into_plant, ctrl),
                  ctrl.direct_feedthrough([k.src_var for k in into_plant], ctrl.names("input")))


def _si(var: Var) -> Tuple[str, float, float]:
    a, b = to_si(var.unit)
    return var.name, a, b


def _signals(plant: FmuInfo, names: Tuple[str, str], unit: str, links: List[Link], what: str
             ) -> Tuple[Tuple[str, float, float], ...]:
    """The plant outputs ``names``, or those that drive the controller inputs of those names."""
    out = []
    for name in names:
        var = plant.variables.get(name)
        if var is None or var.causality != "output":
            src = [k.src_var for k in links if k.dst == "controller" and k.dst_var == name and k.src == "plant"]
            var = plant.variables.get(src[0]) if src else None
        if var is None:
            if what == "rates":
                return ()
            raise UserError(f"the plant FMU {plant.path.name} has no output {name} (the joint {what}, in {unit} or "
                            f"a unit that converts), and none drives a controller input {name}; its outputs: "
                            f"{', '.join(plant.names('output')) or 'none'}")
        out.append(_si(var))
    return tuple(out)


def _rates(plant: FmuInfo, links: List[Link]) -> Tuple[Tuple[str, float, float], ...]:
    return _signals(plant, ("qd1", "qd2"), "rad/s", links, "rates")


def _torques(into_plant: List[Link], ctrl: FmuInfo) -> Tuple[Tuple[str, float, float], ...]:
    """The controller outputs that drive the plant's tau1, tau2 (else the first two that drive it), in N.m."""
    by_dst = {k.dst_var: k for k in into_plant}
    chosen = [by_dst[n] for n in ("tau1", "tau2") if n in by_dst] or into_plant[:2]
    return tuple(_si(ctrl.variables[k.src_var]) for k in chosen)
