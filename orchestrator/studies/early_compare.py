"""Early decisions against full-length cells, cell by cell (``sweep --compare-full``).

A sweep with early decisions (the default: a cell ends once its outcome is decided, cosim/decide.py)
and the same sweep with every cell run to its stop time (``--no-early-stop``) give a map each; this
module compares them cell by cell (a refined map's inferred cells too) and writes every cell whose
outcomes differ into ``agreement.csv`` beside sweep.csv: its id, its parameter values, both outcomes,
and when and why the early cell stopped.
"""
from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any, Dict, List, Mapping, Sequence

FULL_DIR = "full-length"            # the full-length sweep, inside the early one's folder
REPORT = "agreement.csv"            # every disagreeing cell (a header only: none)
DETAIL = ("decided_by", "stop_time", "budget", "cell")


def outcome_of(row: Mapping[str, Any]) -> str:
    """A sweep row's outcome (converged, chattering, diverged, completed), or "failed"."""
    return str(row.get("outcome") or "failed") if row.get("status") in ("done", "inferred") else "failed"


def compare(early: Mapping[int, Mapping[str, Any]], full: Mapping[int, Mapping[str, Any]],
            names: Sequence[str] = ()) -> Dict[str, Any]:
    """Cell by cell (rows by id): how many outcomes agree, their fraction, and every cell that does not
    (its id, the values of ``names``, the full-length and the early outcome, and the early cell's
    decided_by, stop_time [s], budget [s] and cell)."""
    miss: List[Dict[str, Any]] = []
    for cid in sorted(full):
        f, e = full[cid], early.get(cid)
        if e is None or outcome_of(e) != outcome_of(f):
            d: Dict[str, Any] = {"id": cid, **{k: f.get(k) for k in names}, "full": outcome_of(f),
                                 "early": outcome_of(e) if e is not None else "missing"}
            d.update({k: (e or {}).get(k) for k in DETAIL})
            miss.append(d)
    n = len(full)
    return {"cells": n, "agree": n - len(miss), "fraction": (n - len(miss)) / n if n else float("nan"),
            "disagreeing": miss}


def report_text(result: Mapping[str, Any], names: Sequence[str]) -> str:
    """agreement.csv: one line per disagreeing cell (id, the parameters, full, early, decided_by,
    stop_time, budget, cell)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=["id", *names, "full", "early", *DETAIL], extrasaction="ignore",
                       lineterminator="\n")
    w.writeheader()
    for d in result["disagreeing"]:
        w.writerow({k: ("" if v is None else v) for k, v in d.items()})
    return buf.getvalue()


def write_report(folder: Path, result: Mapping[str, Any], names: Sequence[str]) -> Path:
    """Write ``folder``/agreement.csv (atomically); its path."""
    from scara_cosim.cosim import results
    path = Path(folder) / REPORT
    results.write_text_atomically(path, report_text(result, names))
    return path


def summary_line(result: Mapping[str, Any], path: Path) -> str:
    """One line: how many cells agree with the full-length sweep, and where the disagreeing ones are."""
    return (f"early decisions against full-length cells: {result['agree']}/{result['cells']} outcomes agree "
            f"({100 * result['fraction']:.3f} %); {len(result['disagreeing'])} disagreeing cell(s) listed in {path}")
