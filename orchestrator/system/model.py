"""The model of a co-simulated system: its components, the links between them, its timing, its master
algorithm, what is recorded and what its outcome is judged on.

One ``System`` is what every source is read into (a scenario file with ``--set``, the CLI's FMU flags,
an SSP package, the Python API) and what everything downstream reads: the master, the result table,
the summary, the SSP and closed-loop FMU exports, libcosim.

* a **component** is one FMU instance: its name (unique in the system), what its model description
  says (``info``; our own FMUs are described from their variable tables, which also write their model
  descriptions), the values set before initialisation, its interface (Co-Simulation, or Model
  Exchange integrated by the master), and its rate: it takes ``steps`` communication steps per period.
  A component with ``delay`` d (0 < d < 1) shows the result of each step from the fraction d of it on
  (our controller's fractional computation delay): t_k + d h is then a communication point too.
* a **link** sets an input from an output: ``dst.dst_var = factor * src.src_var + offset`` (a unit
  conversion, an SSP LinearTransformation), or, for Integer, Enumeration and Boolean values, through a
  ``table`` of (source value, target value) pairs (an SSP mapping transformation; a value the table does
  not list passes as it is); without either the value is copied as it is.
* the **timing**: the period [s] (the controller's sample period Ts) and the stop time [s], a whole
  number of periods; component i steps period / steps_i.  Every time is computed from indices.
* the **algorithm**: Gauss-Seidel (components exchange in ``order`` at each point: each takes the
  newest outputs of those before it) or Jacobi (every input from the outputs of the last step).
* the **columns** of the result table, and the **outcome** rule with the signals it is judged on.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

from scara_cosim.fmutools.foreign import FmuInfo

ALGORITHMS = ("gauss-seidel", "jacobi")
KINDS = ("Real", "Integer", "Boolean", "Enumeration")     # the kinds of values links carry
INTERFACES = ("cs", "me")
RULES = ("sliding", "tracking", "none")


@dataclass(frozen=True)
class Link:
    """``dst.dst_var = factor * src.src_var + offset``: an input of one component set from an output of another;
    ``table``: (source value, target value) pairs an Integer, Enumeration or Boolean value is mapped through
    (a value not listed passes as it is)."""

    src: str
    src_var: str
    dst: str
    dst_var: str
    factor: float = 1.0
    offset: float = 0.0
    table: Tuple[Tuple[Any, Any], ...] = ()

    @property
    def identity(self) -> bool:
        """No transform and no table: the value is copied as it is."""
        return self.factor == 1.0 and self.offset == 0.0 and not self.table

    def mapped(self, value: Any) -> Any:
        """``value`` through the link's table (as it is when the table does not list it; a Boolean table's
        keys are true and false, which equal 1 and 0)."""
        for a, b in self.table:
            if a == value:
                return b
        return value


@dataclass
class Component:
    """One FMU instance of the system."""

    name: str
    info: FmuInfo                       # what its model description says
    values: Dict[str, Any]              # set before initialisation, by variable name (parameters, start values)
    fmu: Optional[Path] = None          # the FMU file; None: our model info.model_name from the engine's FMU set
    role: Optional[str] = None          # "plant", "controller", "disturbance", ... (None: any component)
    steps: int = 1                      # communication steps per period of the system
    delay: float = 0.0                  # 0 < delay < 1: a step's result shows from this fraction of it on
    interface: str = "cs"               # "cs" (Co-Simulation) | "me" (Model Exchange, integrated by the master)
    ours: bool = False                  # one of this project's models (recognised from its model description)

    def output_names(self) -> List[str]:
        """Its Real (double) outputs, in model description order."""
        return [v.name for v in self.info.variables.values()
                if v.causality == "output" and v.type == "Real" and v.raw in ("", "Real", "Float64")]

    def other_output_names(self) -> List[str]:
        """Its outputs that are not Real (double) values but can be recorded and linked: Integer, Boolean,
        Enumeration and FMI 3.0's Float32, in model description order."""
        real = set(self.output_names())
        return [v.name for v in self.info.variables.values() if v.causality == "output" and v.name not in real
                and v.type in KINDS]


@dataclass(frozen=True)
class Column:
    """One column of the result table after time.

    ``kind``: "output" (``component.variable`` as the component outputs it), "constant" (``value``,
    e.g. a disturbance torque of a system without a disturbance), "reference" (the declared reference of
    tracked signal ``index``: offset - amp cos(omega t)) or "error" (tracked signal ``index`` in SI
    units minus its reference)."""

    name: str
    kind: str
    component: Optional[str] = None
    variable: Optional[str] = None
    unit: str = ""
    value: float = 0.0
    index: int = 0


@dataclass(frozen=True)
class Signal:
    """A signal the outcome is judged on: ``factor * component.variable + offset`` in SI units."""

    component: str
    variable: str
    factor: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Reference:
    """The reference of a tracked signal: offset - amp cos(omega t) [SI units of the signal; omega in rad/s], or,
    with ``source``, another output (in SI units)."""

    offset: float
    amp: float
    omega: float
    source: Optional[Signal] = None


@dataclass
class Outcome:
    """What the outcome is judged on.

    * "sliding": our controller's sliding variables ``sliding`` (s1, s2) and errors ``errors`` (e1, e2), its
      boundary layer ``phi`` [rad/s] and reference frequency ``omega`` [rad/s], and the joint angles
      ``tracked`` (bounds);
    * "tracking": the ``tracked`` signals against their ``references`` (the error columns), and the
      ``commands`` that drive the plant (switching);
    * "none": completed or failed only."""

    rule: str = "none"
    tracked: Tuple[Signal, ...] = ()
    references: Tuple[Reference, ...] = ()
    commands: Tuple[Signal, ...] = ()
    sliding: Tuple[Signal, ...] = ()
    errors: Tuple[Signal, ...] = ()
    phi: float = 0.0
    omega: float = 0.0
    bound: float = 50.0                 # |tracked| beyond which a run has diverged (the joint angles' 50 rad)


@dataclass
class System:
    """A co-simulated system (module docstring)."""

    name: str
    components: Tuple[Component, ...]          # declared order: the order of the result columns
    links: Tuple[Link, ...]
    period: float                              # [s] the controller's sample period Ts
    stop_time: float                           # [s] a whole number of periods
    algorithm: str = "gauss-seidel"
    order: Tuple[str, ...] = ()                # Gauss-Seidel's exchange order (component names); () = declared
    init_order: Tuple[str, ...] = ()           # initialisation and step order; () = declared
    columns: Tuple[Column, ...] = ()
    outcome: Outcome = field(default_factory=Outcome)
    period_source: str = ""                    # where the period came from (e.g. "controller.Ts")
    # "arm": our arm's result folder (its table, its summary); "loop": any loop's (every output, the
    # components, connections and sample semantics in the summary)
    record: str = "loop"
    warnings: List[str] = field(default_factory=list)
    notes: List[str] = field(default_factory=list)
    source: Any = None                         # what it was read from (a Scenario, a package), for the record

    def __post_init__(self) -> None:
        by = {c.name: c for c in self.components}
        for k in self.links:
            why = link_problem(by, k)
            if why is not None:
                from scara_cosim.errors import UserError
                raise UserError(f"{self.name}: link {k.src}.{k.src_var} -> {k.dst}.{k.dst_var}: {why}")

    @property
    def n_periods(self) -> int:
        """Periods from 0 to the stop time."""
        return int(round(self.stop_time / self.period))

    def component(self, name: str) -> Component:
        """The component called ``name``."""
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)

    def by_role(self, role: str) -> Optional[Component]:
        """The component of ``role``, if any."""
        return next((c for c in self.components if c.role == role), None)

    def exchange_order(self) -> Tuple[str, ...]:
        """Gauss-Seidel's order of exchange at a communication point (component names)."""
        return self.order or tuple(c.name for c in self.components)

    def step_order(self) -> Tuple[str, ...]:
        """The order of initialisation and of the steps at a communication point."""
        return self.init_order or tuple(c.name for c in self.components)

    def with_fmus(self, paths: Dict[str, Path]) -> "System":
        """This system with the FMU files of our own models (model name -> path) filled in where none is given."""
        comps = tuple(c if c.fmu is not None else replace(c, fmu=Path(paths[c.info.model_name]))
                      for c in self.components)
        return replace(self, components=comps)


def default_order(components: Tuple[Component, ...], links: Tuple[Link, ...]) -> Tuple[str, ...]:
    """Gauss-Seidel's exchange order of a loop: a component that may compute an output from the inputs just set
    comes before the components it feeds, so that they take its newest outputs; the plant's outputs, and those
    of a component whose model description says they depend on no input, are known from their last step and
    order nothing.  Ties (and any loop of such dependencies left) go by the declared order."""
    index = {c.name: i for i, c in enumerate(components)}

    def orders(c: Component) -> bool:
        if c.role == "plant" or not c.info.names("input"):
            return False
        feed = [c.info.feedthrough.get(n, None) for n in c.output_names()]
        return not feed or any(d is None or d for d in feed)

    ordering = {c.name: orders(c) for c in components}
    need = {c.name: {k.src for k in links if k.dst == c.name and k.src != c.name and ordering[k.src]}
            for c in components}
    out: List[str] = []
    left = [c.name for c in components]
    while left:
        ready = [n for n in left if not (need[n] - set(out))] or [left[0]]
        pick = min(ready, key=lambda n: index[n])
        out.append(pick)
        left.remove(pick)
    return tuple(out)


def link_problem(components: Dict[str, Component], link: Link) -> Optional[str]:
    """Why ``link`` cannot carry its value (None: it can).  A link joins a Real to a Real, an Integer or an
    Enumeration to an Integer or an Enumeration (SSP: Enumeration <-> Integer), a Boolean to a Boolean; a
    transform (factor, offset) needs Real ends.  Ends whose variables the components' descriptions do not
    list are left to the wiring's checks."""
    src, dst = components.get(link.src), components.get(link.dst)
    a = src.info.variables.get(link.src_var) if src is not None else None
    b = dst.info.variables.get(link.dst_var) if dst is not None else None
    if a is None or b is None:
        return None
    if a.type not in KINDS or b.type not in KINDS:
        odd = a if a.type not in KINDS else b
        return (f"{odd.name} is a {odd.type} variable; links carry {', '.join(KINDS[:-1])} and {KINDS[-1]} "
                f"values only")
    numbers = ("Integer", "Enumeration")
    if not (a.type == b.type or (a.type in numbers and b.type in numbers)):
        return (f"{_a(a.type)} {a.type} output cannot drive {_a(b.type)} {b.type} input (a link joins Real to "
                f"Real, Integer or Enumeration to Integer or Enumeration, Boolean to Boolean)")
    if a.type != "Real" and (link.factor, link.offset) != (1.0, 0.0):
        return (f"a transform (factor {link.factor!r}, offset {link.offset!r}) needs Real ends; these are "
                f"{a.type} and {b.type}")
    if link.table:
        if a.type == "Real":
            return "a mapping table needs Integer, Enumeration or Boolean ends; these are Real"
        want = bool if a.type == "Boolean" else int
        wrong = [x for pair in link.table for x in pair if type(x) is not want]
        if wrong:
            return (f"the mapping table's value {wrong[0]!r} is not {'a Boolean' if want is bool else 'an integer'} "
                    f"(the ends are {a.type} and {b.type})")
    return None


def _a(word: str) -> str:
    return "an" if word[0] in "AEIOU" else "a"
