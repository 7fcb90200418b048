"""Writing result rows as CSV text, fast: shortest round-trip decimal for every double.

``np.savetxt(fmt="%.17g")`` formats each value in Python (about 0.45 us a value
here, 9 us a row of 20): a quarter of a co-simulation's time.  orjson formats
doubles in native code with the shortest decimal that reads back to the same
double (Ryu), about 20 ns a value (15 ns reading them straight from the numpy
array).  Rows holding a non-finite value (orjson writes those as null) are
formatted with "%.17g" as before ("nan", "inf").
Either way ``float(text) == value`` for every value: np.loadtxt reads the exact
doubles back.
"""
from __future__ import annotations

from typing import Dict

import numpy as np

try:
    import orjson
    HAVE_ORJSON = True
except ImportError:              # pragma: no cover - a declared dependency; the slow path still writes
    HAVE_ORJSON = False

_LINE: Dict[int, str] = {}


def _percent_rows(block: np.ndarray) -> bytes:
    """The rows as np.savetxt(fmt="%.17g", delimiter=",") writes them (the same bytes)."""
    n, m = block.shape
    line = _LINE.get(m)
    if line is None:
        line = _LINE[m] = ",".join(["%.17g"] * m) + "\n"
    return ((line * n) % tuple(block.ravel().tolist())).encode("ascii")


PIECE = 256      # rows formatted at a time: the text and the floats' objects stay small


def write_rows(fh, block: np.ndarray) -> None:
    """Write the rows of ``block`` to the binary file ``fh`` as CSV lines, PIECE rows at a time."""
    for i in range(0, block.shape[0], PIECE):
        fh.write(format_rows(block[i:i + PIECE]))


def format_rows(block: np.ndarray) -> bytes:
    """CSV lines (comma-separated, "\\n"-terminated) for the rows of a 2-D float array."""
    if block.shape[0] == 0:
        return b""
    if not HAVE_ORJSON:
        return _percent_rows(block)
    finite = np.isfinite(block).all(axis=1)
    if finite.all():
        # the array itself (orjson reads the doubles from its buffer: no Python float per value,
        # the same text as for block.tolist()); its rows "[a,b],[c,d]" become lines by split/join
        # (about twice as fast as bytes.replace here)
        text = orjson.dumps(np.ascontiguousarray(block, dtype=np.float64), option=orjson.OPT_SERIALIZE_NUMPY)
        return b"\n".join(text[2:-2].split(b"],[")) + b"\n"
    out = []
    start = 0
    bad = np.flatnonzero(~finite).tolist()        # Python ints, like start
    for i in bad:                                  # finite runs via orjson, the odd rows via %.17g
        if i > start:
            out.append(format_rows(block[start:i]))
        out.append(_percent_rows(block[i:i + 1]))
        start = i + 1
    if start < block.shape[0]:
        out.append(format_rows(block[start:]))
    return b"".join(out)
