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
from typing import Any, Dict, List, Optional, Tuple, Union, cast

import numpy as np

from scara_cosim import atomic
from scara_cosim.cosim import csvchunk, decide, judge
from scara_cosim.cosim.columns import ColumnStore
from scara_cosim.system.model import System

RESULT = "result.csv"
PARTIAL = "result.partial.csv"
SUMMARY = "summary.json"
UNITS = "units.json"
SCENARIO = "scenario.toml"
# the figure set that plots/run_figures.py draws into a result folder (a new run removes the old ones)
FIGURES = ("tracking.png", "errors.png", "sliding.png", "torques.png", "phase.png", "arm.png")
FORMAT_VERSION = 1
HISTORY_ROWS = 1 << 17      # rows kept in memory for the tail of a run that stops early

def units(system: System) -> Dict[str, str]:
    """Unit of every result column (FMI unit names; "" for dimensionless)."""
    out = {"time": "s"}
    out.update({c.name: c.unit for c in system.columns})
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
    """Receives every communication point's row from the master, streams it to disk, judges on the fly.

    Called as ``sink(t, row)`` with the master's row (a ctypes array of the system's columns, reused
    from point to point); returns False to stop the run once a divergence bound is passed, or a value
    that is not a finite number appears (``nonfinite``: the time and the column), or, with ``early``,
    once the judge's early decision rule has decided the outcome (cosim/decide.py: checked every
    window; the chunk is then a whole number of windows).  ``early``: True, or a time T [s]: the rule's
    virtual tail is then the last 20 % of T instead of the stop time's (a run longer than its loop's
    own stop time, for lack of a model of it: decided on the tail its own stop time gives)."""

    def __init__(self, folder: Optional[Path], system: System, store: Optional[ColumnStore] = None,
                 chunk: int = 4096, rows_per_period: int = 1, early: Union[bool, float] = False):
        self.folder = Path(folder) if folder is not None else None
        self.store = store          # every row also kept in memory here (the API's Result.data)
        self.stop_time = system.stop_time
        self.names = ["time"] + [c.name for c in system.columns]
        self.width = len(self.names)
        self.judge = judge.for_system(system, rows_per_period)
        self._bad = self.judge.bad
        tail_n = None if early is True or not early else max(1, int(round(float(early) / system.period)))
        self.early = bool(early) and self.judge.early(tail_n)
        self._every = (decide.window_samples(min(system.n_periods, tail_n or system.n_periods)) * rows_per_period
                       if self.early else chunk)      # rows between checks
        self.chunk = self._every * max(1, chunk // self._every) if self.early else chunk
        self._mark = self._every        # the next row count (in this chunk) at which to check
        self._rows = array("d")         # rows of this chunk, flat: time, then the columns
        self._bytes: Any = None         # (row, its bytes)
        self.i = 0
        self.rows = 0
        self.t_diverged: Optional[float] = None
        self.nonfinite: Optional[Tuple[float, str, float]] = None     # (time, column, value)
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
            self._fh.write((",".join(self.names) + "\n").encode("utf-8"))

    @property
    def max_tau(self) -> float:
        return self.judge.max_tau

    def __call__(self, t: float, row: Any) -> bool:
        b = self._bytes
        if b is None or b[0] is not row:
            b = self._bytes = self._bind(row)
        rows = self._rows
        rows.append(t)
        if b[1] is not None:
            rows.frombytes(b[1])
        else:
            rows.extend(row)
        self.i += 1
        self.t_last = t
        if self._bad(row):
            self.t_diverged = t
            self._flush()
            return False
        if self.i == self._mark:
            return self._check()
        return True

    def _check(self) -> bool:
        """At a mark: the window to the early rule (with ``early``), the chunk written when it is full."""
        if self.early:
            block = np.frombuffer(self._rows, dtype=float).reshape(self.i, self.width)[self.i - self._every:]
            decided = self.judge.window(block) is not None
            del block
            if decided:
                self._flush()
                return False
        if self.i == self.chunk:
            return self._flush()
        self._mark += self._every
        return True

    @property
    def decision(self) -> Any:
        """The judge's early decision that ended the run (None: none)."""
        return self.judge.decision

    def _bind(self, row: Any) -> Tuple[Any, Any]:
        if len(row) != self.width - 1:
            raise ValueError(f"sink: {len(row)} values, expected {self.width - 1} ({', '.join(self.names[1:])})")
        if isinstance(row, ctypes.Array) and row._type_ is ctypes.c_double:
            return (row, memoryview(row).cast("B"))
        return (row, None)

    def _flush(self) -> bool:
        """Write the chunk; False when it holds a value that is not a finite number (kept: the rows before it)."""
        if self.i == 0:
            return True
        block = np.frombuffer(self._rows, dtype=float).reshape(self.i, self.width)    # a view
        ok = True
        if self.nonfinite is None and self.t_diverged is None and not np.isfinite(block).all():
            r, c = (int(x) for x in np.argwhere(~np.isfinite(block))[0])
            self.nonfinite = (float(block[r, 0]), self.names[c], float(block[r, c]))
            block = block[:r]
            ok = False
        if len(block):
            self._block(block)
        del block                       # the view must go before the rows can be cleared
        del self._rows[:]
        self.i = 0
        self._mark = self._every
        return ok

    def _block(self, block: np.ndarray) -> None:
        t = block[:, 0]
        self.judge.update(block)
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
        self.rows += len(block)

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
        """After an early stop, the judge's tail statistics over the last 20 % of what ran.

        Read back from the CSV, from the chunk that holds the tail's start on (memory
        stays flat however long the run); with no CSV, from the store (every row), else from
        the last HISTORY_ROWS rows kept in memory (all of them when the run was shorter)."""
        t_end = self.t_last
        t_tail = self.judge.t_tail(t_end)
        data = None
        if self.csv is not None and self._offsets:
            starts = [t0 for t0, _ in self._offsets]
            offset = self._offsets[max(0, bisect.bisect_right(starts, t_tail) - 1)][1]
            with open(self.csv, encoding="ascii") as fh:
                fh.seek(offset)
                data = np.loadtxt(fh, delimiter=",", ndmin=2)
        elif self.store is not None:
            data = self.store.table()
        elif self._history:
            data = np.concatenate(list(self._history))
        self.judge.retail(data, t_end)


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
