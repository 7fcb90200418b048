"""Parameter sweeps: a grid of co-simulations, on all local cores or on a Dask cluster.

Every cell is one co-simulation classified exactly as ``run`` classifies it.
Cells are appended to ``sweep.csv`` as they finish (one whole line each, flushed),
so an interruption keeps every finished cell and ``--resume`` runs only the
rest.  ``sweep.json`` records the grid and the base scenario; a resume with a
different grid is refused.  When all cells are done, sweep.csv is rewritten in
cell order (atomically).

Local pool: each worker process opens the FMUs once and resets the instances
between cells.  At most one cell per worker is in flight, so when a worker dies
the cells it may have been running are known: each is retried once, alone in a
fresh worker; a cell that kills its worker again is marked ``failed`` and the
sweep goes on.

Dask (``scheduler`` address): the two FMU files travel to the workers with the
tasks (sent once, as the bytes of one task that returns them) and are extracted
there into the cache, so a worker needs the scara-cosim package installed but no
built FMUs.  Not scattered: scattered data has no task to recompute it, so Dask
loses it for good when the workers holding it die (and its memory manager drops
the replicas a broadcast made); the task's copy is recomputed from the bytes the
scheduler keeps with it.
"""
from __future__ import annotations

import csv
import io
import json
import os
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, Callable, Dict, Optional, Sequence, TextIO, Tuple, cast

from scara_cosim.errors import UserError
from scara_cosim.studies import refine as refine_mod
from scara_cosim.studies.grid import Axis, cell_data, check_folder, make_cells
from scara_cosim.system import scenario

SWEEP_CSV = "sweep.csv"
SWEEP_META = "sweep.json"
FORMAT_VERSION = 1
RESULT_FIELDS = ("outcome", "max_abs_e_tail", "max_abs_s_tail", "t_diverged", "wall_time_s",
                 "stop_time", "status", "attempts", "error")
# with early decisions: which rule ended the cell (cosim/decide.py; "bound", "tail") and the stop time it had
# (``stop_time`` is then when it stopped)
EARLY_FIELDS = ("decided_by", "budget")
KILL_HOOK = "SCARA_COSIM_TEST_KILL_CELL"   # tests: "ID:MARKERFILE" makes the worker die once on cell ID
HOLD_HOOK = "SCARA_COSIM_TEST_HOLD_DIR"    # tests: see _test_hold_hook


# -- running one cell (in a worker) -------------------------------------------
FSYNC_EVERY = 1.0                           # s: sweep.csv is fsynced at most this often (and at the end)
_WORKER: Dict[str, Any] = {}


def disturbance_beside(ctrl_fmu: str) -> Optional[str]:
    """The TorqueDisturbance FMU in the controller FMU's folder, if there is one (the build writes all three)."""
    path = Path(ctrl_fmu).parent / "TorqueDisturbance.fmu"
    return str(path) if path.is_file() else None


def _init_worker(plant_fmu: str, ctrl_fmu: str, reuse: bool, dist_fmu: Optional[str] = None) -> None:
    _WORKER.update(plant=plant_fmu, ctrl=ctrl_fmu, dist=dist_fmu or disturbance_beside(ctrl_fmu),
                   reuse=reuse, session=None)


def _init_pool_worker(plant_fmu: str, ctrl_fmu: str, reuse: bool) -> None:
    """Local pool worker: Ctrl-C (SIGINT to the whole process group) is the parent's to handle.

    Otherwise every worker dies with its own KeyboardInterrupt traceback on stderr."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _init_worker(plant_fmu, ctrl_fmu, reuse)


def _session() -> Any:
    """The worker's engine session: our FMUs as the worker was given them; its master reused while the
    components stay the same FMUs (and ``reuse`` is on)."""
    from scara_cosim import engines
    if not _WORKER.get("reuse", True) and _WORKER.get("session") is not None:
        _WORKER["session"].close()
        _WORKER["session"] = None
    if _WORKER.get("session") is None:
        paths = {"ScaraPlant": Path(_WORKER["plant"]), "DsmcController": Path(_WORKER["ctrl"])}
        if _WORKER.get("dist"):
            paths["TorqueDisturbance"] = Path(_WORKER["dist"])
        _WORKER["session"] = engines.Session("fmpy", paths=paths)
    return _WORKER["session"]


def _test_kill_hook(cell_id: int) -> None:
    hook = os.environ.get(KILL_HOOK)
    if hook:
        target, marker = hook.split(":", 1)
        if int(target) == cell_id and not os.path.exists(marker):
            Path(marker).write_text("killed once\n")
            os._exit(17)


def _test_hold_hook(name: str) -> None:
    """Tests only; nothing happens unless $SCARA_COSIM_TEST_HOLD_DIR names a folder DIR.

    A worker about to run ``name`` (``cell-ID`` here, a run folder's name in reproduce) creates
    DIR/NAME.inside, then waits as long as DIR/NAME.hold exists: a test synchronises on the first
    file instead of guessing how long a cell takes, and keeps the cell in flight with the second."""
    folder = os.environ.get(HOLD_HOOK)
    if folder:
        Path(folder, f"{name}.inside").touch()
        while Path(folder, f"{name}.hold").exists():
            time.sleep(0.01)


def run_cell(base: Dict[str, Dict[str, Any]], cell: Dict[str, Any]) -> Dict[str, Any]:
    """Co-simulate one cell in this process; the row for sweep.csv (never raises for a bad cell)."""
    _test_kill_hook(cell["id"])
    _test_hold_hook(f"cell-{cell['id']}")
    row: Dict[str, Any] = {"id": cell["id"], **cell["values"]}
    early = cell.get("early_stop") or False          # True, or the stop time whose tail decides
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        sc = scenario.resolve(cell_data(base, cell["values"]))
        summary = _session().simulate(sc, None, early_stop=early)
        if summary["stop_reason"] == "fmu_error":
            row.update(outcome="", status="failed", error=summary["message"][:300])
        else:
            row.update(outcome=summary["outcome"], status="done", error="")
        row.update(max_abs_e_tail=summary["max_abs_e_tail"], max_abs_s_tail=summary["max_abs_s_tail"],
                   t_diverged=summary["t_diverged"], stop_time=sc.experiment["stop_time"])
        if early:
            row.update(stop_time=summary["t_end"], budget=sc.experiment["stop_time"],
                       decided_by=summary["early_stop"]["decided_by"] or "")
    except UserError as exc:
        row.update(outcome="", status="failed", error=str(exc)[:300])
    row["wall_time_s"] = time.perf_counter() - t0
    row["cpu_s"] = time.process_time() - c0          # this worker's CPU time for the cell (not in sweep.csv)
    return row


def _fmu_bytes(*blobs: bytes) -> Tuple[bytes, ...]:
    """Dask task: the FMU files' bytes, which its spec holds (recomputed if a worker dies with them)."""
    return blobs


def _run_cell_dask(base, cell, fmus, foreign_fmus=None) -> Dict[str, Any]:
    """Dask task: materialise the FMUs sent as bytes (once per worker process), then run the cell.

    ``foreign_fmus``: role -> the bytes of a foreign FMU of the base scenario; its ``fmu`` path is
    replaced by the worker's copy (the same bytes: its SHA-256 stays)."""
    import copy
    import hashlib
    import threading

    from scara_cosim.fmutools.locations import cache_dir

    paths = []
    if foreign_fmus:
        base = copy.deepcopy(base)
        for role, blob in foreign_fmus.items():
            digest = hashlib.sha256(blob).hexdigest()[:20]
            path = cache_dir() / "sent" / f"foreign-{role}-{digest}.fmu"
            if not path.is_file():
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(f".{os.getpid()}.part")
                tmp.write_bytes(blob)
                os.replace(tmp, path)
            base[role]["fmu"] = str(path)
    for name, blob in zip(("ScaraPlant", "DsmcController", "TorqueDisturbance"), fmus):
        digest = hashlib.sha256(blob).hexdigest()[:20]
        path = cache_dir() / "sent" / f"{name}-{digest}.fmu"
        if not path.is_file():
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.part")
            tmp.write_bytes(blob)
            os.replace(tmp, path)
        paths.append(str(path))
    lock = _WORKER.setdefault("lock", threading.Lock())
    with lock:
        dist = paths[2] if len(paths) > 2 else None
        if (_WORKER.get("plant"), _WORKER.get("ctrl"), _WORKER.get("dist")) != (paths[0], paths[1], dist):
            if _WORKER.get("session") is not None:
                _WORKER["session"].close()
            _init_worker(paths[0], paths[1], True, dist)
        return run_cell(base, cell)


# -- the sweep ----------------------------------------------------------------
class Sweep:
    """A sweep's folder: meta, the rows done so far, appending new ones (folder None: rows in memory only)."""

    def __init__(self, folder: Optional[Path], axes: Sequence[Axis], base: Dict[str, Dict[str, Any]], setup: str,
                 resume: bool, stop_rule: Optional[Dict[str, Any]] = None, refine: Optional[int] = None):
        self.folder = Path(folder) if folder is not None else None
        self.axes = list(axes)
        self.base = base
        self.setup = setup
        self.early = bool(stop_rule and stop_rule.get("early_stop"))
        self.columns = ["id"] + [a.name for a in self.axes] + list(RESULT_FIELDS) + (
            list(EARLY_FIELDS) if self.early else [])
        self.meta = {"format_version": FORMAT_VERSION, "grid": [a.as_dict() for a in self.axes],
                     "setup": setup, "scenario": base}
        if stop_rule is not None:
            self.meta["stop_rule"] = stop_rule
        if refine is not None:                 # a refined sweep (studies/refine.py)
            self.columns, self.meta["refine"] = self.columns + refine_mod.COLUMNS, refine_mod.meta(refine)
        self.done: Dict[int, Dict[str, Any]] = {}
        self._fh: Optional[TextIO] = None
        if self.folder is not None:
            self._open(resume)

    def _open(self, resume: bool) -> None:
        from scara_cosim.cosim import results, runner
        assert self.folder is not None           # only a sweep with a folder opens one
        runner.prepare_folder(self.folder)
        meta_path, csv_path = self.folder / SWEEP_META, self.folder / SWEEP_CSV
        if (self.folder / "summary.json").is_file() or csv_path.exists() or meta_path.exists():
            check_folder(self.folder, json.dumps(_jsonable(self.meta), sort_keys=True), resume)
            self.done = read_rows(csv_path)
            self._rewrite()          # drop a torn last line, keep one row per cell
        else:
            results.write_json(meta_path, self.meta)
            results.write_text_atomically(csv_path, ",".join(self.columns) + "\n")
        self._fh = open(csv_path, "a", encoding="utf-8", newline="")
        self._synced = time.monotonic()

    def _rewrite(self) -> None:
        from scara_cosim.cosim import results
        assert self.folder is not None           # only a sweep with a folder rewrites one
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.columns, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for i in sorted(self.done):
            w.writerow(_csv_row(self.done[i]))
        results.write_text_atomically(self.folder / SWEEP_CSV, buf.getvalue())

    def add(self, row: Dict[str, Any]) -> None:
        """Append one finished cell (one whole line, flushed to disk)."""
        self.done[row["id"]] = row
        if self._fh is None:
            return
        buf = io.StringIO()
        csv.DictWriter(buf, fieldnames=self.columns, extrasaction="ignore", lineterminator="\n").writerow(_csv_row(row))
        self._fh.write(buf.getvalue())
        self._fh.flush()                      # whole lines reach the OS at once: a killed sweep keeps them
        now = time.monotonic()
        if now - self._synced >= FSYNC_EVERY:  # and the disk at least every FSYNC_EVERY seconds
            os.fsync(self._fh.fileno())
            self._synced = now

    def counts(self) -> Dict[str, int]:
        """How many finished cells have each outcome (or status, for a failed cell)."""
        out: Dict[str, int] = {}
        for row in self.done.values():
            key = cast(str, row.get("outcome") or row.get("status"))
            out[key] = out.get(key, 0) + 1
        return out

    def close(self, complete: bool) -> None:
        if self._fh is None:
            return
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()
        if complete:
            self._rewrite()


def _csv_row(row: Dict[str, Any]) -> Dict[str, Any]:
    return {k: ("" if v is None else repr(v) if isinstance(v, float) else v) for k, v in row.items()}


def _jsonable(x: Any) -> Any:
    return json.loads(json.dumps(x))


def read_rows(path: Path) -> Dict[int, Dict[str, Any]]:
    """Rows of a sweep.csv by cell id (a torn last line is ignored; numbers parsed)."""
    rows: Dict[int, Dict[str, Any]] = {}
    if not Path(path).is_file():
        return rows
    with open(path, encoding="utf-8", newline="") as fh:
        reader = csv.DictReader(fh)
        for raw in reader:
            if None in raw or any(v is None for v in raw.values()):
                continue                      # torn line
            try:
                row = {"id": int(raw["id"])}
            except (TypeError, ValueError):
                continue
            if raw.get("status") not in ("done", "failed", "inferred"):   # inferred: a refined sweep's
                continue
            for k, v in raw.items():
                if k == "id":
                    continue
                row[k] = _parse(v)
            rows[row["id"]] = row
    return rows


def _parse(v: str) -> Any:
    if v == "":
        return None
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        return v


def run_local(base, cells: Sequence[Dict[str, Any]], fmus: Tuple[str, str], workers: int,
              on_row: Callable[[Dict[str, Any]], None], reuse: bool = True) -> None:
    """Run ``cells`` on a local process pool; ``on_row`` gets each finished row (and may extend a deque ``cells``)."""
    queue = cells if isinstance(cells, deque) else deque(cells)
    attempts: Dict[int, int] = {}
    suspects: deque = deque()
    while queue or suspects:
        if suspects:
            cell = suspects.popleft()
            _run_isolated(base, cell, fmus, reuse, attempts, on_row)
            continue
        pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_pool_worker,
                                   initargs=(fmus[0], fmus[1], reuse))
        inflight: Dict[Any, Dict[str, Any]] = {}
        try:
            while queue or inflight:
                while queue and len(inflight) < workers:
                    cell = queue[0]
                    inflight[pool.submit(run_cell, base, cell)] = cell   # raises if the pool broke
                    queue.popleft()
                finished, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
                done_rows = []
                broken = False
                for fut in finished:
                    cell = inflight.pop(fut)
                    try:
                        row = fut.result()
                    except BrokenProcessPool:
                        attempts[cell["id"]] = attempts.get(cell["id"], 0) + 1
                        suspects.append(cell)
                        broken = True
                        continue
                    row["attempts"] = attempts.get(cell["id"], 0) + 1
                    done_rows.append(row)
                # the idle workers get their next cell before the rows are written (the write
                # waits for the disk; the workers need not)
                while not broken and queue and len(inflight) < workers:
                    cell = queue[0]
                    inflight[pool.submit(run_cell, base, cell)] = cell
                    queue.popleft()
                for row in done_rows:
                    on_row(row)
        except BrokenProcessPool:
            for cell in inflight.values():
                attempts[cell["id"]] = attempts.get(cell["id"], 0) + 1
                suspects.append(cell)
        finally:
            pool.shutdown(wait=False, cancel_futures=True)
        # any cell left in flight when the pool broke is a suspect; the queue continues after them


def _run_isolated(base, cell, fmus, reuse, attempts, on_row) -> None:
    """Retry one cell alone in a fresh worker: its own death then marks it failed."""
    pool = ProcessPoolExecutor(max_workers=1, initializer=_init_pool_worker, initargs=(fmus[0], fmus[1], reuse))
    try:
        row = pool.submit(run_cell, base, cell).result()
        row["attempts"] = attempts.get(cell["id"], 0) + 1
    except BrokenProcessPool:
        row = {"id": cell["id"], **cell["values"], "outcome": "", "status": "failed",
               "attempts": attempts.get(cell["id"], 0) + 1,
               "error": "the worker process died running this cell, twice"}
    finally:
        pool.shutdown(wait=True)
    on_row(row)


def run_dask(base, cells: Sequence[Dict[str, Any]], fmus: Tuple[str, str], address: str,
             on_row: Callable[[Dict[str, Any]], None]) -> None:
    """Run ``cells`` on the Dask cluster at ``address``; the FMUs travel as bytes."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        from scara_cosim.fmutools import extras
        raise UserError(f"--scheduler needs Dask distributed: {extras.install_line('dask')}") from None
    try:
        client = Client(address, timeout=20)
    except (OSError, TimeoutError, ValueError) as exc:
        raise UserError(f"--scheduler {address}: cannot connect to a Dask scheduler there ({exc})") from None
    try:
        blobs: Tuple[bytes, ...] = (Path(fmus[0]).read_bytes(), Path(fmus[1]).read_bytes())
        if base.get("disturbance") is not None:            # the third FMU travels only when needed
            blobs += (Path(disturbance_beside(fmus[1]) or Path(fmus[1]).parent / "TorqueDisturbance.fmu").read_bytes(),)
        sent = client.submit(_fmu_bytes, *blobs, pure=False)   # not scatter(): see the module's docstring
        foreign = {role: Path(base[role]["fmu"]).read_bytes() for role in ("plant", "controller")
                   if "fmu" in base.get(role, {})}
        extra: Tuple[Any, ...] = (client.submit(dict, foreign, pure=False),) if foreign else ()
        futures: Dict[Any, Dict[str, Any]] = {}
        todo, queue = as_completed(), cells if isinstance(cells, deque) else deque(cells)

        def submit_all():        # a deque that on_row appends to (a refined sweep) is drained after each row
            while queue:
                fut = client.submit(_run_cell_dask, base, queue[0], sent, *extra, pure=False, retries=1)
                futures[fut] = queue.popleft()
                todo.add(fut)
        submit_all()
        for fut in todo:
            cell = futures.pop(fut)
            try:
                row = fut.result()
                row.setdefault("attempts", 1)
            except Exception as exc:       # KilledWorker and friends: the cell, not the sweep, fails
                row = {"id": cell["id"], **cell["values"], "outcome": "", "status": "failed", "attempts": 2,
                       "error": f"{type(exc).__name__}: {exc}"[:300]}
            on_row(row)
            submit_all()
    finally:
        client.close()


def sweep(folder: Optional[Path], axes: Sequence[Axis], base_sc: scenario.Scenario, setup: str,
          fmus: Tuple[str, str], workers: int = 0, scheduler: Optional[str] = None,
          resume: bool = False, progress: bool = True, reuse: bool = True,
          adaptive_stop: bool = True, max_stop_time: Optional[float] = None, refine: Optional[int] = None,
          early_stop: bool = False) -> Sweep:
    """Run (or complete) a sweep into ``folder`` (None: nothing written); returns the Sweep with every
    finished row.

    ``adaptive_stop``: each cell runs at least the scenario's stop time, longer where its predicted
    loop is slow (studies/adaptive_stop.py), up to ``max_stop_time`` [s] (default: 10 x the
    scenario's or 20000 samples, the longer).
    ``early_stop``: each cell ends as soon as its outcome is decided (cosim/decide.py); sweep.csv's
    ``stop_time`` is then when it stopped, ``budget`` the stop time it had and ``decided_by`` the rule
    that ended it.  With ``adaptive_stop``, a loop that no model describes (another tool's FMU) has the
    longest budget, ``max_stop_time``, instead of the scenario's stop time: it is judged on what it does.
    ``refine``: LEVELS of adaptive refinement of a two-axis grid (studies/refine.py; None: every cell).
    FMUs that cannot be used are refused (UserError) before the folder is touched."""
    from scara_cosim import engines
    from scara_cosim.studies import adaptive_stop as adaptive
    paths = {"ScaraPlant": Path(fmus[0]), "DsmcController": Path(fmus[1]),
             "TorqueDisturbance": Path(fmus[1]).parent / "TorqueDisturbance.fmu"}
    with engines.Session("fmpy", paths=paths) as probe:     # every FMU opened and instantiated: refused here
        probe._open(probe.prepare(base_sc))
    base = _jsonable(base_sc.as_dict())
    stop_rule: Dict[str, Any] = {"adaptive": bool(adaptive_stop), "factor": adaptive.FACTOR,
                                 "max_stop_time": max_stop_time if max_stop_time is not None else
                                 f"max({adaptive.CAP:g} x stop_time, {adaptive.CAP_SAMPLES} samples)"} \
        if adaptive_stop else {"adaptive": False}
    if early_stop:
        from scara_cosim.cosim import decide
        stop_rule["early_stop"] = decide.thresholds()
    sw = Sweep(folder, axes, base, setup, resume, stop_rule, refine)
    # a refined sweep: the cells come from the refinement as outcomes arrive
    plan = (refine_mod.Plan(sw, refine, adaptive_stop, max_stop_time, early_stop) if refine is not None
            else None)
    cells = [c for c in make_cells(axes) if c["id"] not in sw.done] if plan is None else plan.queue
    if plan is None:
        cells = [adaptive.prepare_cell(c, base, adaptive_stop, max_stop_time, early_stop) for c in cells]
    total = len(cells) + len(sw.done)
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=total if plan is None else None, initial=len(sw.done), unit="cell", desc="sweep",
                   smoothing=0.1)

    def on_row(row):
        if plan is not None:
            plan.on_row(row)
        sw.add(row)
        if bar is not None:
            bar.update(1)

    complete = False
    try:
        if cells:
            if scheduler:
                run_dask(base, cells, fmus, scheduler, on_row)
            else:
                run_local(base, cells, fmus, workers or (os.cpu_count() or 1), on_row, reuse)
        complete = len(sw.done) == total if plan is None else plan.complete()
    finally:
        if bar is not None:
            bar.close()
        sw.close(complete)
    return sw
