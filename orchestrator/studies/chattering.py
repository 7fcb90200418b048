"""The thesis' unexplained chattering (``scara-cosim study chattering``).

The thesis reports chattering near s = 0 at its Figs. 19-24 design (Ts = 0.05 s > phi = 0.02)
and describes it: "the trajectory of s will never come into the boundary layer ... like a
chattering of teeth".  No ideal setup shows it.  This study runs the thesis' five designs in its
own model (the Euler plant) and on the accurate plant, each ideal and under each sampling
effect, and records the classifier's outcome and two measures of the thesis' description:
the fraction of the tail's samples with |s| > phi, and max |s| / phi.  Saturation can also make
the arm lose the reference without s growing or switching: the verdict "lost".

"Thesis-like chattering" is stated before any run: the classifier says chattering AND more than
half the tail's samples lie outside the layer.  (The classifier alone calls any noise that makes
s change sign often "chattering", even a noise far inside the layer.)  An effect explains the
thesis when it gives thesis-like chattering at Fig. 19 and the thesis' own outcome at the four
other designs.
"""
from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

from scara_cosim import atomic
from scara_cosim.studies import robust_runs

DESIGNS = ("thesis-fig13", "thesis-fig19", "thesis-fig25", "thesis-fig29", "thesis-fig35")
SETUPS = {"thesis": {"plant.integrator": 1}, "continuous": {"plant.integrator": 0}}
OUTSIDE = 0.5        # "thesis-like": more than this fraction of the tail outside the layer
EFFECTS: Tuple[Tuple[str, Dict[str, Any]], ...] = (
    ("ideal", {}),
    ("rate by difference", {"controller.rate_source": 1}),
    ("encoder 10 bit", {"controller.encoder_counts": 1024}),
    ("encoder 12 bit", {"controller.encoder_counts": 4096}),
    ("encoder 16 bit", {"controller.encoder_counts": 65536}),
    ("encoder 12 bit + rate by difference", {"controller.encoder_counts": 4096, "controller.rate_source": 1}),
    ("encoder 16 bit + rate by difference", {"controller.encoder_counts": 65536, "controller.rate_source": 1}),
    ("noise 1e-5 rad", {"controller.noise_q": 1e-5, "controller.noise_seed": 1}),
    ("noise 1e-4 rad", {"controller.noise_q": 1e-4, "controller.noise_seed": 1}),
    ("noise 1e-3 rad", {"controller.noise_q": 1e-3, "controller.noise_seed": 1}),
    ("noise 1e-4 rad + rate by difference", {"controller.noise_q": 1e-4, "controller.noise_seed": 1,
                                             "controller.rate_source": 1}),
    ("saturation 300 N.m", {"controller.tau_max1": 300.0, "controller.tau_max2": 300.0}),
    ("saturation 50 N.m", {"controller.tau_max1": 50.0, "controller.tau_max2": 50.0}),
    ("saturation 20 N.m", {"controller.tau_max1": 20.0, "controller.tau_max2": 20.0}),
)


def verdict(outcome: str, outside: float) -> str:
    """converged | chattering | diverged | lost (module doc).

    chattering only when thesis-like; "lost": the classifier says converged (s neither grows nor
    switches) but more than half the tail is outside the layer: the arm does not follow the
    reference (a saturated amplifier that cannot supply the torque)."""
    if outcome == "chattering":
        return "chattering" if outside > OUTSIDE else "converged"
    if outcome == "converged" and outside > OUTSIDE:
        return "lost"
    return outcome


def chattering_study(out: Optional[Path], fmu_dir: Path, stop_time: float = 20.0, quiet: bool = True) -> Dict[str, Any]:
    """Run every design x setup x effect; write chattering.csv/.json/.md and chattering.png into ``out``."""
    from scara_cosim.system import scenario
    show = robust_runs.progress_line(quiet)
    cases = [(e, s, d) for e in range(len(EFFECTS)) for s in SETUPS for d in DESIGNS]
    rows: List[Dict[str, Any]] = []
    traces: List[Dict[str, Any]] = []
    with robust_runs.Runner(fmu_dir) as runner:
        for n, (ei, setup, design) in enumerate(cases, 1):
            label, over = EFFECTS[ei]
            sc = robust_runs.load(design, {**SETUPS[setup], **over, "experiment.stop_time": stop_time})
            keep = design == "thesis-fig19" and label in ("ideal", "rate by difference", "encoder 12 bit",
                                                          "noise 1e-4 rad", "saturation 50 N.m")
            m = runner.run(sc, keep_rows=keep)
            phi = sc.controller["phi"]
            thesis = scenario.load(design).experiment["thesis_outcome"]
            rows.append({"effect": label, "setup": setup, "design": design, "outcome": m.outcome,
                         "outside_fraction": m.outside, "max_abs_s_over_phi": max(m.max_s) / phi,
                         "max_abs_e": max(m.max_e), "sign_changes_per_sample": m.sign_rate,
                         "verdict": verdict(m.outcome, m.outside), "thesis_reports": thesis})
            if keep:
                assert m.rows is not None            # runner.run keeps them when asked to
                t = m.rows[:, robust_runs.C["time"]]
                traces.append({"label": f"{design}, {setup} setup, {label}: {rows[-1]['verdict']} "
                                        f"({m.outside:.0%} of the tail outside the layer)",
                               "t": t.tolist(), "s2": m.rows[:, robust_runs.C["s2"]].tolist(), "phi": phi})
            show(n, len(cases), f"chattering: {design}, {setup}, {label}")
    result = {"rows": rows, "explains": explains(rows), "outside_threshold": OUTSIDE}
    if out is not None:
        write(Path(out), result, traces)
    return result


def explains(rows: List[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """Per effect and setup: thesis-like chattering at Fig. 19? all five thesis outcomes matched?"""
    out = []
    for label, _ in EFFECTS:
        for setup in SETUPS:
            sel = {r["design"]: r for r in rows if r["effect"] == label and r["setup"] == setup}
            if len(sel) != len(DESIGNS):
                continue
            fig19 = sel["thesis-fig19"]["verdict"] == "chattering"
            matched = [d for d in DESIGNS if sel[d]["verdict"] == sel[d]["thesis_reports"]]
            out.append({"effect": label, "setup": setup, "fig19_chatters": fig19, "matched": len(matched),
                        "all_five": len(matched) == len(DESIGNS),
                        "mismatched": [d for d in DESIGNS if d not in matched]})
    return out


def write(out: Path, result: Dict[str, Any], traces: List[Dict[str, Any]]) -> None:
    """chattering.csv, chattering.json, chattering.md (each written whole) and chattering.png."""
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(result["rows"][0]), lineterminator="\n")
    w.writeheader()
    w.writerows(result["rows"])
    atomic.write_text(out / "chattering.csv", buf.getvalue())
    atomic.write_text(out / "chattering.json", json.dumps(result, indent=2, sort_keys=True) + "\n")
    atomic.write_text(out / "chattering.md", markdown(result))
    if traces:
        from scara_cosim.plots import robustness_figures
        robustness_figures.chattering_figure(traces, traces[0]["phi"], out / "chattering.png")


def markdown(result: Dict[str, Any]) -> str:
    """The table: one line per effect and setup, one cell per design (verdict, % outside, max|s|/phi)."""
    lines = ["| effect | setup | " + " | ".join(d.replace("thesis-", "") for d in DESIGNS) + " | matches thesis |",
             "|---|---|" + "---|" * len(DESIGNS) + "---|"]
    by = {(r["effect"], r["setup"], r["design"]): r for r in result["rows"]}
    ex = {(e["effect"], e["setup"]): e for e in result["explains"]}
    short = {"converged": "conv", "chattering": "**CHAT**", "diverged": "div", "lost": "lost"}
    for label, _ in EFFECTS:
        for setup in SETUPS:
            cells = []
            for d in DESIGNS:
                r = by.get((label, setup, d))
                if r is None:
                    cells.append("")
                    continue
                extra = "" if r["verdict"] == "diverged" else \
                    f" {r['outside_fraction']:.0%} {r['max_abs_s_over_phi']:.2g}phi"
                cells.append(short[r["verdict"]] + extra + (" (c)" if r["outcome"] == "chattering"
                                                            and r["verdict"] != "chattering" else ""))
            e = ex.get((label, setup))
            cells.append(f"{e['matched']}/5" if e else "")
            lines.append(f"| {label} | {setup} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("Thesis: 13 conv, 19 **CHAT**, 25 div, 29 conv, 35 div. Cell: verdict, share of the tail "
                 "outside the layer, max |s| / phi; (c): the classifier says chattering, but at most half "
                 "of the tail is outside the layer (s switches sign mostly inside it: not the thesis' "
                 "'chattering of teeth'); lost: s neither grows nor switches but stays outside the layer "
                 "(the reference is not followed).")
    return "\n".join(lines) + "\n"
