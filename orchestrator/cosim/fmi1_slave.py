"""An FMI 1.0 Co-Simulation FMU (loaded by fmpy's FMU1Slave) with the FMI 2.0 calls the master makes.

FMI 1.0 has no initialisation mode: the start values, parameters and the inputs of the components
initialised before it are set after fmiInstantiateSlave, and fmiInitializeSlave(tStart, stopTimeDefined,
tStop) initialises the slave.  So ``setupExperiment`` keeps the start and stop time,
``enterInitializationMode`` makes no call, and ``exitInitializationMode`` is fmiInitializeSlave.  The other
names map one to one: fmiGetReal/fmiSetReal, fmiGetInteger/fmiSetInteger (an Enumeration too),
fmiGetBoolean/fmiSetBoolean (fmiBoolean is a char: 0 or 1), fmiDoStep(c, t, h, newStep = fmiTrue),
fmiTerminateSlave, fmiResetSlave, fmiFreeSlaveInstance.  The functions are the binary's
``<modelIdentifier>_fmi...`` symbols.

fmpy 0.3 declares fmiInitializeSlave and fmiDoStep as returning a string: their status would not be
checked (and a status above OK read as a pointer).  So every call the master makes goes through a
prototype of its own here, with the FMI 1.0 signature and fmiStatus (int) as the result, and fails as
fmpy's checked calls do (``FMICallException`` with the status).
"""
from __future__ import annotations

from ctypes import POINTER, c_double, c_int, c_size_t, c_uint, c_uint8, c_void_p
from typing import Any, Dict, List, Optional

_TRUE = 1


class Fmu1Slave:
    """fmpy's FMU1Slave behind the FMI 2.0 method names the master's instances use (cosim/instance.py)."""

    def __init__(self, guid: str, unzipDirectory: str, modelIdentifier: str, instanceName: str):
        from fmpy.fmi1 import FMU1Slave

        self.s = FMU1Slave(guid=guid, unzipDirectory=unzipDirectory, modelIdentifier=modelIdentifier,
                           instanceName=instanceName)
        self.dll = self.s.dll
        self.start: float = 0.0
        self.stop: Optional[float] = None
        vr = POINTER(c_uint)

        def proto(name: str, restype: Any, *argtypes: Any) -> Any:
            fn = self.dll[f"{modelIdentifier}_{name}"]     # a function object of its own: fmpy's keep theirs
            fn.restype, fn.argtypes = restype, list(argtypes)
            return fn

        self._functions: Dict[str, Any] = {
            "fmiGetReal": proto("fmiGetReal", c_int, c_void_p, vr, c_size_t, POINTER(c_double)),
            "fmiSetReal": proto("fmiSetReal", c_int, c_void_p, vr, c_size_t, POINTER(c_double)),
            "fmiGetInteger": proto("fmiGetInteger", c_int, c_void_p, vr, c_size_t, POINTER(c_int)),
            "fmiSetInteger": proto("fmiSetInteger", c_int, c_void_p, vr, c_size_t, POINTER(c_int)),
            "fmiGetBoolean": proto("fmiGetBoolean", c_int, c_void_p, vr, c_size_t, POINTER(c_uint8)),
            "fmiSetBoolean": proto("fmiSetBoolean", c_int, c_void_p, vr, c_size_t, POINTER(c_uint8)),
            "fmiDoStep": proto("fmiDoStep", c_int, c_void_p, c_double, c_double, c_uint8),
            "fmiInitializeSlave": proto("fmiInitializeSlave", c_int, c_void_p, c_double, c_uint8, c_double),
            "fmiTerminateSlave": proto("fmiTerminateSlave", c_int, c_void_p),
            "fmiResetSlave": proto("fmiResetSlave", c_int, c_void_p),
            "fmiFreeSlaveInstance": proto("fmiFreeSlaveInstance", None, c_void_p),
        }

    @property
    def component(self) -> Any:
        return self.s.component

    def _check(self, name: str, *args: Any) -> None:
        from fmpy.fmi1 import FMICallException
        status = self._functions[name](self.s.component, *args)
        if status > 1:
            raise FMICallException(function=name, status=status)

    def instantiate(self, loggingOn: bool, callbacks: Any) -> None:
        """fmiInstantiateSlave with ``callbacks`` (an fmi1CallbackFunctions, kept alive by the caller);
        RuntimeError when it returns NULL."""
        self.s.instantiate(functions=callbacks, loggingOn=loggingOn)
        if not self.s.component:
            raise RuntimeError("fmiInstantiateSlave returned NULL")

    def setupExperiment(self, startTime: float = 0.0, stopTime: Optional[float] = None, tolerance=None) -> None:
        self.start, self.stop = startTime, stopTime

    def enterInitializationMode(self) -> None:
        """No call: FMI 1.0 takes the values set before fmiInitializeSlave."""

    def exitInitializationMode(self) -> None:
        """fmiInitializeSlave(tStart, stopTimeDefined, tStop)."""
        stop = self.stop
        self._check("fmiInitializeSlave", float(self.start), 0 if stop is None else _TRUE,
                    0.0 if stop is None else float(stop))

    def _array(self, kind: Any, values: List[Any]) -> Any:
        return (kind * len(values))(*values)

    def getReal(self, vr: List[int]) -> List[float]:
        out = (c_double * len(vr))()
        self._check("fmiGetReal", self._array(c_uint, vr), len(vr), out)
        return list(out)

    def setReal(self, vr: List[int], values: List[float]) -> None:
        self._check("fmiSetReal", self._array(c_uint, vr), len(vr), self._array(c_double, values))

    def getInteger(self, vr: List[int]) -> List[int]:
        out = (c_int * len(vr))()
        self._check("fmiGetInteger", self._array(c_uint, vr), len(vr), out)
        return list(out)

    def setInteger(self, vr: List[int], values: List[int]) -> None:
        self._check("fmiSetInteger", self._array(c_uint, vr), len(vr), self._array(c_int, values))

    def getBoolean(self, vr: List[int]) -> List[bool]:
        out = (c_uint8 * len(vr))()
        self._check("fmiGetBoolean", self._array(c_uint, vr), len(vr), out)
        return [x != 0 for x in out]

    def setBoolean(self, vr: List[int], values: List[bool]) -> None:
        self._check("fmiSetBoolean", self._array(c_uint, vr), len(vr),
                    self._array(c_uint8, [1 if v else 0 for v in values]))

    def setString(self, vr: List[int], values: List[str]) -> None:
        self.s.setString(vr, values)

    def doStep(self, currentCommunicationPoint: float, communicationStepSize: float,
               noSetFMUStatePriorToCurrentPoint: bool = True) -> None:
        self._check("fmiDoStep", currentCommunicationPoint, communicationStepSize, _TRUE)

    def reset(self) -> None:
        self._check("fmiResetSlave")

    def terminate(self) -> None:
        self._check("fmiTerminateSlave")

    def freeInstance(self) -> None:
        self._functions["fmiFreeSlaveInstance"](self.s.component)
        self.s.freeLibrary()

