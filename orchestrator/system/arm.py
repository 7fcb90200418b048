"""Our arm as a system: the variables its three models exchange and the columns of its result table.

The plant's Real outputs, the controller's and the disturbance's, in their tables' order (each table's
order is its FMU's model description's): the arm's result.csv is time, then these, the disturbance's two
torques present (zero) even when the system has no disturbance.
"""
from __future__ import annotations

from types import ModuleType
from typing import Tuple

from scara_cosim.controller import variables as controller_vars
from scara_cosim.disturbance import variables as dist_vars
from scara_cosim.plant import variables as plant_vars


def _outputs(table: ModuleType) -> Tuple[str, ...]:
    return tuple(r.name for r in table.TABLE if r.causality == "output" and r.type == "Real")


PLANT_OUT = _outputs(plant_vars)               # q1, q2, qd1, qd2, qdd1, qdd2, E_kin, E_pot, E_total, x_tip, y_tip
CTRL_OUT = _outputs(controller_vars)           # tau1, tau2, s1, s2, e1, e2, q1_d, q2_d
DIST_OUT = _outputs(dist_vars)                 # d1, d2
CTRL_IN = ("q1", "q2", "qd1", "qd2")           # the plant outputs the controller reads
PLANT_IN = ("tau1", "tau2")                    # the controller outputs the plant reads
PLANT_DIST_IN = ("tau_dist1", "tau_dist2")     # the plant inputs the disturbance drives
COLUMNS = ("time",) + PLANT_OUT + CTRL_OUT + DIST_OUT
