"""The thesis' Fig. 11 energy check: the plant FMU alone, no torque, gravity and Coulomb friction.

The arm (grav = 9.81, a vertical double pendulum) starts at rest from nonzero
angles; with constant (Coulomb) friction in both joints its total energy must
fall monotonically until the arm comes to rest.  The plant FMU is driven by
fmpy's own ``simulate_fmu`` (a master other than ours), whose result is checked
to have reached the stop time.  Its figure, energy.png: plots/energy_figure.py.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Dict

import numpy as np

from scara_cosim.errors import UserError

START = {"grav": 9.81, "fc1": 0.5, "fc2": 0.5, "q1_0": 1.0, "q2_0": -0.5}
STOP_TIME = 30.0          # s
STEP = 0.01               # s, communication step
# a rise of E_total larger than this [J] counts as a rise (rounding of E ~ 10 J is ~1e-14 J)
RISE_TOLERANCE = 1e-9


def energy_check(plant_fmu: Path, stop_time: float = STOP_TIME) -> Dict[str, Any]:
    """Run the check; returns the time series and the verdict (energies in J, times in s)."""
    from fmpy import simulate_fmu

    from scara_cosim.cosim.interrupts import deferred_interrupts, interrupt_pending
    from scara_cosim.fmutools.fmu_files import open_fmu
    from scara_cosim.plant import variables

    fmu = open_fmu(plant_fmu, "ScaraPlant", variables.ROWS.keys())
    out = ["q1", "q2", "qd1", "qd2", "E_kin", "E_pot", "E_total"]
    # Ctrl-C stops fmpy's loop between steps (raised when the block ends), not inside the FMU
    with deferred_interrupts():
        res = simulate_fmu(str(fmu.unzipdir), validate=False, stop_time=stop_time, step_size=STEP,
                           output_interval=STEP, start_values=dict(START), output=out, fmi_type="CoSimulation",
                           step_finished=lambda time, recorder: not interrupt_pending())
    t = res["time"]
    if len(t) == 0 or abs(t[-1] - stop_time) > 1e-9 * stop_time:
        raise UserError(f"energy check: fmpy's simulate_fmu stopped at t = {t[-1] if len(t) else 0} s "
                        f"before {stop_time} s")
    E = res["E_total"]
    rises = np.diff(E)
    moving = np.nonzero((res["qd1"] != 0.0) | (res["qd2"] != 0.0))[0]
    t_rest = float(t[moving[-1] + 1]) if len(moving) and moving[-1] + 1 < len(t) else None
    return {
        "time": t, "E_total": E, "E_kin": res["E_kin"], "E_pot": res["E_pot"],
        "q1": res["q1"], "q2": res["q2"],
        "E_start": float(E[0]), "E_end": float(E[-1]),
        "max_rise": float(rises.max()) if len(rises) else 0.0,
        "monotone": bool(rises.max() <= RISE_TOLERANCE) if len(rises) else True,
        "t_rest": t_rest, "q_rest": [float(res["q1"][-1]), float(res["q2"][-1])],
        "start_values": dict(START), "stop_time": stop_time,
    }
