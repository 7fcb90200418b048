"""A native FMI 2.0 FMU's printf-style messages, formatted, with no pointer of anyone else's ever called.

A native FMU calls its logger with a printf format and variadic arguments, which ctypes cannot pass
to Python.  fmpy's C logger proxy (``fmpy.logging.addLoggerProxy``) formats them, then calls ONE
process-wide Python logger: the one given to its last call.  Every other user of the proxy in the
process (fmpy's own default callbacks, ``instantiate_fmu(logger=...)``, a test's fixtures) shares
that one slot, and fmpy keeps the callback it holds alive only as long as the FMU object that set it.

So this module never keeps, calls or writes back what it finds in the slot: a raw address there may
already be freed.  ``acquire`` finds the slot once (by setting it to two sentinels and comparing the
proxy library's writable memory) and puts ``_dispatch`` into it, a callback that lives as long as the
process; ``_dispatch`` routes each message by its componentEnvironment to our instance, and counts and
drops a message it cannot route (``dropped``).  The slot is taken again before every run and before an
instance is closed (another fmpy user may have taken it since), and is left holding ``_dispatch``
after the last ``release``: another user takes it back by its next ``addLoggerProxy`` (fmpy's
``instantiate_fmu(logger=...)`` does).  When the slot cannot be found (another fmpy build), ``acquire``
returns False and the messages arrive as their raw format strings.
"""
from __future__ import annotations

import ctypes
import threading
from typing import Any, Callable, Dict, List, Optional, Tuple

_ROUTES: Dict[int, Callable[..., None]] = {}        # componentEnvironment -> an instance's logger
_LOCK = threading.Lock()
_STATE: Dict[str, Any] = {"slot": None, "probed": False, "count": 0, "callback": None, "dropped": 0,
                          "pending": None}
_NEXT = [0]


def _dispatch(env: Any, instance: Any, status: int, category: Any, message: Any) -> None:
    key = ctypes.cast(env, ctypes.c_void_p).value if env is not None else None
    route = _ROUTES.get(int(key or 0)) or _STATE["pending"]
    if route is not None:
        route(env, instance, status, category, message)
    else:                        # not ours (another user's, or an instance already forgotten)
        _STATE["dropped"] += 1


def dropped() -> int:
    """How many messages reached the slot that no instance of ours could take (dropped)."""
    return int(_STATE["dropped"])


def _writable_pages(name: str) -> List[Tuple[int, int]]:
    out = []
    with open("/proc/self/maps", encoding="utf-8", errors="replace") as fh:
        for line in fh:
            parts = line.split()
            if len(parts) >= 6 and parts[1].startswith("rw") and parts[5] == name:
                lo, hi = (int(x, 16) for x in parts[0].split("-"))
                out.append((lo, hi))
    return out


def _probe() -> Optional[int]:
    """The address of the proxy's logger slot (left holding a sentinel of ours); None when not found."""
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.logging import addLoggerProxy, logging as lib
    pages = _writable_pages(str(lib._name))
    if not pages:
        return None

    def words() -> Dict[int, int]:
        out = {}
        for lo, hi in pages:
            data = ctypes.string_at(lo, hi - lo)
            for off in range(0, len(data) - 7, 8):
                out[lo + off] = int.from_bytes(data[off:off + 8], "little")
        return out

    seen = []
    for _ in range(2):
        cb = fmi2CallbackFunctions()
        fn = fmi2CallbackLoggerTYPE(lambda *args: None)
        cb.logger = fn
        _STATE.setdefault("sentinels", []).append((cb, fn))     # alive for good: the slot may keep one
        ptr = ctypes.cast(fn, ctypes.c_void_p).value
        addLoggerProxy(ctypes.byref(cb))
        seen.append((ptr, words()))
    hits = [a for a, v in seen[0][1].items() if v == seen[0][0] and seen[1][1].get(a) == seen[1][0]]
    if len(hits) != 1:
        return None
    return hits[0]


def acquire() -> bool:
    """Take the proxy's slot for our native instances (counted); False when it cannot be done here."""
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE
    with _LOCK:
        if not _STATE["probed"]:
            _STATE["probed"] = True
            try:
                _STATE["slot"] = _probe()
            except Exception:            # no /proc, no proxy library: raw messages
                _STATE["slot"] = None
            _STATE["callback"] = fmi2CallbackLoggerTYPE(_dispatch)
        if _STATE["slot"] is None:
            return False
        _take()
        _STATE["count"] += 1
        return True


def _take() -> None:
    """Our dispatcher into the slot (whatever it held is neither kept nor called)."""
    ctypes.c_void_p.from_address(_STATE["slot"]).value = ctypes.cast(_STATE["callback"], ctypes.c_void_p).value


def retake() -> None:
    """The slot ours again while instances of ours live (another fmpy user may have taken it since)."""
    with _LOCK:
        if _STATE["count"] > 0 and _STATE["slot"] is not None:
            _take()


def release() -> None:
    """One user fewer; the slot keeps our dispatcher, which lives as long as the process."""
    with _LOCK:
        if _STATE["count"] > 0:
            _STATE["count"] -= 1


def callbacks(route: Callable[..., None]) -> Tuple[Any, int]:
    """(an fmi2CallbackFunctions whose logger is the formatting proxy, its componentEnvironment key);
    its messages go to ``route(env, instance, status, category, message)``.  Needs ``acquire``."""
    from fmpy.fmi1 import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
    )
    from fmpy.logging import addLoggerProxy
    with _LOCK:
        _NEXT[0] += 1
        key = _NEXT[0]
        _ROUTES[key] = route
        cb = fmi2CallbackFunctions()
        cb.logger = _STATE["callback"]
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.componentEnvironment = ctypes.c_void_p(key)
        addLoggerProxy(ctypes.byref(cb))       # cb.logger becomes the proxy; the slot: our dispatcher
    return cb, key


def callbacks_fmi1(route: Callable[..., None]) -> Any:
    """An fmi1CallbackFunctions whose logger is the formatting proxy, for an FMI 1.0 instance about to be
    instantiated.  FMI 1.0's logger takes the instance (fmiComponent) where FMI 2.0's takes the environment, and
    the instance is not known until fmiInstantiateSlave returns: until ``bind_fmi1`` (or ``unpend``) every
    message that no instance claims goes to ``route`` (those of fmiInstantiateSlave).  Needs ``acquire``."""
    from fmpy.fmi1 import (
        calloc,
        fmi1CallbackAllocateMemoryTYPE,
        fmi1CallbackFreeMemoryTYPE,
        fmi1CallbackFunctions,
        free,
    )
    from fmpy.logging import addLoggerProxy
    with _LOCK:
        _STATE["pending"] = route
        cb = fmi1CallbackFunctions()
        cb.logger = _STATE["callback"]         # the same C prototype as FMI 2.0's logger
        cb.allocateMemory = fmi1CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi1CallbackFreeMemoryTYPE(free)
        cb.stepFinished = None
        addLoggerProxy(ctypes.byref(cb))       # cb.logger becomes the proxy; the slot: our dispatcher
    return cb


def bind_fmi1(component: Any, route: Callable[..., None]) -> int:
    """The FMI 1.0 instance ``component`` (its fmiComponent) logs to ``route`` from now on; returns its key."""
    key = int(ctypes.cast(component, ctypes.c_void_p).value or 0)
    with _LOCK:
        _STATE["pending"] = None
        if key:
            _ROUTES[key] = route
    return key


def unpend() -> None:
    """No instance is being instantiated any more (fmiInstantiateSlave failed)."""
    _STATE["pending"] = None


def forget(key: int) -> None:
    """No more messages for ``key``'s instance (it is freed)."""
    _ROUTES.pop(key, None)
