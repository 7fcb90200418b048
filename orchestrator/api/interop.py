"""The API's interop helpers (the FMUs in other FMI tools; docs/interop.md): ``ssp_parameter_set``."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Union


def ssp_parameter_set(path: Union[str, Path]) -> Any:
    """What ``fmpy.ssp.simulation.simulate_ssp(path, ..., parameter_set=...)`` needs to apply the parameter
    values of an SSP package written by ``scara-cosim export-ssp`` (fmpy 0.3.32 applies no
    ParameterBindings of the package by itself).

    Args:
        path: the .ssp package.

    Returns:
        An ``fmpy.ssp.ssd.ParameterSet`` named ``plant.M2``, ``controller.lambda``, ... (the FMUs' SI units).

    Raises:
        ScenarioError: a file that is not such a package (one line).
    """
    from scara_cosim.interop import ssp_fmpy
    return ssp_fmpy.ssp_parameter_set(path)
