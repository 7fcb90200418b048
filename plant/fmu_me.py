"""ScaraPlant as an FMI 3.0 Model Exchange FMU: the Co-Simulation class (plant/fmu.py) with its state exposed.

A thin shell around ``plant.model_exchange``: the importer sets the time and the continuous states
(q1, q2, qd1, qd2) and reads their derivatives and the two friction event indicators; at an event
(fmi3UpdateDiscreteStates) the friction modes are chosen anew.  The outputs are those of the
Co-Simulation plant at the current state and inputs.  Same parameters, inputs and outputs
(plant/variables.py), plus the four derivatives ``der(q1)`` ... ``der(qd2)`` and the indicators
``friction_event1``, ``friction_event2``; ``n_deriv`` counts the derivative evaluations the importer
asked for.  The Euler integrator (integrator = 1) is refused at exitInitializationMode with one line
(``model_exchange.refusal``).

Built only by ``scara-cosim build --fmi-version 3 --interface model-exchange`` (fmutools/build_me.py),
which mixes pythonfmu3's ModelExchange into this class and declares the FMU as Model Exchange only:
``do_step`` is never called.  Standard library and pythonfmu (pythonfmu3 in the build) only.
"""
from __future__ import annotations

from math import isfinite
from typing import Any, Callable, List, Optional, Sequence, Tuple, cast

from pythonfmu import Fmi2Causality, Fmi2Variability, Real

from scara_cosim.fmi_runtime import shell
from scara_cosim.plant import fmu, integrator, model_exchange, runtime, variables

_TAU1, _TAU2, _DIST1, _DIST2 = (variables.INPUTS.index(n) for n in ("tau1", "tau2", "tau_dist1", "tau_dist2"))
_NAMES = runtime.REAL_OUTPUTS + model_exchange.DERIVATIVES + model_exchange.INDICATORS
_POS = {n: i for i, n in enumerate(_NAMES)}
ME_ENTRY_POINTS = ("get_continuous_states", "set_continuous_states", "get_continuous_state_derivatives",
                   "get_nominals_of_continuous_states", "set_time", "get_event_indicators", "update_discrete_states")
# the flags of fmi3UpdateDiscreteStates that the plant answers false, under the names pythonfmu3 0.3.4's binary
# reads (PySlaveInstance.cpp) and those of its result dataclass
FALSE_FLAGS = ("discreteStatesNeedUpdate", "discreteStateNeedsUpdate", "terminateSimulation",
               "nominalContinuousStatesChanged", "nominalsOfContinuousStatesChanged", "nextEventTimeDefined")


class ScaraPlantME(fmu.ScaraPlant):
    description = model_exchange.DESCRIPTION

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.time = 0.0                  # pythonfmu3's ModelExchange requires it [s]
        self.x: integrator.State = runtime.initial_state(self.state.params)
        self.arm: Optional[integrator.ArmIntegrator] = None      # the friction modes, once initialised
        self._key: Optional[tuple] = None            # (x, u) of the values in self._me
        self._me: Tuple[float, ...] = ()
        for name, text in zip(model_exchange.DERIVATIVES + model_exchange.INDICATORS,    # units: the build
                              model_exchange.DER_DESCRIPTIONS + model_exchange.INDICATOR_DESCRIPTIONS):
            self.register_variable(Real(name, causality=Fmi2Causality.local, variability=Fmi2Variability.continuous,
                                        description=text, getter=self._getter(name)))
            if name in model_exchange.INDICATORS:
                self.register_event_indicator(len(self.vars) - 1)      # pythonfmu3's (FMI 3.0 builds only)
        shell.index_variables(self, runtime.REAL_OUTPUTS)

    def _getter(self, name: str) -> Callable[[], Any]:
        return lambda: self._output(name)

    # -- values at the current state and inputs -------------------------------
    def _output(self, name: str) -> Any:
        if name == "n_deriv":
            return self.n_deriv
        arm = self.arm
        if not self.state.initialized:      # the InitialUnknowns: from the parameters set so far
            self._initial_outputs()
            p = self.state.params
            if variables.validate(p)[0]:
                return self._values[_POS[name]] if name in runtime.REAL_OUTPUTS else 0.0
            arm, self.x, self._key = model_exchange.make_arm(p), runtime.initial_state(p), None
        return self._values_now(cast(integrator.ArmIntegrator, arm))[_POS[name]]

    def _values_now(self, arm: integrator.ArmIntegrator) -> Tuple[float, ...]:
        """The Real outputs, the derivatives and the indicators (``_NAMES`` order) at the current state and
        inputs under the modes of ``arm``."""
        u = self.state.u
        key = (self.x, tuple(u), arm.m1, arm.m2)
        if key != self._key:
            x, u1, u2 = self.x, u[_TAU1] + u[_DIST1], u[_TAU2] + u[_DIST2]
            d = model_exchange.derivatives(arm, x, u1, u2)
            p = self.state.params
            self._me = (runtime.output_values(arm.k, p["L1"], p["L2"], x, d[2], d[3]) + d
                        + model_exchange.indicators(arm, x, u1, u2))
            self._key = key
        return self._me

    def _u(self) -> Tuple[float, float]:
        u = self.state.u
        return u[_TAU1] + u[_DIST1], u[_TAU2] + u[_DIST2]

    # -- FMI -------------------------------------------------------------------
    def exit_initialization_mode(self) -> None:
        why = model_exchange.refusal(self.state.params)
        if why is not None:
            shell.refuse(self.state, f"plant: {why}")
        super().exit_initialization_mode()
        self.arm = model_exchange.make_arm(self.state.params)
        self.x = self.arm.y
        self._out = None            # outputs from the getters: they follow the state and inputs
        self._key = None
        self.n_deriv = 0

    def set_time(self, time: float) -> None:
        self.time = self.t = time

    def get_number_of_continuous_states(self) -> int:
        return len(model_exchange.STATES)

    def get_continuous_states(self) -> List[float]:
        return list(self.x)

    def set_continuous_states(self, values: Sequence[float]) -> None:
        x = tuple(float(v) for v in values)
        if len(x) != len(model_exchange.STATES) or not all(isfinite(v) for v in x):
            shell.refuse(self.state, f"plant: set_continuous_states: {len(x)} values {list(x)}, expected "
                                     f"{len(model_exchange.STATES)} finite values (q1, q2, qd1, qd2)")
        self.x = cast(integrator.State, x)

    def get_continuous_state_derivatives(self) -> List[float]:
        self.n_deriv += 1
        return list(model_exchange.derivatives(cast(integrator.ArmIntegrator, self.arm), self.x, *self._u()))

    def get_event_indicators(self) -> List[float]:
        return list(model_exchange.indicators(cast(integrator.ArmIntegrator, self.arm), self.x, *self._u()))

    def update_discrete_states(self) -> Any:
        """The event: the state after it and every flag of fmi3UpdateDiscreteStates, all false but
        ``valuesOfContinuousStatesChanged`` (the plant has no discrete states to iterate, no time events).

        pythonfmu3 0.3.4's binary copies a flag from the result only when the result has an attribute of
        that name, and two of the names it reads are not those of its dataclass
        (``discreteStatesNeedUpdate``, ``nominalContinuousStatesChanged``; the dataclass has
        ``discreteStateNeedsUpdate``, ``nominalsOfContinuousStatesChanged``).  A flag it cannot find keeps
        what the importer put there, and an importer that sets discreteStatesNeedUpdate = true before the
        call (fmusim, the standard's pseudo-code) would iterate forever: every name is set here."""
        from pythonfmu3.modelexchange import Fmi3UpdateDiscreteStatesResult

        self.x, changed = model_exchange.event(cast(integrator.ArmIntegrator, self.arm), self.x, *self._u())
        result = Fmi3UpdateDiscreteStatesResult(valuesOfContinuousStatesChanged=changed)
        for name in FALSE_FLAGS:
            setattr(result, name, False)
        return result

    def get_nominals_of_continuous_states(self, size: int) -> List[float]:
        return list(model_exchange.NOMINALS)


def _guard(cls: type, name: str) -> None:
    method = getattr(cls, name)

    def call(self: Any, *args: Any) -> Any:
        try:
            return method(self, *args)
        except BaseException as exc:    # KeyboardInterrupt too (see shell.guard_entry_points)
            shell.refuse_exception(self.state, name, exc)
    call.__name__ = name
    setattr(cls, name, call)


shell.guard_entry_points(ScaraPlantME)
for _name in ME_ENTRY_POINTS:
    _guard(ScaraPlantME, _name)
