"""Adaptive refinement of a two-axis map (``sweep --refine LEVELS``): co-simulate where outcomes differ.

Cells are indexed (i, j) on the full grid (cell id = i * ny + j, the sweep's order).  Blocks are
closed index rectangles [i0, i1] x [j0, j1]; their corners and edges are cells of the full grid.

* The coarse grid: every 2^LEVELS-th index of each axis, and the last one (both ends included).
  Its cells and, as the guard against islands, every second cell (GUARD_STEP) along the coarse
  grid's lines (the edges of every coarse block, and their ends) are co-simulated.  So any region
  that crosses the edge of a coarse block over two cells or more is seen.  Every cell of the edges
  would cost twice as much: 2 N^2 / 2^LEVELS cells, 7.4 % of a 160 x 160 map at LEVELS = 5, where
  every second cell costs 3.7 % and the refinement of the boundaries of the thesis map about 6 %.
* A block splits (at the middle of each axis longer than one step, into 2 or 4 blocks whose corners
  are then co-simulated) as soon as two co-simulated cells on its perimeter differ in outcome.  A
  block of one step in both axes has no cell that is not a corner: it never splits.
* When nothing is left to run, every block that did not split (a leaf) has one outcome on all the
  co-simulated cells of its perimeter; the cells it holds that were not co-simulated are filled with
  that outcome, marked ``inferred`` in sweep.csv, with the ids of the leaf's four corners.

Only co-simulated outcomes decide (``failed`` is an outcome like the others); the analysis is never
consulted.  The rule is monotone in the set of co-simulated cells (a cell once run stays run, a
block once split stays split), so the cells run and the map are the same whatever order the cells
finish in: with any number of workers, on Dask, and after --resume.  There is no barrier between
levels: a block splits the moment its perimeter disagrees, and its new corners go to the front of
the queue (depth first, so that chains of refinement do not all wait for the end).

What it can still miss: a region that lies inside one coarse block without reaching two cells of
its edges, and that no co-simulated cell of a refined block reaches.  Constructed example (tests/
studies/test_refine.py): on a 65 x 65 grid with LEVELS = 5, a 5 x 5 island of ``diverged`` centred
at (16, 16) in a sea of ``converged``: the coarse block [0, 32] x [0, 32] has one outcome on its
whole perimeter, so it is filled ``converged`` and the island is not seen.  The same island moved
to cross the line i = 32 is found, and so is its whole boundary.  Likewise a filament one cell
wide that crosses a coarse line between two guard cells, and a thin finger of one region reaching
into a leaf between two of its corners, below the coarse scale.  A region narrower
than 2^LEVELS steps in both axes can therefore hide; choose LEVELS so that 2^LEVELS steps are
smaller than the smallest region the map must show.
"""
from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections import deque
from typing import Any, Callable, Deque, Dict, Iterable, Iterator, List, Optional, Set, Tuple

from scara_cosim.errors import UserError

Block = Tuple[int, int, int, int]          # i0, i1, j0, j1 (closed index rectangle)
MAX_LEVELS = 16
GUARD_STEP = 2              # the guard: every GUARD_STEP-th cell of every coarse line is co-simulated
GUARD = "every second cell of the edges of every coarse block co-simulated"
COLUMNS = ["cell", "inferred_from"]        # sweep.csv's columns of a refined sweep: ran | inferred, corner ids


def meta(levels: int) -> Dict[str, Any]:
    """sweep.json's ``refine`` entry."""
    return {"levels": levels, "guard": GUARD}


def check_levels(levels: Any, counts: Iterable[int]) -> int:
    """LEVELS as an int (UserError unless an integer in 1..MAX_LEVELS, on a grid of two axes of >= 2 points)."""
    counts = list(counts)
    if isinstance(levels, bool) or not isinstance(levels, int) or not 1 <= levels <= MAX_LEVELS:
        raise UserError(f"--refine {levels!r}: LEVELS must be an integer from 1 to {MAX_LEVELS}")
    if len(counts) != 2:
        raise UserError(f"--refine needs a grid of two axes (two --grid), not {len(counts)}")
    if min(counts) < 2:
        raise UserError(f"--refine needs at least 2 points on each axis (got {' x '.join(map(str, counts))})")
    return levels


def coarse_indices(n: int, levels: int) -> List[int]:
    """Every 2^levels-th index of 0..n-1, and n-1."""
    return sorted(set(range(0, n, 2 ** levels)) | {n - 1})


def guard_indices(n: int) -> List[int]:
    """The cells of a coarse line of n points that the guard co-simulates: every GUARD_STEP-th, and the last."""
    return sorted(set(range(0, n, GUARD_STEP)) | {n - 1})


def outcome_key(row: Dict[str, Any]) -> str:
    """What a co-simulated row says for refinement: its outcome, or ``failed``."""
    return str(row.get("outcome") or "failed") if row.get("status") == "done" else "failed"


class Refinement:
    """The refinement of an nx x ny grid: which cells to co-simulate next, and the map once done.

    ``queue`` holds the ids still to run (``take`` pops one); ``add(id, key)`` records a
    co-simulated outcome and queues whatever it makes necessary."""

    def __init__(self, nx: int, ny: int, levels: int):
        self.nx, self.ny, self.levels = nx, ny, levels
        self.xs, self.ys = coarse_indices(nx, levels), coarse_indices(ny, levels)
        self.known: Dict[int, str] = {}
        self.wanted: Set[int] = set()
        self.queue: Deque[int] = deque()
        self.children: Dict[Block, List[Block]] = {}
        self.seen: Dict[Block, Set[str]] = {}          # open blocks: outcomes on their perimeter
        self.coarse = [(a, b, c, d) for a, b in zip(self.xs, self.xs[1:]) for c, d in zip(self.ys, self.ys[1:])]
        for blk in self.coarse:
            self.seen[blk] = set()
        for i in self.xs:                        # the coarse points first, then the lines between them
            for j in self.ys:
                self._want(i, j)
        for i in self.xs:
            for j in guard_indices(ny):
                self._want(i, j)
        for j in self.ys:
            for i in guard_indices(nx):
                self._want(i, j)

    # -- bookkeeping ---------------------------------------------------------------------------
    def cell(self, i: int, j: int) -> int:
        return i * self.ny + j

    def ij(self, cid: int) -> Tuple[int, int]:
        return divmod(cid, self.ny)

    def _want(self, i: int, j: int, front: bool = False) -> None:
        cid = self.cell(i, j)
        if cid in self.wanted:
            return
        self.wanted.add(cid)
        if cid not in self.known:
            if front:
                self.queue.appendleft(cid)
            else:
                self.queue.append(cid)

    def take(self) -> Optional[int]:
        """The next cell id to co-simulate (None: nothing to run until more outcomes arrive)."""
        while self.queue:
            cid = self.queue.popleft()
            if cid not in self.known:            # a resumed sweep's cells were queued before their rows came
                return cid
        return None

    # -- the rule ------------------------------------------------------------------------------
    def add(self, cid: int, key: str) -> None:
        """Record the co-simulated outcome ``key`` of cell ``cid`` and split what it makes disagree."""
        if cid in self.known:
            return
        self.known[cid] = key
        self.wanted.add(cid)
        i, j = self.ij(cid)
        for blk in list(self._open_at(i, j)):
            if blk in self.seen and _on_perimeter(blk, i, j):
                self.seen[blk].add(key)
                if len(self.seen[blk]) > 1:
                    self._split(blk)

    def _open_at(self, i: int, j: int) -> Iterator[Block]:
        """The open (unsplit) blocks whose closed rectangle holds (i, j)."""
        ka = range(max(bisect_left(self.xs, i) - 1, 0), min(bisect_right(self.xs, i), len(self.xs) - 1))
        kb = range(max(bisect_left(self.ys, j) - 1, 0), min(bisect_right(self.ys, j), len(self.ys) - 1))
        stack = [(self.xs[a], self.xs[a + 1], self.ys[b], self.ys[b + 1]) for a in ka for b in kb]
        while stack:
            blk = stack.pop()
            kids = self.children.get(blk)
            if kids is None:
                yield blk
            else:
                stack.extend(k for k in kids if k[0] <= i <= k[1] and k[2] <= j <= k[3])

    def _split(self, blk: Block) -> None:
        i0, i1, j0, j1 = blk
        if i1 - i0 <= 1 and j1 - j0 <= 1:
            return                                   # every cell is a corner: nothing to refine
        del self.seen[blk]
        si = [(i0, (i0 + i1) // 2), ((i0 + i1) // 2, i1)] if i1 - i0 > 1 else [(i0, i1)]
        sj = [(j0, (j0 + j1) // 2), ((j0 + j1) // 2, j1)] if j1 - j0 > 1 else [(j0, j1)]
        kids = [(a, b, c, d) for a, b in si for c, d in sj]
        self.children[blk] = kids
        for kid in kids:
            self.seen[kid] = {self.known[c] for c in _perimeter(kid, self.ny) if c in self.known}
        for a, b, c, d in reversed(kids):            # the new corners, at the front of the queue
            for i, j in ((a, c), (a, d), (b, c), (b, d)):
                self._want(i, j, front=True)
        for kid in kids:
            if len(self.seen.get(kid, ())) > 1:
                self._split(kid)

    # -- the result ----------------------------------------------------------------------------
    def finished(self) -> bool:
        """True when every cell the rule asks for has been co-simulated."""
        return self.wanted <= self.known.keys()

    def leaves(self) -> List[Block]:
        """The blocks that did not split."""
        return sorted(self.seen)

    def inferred(self) -> Dict[int, Tuple[str, Tuple[int, ...]]]:
        """{cell id: (outcome, ids of the four corners it comes from)} for every cell not co-simulated."""
        out: Dict[int, Tuple[str, Tuple[int, ...]]] = {}
        for blk, keys in sorted(self.seen.items()):
            i0, i1, j0, j1 = blk
            if i1 - i0 <= 1 and j1 - j0 <= 1:
                continue                              # all corners: every cell co-simulated
            if len(keys) != 1:
                raise RuntimeError(f"refinement: leaf {blk} has outcomes {sorted(keys)} (not finished?)")
            key = next(iter(keys))
            corners = tuple(self.cell(i, j) for i in (i0, i1) for j in (j0, j1))
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    cid = self.cell(i, j)
                    if cid not in self.known and cid not in out:
                        out[cid] = (key, corners)
        return out


def _on_perimeter(blk: Block, i: int, j: int) -> bool:
    i0, i1, j0, j1 = blk
    return (i in (i0, i1) and j0 <= j <= j1) or (j in (j0, j1) and i0 <= i <= i1)


def _perimeter(blk: Block, ny: int) -> Iterator[int]:
    i0, i1, j0, j1 = blk
    for j in range(j0, j1 + 1):
        yield i0 * ny + j
        yield i1 * ny + j
    for i in range(i0 + 1, i1):
        yield i * ny + j0
        yield i * ny + j1


def refine_map(nx: int, ny: int, levels: int, outcome: Callable[[int, int], str]) -> Tuple[Refinement, List[str]]:
    """Refine a map whose outcome at (i, j) is ``outcome(i, j)`` (a function instead of co-simulations:
    for tests and for reasoning about the rule); returns the Refinement and the map (cell order)."""
    ref = Refinement(nx, ny, levels)
    while True:
        cid = ref.take()
        if cid is None:
            break
        ref.add(cid, outcome(*ref.ij(cid)))
    fill = ref.inferred()
    return ref, [ref.known[c] if c in ref.known else fill[c][0] for c in range(nx * ny)]


# -- a refined sweep: the glue between the rule above and studies/sweep.py's runners ------------
class CellQueue(deque):
    """The sweep runners' queue of cells (dicts), taken one at a time from the Refinement when the
    runner asks, so that its order (new corners first) holds and each cell's stop time is computed
    only when it is about to run.  The runners see a deque (studies/sweep.py run_local, run_dask)."""

    def __init__(self, ref: Refinement, make: Callable[[int], Dict[str, Any]]):
        super().__init__()
        self.ref, self.make = ref, make

    def _fill(self) -> None:
        if not deque.__len__(self):
            cid = self.ref.take()
            if cid is not None:
                self.append(self.make(cid))

    def __len__(self) -> int:
        self._fill()
        return deque.__len__(self)

    def __bool__(self) -> bool:
        return len(self) > 0

    def __getitem__(self, k):
        self._fill()
        return deque.__getitem__(self, k)

    def popleft(self):
        self._fill()
        return deque.popleft(self)


class Plan:
    """A refined sweep of ``levels`` over the two axes of the Sweep ``sw`` (rows it holds are resumed)."""

    def __init__(self, sw: Any, levels: int, adaptive_stop: bool, max_stop_time: Optional[float],
                 early_stop: bool = False):
        from scara_cosim.studies.grid import make_cells
        self.sw = sw
        self.nx, self.ny = (len(a.values) for a in sw.axes)
        self.ref = Refinement(self.nx, self.ny, levels)
        self.all_cells = make_cells(sw.axes)
        self.adaptive_stop, self.max_stop_time, self.early_stop = adaptive_stop, max_stop_time, early_stop
        for cid in [c for c, r in sw.done.items() if r.get("cell") == "inferred" or r.get("status") == "inferred"]:
            del sw.done[cid]                     # inferred once, inferred again from the cells run
        for cid, row in sorted(sw.done.items()):
            self.ref.add(cid, outcome_key(row))
        self.queue = CellQueue(self.ref, self._cell)

    def _cell(self, cid: int) -> Dict[str, Any]:
        from scara_cosim.studies import adaptive_stop as adaptive
        return adaptive.prepare_cell(self.all_cells[cid], self.sw.base, self.adaptive_stop, self.max_stop_time,
                                     self.early_stop)

    def on_row(self, row: Dict[str, Any]) -> None:
        """A co-simulated row (before the Sweep records it): marked ``ran``, and refined on."""
        row["cell"] = "ran"
        row["inferred_from"] = ""
        self.ref.add(row["id"], outcome_key(row))

    def finished(self) -> bool:
        return self.ref.finished()

    def complete(self) -> bool:
        """True when finished, and then the inferred rows are in the Sweep."""
        if self.finished():
            self.fill()
        return self.finished()

    def fill(self) -> int:
        """Add the inferred rows to the Sweep (only when finished); returns how many."""
        fill = self.ref.inferred()
        for cid, (key, corners) in fill.items():
            self.sw.done[cid] = {"id": cid, **self.all_cells[cid]["values"], "outcome": "" if key == "failed" else key,
                                 "status": "inferred", "cell": "inferred",
                                 "inferred_from": " ".join(str(c) for c in corners)}
        return len(fill)
