"""DsmcController: the DSMC law as an FMI 2.0 Co-Simulation slave (pythonfmu).

Samples are taken at t_k = k Ts only; between them the outputs are held.

computation_delay = false (direct feedthrough): the sample is taken when the
inputs are set at the sample instant t_k; from then on the outputs are computed
from those inputs, so a master that sets the inputs and then reads the outputs
at t_k (Gauss-Seidel) applies the torque without delay.  Until inputs are set at
t_k the outputs still hold sample k-1: a Jacobi master, which reads the outputs
before it sets the new inputs, therefore applies each torque exactly one sample
late (docs/model.md section 5), the same loop as computation_delay = true.  Reading
again, or setting the same inputs again, gives the same values; only doStep
commits the sample (computed from the inputs present at doStep).

computation_delay = true: the sample taken at t_k (from the inputs present when
doStep(t_k, .) is called) appears at the outputs from t_(k+1) on.  The outputs
then never depend on the current inputs, so every master sees the same thing.
All outputs (tau, s, e, q_d) always describe the one sample whose torque is at
the outputs; before the first such sample they are tau = s = e = 0 and q_d at
the start time.

delay_fraction = d (0 < d < 1; d = 1 is computation_delay = true): the sample taken at
t_k appears at the outputs from t_k + d Ts on, so the master must make t_k + d Ts a
communication point.  Outputs then never depend on the current inputs, as with d = 1.

A doStep that would cross a sample instant (or, with 0 < d < 1, the instant
t_k + d Ts at which a pending sample appears) without landing on it returns
fmi2Discard with an error naming Ts, d and the step.

When a time is "at" an instant (``time_tolerance``): a communication point t is
the sample instant k Ts (or t_k + d Ts) when it lies within tol(t) of it, and a
step crosses the instant only when it ends more than tol(t) beyond it; the same
tol(t) decides the three questions, and a doStep time that differs from the
controller's own time by no more (or by at most 1e-9 max(Ts, |t|), as always) is
the same time.  A host that computes its points from indices (t = n h: our
master, libcosim) lands within a few ulps of k Ts.  A host that sums its steps
(t += h: fmpy's simulate_ssp) drifts: each addition rounds by at most half an
ulp of its result, at most u |t| with u = eps / 2 = 2^-53, so n summed steps
from t0 are off n h by at most n u max(|t|, |t0|); the host's h is off Ts / M by
at most u h (n h then by u |t - t0|), and the controller's k Ts and (k + d) Ts
are rounded by at most u |t| and 2 u |t|.  In all at most
(n / 2 + 2) eps max(|t|, |t0|).  The controller takes

    tol(t) = max(1e-9 Ts, min(1e-4 min(h, Ts), (n + 3) eps max(|t|, |t0|))),  n = |t - t0| / h,

with h the step that ends at t: twice the bound, because n is estimated from one
step (a host that alternates steps of d Ts and (1 - d) Ts takes up to twice as
many).  Measured (t += Ts / M from 0 over 1000 s; Ts from 1 ms to 0.2 s, M 1 to
10, with and without t_k + d Ts) the drift is at most 0.15 (n eps |t|), and 0.17
of tol(t) or less.  The floor 1e-9 Ts is the tolerance of an index-timed host:
below about 2100 sqrt(M) steps from 0 the grown term is under it, and later an
index-timed host still gets every decision as before unless it makes two points
within tol(t) of each other (a delay_fraction within tol(t) / Ts of 0, 1 or a
substep i / m).  The cap keeps tol(t) at most 1e-4 of the step the host takes
(and of Ts), so far below any step it makes (the finest fixed-step export grid,
Ts / 1000, gets at most 1e-7 Ts), and a step that overshoots an instant by more
is refused however late it comes.  A summing host runs while its drift stays
under the cap: about 2.5 million summed steps (Ts = 0.01 s stepped once a
sample: about 24000 s; Ts = 1 ms: about 2700 s); beyond that it must compute its
times from indices.
"""
from __future__ import annotations

from typing import Any, Optional, Sequence

from pythonfmu import DefaultExperiment, Fmi2Slave
from pythonfmu.enums import Fmi2Status

from scara_cosim.controller import runtime, signals, variables
from scara_cosim.fmi_runtime import shell

_TIME_TOL = 1e-9  # relative to Ts: how close to k Ts a time is always taken to be the sample instant
_STEP_CAP = 1e-4  # relative to the step (and to Ts): the most the tolerance grows to for a summing host
_EPS = 2.0 ** -52   # the machine epsilon of a double (sys.float_info.epsilon)
_OUTPUTS = signals.Sample._fields   # the Real outputs, in the order of a Sample


def time_tolerance(t: float, t0: float, h: float, Ts: float) -> float:
    """How far [s] a communication point ``t`` [s], reached from the start time ``t0`` [s] by
    steps of ``h`` [s], may lie from a sample instant of period ``Ts`` [s] (or from t_k + d Ts)
    and still be it: max(1e-9 Ts, min(1e-4 min(h, Ts), (n + 3) eps max(|t|, |t0|))), n = |t - t0| / h,
    the rounding that summing n steps can give (module docstring)."""
    a, a0 = abs(t), abs(t0)
    grown = (abs(t - t0) / h + 3.0) * _EPS * (a if a > a0 else a0)
    cap = _STEP_CAP * (h if h < Ts else Ts)
    tol = grown if grown < cap else cap
    floor = _TIME_TOL * Ts
    return tol if tol > floor else floor


class DsmcController(Fmi2Slave):
    author = "scara-cosim"
    description = variables.DESCRIPTION
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0,
                                           step_size=variables.ROWS["Ts"].start)
    set_real = shell.set_real

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.state = shell.State(variables.TABLE)
        self.t = 0.0
        self.t0 = 0.0             # the start time [s] (setup_experiment): where a summing host began
        self.k = 0                # index of the next sample to take
        # set by exitInitializationMode (None before it)
        self.law: Any = None
        self.sensor: Any = None
        self.held: Any = None     # sample at the outputs between instants
        self.pending: Optional[signals.Sample] = None  # delay d > 0: sample taken, shown from t_switch on
        self.t_switch = 0.0       # (k + d) Ts of the pending sample [s]
        self.d = 0.0              # computation delay as a fraction of Ts
        self._cache: Any = None   # the sample computed at (k, input_sets) = (_cache_k, _cache_sets)
        self._cache_k: Optional[int] = None
        self._cache_sets: Optional[int] = None
        self._measured: Any = None  # the measurement the cached sample was computed from
        self._sets_on_arrival = 0   # input_sets when the current time was reached
        self._at = False            # the current time is a sample instant
        self._live = False          # feedthrough at a sample instant: the outputs follow the inputs
        self._delay = False         # computation_delay (fixed at initialisation)
        self._tol = 0.0             # _TIME_TOL * Ts: the tolerance's floor (set at initialisation)
        self._cap = 0.0             # _STEP_CAP * Ts: the most it grows to; in between, time_tolerance decides
        self._frac = False          # 0 < d < 1: a fractional delay (fixed at initialisation)
        self._sensor_commit: Any = None     # the sensor's commit; None for an ideal sensor (no memory read)
        self._ideal = False         # an ideal sensor: the measurement is the inputs (set at initialisation)
        self._unlimited = False     # no torque limits: runtime.limit returns the sample (set at initialisation)
        shell.register(self, variables.TABLE, "controller", self.state, self._output)
        shell.index_variables(self, _OUTPUTS)

    def _blank(self, t: float) -> signals.Sample:
        return runtime.blank(runtime.make_reference(self.state.params), t)

    def setup_experiment(self, start_time: float, stop_time: Optional[float] = None,
                         tolerance: Optional[float] = None) -> None:
        self.t = self.t0 = start_time

    def exit_initialization_mode(self) -> None:
        for msg in shell.check_parameters("controller", self.state, variables.validate):
            self.log(msg, Fmi2Status.warning)
        p = self.state.params
        self.law = runtime.make_law(p)
        self.sensor = runtime.make_sensor(p)
        self.d = variables.delay_fraction(p)
        Ts = p["Ts"]
        k = round(self.t / Ts)
        self.k = k if abs(self.t - k * Ts) <= time_tolerance(self.t, self.t0, Ts, Ts) or k * Ts > self.t else k + 1
        self.held = self._blank(self.t)
        self._sets_on_arrival = self.state.input_sets
        self.state.initialized = True
        self._delay = self.d > 0.0
        self._frac = 0.0 < self.d < 1.0
        self._tol = _TIME_TOL * self.law.Ts
        self._cap = _STEP_CAP * self.law.Ts
        # an ideal sensor returns its arguments and never reads what commit keeps: not called then
        self._sensor_commit = None if self.sensor.ideal else self.sensor.commit
        self._ideal = self.sensor.ideal
        fx = self.sensor.fx
        self._unlimited = fx.tau_max1 == 0.0 and fx.tau_max2 == 0.0    # as runtime.limit tests it
        self._arrived()

    # -- outputs -----------------------------------------------------------
    def _at_instant(self) -> bool:
        """Whether the current time is the sample instant k Ts (at initialisation: no step taken yet)."""
        Ts = self.law.Ts
        return abs(self.t - self.k * Ts) <= time_tolerance(self.t, self.t0, Ts, Ts)

    def _arrived(self) -> None:
        """At a new time: whether it is a sample instant, and whether the outputs now follow the
        inputs (feedthrough at an instant)."""
        self._at = self._at_instant()
        self._live = self._at and not self._delay

    def _current(self) -> signals.Sample:
        """The sample that the law gives now from the current inputs (not committed)."""
        k, sets = self.k, self.state.input_sets
        if self._cache_k != k or self._cache_sets != sets:
            u = self.state.u
            # an ideal sensor's measure() returns its arguments: the inputs (q1, q2, qd1, qd2) as they are
            measured = (*u,) if self._ideal else self.sensor.measure(k, *u)
            sample = self.law.compute(k, *measured)
            self._cache = sample if self._unlimited else runtime.limit(sample, self.sensor.fx)
            self._measured = measured
            self._cache_k, self._cache_sets = k, sets
        return self._cache

    def _visible(self) -> signals.Sample:
        """The sample the outputs show now."""
        if self.law is None:           # before initialisation: blank sample at the start time
            return self._blank(self.t)
        if self._live and self.state.input_sets != self._sets_on_arrival:
            return self._current()
        return self.held

    def _output(self, name: str) -> float:
        return getattr(self._visible(), name)

    def get_real(self, vrs: Sequence[int]) -> Any:
        try:                        # guarded here, not by guard_entry_points (one call frame less)
            if self._live and self.state.input_sets != self._sets_on_arrival:
                sample = self._current()
            else:
                sample = self.held      # None before initialisation: the slow path below
            if vrs == self._out_vrs:
                return [*sample]
            pos = self._out_vr
            return [sample[pos[vr]] for vr in vrs]
        except Exception:
            return shell.guarded_call(self, "get_real", shell.get_real_slow, vrs)
        except BaseException as exc:    # KeyboardInterrupt too: balanced, never retried
            shell.refuse_exception(self.state, "get_real", exc)

    get_real.guarded = True      # type: ignore[attr-defined]

    # -- stepping ----------------------------------------------------------
    def do_step(self, current_time: float, step_size: float) -> bool:
        try:                        # guarded here, not by guard_entry_points (one call frame less)
            Ts = self.law.Ts        # AttributeError before initialisation: refused below
            tol = self._tol         # _TIME_TOL * Ts: the fast checks; past it, time_tolerance decides
            if not step_size > 0.0:
                self.log(f"controller: doStep step size {step_size!r} s must be > 0", Fmi2Status.error)
                return False
            t = self.t
            at = abs(t)
            miss = abs(current_time - t)
            if (miss > _TIME_TOL * (at if at > Ts else Ts)                      # max(Ts, |t|)
                    and miss > time_tolerance(current_time, self.t0, step_size, Ts)):
                self.log(f"controller: doStep at t = {current_time!r} s, but the controller is at "
                         f"t = {t!r} s", Fmi2Status.error)
                return False
            at_instant = self._at
            k = self.k
            k_next = k + 1 if at_instant else k
            t_end = current_time + step_size
            t_next = k_next * Ts        # the next sample instant
            if t_end > t_next + tol and (t_end > t_next + self._cap
                                         or t_end - t_next > time_tolerance(t_end, self.t0, step_size, Ts)):
                self.log(f"controller: the step from t = {current_time!r} s of {step_size!r} s crosses the "
                         f"sample instant {t_next!r} s without landing on it (Ts = {Ts!r} s): every "
                         f"sample instant k Ts must be a communication point", Fmi2Status.error)
                return False
            if self._frac:              # 0 < d < 1
                d = self.d
                t_switch = (k + d) * Ts if at_instant else (self.t_switch if self.pending is not None else None)
                if t_switch is not None and t_end > t_switch + tol and (
                        t_end > t_switch + self._cap
                        or t_end - t_switch > time_tolerance(t_end, self.t0, step_size, Ts)):
                    self.log(f"controller: the step from t = {current_time!r} s of {step_size!r} s crosses "
                             f"t_k + d Ts = {t_switch!r} s (delay_fraction d = {d!r}, Ts = {Ts!r} s), where the "
                             f"torque of the sample at t_k starts to act, without landing on it: with a "
                             f"fractional delay every t_k + d Ts must be a communication point", Fmi2Status.error)
                    return False
            state = self.state
            if at_instant:
                if self._cache_k == k and self._cache_sets == state.input_sets:
                    sample = self._cache            # what get_real computed from these inputs
                else:
                    sample = self._current()
                self.law.commit(sample)
                if self._sensor_commit is not None:
                    self._sensor_commit(self._measured, sample)
                if self._delay:
                    self.pending = sample
                    self.t_switch = (k + self.d) * Ts
                else:
                    self.held = sample
                self.k = k_next
            self.t = t_end
            self._sets_on_arrival = state.input_sets
            # _arrived(), written out: a sample instant now (k_next Ts is k Ts of the new k)? feedthrough there?
            # Beyond the cap: not at it (a substep: one comparison); within the floor tol: at it; between
            # them time_tolerance decides.
            miss = abs(t_end - t_next)
            at_next = miss <= self._cap and (miss <= tol or miss <= time_tolerance(t_end, self.t0, step_size, Ts))
            if self._delay:
                self._at = at_next
                self._live = False
                if self.pending is not None:
                    miss = abs(t_end - self.t_switch)
                    if miss <= self._cap and (miss <= tol
                                              or miss <= time_tolerance(t_end, self.t0, step_size, Ts)):
                        self.held, self.pending = self.pending, None
            else:                       # no delay: never a pending sample
                self._at = self._live = at_next
            return True
        except BaseException as exc:    # KeyboardInterrupt too: pythonfmu over-releases for any
            shell.refuse_exception(self.state, "do_step", exc)

    do_step.guarded = True      # type: ignore[attr-defined]


shell.guard_entry_points(DsmcController)
