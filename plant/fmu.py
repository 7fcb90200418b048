"""ScaraPlant: the two-link SCARA arm as an FMI 2.0 Co-Simulation slave (pythonfmu).

A thin shell: the physics is ``plant.dynamics``, the integration
``plant.integrator``, the variables ``plant.variables``.  Between communication
points the inputs are held and the state is integrated; outputs are the values
at the end of the last step.  Bad parameters raise at exitInitializationMode
(fmi2Fatal, message logged); non-finite inputs raise at fmi2SetReal (fmi2Fatal);
a step that cannot be integrated returns fmi2Discard with an error logged.
"""
from __future__ import annotations

import math

from pythonfmu import DefaultExperiment, Fmi2Slave
from pythonfmu.enums import Fmi2Status

from plant import dynamics, fmi_shell, integrator, variables


class ScaraPlant(Fmi2Slave):
    author = "scara-cosim"
    description = variables.DESCRIPTION
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=20.0, step_size=0.01)
    get_real = fmi_shell.get_real
    set_real = fmi_shell.set_real

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.state = fmi_shell.State(variables.TABLE)
        self.t = 0.0
        self.integ = None
        self.out = {}
        self.k = variables.coefficients(self.state.params)
        self._update_outputs(self._initial_state(), (0.0, 0.0), 0)
        fmi_shell.register(self, variables.TABLE, "plant", self.state, self._output)
        fmi_shell.index_variables(self)

    def _initial_state(self):
        p = self.state.params
        return (p["q1_0"], p["q2_0"], p["qd1_0"], p["qd2_0"])

    def _update_outputs(self, y, qdd, n_eval) -> None:
        p = self.state.params
        kin, pot = dynamics.energy(self.k, *y)
        x, yy = dynamics.tip(p["L1"], p["L2"], y[0], y[1])
        self.out.update(q1=y[0], q2=y[1], qd1=y[2], qd2=y[3], qdd1=qdd[0], qdd2=qdd[1],
                        E_kin=kin, E_pot=pot, E_total=kin + pot, x_tip=x, y_tip=yy, n_deriv=n_eval)

    def _output(self, name):
        if not self.state.initialized:
            self._initial_outputs()
        return self.out[name]

    def _initial_outputs(self) -> None:
        """Before exitInitializationMode: the outputs at the start from the parameters and inputs
        set so far (the InitialUnknowns).  Values that exitInitializationMode will refuse leave
        the last consistent outputs in place."""
        errors, _ = variables.validate(self.state.params)
        if errors:
            return
        self.k = variables.coefficients(self.state.params)
        self.integ = self._make_integrator()
        self._update_outputs(self.integ.y, self._accel(), self.integ.n_eval)
        self.integ = None

    def _make_integrator(self):
        p = self.state.params
        fc, b, y0 = (p["fc1"], p["fc2"]), (p["b1"], p["b2"]), self._initial_state()
        if p["integrator"] == variables.EULER:
            return integrator.EulerIntegrator(self.k, fc, b, y0)
        return integrator.ArmIntegrator(self.k, fc, b, p["rtol"], p["atol"], y0)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.t = start_time

    def exit_initialization_mode(self):
        for msg in fmi_shell.check_parameters("plant", self.state, variables.validate):
            self.log(msg, Fmi2Status.warning)
        self.k = variables.coefficients(self.state.params)
        self.integ = self._make_integrator()
        self.state.initialized = True
        self._update_outputs(self.integ.y, self._accel(), self.integ.n_eval)

    def _accel(self):
        u = self.state.inputs
        return self.integ.accel(self.integ.y, u["tau1"] + u["tau_dist1"], u["tau2"] + u["tau_dist2"])

    def do_step(self, current_time, step_size):
        if not step_size > 0.0:
            self.log(f"plant: doStep step size {step_size!r} s must be > 0", Fmi2Status.error)
            return False
        if abs(current_time - self.t) > 1e-9 * max(1.0, abs(self.t)):
            self.log(f"plant: doStep at t = {current_time!r} s, but the plant is at t = {self.t!r} s",
                     Fmi2Status.error)
            return False
        u = self.state.inputs
        t1 = current_time + step_size
        try:
            self.integ.advance(current_time, t1, u["tau1"] + u["tau_dist1"], u["tau2"] + u["tau_dist2"])
            qdd = self._accel()
        except (integrator.IntegrationError, ZeroDivisionError, OverflowError) as exc:
            self.log(f"plant: step from t = {current_time!r} s to {t1!r} s failed: {exc}", Fmi2Status.error)
            return False
        if not all(math.isfinite(v) for v in qdd):
            self.log(f"plant: acceleration not finite at t = {t1!r} s", Fmi2Status.error)
            return False
        self.t = t1
        self._update_outputs(self.integ.y, qdd, self.integ.n_eval)
        return True


fmi_shell.guard_entry_points(ScaraPlant)
