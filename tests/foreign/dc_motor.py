"""An armature-controlled DC motor written from the textbook for the tests of a generic master (pythonfmu).

Independent of scara_cosim and of the arm: the standard library and pythonfmu only.  The motor of the
control textbooks (Franklin, Powell & Emami-Naeini; the "DC Motor Speed" example of the Control Tutorials
for MATLAB and Simulink, whose constants are the defaults here):

    L di/dt     = voltage - R i - Ke omega          (armature circuit, back EMF Ke omega)
    J domega/dt = Kt i - b omega - load_torque      (rotor, viscous friction b)
    dtheta/dt   = omega

with the armature current i [A], the speed omega [rad/s] and the angle theta [rad] as states and outputs
(current, speed, angle), the inputs voltage [V] and load_torque [N.m] held over each step.  Integrated with
classical fourth-order Runge-Kutta: each doStep of length H takes n = ceil(H / h_max) equal substeps.  The
outputs are states: no direct feedthrough.  h_max <= 0 is refused by doStep (a logged error, fmi2Discard).
"""
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

PARAMETERS = (("R", 1.0), ("L", 0.5), ("Kt", 0.01), ("Ke", 0.01), ("J", 0.01), ("b", 0.1),
              ("current_0", 0.0), ("speed_0", 0.0), ("angle_0", 0.0), ("h_max", 1e-3))
OUTPUTS = ("current", "speed", "angle")


class DcMotor(Fmi2Slave):
    """Armature-controlled DC motor, fixed-step RK4 at h_max [s]."""

    author = "foreign_fmus (scara-cosim tests)"
    description = "Armature-controlled DC motor (current, speed, angle), fixed-step classical RK4"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.01)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.voltage = self.load_torque = 0.0
        for name, value in PARAMETERS:
            setattr(self, name, value)
        self.x = [0.0, 0.0, 0.0]
        for name in ("voltage", "load_torque"):
            self.register_variable(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        for i, name in enumerate(OUTPUTS):
            self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                        getter=self._getter(i)))
        for name, _ in PARAMETERS:
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))

    def _getter(self, i):
        return lambda: self.x[i]

    def exit_initialization_mode(self):
        self.x = [self.current_0, self.speed_0, self.angle_0]

    def rhs(self, x, v, tl):
        """(di/dt, domega/dt, dtheta/dt) at x = (i, omega, theta) under the voltage v [V], load torque tl [N.m]."""
        i, w, _ = x
        return ((v - self.R * i - self.Ke * w) / self.L, (self.Kt * i - self.b * w - tl) / self.J, w)

    def do_step(self, current_time, step_size):
        if not self.h_max > 0.0:
            self.log(f"h_max = {self.h_max!r} s: the internal step must be > 0", Fmi2Status.error)
            return False
        n = max(1, math.ceil(step_size / self.h_max - 1e-9))
        dt = step_size / n
        v, tl = self.voltage, self.load_torque
        x = self.x
        for _ in range(n):
            k1 = self.rhs(x, v, tl)
            k2 = self.rhs([a + 0.5 * dt * b for a, b in zip(x, k1)], v, tl)
            k3 = self.rhs([a + 0.5 * dt * b for a, b in zip(x, k2)], v, tl)
            k4 = self.rhs([a + dt * b for a, b in zip(x, k3)], v, tl)
            x = [a + dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
        self.x = x
        return True
