"""ScaraPlant: the two-link SCARA arm as an FMI 2.0 Co-Simulation slave (pythonfmu).

A thin shell: the physics is ``plant.dynamics``, the integration
``plant.integrator`` (built by ``plant.runtime``), the variables ``plant.variables``.  Between communication
points the inputs are held and the state is integrated; outputs are the values
at the end of the last step, computed once per step (``runtime.output_values``)
and served from a tuple.  Bad parameters raise at exitInitializationMode
(fmi2Fatal, message logged); non-finite inputs raise at fmi2SetReal (fmi2Fatal);
a step that cannot be integrated returns fmi2Discard with an error logged.
"""
from __future__ import annotations

from math import isfinite
from typing import Any, Optional, Tuple

from pythonfmu import DefaultExperiment, Fmi2Slave
from pythonfmu.enums import Fmi2Status

from scara_cosim.fmi_runtime import shell
from scara_cosim.plant import integrator, runtime, variables

_POS = {n: i for i, n in enumerate(runtime.REAL_OUTPUTS)}
_TAU1, _TAU2, _DIST1, _DIST2 = (variables.INPUTS.index(n) for n in ("tau1", "tau2", "tau_dist1", "tau_dist2"))


class ScaraPlant(Fmi2Slave):
    author = "scara-cosim"
    description = variables.DESCRIPTION
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.01)
    get_real = shell.get_real
    set_real = shell.set_real

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.state = shell.State(variables.TABLE)
        self.t = 0.0
        self.integ: runtime.Integrator = None  # type: ignore[assignment]  # until exitInitializationMode
        # the Real outputs once initialised (shell.get_real serves them), else None
        self._out: Optional[Tuple[float, ...]] = None
        self.n_deriv = 0
        self.k = variables.coefficients(self.state.params)
        self._values = self._outputs(runtime.initial_state(self.state.params), 0.0, 0.0)
        shell.register(self, variables.TABLE, "plant", self.state, self._output)
        shell.index_variables(self, runtime.REAL_OUTPUTS)

    def _outputs(self, y: integrator.State, a1: float, a2: float) -> Tuple[float, ...]:
        p = self.state.params
        return runtime.output_values(self.k, p["L1"], p["L2"], y, a1, a2)

    def _output(self, name: str) -> Any:
        if not self.state.initialized:
            self._initial_outputs()
        if name == "n_deriv":
            return self.n_deriv
        return self._values[_POS[name]]

    def _initial_outputs(self) -> None:
        """Before exitInitializationMode: the outputs at the start from the parameters and inputs
        set so far (the InitialUnknowns).  Values that exitInitializationMode will refuse leave
        the last consistent outputs in place."""
        errors, _ = variables.validate(self.state.params)
        if errors:
            return
        self.integ = runtime.make_integrator(self.state.params)
        self.k = self.integ.k
        self._values = self._outputs(self.integ.y, *self._accel())
        self.n_deriv = self.integ.n_eval
        self.integ = None  # type: ignore[assignment]  # (see __init__)

    def setup_experiment(self, start_time: float, stop_time: Optional[float] = None,
                         tolerance: Optional[float] = None) -> None:
        self.t = start_time

    def exit_initialization_mode(self) -> None:
        for msg in shell.check_parameters("plant", self.state, variables.validate):
            self.log(msg, Fmi2Status.warning)
        self.integ = runtime.make_integrator(self.state.params)
        self.k = self.integ.k
        p = self.state.params
        self._tip = (p["L1"], p["L2"])
        self.state.initialized = True
        self._values = self._out = self._outputs(self.integ.y, *self._accel())
        self.n_deriv = self.integ.n_eval

    def _accel(self) -> Tuple[float, float]:
        u = self.state.u
        return self.integ.accel(self.integ.y, u[_TAU1] + u[_DIST1], u[_TAU2] + u[_DIST2])

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:                        # guarded here, not by guard_entry_points (one call frame less)
            if not step_size > 0.0:
                self.log(f"plant: doStep step size {step_size!r} s must be > 0", Fmi2Status.error)
                return False
            t = self.t
            at = abs(t)
            if abs(current_time - t) > 1e-9 * (at if at > 1.0 else 1.0):     # max(1, |t|)
                self.log(f"plant: doStep at t = {current_time!r} s, but the plant is at t = {t!r} s",
                         Fmi2Status.error)
                return False
            u = self.state.u
            u1, u2 = u[_TAU1] + u[_DIST1], u[_TAU2] + u[_DIST2]
            t1 = current_time + step_size
            integ = self.integ
            try:
                integ.advance(current_time, t1, u1, u2)
                a1, a2 = integ.accel(integ.y, u1, u2)
            except (integrator.IntegrationError, ZeroDivisionError, OverflowError) as exc:
                self.log(f"plant: step from t = {current_time!r} s to {t1!r} s failed: {exc}", Fmi2Status.error)
                return False
            if not (isfinite(a1) and isfinite(a2)):
                self.log(f"plant: acceleration not finite at t = {t1!r} s", Fmi2Status.error)
                return False
            self.t = t1
            L1, L2 = self._tip
            self._values = self._out = runtime.output_values(self.k, L1, L2, integ.y, a1, a2)
            self.n_deriv = integ.n_eval
            return True
        except BaseException as exc:    # KeyboardInterrupt too: pythonfmu over-releases for any
            shell.refuse_exception(self.state, "do_step", exc)

    do_step.guarded = True      # type: ignore[attr-defined]


shell.guard_entry_points(ScaraPlant)
