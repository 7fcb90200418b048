"""Result folders: result.csv streamed as the run goes, units.json, scenario.toml, summary.json.

Every file is written whole: a temporary file in the same folder, then an
atomic rename.  result.csv is streamed to ``.result.csv.part`` in chunks
(memory stays flat however long the run) and renamed when the run ends; a run
that did not end properly (an FMU error, an interruption) leaves
``result.partial.csv`` instead, and its summary.json says ``"complete": false``.
"""
from __future__ import annotations

import bisect
import ctypes
import json
import warnings
from array import array
from collections import deque
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple, cast

import numpy as np

from scara_cosim import atomic
from scara_cosim.controller import variables as controller_vars
from scara_cosim.cosim import classify, csvchunk
from scara_cosim.cosim.columns import ColumnStore
from scara_cosim.cosim.master import COLUMNS, CTRL_OUT, DIST_OUT, PLANT_OUT
from scara_cosim.disturbance import variables as dist_vars
from scara_cosim.plant import variables as plant_vars

RESULT = "result.csv"
PARTIAL = "result.partial.csv"
SUMMARY = "summary.json"
UNITS = "units.json"
SCENARIO = "scenario.toml"
# the figure set that plots/run_figures.py draws into a result folder (a new run removes the old ones)
FIGURES = ("tracking.png", "errors.png", "sliding.png", "torques.png", "phase.png", "arm.png")
FORMAT_VERSION = 1
HISTORY_ROWS = 1 << 17      # rows kept in memory for the tail of a run that stops early

_IDX = {name: i for i, name in enumerate(COLUMNS)}


def units() -> Dict[str, str]:
    """Unit of every result column (FMI unit names; "" for dimensionless)."""
    out = {"time": "s"}
    out.update({n: plant_vars.ROWS[n].unit for n in PLANT_OUT})
    out.update({n: controller_vars.ROWS[n].unit for n in CTRL_OUT})
    out.update({n: dist_vars.ROWS[n].unit for n in DIST_OUT})
    return out


atomic_path = atomic.atomic_path
write_text_atomically = atomic.write_text


def json_text(data: Any) -> str:
    """``data`` as the result folder's JSON files hold it: sorted keys, indented, NaN/inf as null."""
    return json.dumps(_finite(data), indent=2, sort_keys=True) + "\n"


def write_json(path: Path, data: Any, after: Optional[atomic.Background] = None) -> None:
    """JSON with sorted keys, written atomically (NaN/inf written as null); renamed into place
    only once ``after`` (a file finishing in a thread) is in place."""
    write_text_atomically(path, json_text(data), after=after)


def as_json(data: Any) -> Any:
    """``data`` as ``write_json`` stores it, read back (NaN/inf as None, tuples as lists)."""
    return json.loads(json.dumps(_finite(data)))


def _finite(x: Any) -> Any:
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


class ResultSink:
    """Receives every communication point from the master, streams it to disk, classifies on the fly.

    Called as ``sink(t, y, u)`` with the master's ctypes arrays (plant outputs,
    controller outputs); returns False to stop the run once a divergence bound
    is passed.
    """

    def __init__(self, folder: Optional[Path], stop_time: float, chunk: int = 4096,
                 store: Optional[ColumnStore] = None):
        self.folder = Path(folder) if folder is not None else None
        self.store = store          # every row also kept in memory here (the API's Result.data)
        self.stop_time = stop_time
        self.chunk = chunk
        self._rows = array("d")         # rows of this chunk, flat: time, plant outputs, controller outputs
        self._bytes = None              # (y, u, views, view): the master's arrays, as bytes (see _bind)
        self.i = 0
        self.rows = 0
        self.stats = classify.TailStats(t_tail=(1 - classify.TAIL) * stop_time,
                                        t_mid=(1 - classify.TAIL / 2) * stop_time)
        self.max_tau = 0.0
        self.t_diverged: Optional[float] = None
        self.t_last = 0.0
        # for the tail of a run that stops early: where each flushed chunk starts in the CSV
        # (time, file offset), or, with no CSV, the last HISTORY_ROWS rows in memory (or the store)
        self._offsets: List[Tuple[float, int]] = []
        self._history: "deque[np.ndarray]" = deque()
        self._history_rows = 0
        self.csv: Optional[Path] = None
        self._fh = None
        self.part: Optional[Path] = None
        if self.folder is not None:
            self.part = self.folder / f".{RESULT}.part"
            self._fh = open(self.part, "wb")
            self._fh.write((",".join(COLUMNS) + "\n").encode("ascii"))

    def __call__(self, t: float, y, u) -> bool:
        b = self._bytes
        if b is None or b[0] is not y or b[1] is not u:
            b = self._bytes = self._bind(y, u)
        rows = self._rows
        rows.append(t)
        if b[3] is not None:            # y and u side by side (the master's): one view of both
            rows.frombytes(b[3])
        elif b[2] is not None:
            for view in b[2]:
                rows.frombytes(view)
        else:
            rows.extend(y)
            rows.extend(u)
        self.i += 1
        self.t_last = t
        if classify.out_of_bounds(y[0], y[1], u[2], u[3]):
            self.t_diverged = t
            self._flush()
            return False
        if self.i == self.chunk:
            self._flush()
        return True

    @staticmethod
    def _bind(y, u):
        """(y, u, views, view): the bytes of y and u to append (``view``: one view of both when the two
        arrays are side by side in memory, as the master's are, else None), or views None: appended
        value by value."""
        if len(y) != len(PLANT_OUT) or len(u) != len(CTRL_OUT) + len(DIST_OUT):
            raise ValueError(f"sink: {len(y)} plant and {len(u)} controller and disturbance values, expected "
                             f"{len(PLANT_OUT)} and {len(CTRL_OUT) + len(DIST_OUT)}")
        if not (isinstance(y, ctypes.Array) and isinstance(u, ctypes.Array)
                and y._type_ is ctypes.c_double and u._type_ is ctypes.c_double):
            return (y, u, None, None)
        by, bu = memoryview(y).cast("B"), memoryview(u).cast("B")
        if ctypes.addressof(y) + len(by) == ctypes.addressof(u):
            both = (ctypes.c_char * (len(by) + len(bu))).from_address(ctypes.addressof(y))
            view = memoryview(both).cast("B")
            return (y, u, (view,), view)
        return (y, u, (by, bu), None)

    def _flush(self) -> None:
        if self.i == 0:
            return
        block = np.frombuffer(self._rows, dtype=float).reshape(self.i, len(COLUMNS))    # a view
        t = block[:, 0]
        self.stats.update(t, (block[:, _IDX["e1"]], block[:, _IDX["e2"]]),
                          (block[:, _IDX["s1"]], block[:, _IDX["s2"]]))
        taus = np.abs(block[:, [_IDX["tau1"], _IDX["tau2"]]])
        self.max_tau = max(self.max_tau, float(np.nanmax(taus)) if np.isfinite(taus).any() else np.inf)
        if self.store is not None:
            self.store.append(block)
        if self._fh is not None:
            self._offsets.append((float(t[0]), self._fh.tell()))
            csvchunk.write_rows(self._fh, block)
        elif self.store is None:
            self._history.append(block.copy())
            self._history_rows += len(block)
            while self._history_rows - len(self._history[0]) >= HISTORY_ROWS:
                self._history_rows -= len(self._history.popleft())
        del block, t, taus              # the view must go before the rows can be cleared
        del self._rows[:]
        self.rows += self.i
        self.i = 0

    def finish(self, complete: bool) -> Optional[Path]:
        """Flush, close and rename the CSV (result.csv, or result.partial.csv when not complete)."""
        job = self.finish_background(complete)
        if job is not None:
            job.wait()
        return self.csv

    def finish_background(self, complete: bool) -> Optional[atomic.Background]:
        """``finish`` with the CSV's fsync and rename in a thread (None without a CSV); the CSV is
        in place once the returned job's ``wait()`` returns."""
        self._flush()
        if self._fh is None:
            return None
        fh, self._fh = self._fh, None
        folder = cast(Path, self.folder)    # a file is open only when there is a folder
        target = folder / (RESULT if complete else PARTIAL)
        other = folder / (PARTIAL if complete else RESULT)
        other.unlink(missing_ok=True)
        self.csv = target
        part, self.part = self.part, None
        return atomic.Background(fh, cast(Path, part), target)

    def discard(self) -> None:
        """Close and delete the partial stream (used when nothing should be kept)."""
        if self._fh is not None:
            fh, self._fh = self._fh, None
            try:
                fh.close()          # flushes what is buffered: fails again on a full disk
            except OSError:
                pass
        if self.part is not None:
            self.part.unlink(missing_ok=True)

    def tail_of_early_stop(self) -> None:
        """After an early stop, the tail statistics over the last 20 % of what ran.

        Read back from the CSV, from the chunk that holds the tail's start on (memory
        stays flat however long the run); with no CSV, from the store (every row), else from
        the last HISTORY_ROWS rows kept in memory (all of them when the run was shorter)."""
        t_end = self.t_last
        stats = classify.TailStats(t_tail=(1 - classify.TAIL) * t_end, t_mid=(1 - classify.TAIL / 2) * t_end)
        data = None
        if self.csv is not None and self._offsets:
            starts = [t0 for t0, _ in self._offsets]
            offset = self._offsets[max(0, bisect.bisect_right(starts, stats.t_tail) - 1)][1]
            with open(self.csv, encoding="ascii") as fh:
                fh.seek(offset)
                data = np.loadtxt(fh, delimiter=",", ndmin=2)
        elif self.store is not None:
            data = self.store.table()
        elif self._history:
            data = np.concatenate(list(self._history))
        if data is not None and data.size:
            stats.update(data[:, 0], (data[:, _IDX["e1"]], data[:, _IDX["e2"]]),
                         (data[:, _IDX["s1"]], data[:, _IDX["s2"]]))
        self.stats = stats


def read_result(folder: Path) -> Dict[str, np.ndarray]:
    """The columns of a result folder's CSV (result.csv, else result.partial.csv), by name."""
    folder = Path(folder)
    path = folder / RESULT if (folder / RESULT).is_file() else folder / PARTIAL
    with open(path, encoding="ascii") as fh:
        header = fh.readline().strip().split(",")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # numpy's "input contained no data": refused below
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.shape[0] == 0:
        raise ValueError(f"{path.name} holds no rows")
    if data.shape[1] != len(header):
        raise ValueError(f"{path.name} has {data.shape[1]} columns but {len(header)} names in its header")
    return {name: data[:, i] for i, name in enumerate(header)}
