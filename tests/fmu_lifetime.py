"""How long the tests' own fmpy instances and their logger callbacks live: no call after fmi2Fatal, no freed logger.

After an instance returned fmi2Fatal (fmi3Fatal) FMI 2.0 and 3.0 allow no further call to it, not even
fmi2FreeInstance.  pythonfmu 0.7 shows why: when a slave's Python method raises, it reports fmi2Fatal and
releases the slave's Python objects, and its fmi2FreeInstance releases them a second time; the garbage
collector meets the freed objects later and the process dies.  An instance that returned fatal is therefore
abandoned (``abandon``): kept referenced here for the life of the process, never terminated, reset or freed.

fmpy's C logger proxy (``fmpy.logging.addLoggerProxy``, which ``instantiate_fmu(logger=...)`` uses) formats a
native FMU's printf-style message and passes it to ONE process-wide raw pointer, the last logger given to
it; every FMI 2.0 instance whose callbacks went through the proxy logs through that pointer, whoever set it.
A logger given to the proxy must therefore live as long as the process, and a second user of the proxy takes
every message away from the first.  So the tests never hand the proxy a logger of their own:
``proxied_callbacks(route)`` gives FMI 2.0 callbacks whose messages go, formatted, to ``route``; the proxy's
one pointer is always ``_dispatch``, which lives as long as the process and routes each message by the
callbacks' componentEnvironment, and every route and callback struct is kept referenced for good.

``Watch`` records the statuses that the failed FMI calls of one fmpy instance returned, whichever way the call
was made (the instance's helper methods or its ``fmi2...`` functions), and stops any call after fatal before it
reaches the FMU (``CalledAfterFatal``, a test failure).  Nothing here imports scara_cosim.
"""
from __future__ import annotations

import ctypes
import itertools
from typing import Any, Callable, Dict, List, Optional, Set

from fmpy import calloc, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

ERROR, FATAL = 3, 4                  # fmi2Error / fmi3Error, fmi2Fatal / fmi3Fatal

_ABANDONED: List[Any] = []           # instances that returned fatal: referenced until the process exits
_KEPT: List[Any] = []                # logger callbacks (and the structs holding them) given to fmpy


def keep_alive(*objects: Any) -> None:
    """Keep ``objects`` (logger callbacks, callback structs) referenced until the process exits."""
    _KEPT.extend(objects)


def abandon(*objects: Any) -> None:
    """After fmi2Fatal: keep the instance ``objects`` referenced until the process exits (never call them)."""
    _ABANDONED.extend(objects)


def abandoned() -> List[Any]:
    """The objects abandoned so far, oldest first (a copy)."""
    return list(_ABANDONED)


Route = Callable[[Any, Any, int, Any, Any], None]    # (env, instance name, status, category, message)
_ROUTES: Dict[int, Route] = {}        # componentEnvironment key -> where that instance's messages go
_FALLBACK: List[Optional[Route]] = [None]   # the messages of callbacks not made here (fmpy's default ones)
_KEYS = itertools.count(1)


def _dispatch(env: Any, instance: Any, status: int, category: Any, message: Any) -> None:
    route = _ROUTES.get(int(env or 0)) or _FALLBACK[0]
    if route is not None:
        route(env, instance, status, category, message)


_DISPATCH = fmi2CallbackLoggerTYPE(_dispatch)     # the proxy's one pointer: referenced for good


def proxied_callbacks(route: Route, fallback: bool = False) -> Any:
    """FMI 2.0 callbacks (fmi2CallbackFunctions) whose messages reach ``route``, formatted by fmpy's proxy.

    ``fallback``: ``route`` also gets the messages of instances whose callbacks were not made here (fmpy's
    default callbacks), which the proxy's one pointer receives as well.  Without the proxy library the
    messages arrive as their raw format strings."""
    key = next(_KEYS)
    _ROUTES[key] = route
    if fallback:
        _FALLBACK[0] = route
    cb = fmi2CallbackFunctions()
    cb.logger = _DISPATCH
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = ctypes.c_void_p(key)
    keep_alive(cb)
    try:
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(ctypes.byref(cb))       # cb.logger becomes the proxy; its pointer: _DISPATCH
    except Exception:  # pragma: no cover - no proxy library on this platform
        pass
    return cb


def retake_logger_proxy() -> None:
    """The proxy's one pointer ``_dispatch`` again (a run of the product with a native FMU puts its own
    dispatcher there, which does not know the routes made here)."""
    cb = fmi2CallbackFunctions()
    cb.logger = _DISPATCH
    keep_alive(cb)
    try:
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(ctypes.byref(cb))
    except Exception:  # pragma: no cover - no proxy library on this platform
        pass


class CalledAfterFatal(AssertionError):
    """A test tried to call an instance that had returned fatal (the call was not made)."""


class Watch:
    """The statuses that the failed FMI calls of the fmpy instance ``fmu`` returned; no call after fatal.

    Every FMI function of an fmpy instance (FMU2Slave, FMU3Slave, ...) is called through its ``_call``, which
    raises FMICallException with the status when the status is worse than a warning; the watch wraps it.
    Once a call returned fatal, a further call raises CalledAfterFatal instead of reaching the FMU.
    """

    def __init__(self, fmu: Any) -> None:
        self.failed: Set[int] = set()
        call = fmu._call              # an AttributeError here: another fmpy, and this must be redone

        def watched(fname: str, *args: Any) -> Any:
            if FATAL in self.failed:
                raise CalledAfterFatal(f"{fname} called after the instance returned fatal: FMI allows no call")
            try:
                return call(fname, *args)
            except FMICallException as exc:
                self.failed.add(int(exc.status))
                raise

        fmu._call = watched

    @property
    def fatal(self) -> bool:
        """True once a call returned fatal: the instance must never be called again."""
        return FATAL in self.failed

    @property
    def error(self) -> bool:
        """True once a call returned an error: only fmi2FreeInstance (or a reset) is allowed, no terminate."""
        return ERROR in self.failed
