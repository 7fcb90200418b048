"""One controller sample with a fractional computation delay 0 < d < 1, for cosim/master.py.

The torque computed from y(t_k) acts from t_a = t_k + d Ts (docs/model.md sections 2.5, 5.3): the
plant's communication points of sample k are the grid n Ts/m plus t_a (``points``); the plant (and
the disturbance, if any) steps to t_a under the held torque, the controller steps [t_k, t_a] and
shows sample k from t_a, its outputs go to the plant, the plant steps on to t_(k+1), and the
controller steps [t_a, t_(k+1)].  Every FMU status above fmi2Warning raises through ``io.failed``.
"""
from __future__ import annotations

from typing import Any, Callable, List, NamedTuple, Optional, Tuple

GET, SET, STEP = "fmi2GetReal", "fmi2SetReal", "fmi2DoStep"


def points(k: int, m: int, Ts: float, d: float) -> Tuple[List[float], int]:
    """(points, i_a) of sample k: the plant's communication points [s] from t_k to t_(k+1) (the grid
    n Ts/m, plus t_a = (k + d) Ts unless it is within 1e-9 Ts of a grid point, which then stands for
    it) and the index of t_a among them."""
    h = Ts / m
    grid = [(k * m + j) * h for j in range(m + 1)]
    t_a = (k + d) * Ts
    j = min(range(1, m), key=lambda i: abs(grid[i] - t_a), default=None)
    if j is not None and abs(grid[j] - t_a) <= 1e-9 * Ts:
        return grid, j
    i_a = next(i for i in range(1, m + 1) if grid[i] > t_a)
    return grid[:i_a] + [t_a] + grid[i_a:], i_a


class Io(NamedTuple):
    """The master's raw FMU calls, components, value references and buffers for one run."""

    step_p: Callable
    get_p: Callable
    set_p: Callable
    cp: Any
    vpo: Any
    npo: int
    vpi: Any
    u_p: Any
    y: Any
    u: Any
    step_c: Callable
    get_c: Callable
    cc: Any
    vco: Any
    nco: int
    dist: Optional[Tuple]           # (step_d, get_d, cd, vdo, vpd, u_d) or None
    failed: Callable[[str, int, str], None]   # (call, status, 'p' | 'c' | 'd')


def sample(k: int, Ts: float, m: int, d: float, sink: Callable, io: Io, interrupted: List[bool]) -> Optional[float]:
    """Co-simulate sample k (the exchange at t_k done by the master); the time [s] at which ``sink``
    asked to stop, else None."""
    pts, i_a = points(k, m, Ts, d)
    t, t_a = k * Ts, pts[i_a]
    failed = io.failed
    for i in range(len(pts) - 1):
        tj, t1 = pts[i], pts[i + 1]
        if interrupted[0]:
            raise KeyboardInterrupt
        if not sink(tj, io.y, io.u):
            return tj
        if (st := io.step_p(io.cp, tj, t1 - tj, 1)) > 1:
            failed(STEP, st, "p")
        if io.dist is not None:
            step_d, get_d, cd, vdo, vpd, u_d = io.dist
            if (st := step_d(cd, tj, t1 - tj, 1)) > 1:
                failed(STEP, st, "d")
            if (st := get_d(cd, vdo, 2, u_d)) > 1:
                failed(GET, st, "d")
            if (st := io.set_p(io.cp, vpd, 2, u_d)) > 1:
                failed(SET, st, "p")
        if (st := io.get_p(io.cp, io.vpo, io.npo, io.y)) > 1:
            failed(GET, st, "p")
        if i + 1 == i_a:
            if (st := io.step_c(io.cc, t, t_a - t, 1)) > 1:
                failed(STEP, st, "c")
            if (st := io.get_c(io.cc, io.vco, io.nco, io.u)) > 1:
                failed(GET, st, "c")
            if (st := io.set_p(io.cp, io.vpi, 2, io.u_p)) > 1:
                failed(SET, st, "p")
    if (st := io.step_c(io.cc, t_a, (k + 1) * Ts - t_a, 1)) > 1:
        failed(STEP, st, "c")
    return None
