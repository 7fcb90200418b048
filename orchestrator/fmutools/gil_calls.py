"""An FMU's C function called without ctypes releasing the interpreter lock (the GIL) around it.

fmpy loads an FMU's binary with ``ctypes.cdll``: every call releases the GIL on the way in and
takes it back on the way out.  A pythonfmu FMU's first act in every FMI function is to take the
GIL again (``PyGILState_Ensure``: it runs the FMU's Python code in this interpreter) and its last
is to release it, so each call drops and re-takes the lock twice for nothing.  The same
function called through a ``ctypes.PYFUNCTYPE`` prototype (the function type of
``ctypes.PyDLL``; same address, argument and result types) keeps the GIL held: pythonfmu's
``PyGILState_Ensure`` then finds it held by this thread and only counts it.
Measured here: about 0.15 us per call, 1 us per sample of the six calls (docs/benchmarks.md).

Behaviour is otherwise the same: the status is returned as before, a Python error that the
binary leaves set is raised as before (ctypes raises it for a PyDLL function, the interpreter for
a cdll one), and Ctrl-C is handled as before (the FMU's Python code runs either way, and the
master's handler only sets a flag: cosim/interrupts.py).  Anything that is not a plain ctypes
function of a loaded library (an FMI 3.0 adapter's Python callable) is returned unchanged.
"""
from __future__ import annotations

import ctypes
from _ctypes import CFuncPtr  # the type of every ctypes function
from typing import Any


def holding_gil(fn: Any) -> Any:
    """``fn`` (a ctypes function with argtypes, of a library fmpy loaded) as the same C function
    called with the GIL held (a ``ctypes.PYFUNCTYPE`` of the same address, argument and result
    types); anything else unchanged.  The library must stay loaded while it is used (the fmpy
    slave that loaded it is kept alive, as for ``fn``)."""
    pythonapi = getattr(ctypes, "_FUNCFLAG_PYTHONAPI", 4)       # the flag of a PyDLL function
    if not isinstance(fn, CFuncPtr) or fn.argtypes is None or fn._flags_ & pythonapi:
        return fn
    address = ctypes.cast(fn, ctypes.c_void_p).value
    if not address:
        return fn
    restype: Any = fn.restype
    proto: Any = ctypes.PYFUNCTYPE(restype, *fn.argtypes)
    return proto(address)
