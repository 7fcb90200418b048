"""fmutools/gil_calls.py: the same C function, called with the interpreter lock held."""
from __future__ import annotations

import ctypes

from scara_cosim.fmutools.gil_calls import holding_gil


def _c(name, restype, *argtypes):
    fn = getattr(ctypes.CDLL(None), name)
    fn.argtypes, fn.restype = list(argtypes), restype
    return fn


def test_the_gil_is_held_during_the_call_and_released_without():
    """PyGILState_Check() answers from inside the C call: 0 through ctypes.cdll (the lock
    released around the call), 1 through holding_gil."""
    check = _c("PyGILState_Check", ctypes.c_int)
    assert check() == 0
    assert holding_gil(check)() == 1


def test_same_results_and_types():
    labs = _c("labs", ctypes.c_long, ctypes.c_long)
    fast = holding_gil(labs)
    assert [fast(x) for x in (-7, 0, 5, -(2 ** 40))] == [labs(x) for x in (-7, 0, 5, -(2 ** 40))]
    assert fast.restype is labs.restype and list(fast.argtypes) == list(labs.argtypes)
    assert holding_gil(fast) is fast             # already holding the GIL: unchanged


def test_anything_else_is_returned_unchanged():
    def py(*args):
        return 0
    bare = ctypes.CDLL(None).labs                # no argtypes: the prototype would not know them
    assert holding_gil(py) is py and holding_gil(bare) is bare
