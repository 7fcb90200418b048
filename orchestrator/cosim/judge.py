"""The outcome of a run, judged on the signals its system names (``System.outcome``), row by row and chunk by chunk.

* "sliding" (our controller: it outputs s): cosim/classify.py's rules on s1, s2 and e1, e2, with the
  divergence bounds on the joint angles and s checked at every row;
* "tracking" (any other controller): cosim/tracking.py's rules on the tracking error and the commands at
  the sample instants, with the angles' bound and finite commands checked at every row;
* "none": no outcome of a loop: a run is completed or failed.

A judge sees every row (``bad(row)``: the run stops at a bound), every flushed chunk of rows (``update``),
and gives the outcome with the figures it was decided on (``figures``); after a run that stopped early it
recomputes its tail statistics over the last 20 % of what ran (``retail``).  With early decisions
(``early``, cosim/decide.py) it also sees every window of ``decide.W`` samples (``window``): the signals
its outcome is judged on, reduced to a few figures, and ends the run once the rule decides; the tail
statistics are then those of the virtual tail the rule decided on.
"""
from __future__ import annotations

import math
from array import array
from typing import Any, Dict, List, Optional

import numpy as np

from scara_cosim.cosim import classify, decide, tracking
from scara_cosim.system.model import Signal, System


def _col(system: System, sig: Signal) -> int:
    """The row index (after time) of the signal's column."""
    for i, c in enumerate(system.columns):
        if c.kind == "output" and c.component == sig.component and c.variable == sig.variable:
            return i
    raise ValueError(f"the outcome signal {sig.component}.{sig.variable} is not a column of {system.name}")


def _sign_changes(x: np.ndarray, last: List[float]) -> List[int]:
    """Sign changes of each column of ``x`` (rows in time order), zeros skipped as classify.TailStats skips
    them, the first row's against ``last`` (each column's last nonzero value before, 0: none; updated)."""
    if x.all():                 # no zero (the common case): a change is a flip of the sign bit
        sb = np.signbit(x)
        counts = (sb[1:] ^ sb[:-1]).sum(0).tolist()
        for j, v in enumerate(x[0].tolist()):
            if last[j] * v < 0.0:
                counts[j] += 1
        last[:] = x[-1].tolist()
        return counts
    out = []
    for j in range(x.shape[1]):
        col = x[:, j]
        nz = col[col != 0]
        c = 0
        if nz.size:
            sg = np.sign(nz)
            c = int(np.count_nonzero(sg[1:] != sg[:-1])) + (1 if last[j] * float(nz[0]) < 0.0 else 0)
            last[j] = float(nz[-1])
        out.append(c)
    return out


class Judge:
    """No outcome of a loop: completed or failed."""

    rule = "none"

    def __init__(self, system: System, rows_per_period: int):
        self.stop_time = system.stop_time
        self.Ts = system.period
        self.n = system.n_periods
        self.rows_per_period = rows_per_period
        self.max_tau = 0.0
        self.decider: Optional[decide.Decider] = None

    @property
    def decision(self) -> Optional[decide.Decision]:
        """The early decision that ended the run (None: none, or no early decisions)."""
        return self.decider.decision if self.decider is not None else None

    def early(self, tail_n: Optional[int] = None) -> bool:
        """Start deciding early (True), or say that this rule cannot (False: no outcome to decide);
        ``tail_n``: the virtual tail is the last 20 % of that many samples (decide.Decider)."""
        return False

    def window(self, block: np.ndarray) -> Optional[decide.Decision]:
        """The next window's rows (``decide.W`` samples, time first); the decision once there is one."""
        return None

    def virtual_tail(self) -> Optional[tuple]:
        """(t_tail, t_mid) [s] of the virtual tail an early decision was taken on (None: no decision)."""
        d = self.decision
        if d is None:
            return None
        return d.figures["t_tail"], d.figures["t_mid"]

    def bad(self, row: Any) -> bool:
        """True when the row passes a divergence bound (the run stops there)."""
        return False

    def update(self, block: np.ndarray) -> None:
        """Add a chunk of rows (time first)."""

    def retail(self, data: Optional[np.ndarray], t_end: float) -> None:
        """The tail statistics again, over the last 20 % of a run that ended at ``t_end`` [s] (``data``: its
        rows from the tail's start on, time first; None when none are kept)."""

    def figures(self, diverged: bool) -> Dict[str, Any]:
        """The outcome and the figures it was decided on (summary.json's keys)."""
        return {"outcome": "completed", "outcome_rule": "none (no loop's outcome: completed or failed)"}

    def t_tail(self, t_end: float) -> float:
        """Where the tail of a run ending at ``t_end`` [s] starts (an early decision's: its virtual tail's)."""
        vt = self.virtual_tail()
        return vt[0] if vt is not None else (1 - classify.TAIL) * t_end

    def _window_times(self, block: np.ndarray) -> None:
        """Where the virtual tail of a decision on this window starts, and its second half."""
        d = self.decider
        if d is not None and d.decision is not None and "t_tail" not in d.decision.figures:
            f = d.decision.figures
            f["t"] = float(block[-1, 0])
            half = f["half_windows"]
            f["t_tail"] = d.start_of(d.decision.window - 2 * half)
            f["t_mid"] = d.start_of(d.decision.window - half)


class Sliding(Judge):
    """Our controller's sliding variables (cosim/classify.py)."""

    rule = "sliding"

    def __init__(self, system: System, rows_per_period: int):
        super().__init__(system, rows_per_period)
        o = system.outcome
        (self.q1, a1, b1), (self.q2, a2, b2) = ((_col(system, s), s.factor, s.offset) for s in o.tracked)
        self.plain = (a1, b1, a2, b2) == (1.0, 0.0, 1.0, 0.0)
        self.ab = (a1, b1, a2, b2)
        self.s1, self.s2 = (_col(system, s) for s in o.sliding)
        self.e = [_col(system, s) for s in o.errors]
        self.tau = [_col(system, s) for s in o.commands]
        self.phi, self.omega = o.phi, o.omega
        self.stats = self._stats(self.stop_time)
        self.bad = self._bounds()            # type: ignore[method-assign]

    def _bounds(self) -> Any:
        """The row check as one closure (it runs at every row): classify.out_of_bounds on q1, q2, s1, s2."""
        q1, q2, s1, s2 = self.q1, self.q2, self.s1, self.s2
        QB, SB = classify.Q_BOUND, classify.S_BOUND
        if self.plain:
            def bad(row: Any) -> bool:
                return not (abs(row[q1]) < QB and abs(row[q2]) < QB and abs(row[s1]) < SB and abs(row[s2]) < SB)
            return bad
        a1, b1, a2, b2 = self.ab

        def bad_scaled(row: Any) -> bool:
            return not (abs(a1 * row[q1] + b1) < QB and abs(a2 * row[q2] + b2) < QB
                        and abs(row[s1]) < SB and abs(row[s2]) < SB)
        return bad_scaled

    @staticmethod
    def _stats(t_end: float, tail: Optional[tuple] = None) -> classify.TailStats:
        if tail is not None:
            return classify.TailStats(t_tail=tail[0], t_mid=tail[1])
        return classify.TailStats(t_tail=(1 - classify.TAIL) * t_end, t_mid=(1 - classify.TAIL / 2) * t_end)

    def early(self, tail_n: Optional[int] = None) -> bool:
        self.decider = decide.Decider(self.n, self.Ts, self.omega, self.phi, self.phi, classify.S_BOUND, tail_n)
        self._last = [0.0, 0.0]            # the last nonzero s1, s2 (sign changes across windows)
        # s1 and s2 side by side (our controller's outputs): one view of both, else a copy of the two
        self._s_cols: Any = (slice(1 + self.s1, 2 + self.s2) if self.s2 == self.s1 + 1
                             else [1 + self.s1, 1 + self.s2])
        return True

    def window(self, block: np.ndarray) -> Optional[decide.Decision]:
        x = block[:, self._s_cols]
        a = float(abs(x).max())
        if not math.isfinite(a):
            return None
        changes = _sign_changes(x, self._last)
        assert self.decider is not None
        d = self.decider.window(a, (a, a), changes, classify.FLOOR_PHI * self.phi)
        self._window_times(block)
        return d

    def update(self, block: np.ndarray) -> None:
        self._update(self.stats, block)
        taus = np.abs(block[:, [1 + i for i in self.tau]])
        self.max_tau = max(self.max_tau, float(np.nanmax(taus)) if np.isfinite(taus).any() else np.inf)

    def _update(self, stats: classify.TailStats, block: np.ndarray) -> None:
        e1, e2 = (block[:, 1 + i] for i in self.e)
        stats.update(block[:, 0], (e1, e2), (block[:, 1 + self.s1], block[:, 1 + self.s2]))

    def retail(self, data: Optional[np.ndarray], t_end: float) -> None:
        stats = self._stats(t_end, self.virtual_tail())
        if data is not None and data.size:
            self._update(stats, data)
        self.stats = stats

    def figures(self, diverged: bool) -> Dict[str, Any]:
        st = self.stats
        d = self.decision
        outcome = d.outcome if d is not None else classify.classify(st, self.phi, self.Ts, diverged, self.omega)
        return {"outcome": outcome,
                "outcome_rule": "sliding (our controller's s)",
                "max_abs_e_tail": st.max_e, "max_abs_s_tail": st.max_s, "max_abs_tau": self.max_tau,
                "sign_changes_tail": dict(st.sign_changes), "thresholds": classify.thresholds()}


class Tracking(Judge):
    """The tracking error against the declared reference and the commands (cosim/tracking.py)."""

    rule = "tracking"

    def __init__(self, system: System, rows_per_period: int):
        super().__init__(system, rows_per_period)
        o = system.outcome
        self.angles = [(_col(system, s), s.factor, s.offset) for s in o.tracked]
        self.taus = [(_col(system, s), s.factor, s.offset) for s in o.commands]
        self.e = [i for i, c in enumerate(system.columns) if c.kind == "error"]
        self.omega = o.omega
        self.bound = o.bound
        self._series = array("d")          # t, e1, e2, tau1, tau2 [s, rad, N.m] of every row

    def bad(self, row: Any) -> bool:
        bound = self.bound
        if not all(abs(a * row[i] + b) < bound for i, a, b in self.angles):
            return True
        for i, a, b in self.taus:         # a loop, not all(generator): called for every row
            if not math.isfinite(a * row[i] + b):
                return True
        return False

    def update(self, block: np.ndarray) -> None:
        n = len(block)
        cols = [block[:, 0]] + [block[:, 1 + i] for i in self.e[:2]] + [np.zeros(n)] * (2 - len(self.e[:2]))
        cols += [a * block[:, 1 + i] + b for i, a, b in self.taus[:2]]
        cols += [np.zeros(n)] * (2 - len(self.taus[:2]))
        self._series.frombytes(np.ascontiguousarray(np.column_stack(cols)).tobytes())

    def series(self) -> np.ndarray:
        """(rows x 5): t [s], e1, e2 [rad], tau1, tau2 [N.m] of every row so far."""
        return np.frombuffer(self._series, dtype=float).reshape(-1, 5)

    def early(self, tail_n: Optional[int] = None) -> bool:
        self.decider = decide.Decider(self.n, self.Ts, self.omega, tracking.E_FLOOR, None, self.bound, tail_n)
        self._prev: Optional[np.ndarray] = None          # the torques' last sample (1 x joints) [N.m]
        self._last = [0.0] * len(self.taus)                # their increments' last nonzero value
        self._peak = 0.0                                   # max |tau| so far [N.m]
        self._e_cols = [1 + i for i in self.e]
        return True

    def window(self, block: np.ndarray) -> Optional[decide.Decision]:
        at = block[::self.rows_per_period] if self.rows_per_period > 1 else block
        grow = float(abs(at[:, self._e_cols]).max()) if self.e else 0.0
        if not self.taus:
            return None
        tau = np.column_stack([a * at[:, 1 + i] + b for i, a, b in self.taus])
        if not (math.isfinite(grow) and np.isfinite(tau).all()):
            return None
        self._peak = max(self._peak, float(abs(tau).max()))
        d = np.diff(tau if self._prev is None else np.vstack((self._prev, tau)), axis=0)
        self._prev = tau[-1:].copy()
        amps = [float(v) for v in abs(d).max(0)] if len(d) else [0.0] * tau.shape[1]
        changes = _sign_changes(d, self._last) if len(d) else [0] * tau.shape[1]
        assert self.decider is not None
        decision = self.decider.window(grow, amps, changes, tracking.TAU_FLOOR * self._peak)
        self._window_times(block)
        return decision

    def figures(self, diverged: bool) -> Dict[str, Any]:
        s = self.series()
        taus = np.abs(s[:, 3:5])
        self.max_tau = float(np.nanmax(taus)) if np.isfinite(taus).any() else math.inf
        at = s[::self.rows_per_period] if self.rows_per_period > 1 else s
        fig = tracking.outcome(at[:, 0], at[:, 1:3], at[:, 3:5], self.Ts, self.omega, diverged, self.virtual_tail())
        if self.decision is not None:
            fig["outcome"] = self.decision.outcome
        fig.update({"max_abs_s_tail": None, "sign_changes_tail": None, "outcome_rule": "tracking (error and torque)",
                    "thresholds": tracking.thresholds()})
        return fig


def for_system(system: System, rows_per_period: int) -> Judge:
    """The judge of ``system``'s outcome rule."""
    return {"sliding": Sliding, "tracking": Tracking}.get(system.outcome.rule, Judge)(system, rows_per_period)

