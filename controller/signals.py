"""What every control law shares: the reference trajectory and the sample at the controller's outputs.

Standard library only (bundled into the controller FMU).
"""
from __future__ import annotations

import functools
import math
from typing import Callable, NamedTuple, Tuple


class Sample(NamedTuple):
    """One controller sample: torques [N.m], sliding variables [rad/s], errors [rad], reference [rad].

    The fields are the controller FMU's outputs, in the order of ``controller/variables.py``."""

    tau1: float
    tau2: float
    s1: float
    s2: float
    e1: float
    e2: float
    q1_d: float
    q2_d: float


# ``new_sample((tau1, tau2, s1, s2, e1, e2, q1_d, q2_d))`` is ``Sample(tau1, ..., q2_d)`` without the
# Python-level ``__new__`` that NamedTuple generates (one C call: about 0.15 us less per sample); the
# caller passes the eight values in field order
new_sample: Callable[[Tuple[float, ...]], Sample] = functools.partial(tuple.__new__, Sample)


class Reference(NamedTuple):
    """q_d,i(t) = offset_i - amp_i cos(omega t) [rad], omega [rad/s]."""

    offset1: float
    amp1: float
    offset2: float
    amp2: float
    omega: float

    def at(self, t: float) -> Tuple[float, float, float, float]:
        """(q1_d, q2_d, v1_d, v2_d) at time t [s]: angles [rad] and rates [rad/s]."""
        c, s = math.cos(self.omega * t), math.sin(self.omega * t)
        w = self.omega
        return (self.offset1 - self.amp1 * c, self.offset2 - self.amp2 * c,
                self.amp1 * w * s, self.amp2 * w * s)
