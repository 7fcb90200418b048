"""What the master does in one period of a system: its communication points and, at each, who steps,
who is read, whose inputs are set from what (the schedule that cosim/loop.py turns into code).

A period [k P, (k+1) P) holds the points of every component: component i, with N_i steps per period,
has the grid points j / N_i (j = 0 .. N_i - 1) of the period; a component with a delay d also has, in
each of its steps, the point (j + d) / N_i (unless it lies within 1e-9 of a step of a grid point of
another component, which then stands for it: the point where its step's result appears).  A delay point
is also a point of the delayed component's readers and of the fastest components (the plant, a
disturbance that steps with it).  Positions are exact fractions of the period; every time is computed
from indices by the component's own expression, (k N_i + j) h_i with h_i = P / N_i, or (k N_i + j + d) h_i.

At a point, in this order:

1. **ends**: every component whose step ends here takes it (in the step order) and is read (its outputs
   after the step), unless it is read again in the exchange below before anyone needs those values;
2. **exchange**: in the exchange order, every component that takes inputs here (at its own grid points;
   at a delay point, those landing there but the delayed component) gets the inputs whose sources were
   read since it last got them; under Gauss-Seidel a component with direct feedthrough whose outputs feed
   one later in the order is read again after its inputs are set;
3. the row of the point is recorded (time, then every column).

A component steps from each of its points to its next one.  Under Jacobi nobody is read again in the
exchange: every input comes from the outputs of the last step.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from typing import Dict, List, Optional, Sequence, Set, Tuple

from scara_cosim.errors import UserError
from scara_cosim.system.model import Link, System

SNAP = Fraction(1, 10**9)     # a delay point this close (in steps of its component) to a grid point is that point


@dataclass
class Point:
    """One communication point of the period."""

    frac: Fraction                            # position in the period, 0 <= frac < 1
    owners: Set[int]                          # components whose own grid point it is
    delay_of: Optional[int] = None            # the component whose delay point it is
    delay_j: int = 0                          # ... in its step j
    landers: Set[int] = field(default_factory=set)     # components with a communication point here
    ends: List[Tuple[int, int, bool]] = field(default_factory=list)    # (component, start point, read after)
    sets: List[Tuple[int, Tuple[int, ...]]] = field(default_factory=list)   # (component, links) in order
    rereads: Set[int] = field(default_factory=set)


@dataclass
class Plan:
    """The schedule of one period (points in order) and the final point at the stop time."""

    points: List[Point]
    end: List[Tuple[int, int, bool]]          # the steps that end at the period's end (frac 1)
    final_sets: List[Tuple[int, Tuple[int, ...]]]
    final_rereads: Set[int]
    init_sets: Dict[int, Tuple[int, ...]]     # links set during a component's initialisation
    fastest: int                              # the largest N_i


def _feedthrough(system: System, i: int) -> bool:
    """Whether component i may compute an output from the inputs just set (unknown: yes)."""
    info = system.components[i].info
    outs = [v.name for v in info.variables.values() if v.causality == "output"]
    ins = [v.name for v in info.variables.values() if v.causality == "input"]
    return bool(ins) and info.direct_feedthrough(outs, ins)


def key(system: System) -> Tuple:
    """What the schedule of ``system`` depends on: its components' rates, delays, descriptions and interfaces,
    its links' ends, its algorithm and orders (not the values, the period or the stop time)."""
    return (system.algorithm, system.exchange_order(), system.step_order(),
            tuple((c.name, c.steps, c.delay, id(c.info), c.interface) for c in system.components),
            tuple((k.src, k.src_var, k.dst, k.dst_var) for k in system.links))


_PLANS: Dict[Tuple, "Plan"] = {}


def make(system: System) -> Plan:
    """The period's schedule of ``system`` (made once per ``key``); UserError when it cannot be stepped so."""
    k = key(system)
    plan = _PLANS.get(k)
    if plan is None:
        plan = _PLANS[k] = _make(system)
        if len(_PLANS) > 256:
            _PLANS.pop(next(iter(_PLANS)))
    return plan


def _make(system: System) -> Plan:
    comps = system.components
    index = {c.name: i for i, c in enumerate(comps)}
    n = len(comps)
    N = [c.steps for c in comps]
    fastest = max(N)
    links: Sequence[Link] = system.links
    into: Dict[int, List[int]] = {i: [] for i in range(n)}
    readers: Dict[int, Set[int]] = {i: set() for i in range(n)}
    for li, link in enumerate(links):
        into[index[link.dst]].append(li)
        readers[index[link.src]].add(index[link.dst])
    # -- the points --------------------------------------------------------------------------------
    by_frac: Dict[Fraction, Point] = {}
    for i in range(n):
        for j in range(N[i]):
            f = Fraction(j, N[i])
            by_frac.setdefault(f, Point(f, set())).owners.add(i)
    grid = sorted(by_frac)
    for i, c in enumerate(comps):
        if not 0.0 < c.delay < 1.0:
            continue
        d = Fraction(c.delay)
        for j in range(N[i]):
            lo, hi = Fraction(j, N[i]), Fraction(j + 1, N[i])
            target = (j + d) / N[i]
            near = [g for g in grid if lo < g < hi and abs(g - target) * N[i] <= SNAP]
            if near:
                p = by_frac[near[0]]
            else:
                p = by_frac.setdefault(target, Point(target, set()))
            if p.delay_of is not None:
                raise UserError(f"components {comps[p.delay_of].name} and {c.name} both delay their results to "
                                f"the same point of the period: give them different delays")
            p.delay_of, p.delay_j = i, j
    points = [by_frac[f] for f in sorted(by_frac)]
    for p in points:
        p.landers = set(p.owners)
        if p.delay_of is not None:
            i = p.delay_of
            p.landers |= {i} | readers[i] | {x for x in range(n) if N[x] == fastest}
            for x in sorted(p.landers - p.owners - {i}):
                info = comps[x].info
                if not getattr(info, "variable_step", True):
                    raise UserError(f"{comps[i].name} shows its results at a fraction {comps[i].delay!r} of its "
                                    f"step, so {comps[x].name} must take a step to that point, but its model "
                                    f"description says it cannot change its step size "
                                    f"(canHandleVariableCommunicationStepSize = false)")
    # -- steps: each component from each of its points to its next one ---------------------------------
    own_points = {i: [k for k, p in enumerate(points) if i in p.landers] for i in range(n)}
    step_order = [index[name] for name in system.step_order()]
    exchange = [index[name] for name in system.exchange_order()]
    gs = system.algorithm == "gauss-seidel"
    feed = [_feedthrough(system, i) for i in range(n)]
    version = [1] * n               # outputs read since the start (after initialisation: all fresh)
    seen = {li: 0 for li in range(len(links))}     # the source version each link was last set from

    def takes_inputs(p: Point, i: int) -> bool:
        return i in p.owners or (i in p.landers and p.delay_of is not None and i != p.delay_of)

    def do_exchange(p_landers: Set[int], takes: Dict[int, bool]) -> Tuple[List[Tuple[int, Tuple[int, ...]]], Set[int]]:
        sets: List[Tuple[int, Tuple[int, ...]]] = []
        rereads: Set[int] = set()
        order = [i for i in exchange if i in p_landers]
        for pos, i in enumerate(order):
            if not takes[i]:
                continue
            fresh = tuple(li for li in into[i] if seen[li] != version[index[links[li].src]])
            if not fresh:
                continue
            for li in fresh:
                seen[li] = version[index[links[li].src]]
            sets.append((i, fresh))
            later = {x for x in order[pos + 1:] if takes[x]}
            if gs and feed[i] and readers[i] & later:
                rereads.add(i)
                version[i] += 1
        return sets, rereads

    def ends_at(k: Optional[int]) -> List[Tuple[int, int]]:
        """(component, its start point) of the steps that end at point k (None: at the period's end)."""
        out = []
        for i in step_order:
            pts = own_points[i]
            if k is None:
                out.append((i, pts[-1]))
            elif k in pts and pts.index(k) > 0:
                out.append((i, pts[pts.index(k) - 1]))
        return out

    def at_point(p: Point, ending: List[Tuple[int, int]]
                 ) -> Tuple[List[Tuple[int, int, bool]], List[Tuple[int, Tuple[int, ...]]], Set[int]]:
        """The steps ending at ``p`` with whether each is read after it, and ``p``'s exchange.  Every ending
        component is first counted as read; one read again in the exchange before anyone before it in the
        order took its outputs needs no read after its step."""
        for i, _ in ending:
            version[i] += 1
        takes = {i: takes_inputs(p, i) for i in p.landers}
        sets, rereads = do_exchange(p.landers, takes)
        order = [x for x in exchange if x in p.landers]
        ends = []
        for i, start in ending:
            before = {x for x, ls in sets if order.index(x) < order.index(i)
                      and any(index[links[li].src] == i for li in ls)} if i in order else set()
            ends.append((i, start, not (i in rereads and not before)))
        return ends, sets, rereads

    for k, p in enumerate(points):
        p.ends, p.sets, p.rereads = at_point(p, ends_at(k) if k > 0 else [])
    p0 = points[0]
    first = ([(i, set(ls)) for i, ls in p0.sets], set(p0.rereads))
    end, final_sets, final_rereads = at_point(Point(Fraction(1), set(p0.owners), landers=set(p0.landers)),
                                              ends_at(None))
    # the steady state: point 0 of every later period (and the final point) does what the first one did
    if ([(i, set(ls)) for i, ls in final_sets], final_rereads) != first:
        raise RuntimeError(f"the schedule of {system.name} is not periodic: {final_sets} != {p0.sets}")
    # -- initialisation: each component takes the inputs of the components initialised before it ---------
    done: Set[int] = set()
    init_sets: Dict[int, Tuple[int, ...]] = {}
    for i in step_order:
        ready = tuple(li for li in into[i] if index[links[li].src] in done)
        if ready:
            init_sets[i] = ready
        done.add(i)
    return Plan(points, end, final_sets, final_rereads, init_sets, fastest)
