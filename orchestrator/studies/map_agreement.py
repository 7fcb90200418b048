"""How often a sweep's co-simulated outcomes equal the three-region prediction, and which cells do not.

The prediction of a cell comes from its loop's spectral radii (analysis/laws.py: eigenvalues of the
closed-loop matrix of the cell's law in the model of its setup), not from the exact stability limits
that map.png draws: a second computation of the same prediction.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Dict, List

from scara_cosim.analysis import laws, linear
from scara_cosim.controller import variables as controller_vars
from scara_cosim.cosim import setups
from scara_cosim.studies import sweep


def predicted(law: Any, model: str, x: float, alpha: float, gamma: float, phi: float, d: float) -> Dict[str, Any]:
    """{"prediction", "rho_inside", "rho_reaching"} of one cell (x = lambda Ts [-]); None for all three
    when the law is not linear (super-twisting: no prediction)."""
    if laws.law_name(law) not in laws.LINEAR:
        return {"prediction": None, "rho_inside": None, "rho_reaching": None}
    g_in, g_re = laws.gains(laws.law_name(law), alpha, gamma, phi)
    r_in = float(laws.spectral_radius(law, model, x, g_in, d))
    r_re = float(laws.spectral_radius(law, model, x, g_re, d))
    return {"prediction": linear.predict(r_in < 1.0, r_re < 1.0), "rho_inside": r_in, "rho_reaching": r_re}


def agreement(folder: Path, inferred: bool = False) -> Dict[str, Any]:
    """{"cells", "agree", "fraction", "misses": [...]} of the sweep in ``folder``: over every co-simulated
    cell, and with ``inferred`` also over the cells a refined sweep inferred (its map's every cell).
    Cells of a law without a prediction (super-twisting) are not counted (``unpredicted``).
    ``agreement_both`` gives the two separately."""
    meta = json.loads((Path(folder) / sweep.SWEEP_META).read_text())
    rows = sweep.read_rows(Path(folder) / sweep.SWEEP_CSV)
    base = meta["scenario"]["controller"]
    model = setups.MODEL_OF_SETUP[meta["setup"]]
    d = controller_vars.delay_fraction({"delay_fraction": 0.0, **base})
    if 0.0 < d < 1.0:
        model = laws.FRACTIONAL
    misses: List[Dict[str, Any]] = []
    n = agree = unpredicted = 0
    for i, r in sorted(rows.items()):
        if r.get("status") != "done" and not (inferred and r.get("status") == "inferred"):
            continue
        c = dict(base)
        for a in meta["grid"]:
            section, key = a["name"].split(".", 1)
            if section == "controller":
                c[key] = r[a["name"]]
        p = predicted(c.get("law", 0), model, c["lambda"] * c["Ts"], c["alpha"], c["gamma"], c["phi"], d)
        if p["prediction"] is None:
            unpredicted += 1
            continue
        n += 1
        if p["prediction"] == r["outcome"]:
            agree += 1
        else:
            misses.append({"id": i, "Ts": c["Ts"], "lambda": c["lambda"], "lambda_ts": c["lambda"] * c["Ts"],
                           "outcome": r["outcome"], "stop_time": r.get("stop_time"), **p,
                           "closest_rho": min((p["rho_inside"], p["rho_reaching"]), key=lambda v: abs(math.log(v)))})
    return {"setup": meta["setup"], "model": model, "cells": n, "agree": agree,
            "fraction": agree / n if n else float("nan"), "misses": misses, "unpredicted": unpredicted}


def agreement_both(folder: Path) -> Dict[str, Dict[str, Any]]:
    """{"cosimulated": agreement over the co-simulated cells, "all": over all cells, inferred ones too}."""
    return {"cosimulated": agreement(folder), "all": agreement(folder, inferred=True)}
