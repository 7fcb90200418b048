"""``scara-cosim reproduce``: the thesis' simulation table in three setups, with the analysis beside it.

Runs the five scenarios of docs/model.md section 4 in the setups thesis / continuous /
delayed (cosim/setups.py), the Fig. 11 energy check and the Fig. 12 root
locus, and writes report.md, report.html (figures embedded), table.csv and
table.json (studies/reproduce_report.py).  Every run keeps its own result
folder under runs/.
"""
from __future__ import annotations

import importlib
import math
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Dict, Optional, Tuple

from scara_cosim.cosim import setups
from scara_cosim.errors import UserError
from scara_cosim.studies import grid, reproduce_report
from scara_cosim.system import scenario

SCENARIOS = setups.THESIS_SCENARIOS


def check_options(stop_time: Optional[float], workers: int) -> None:
    """UserError unless ``stop_time`` [s] (None: each scenario's) and ``workers`` (0: all cores) are usable."""
    if stop_time is not None and not (math.isfinite(stop_time) and stop_time > 0):
        raise UserError(f"--stop-time {stop_time} is outside (0, inf) s")
    grid.check_workers(workers)


def _scenario(name: str, setup: str, stop_time: Optional[float]) -> scenario.Scenario:
    sets = setups.overrides(setup)
    sc = scenario.load(name, sets)
    if stop_time is not None:
        sc = scenario.load(name, sets + [f"experiment.stop_time={scenario.whole_samples(stop_time, sc.Ts)!r}"])
    return sc


def _init_worker(plant_fmu: str, ctrl_fmu: str) -> None:
    """Pool worker: Ctrl-C only marks the interrupt; the run in progress stops at its next plant step
    (its folder then holds result.partial.csv and a summary with "complete": false), and no new run
    starts.  The parent forwards Ctrl-C to the workers, so this holds however it was sent."""
    import signal

    from scara_cosim.cosim import interrupts
    signal.signal(signal.SIGINT, interrupts.note_sigint)    # first: a forked worker has it from birth anyway
    from scara_cosim.studies import sweep
    sweep._init_worker(plant_fmu, ctrl_fmu, True)


def _run_one(sc: scenario.Scenario, folder: str) -> Dict[str, Any]:
    """Worker: one scenario in one setup, with its figures."""
    from scara_cosim.cosim import interrupts
    from scara_cosim.plots import run_figures
    from scara_cosim.studies import sweep
    if interrupts.interrupt_pending():
        raise KeyboardInterrupt
    sweep._test_hold_hook(Path(folder).name)          # tests only (no effect unless its variable is set)
    summary = sweep._session().simulate(sc, Path(folder))
    if summary["rows"] > 1:
        run_figures.plot_folder(Path(folder))
    return summary


def _stop_workers(pool: ProcessPoolExecutor, futs) -> None:
    """No new run; SIGINT to every worker (see _init_worker) so that the runs in progress stop."""
    import signal
    for fut in futs:
        fut.cancel()
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        try:
            os.kill(proc.pid, signal.SIGINT)
        except (OSError, AttributeError):
            pass


def _predict(sc: scenario.Scenario) -> Dict[str, Any]:
    from scara_cosim.analysis import linear
    c = sc.controller
    return linear.analyze(lam=c["lambda"], ts=c["Ts"], alpha=c["alpha"], gamma=c["gamma"], phi=c["phi"])


def reproduce(out: Path, stop_time: Optional[float], workers: int, fmus: Tuple[str, str],
              progress: bool = True) -> Dict[str, Any]:
    """Run everything and write the report into ``out``; returns the table rows and checks.

    Bad input (a stop time, the FMUs) is refused before anything is written.  Ctrl-C, or a
    run that fails, stops the other runs at their next plant step; the runs that finished
    keep their folders, and no report or table is written (an older one is removed first)."""
    from scara_cosim.controller import variables as controller_vars
    from scara_cosim.cosim import interrupts, runner
    from scara_cosim.fmutools.fmu_files import open_fmu
    from scara_cosim.plant import variables as plant_vars
    from scara_cosim.plots import analysis_figures, energy_figure
    from scara_cosim.studies import energy
    importlib.import_module("scara_cosim.studies.sweep")     # before the workers fork (see below)
    check_options(stop_time, workers)
    tasks = [(name, setup) for name in SCENARIOS for setup in setups.NAMES]
    scs = {task: _scenario(*task, stop_time) for task in tasks}    # refused here, before anything is written
    open_fmu(Path(fmus[0]), "ScaraPlant", plant_vars.ROWS.keys())
    open_fmu(Path(fmus[1]), "DsmcController", controller_vars.ROWS.keys())
    created = [p for p in (out / "runs", out) if not p.exists()]
    out = runner.prepare_folder(out)
    runs_dir = runner.prepare_folder(out / "runs")
    for stale in reproduce_report.REPORT_FILES:          # never an older report beside new runs
        (out / stale).unlink(missing_ok=True)
    summaries: Dict[Tuple[str, str], Dict[str, Any]] = {}
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=len(tasks), unit="run", desc="reproduce")       # the runs; then the energy check
    pool = ProcessPoolExecutor(max_workers=min(workers or (os.cpu_count() or 1), len(tasks)),
                               initializer=_init_worker, initargs=(fmus[0], fmus[1]))
    futs = {}
    try:
        # the workers are forked during the first submit: with Ctrl-C deferred, they are born with the
        # deferring handler (and with sweep imported), so no Ctrl-C reaches one before _init_worker ran
        with interrupts.deferred_interrupts():
            futs = {pool.submit(_run_one, scs[(name, setup)], str(runs_dir / f"{name}-{setup}")): (name, setup)
                    for name, setup in tasks}
        for fut in as_completed(futs):
            summaries[futs[fut]] = fut.result()
            if bar is not None:
                bar.update(1)
    except BaseException:
        _stop_workers(pool, futs)
        for p in created:                 # folders made for nothing
            try:
                p.rmdir()
            except OSError:
                pass
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    if bar is not None:
        bar.set_postfix_str("the energy check (Fig. 11)")
    check = energy.energy_check(Path(fmus[0]))
    energy_figure.plot_energy(check, out / "energy.png")
    if bar is not None:
        bar.close()
    analysis_figures.root_locus(out / "root_locus.png")
    rows = []
    for (name, setup), sc in scs.items():
        rows.append(_row(sc, setup, summaries[(name, setup)], _predict(sc), runs_dir / f"{name}-{setup}", out))
    reproduce_report.write_tables(out, rows)
    reproduce_report.write_reports(out, rows, check, stop_time)
    return {"rows": rows, "energy": {k: v for k, v in check.items() if not hasattr(v, "shape")}}


def _row(sc, setup, summary, pred, folder: Path, out: Path) -> Dict[str, Any]:
    model = setups.MODEL_OF_SETUP[setup]
    c = sc.controller
    m = pred["models"][model]
    thesis_outcome = sc.experiment["thesis_outcome"]
    outcome = summary["outcome"] or summary["stop_reason"]
    return {
        "scenario": sc.name, "setup": setup, "Ts": c["Ts"], "lambda": c["lambda"], "phi": c["phi"],
        "lambda_Ts": c["lambda"] * c["Ts"], "beta": pred["beta"], "outcome": outcome,
        "max_abs_e_tail": summary["max_abs_e_tail"], "max_abs_s_tail": summary["max_abs_s_tail"],
        "t_diverged": summary["t_diverged"], "model": model, "prediction": m["prediction"],
        "thesis_outcome": thesis_outcome, "thesis_reports": sc.experiment["thesis"],
        "agrees_with_prediction": outcome == m["prediction"],
        "agrees_with_thesis": (outcome == thesis_outcome) if thesis_outcome else None,
        "folder": os.path.relpath(folder, out),
        "_model": m, "_summary": summary,
    }
