"""One co-simulation end to end: system -> master -> result folder (used by run, reproduce, sweep, the studies)."""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Protocol, Union

from scara_cosim import atomic
from scara_cosim.cosim import plan as plan_mod, results, summary as summary_mod
from scara_cosim.cosim.columns import ColumnStore
from scara_cosim.cosim.interrupts import deferred_interrupts
from scara_cosim.cosim.master import RunInfo
from scara_cosim.errors import UserError
from scara_cosim.system.model import System


def prepare_folder(folder: Path) -> Path:
    """Create ``folder`` (and parents) and check that it is writable; UserError otherwise."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create the output folder {folder}: {exc.strerror}") from None
    if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
        raise UserError(f"the output folder {folder} is not a writable folder")
    return folder


class Engine(Protocol):
    """What a run needs of a master (ours, or another engine: docs/architecture.md)."""

    def run(self, system: System, sink: Callable[..., bool],
            progress: Optional[Callable[[float], None]] = None) -> RunInfo: ...

    @property
    def guids(self) -> Dict[str, str]: ...


def rows(system: System) -> int:
    """Rows of a complete run of ``system``: one per communication point, t = 0 and the stop time included."""
    return system.n_periods * len(plan_mod.make(system).points) + 1


def simulate(sc: System, folder: Optional[Path], master: Engine,
             progress_bar: bool = False, store: Optional[ColumnStore] = None,
             early_stop: Union[bool, float] = False) -> Dict[str, Any]:
    """Co-simulate the system ``sc`` with ``master``; write the result folder (unless None); return the summary.

    ``store`` (optional) also keeps every row in memory, as the run goes.  ``early_stop``: the run ends
    as soon as its outcome is decided (cosim/decide.py): ``stop_reason`` "decided", ``complete`` true,
    the outcome the rule decided, and the summary's ``early_stop`` says by which rule and when; a time
    T [s] instead of True: decided on the tail of a run of T (results.ResultSink).

    Ctrl-C stops the run between FMU calls and leaves result.partial.csv and a summary
    with ``"complete": false`` (a Ctrl-C while the finished result is written takes
    effect once it is whole).  Any other failure on the way (a full disk, a bug) leaves
    no result file, no summary and no stream behind."""
    with deferred_interrupts():
        return _simulate(sc, folder, master, progress_bar, store, early_stop)


def _simulate(sc: System, folder: Optional[Path], master: Engine, progress_bar: bool,
              store: Optional[ColumnStore], early_stop: Union[bool, float] = False) -> Dict[str, Any]:
    started: List[atomic.Background] = []   # scenario.toml, units.json: fsynced in a thread during the run
    if folder is not None:
        folder = prepare_folder(folder)
        where = folder

        def remove_stale() -> None:
            """An older run's files, figures included, must not stand beside this run's: removed (in
            the thread, first: deleting an older result.csv takes the file system about 1 ms) before
            scenario.toml and units.json are renamed into place, and before any result of this run
            (the job is waited for before the result's own files are put in place)."""
            for stale in (results.SUMMARY, results.RESULT, results.PARTIAL) + results.FIGURES:
                (where / stale).unlink(missing_ok=True)
        unit_table = results.units(sc)
        started = [atomic.write_texts_background(
            [(folder / results.SCENARIO, summary_mod.scenario_toml(sc)),
             (folder / results.UNITS, results.json_text(unit_table))], before=remove_stale)]
    try:
        return _run(sc, folder, master, progress_bar, started, store, early_stop)
    except BaseException:
        for job in started:         # nothing is left going on behind a failure
            job.wait(quiet=True)
        raise


def _run(sc: System, folder: Optional[Path], master: Engine, progress_bar: bool,
         started: List[atomic.Background], store: Optional[ColumnStore],
         early_stop: Union[bool, float]) -> Dict[str, Any]:
    stop = sc.stop_time
    sink = results.ResultSink(folder, sc, store=store, rows_per_period=len(plan_mod.make(sc).points),
                              early=early_stop)
    bar = _progress(stop, sc.name) if progress_bar else None
    t0 = time.perf_counter()
    info: Optional[RunInfo] = None
    try:
        info = master.run(sc, sink, (lambda t: bar.update(t - bar.n)) if bar else None)
    except KeyboardInterrupt:
        wall = time.perf_counter() - t0
        try:
            for job in started:         # the older run's files are gone before this run's are in place
                job.wait()
            sink.finish(complete=False)
            summary = summary_mod.summary(sc, master, sink, None, wall, interrupted=True, early_stop=early_stop)
            if folder is not None:
                results.write_json(folder / results.SUMMARY, summary)
        except Exception:
            _discard(folder, sink)
        raise
    except BaseException:
        _discard(folder, sink)
        raise
    finally:
        if bar is not None:
            bar.close()
    csv_job: Optional[atomic.Background] = None
    try:
        wall = time.perf_counter() - t0
        if info.stop_reason == "stopped" and sink.nonfinite is not None:
            info = summary_mod.nonfinite(sc, info, sink.nonfinite)
        # a run that stopped at a bound, or once its outcome was decided, ended properly
        ended_ok = info.completed or (info.stop_reason == "stopped" and (sink.t_diverged is not None
                                                                        or sink.decision is not None))
        for job in started:             # the older run's files are gone before this run's are in place
            job.wait()
        # result.csv's fsync and rename go on in a thread while summary.json is written and fsynced;
        # summary.json is renamed into place only after result.csv
        csv_job = sink.finish_background(complete=ended_ok)
        if not info.completed and csv_job is not None:
            csv_job.wait()              # the tail is read back from the CSV
        if not info.completed:
            sink.tail_of_early_stop()
        summary = summary_mod.summary(sc, master, sink, info, wall, early_stop=early_stop)
        if folder is not None:
            results.write_json(folder / results.SUMMARY, summary, after=csv_job)
    except BaseException:
        if csv_job is not None:
            csv_job.wait(quiet=True)
        _discard(folder, sink)
        raise
    return summary


def _discard(folder: Optional[Path], sink: results.ResultSink) -> None:
    """After a failure that is not the run's own: no stream, no result file, no summary of this run."""
    sink.discard()
    if folder is not None:
        for name in (results.SUMMARY, results.RESULT, results.PARTIAL):
            try:
                (folder / name).unlink(missing_ok=True)
            except OSError:
                pass


def _progress(stop: float, name: str):
    from tqdm.auto import tqdm
    return tqdm(total=stop, unit="s", desc=name, delay=1.0, leave=False,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s simulated [{elapsed}<{remaining}]")
