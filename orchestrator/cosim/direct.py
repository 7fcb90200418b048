"""The same closed loop without FMI: plant and controller code called in-process.

A second, independent implementation of the sampled-data loop (the controller's
timing written out directly instead of through the FMUs and the master), used
to check the co-simulation (tests) and to measure what FMI costs (benchmarks).
Gauss-Seidel ordering; ``computation_delay`` as in the controller FMU; the
controller's sampling effects and a ``[disturbance]`` as their FMUs apply them.
"""
from __future__ import annotations

from typing import List

import numpy as np

from scara_cosim.controller import runtime as controller_runtime
from scara_cosim.disturbance import profiles, variables as dist_vars
from scara_cosim.plant import runtime as plant_runtime
from scara_cosim.system.arm import PLANT_OUT
from scara_cosim.system.scenario import Scenario

if PLANT_OUT != plant_runtime.REAL_OUTPUTS:     # the rows take the plant's outputs as they come
    raise RuntimeError("system.arm.PLANT_OUT must be plant.runtime.REAL_OUTPUTS, in the same order")

# what the loop builds its objects with: plant/runtime.py and controller/runtime.py, as the FMUs do
# (module attributes, so that a benchmark can wrap them)
make_integrator = plant_runtime.make_integrator
make_law = controller_runtime.make_law


def simulate_direct(sc: Scenario) -> np.ndarray:
    """Rows (time, plant outputs, controller outputs) at every plant communication point, as the master records."""
    p, c = sc.plant, sc.controller
    plant = make_integrator(p)
    law = make_law(c)
    sensor = controller_runtime.make_sensor(c)
    dist = (profiles.Generator(dist_vars.profile(sc.disturbance), 0.0) if sc.disturbance is not None
            else None)
    d = dist.value if dist is not None else (0.0, 0.0)
    Ts, m = c["Ts"], sc.experiment["plant_substeps"]
    n_samples = int(round(sc.experiment["stop_time"] / Ts))
    h = Ts / m
    frac = controller_runtime.variables.delay_fraction(c)     # the computation delay d [-] of Ts
    delay = frac > 0.0
    shown = controller_runtime.blank(law.reference, 0.0)     # what the outputs show
    pending = None
    rows: List[list] = []
    qdd = plant.accel(plant.y, 0.0 + d[0], 0.0 + d[1])      # the plant starts with d(0) at its inputs

    L1, L2 = p["L1"], p["L2"]

    def outputs(y, qdd):
        return list(plant_runtime.output_values(plant.k, L1, L2, y, qdd[0], qdd[1]))

    for k in range(n_samples + 1):
        measured = sensor.measure(k, *plant.y)
        sample = controller_runtime.limit(law.compute(k, *measured), sensor.fx)
        if delay:
            if pending is not None:
                shown, pending = pending, None
        else:
            shown = sample
        if k == n_samples:
            rows.append([n_samples * Ts] + outputs(plant.y, qdd) + list(shown) + list(d))
            break
        law.commit(sample)
        sensor.commit(measured, sample)
        if delay:
            pending = sample
        if 0.0 < frac < 1.0:        # the torque of sample k acts from t_k + d Ts on
            t_a = (k + frac) * Ts
            times = [(k * m + j) * h for j in range(m + 1)]
            if not any(abs(x - t_a) <= 1e-9 * Ts for x in times):
                times = sorted(times + [t_a])
            for t0, t1 in zip(times[:-1], times[1:]):
                if pending is not None and abs(t0 - t_a) <= 1e-9 * Ts:
                    shown, pending = pending, None
                rows.append([t0] + outputs(plant.y, qdd) + list(shown) + list(d))
                plant.advance(t0, t1, shown.tau1 + d[0], shown.tau2 + d[1])
                qdd = plant.accel(plant.y, shown.tau1 + d[0], shown.tau2 + d[1])
                if dist is not None:
                    d = dist.advance(t0 + (t1 - t0))
            continue
        for j in range(m):
            n = k * m + j
            tj = n * h
            rows.append([tj] + outputs(plant.y, qdd) + list(shown) + list(d))
            plant.advance(tj, (n + 1) * h, shown.tau1 + d[0], shown.tau2 + d[1])
            qdd = plant.accel(plant.y, shown.tau1 + d[0], shown.tau2 + d[1])   # under the torques held
            if dist is not None:
                d = dist.advance(tj + ((n + 1) * h - tj))
    return np.array(rows)
