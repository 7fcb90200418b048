"""A sweep cell's stop time: at least the scenario's, longer where its predicted loop is slow.

Near a stability limit the spectral radius rho of the loop is close to 1 and a fixed run is too
short to show what the loop will do.  Each cell therefore runs for at least the samples that the
slowest mode of its two predicted loops (inside and reaching; analysis/laws.py, the model of the
cell's setup) needs to decay or grow by ``FACTOR``: n = ln(FACTOR) / |ln rho|, up to a cap.
The outcome stays what the co-simulation shows; only its length comes from the analysis, and the
stop time used is recorded per cell (sweep.csv ``stop_time``).
"""
from __future__ import annotations

import math
from typing import Any, Dict, Optional, Union

from scara_cosim.analysis import laws
from scara_cosim.controller import variables as controller_vars
from scara_cosim.cosim import classify
from scara_cosim.plant import variables as plant_vars
from scara_cosim.system import scenario

# Why 1e6: the classifier (cosim/classify.py) compares max |s| over the last 10 % of a run with the
# 10 % before; a mode decaying by FACTOR over the whole run falls by FACTOR^0.1 between the two, which
# must be clearly below its DECAY_RATIO = 0.5 for a converging oscillation not to look sustained:
# 1e3 gives exactly 0.5 (the edge), 1e6 gives 0.25.  Growth: 1e6 lifts a 1e-3 rad/s residual past phi.
FACTOR = 1e6          # the slowest mode decays or grows by this factor [-]
CAP = 10.0            # at most this many times the scenario's stop time [-] ...
CAP_SAMPLES = 20000   # ... or this many samples, whichever is longer (a run of large Ts has few samples)
# The fewest samples in which the classifier can call a run chattering at all: its tail (TAIL of the run)
# must hold MIN_SIGN_CHANGES sign changes at MIN_SIGN_RATE per sample at least: 10 / 0.1 / 0.2 = 500.
MIN_SAMPLES = math.ceil(classify.MIN_SIGN_CHANGES / classify.MIN_SIGN_RATE / classify.TAIL)


def stop_time(sc: scenario.Scenario, factor: float = FACTOR, max_stop: Optional[float] = None,
              early: bool = False) -> float:
    """Stop time [s] for ``sc``: max(its stop_time, n Ts) with n as in the module docstring (and at least
    MIN_SAMPLES, without which the classifier cannot see chattering), capped at
    ``max_stop`` [s] (default: CAP x its stop_time or CAP_SAMPLES samples, the longer), in whole samples.
    A setup that no model describes (Euler plant with a delay or substeps, a foreign FMU) keeps its stop_time;
    a law that is not linear (super-twisting) runs at least MIN_SAMPLES.  With ``early`` (the run ends once
    its outcome is decided, cosim/decide.py) a loop without a predicted model gets ``max_stop`` or CAP x its
    stop_time instead: the run itself decides when it has shown its outcome (``decided_on``)."""
    c, base = sc.controller, sc.experiment["stop_time"]
    Ts = sc.Ts
    cap = default_cap(base, Ts) if max_stop is None else max_stop
    model = _model(sc)
    if model is None:
        if not early:
            return base
        longest = CAP * base if max_stop is None else max_stop
        return base if longest <= base else scenario.whole_samples(longest, Ts)
    if cap <= base:
        return base
    if laws.LAWS[c["law"]] not in laws.LINEAR:         # no predicted loop: only what the classifier needs
        n = float(MIN_SAMPLES)
        return base if n * c["Ts"] <= base else scenario.whole_samples(min(cap, n * c["Ts"]), c["Ts"])
    d = controller_vars.delay_fraction(c)
    n = laws.slowest_samples(c["law"], model, c["lambda"] * c["Ts"], c["alpha"], c["gamma"], c["phi"], d, factor)
    n = max(n, MIN_SAMPLES)
    want = min(cap, n * c["Ts"]) if math.isfinite(n) else cap
    return base if want <= base else scenario.whole_samples(want, c["Ts"])


def _model(sc: scenario.Scenario) -> Optional[str]:
    """The analysis model of ``sc``'s loop with our controller (analysis/laws.py), None when none describes it."""
    if sc.is_foreign:         # no model of ours describes a foreign FMU's loop
        return None
    c = sc.controller
    return laws.model_for(controller_vars.delay_fraction(c), sc.master["algorithm"],
                          sc.plant["integrator"] == plant_vars.EULER, sc.experiment["plant_substeps"])


def decided_on(sc: scenario.Scenario) -> Union[bool, float]:
    """What early decisions of ``sc``'s run look at (``early_stop`` of runner.simulate): True (the tail of
    its own stop time) where a model predicts its loop; where none does, the tail of the stop time
    ``sc`` was given (its run may last up to ``stop_time(early=True)``, longer: what its tail shows is
    extrapolated to the longer run's, decide.Decider)."""
    return True if _model(sc) is not None else float(sc.experiment["stop_time"])


def prepare_cell(cell: Dict[str, Any], base: Dict[str, Dict[str, Any]], adaptive: bool,
                 max_stop: Optional[float], early: bool) -> Dict[str, Any]:
    """A sweep cell (``{"id", "values"}``) as it runs: with ``adaptive``, its stop time from ``stop_time``
    (``experiment.stop_time`` among its values); with ``early``, marked to end once decided (``early_stop``:
    what ``decided_on`` says of it)."""
    from scara_cosim.studies.grid import cell_data
    c = dict(cell)
    if adaptive or early:
        sc = scenario.resolve(cell_data(base, c["values"]))
        if early:
            c["early_stop"] = decided_on(sc) if adaptive else True
        if adaptive:
            c["values"] = {**c["values"], "experiment.stop_time": stop_time(sc, max_stop=max_stop, early=early)}
    return c


def default_cap(stop_time: float, Ts: float) -> float:
    """The longest adaptive stop time [s] of a run of ``stop_time`` [s] at sampling period ``Ts`` [s]."""
    return max(CAP * stop_time, CAP_SAMPLES * Ts)
