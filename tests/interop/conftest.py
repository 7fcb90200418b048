"""Fixtures of the interop suite: the FMUs built once per test process, libcosim and gcc when present.

``fmu_dir`` builds ScaraPlant.fmu and DsmcController.fmu with
``fmutools.build.build_all`` into a temporary folder once per test process (orch_helpers.built, shared
with the other tests)
(never into the project's fmus/; no test writes into it), and ``fmi3_dir`` / ``me_dir`` the FMI 3.0
and Model Exchange builds, once per test process too.  ``need_libcosim`` skips a test when
libcosimpy cannot be used on this machine (it is an optional dependency,
``pip install .[interop]``); ``c_host`` compiles tests/interop/c_host.c and
skips only when gcc is missing; ``fmusim`` (once per test session) finds or
builds the Reference FMUs' simulator (fmusim_host.py) and skips, saying where it
looked or why it could not be built, when it cannot be had.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

import orch_helpers

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import fmusim_host  # noqa: E402  (from HERE, put on sys.path just above)
import interop_helpers  # noqa: E402


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """Both FMUs built once for the test process: model -> build.Built."""
    return {b.model: b for b in orch_helpers.built(tmp_path_factory)}


@pytest.fixture(scope="session")
def fmu_dir(built) -> Path:
    """The folder holding the process's ScaraPlant.fmu and DsmcController.fmu."""
    return built["ScaraPlant"].path.parent


@pytest.fixture(scope="session")
def fmi3_dir(tmp_path_factory) -> Path:
    """The FMI 3.0 builds of both FMUs (fmutools.build_fmi3), once for the test process; read only."""
    from scara_cosim.fmutools import build_fmi3
    out = tmp_path_factory.mktemp("fmi3_fmus")
    build_fmi3.build_all(out)
    return out


@pytest.fixture(scope="session")
def me_dir(tmp_path_factory) -> Path:
    """The Model Exchange builds (fmutools.build_me), once for the test process; read only."""
    from scara_cosim.fmutools import build_me
    out = tmp_path_factory.mktemp("me_fmus")
    build_me.build_all(out)
    return out


@pytest.fixture
def need_libcosim():
    from scara_cosim.interop import libcosim_engine
    why = libcosim_engine.available()
    if why:
        pytest.skip(why)


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    """tests/interop/c_host.c compiled with gcc (skipped when gcc is missing)."""
    if interop_helpers.gcc() is None:
        pytest.skip("gcc is not installed: the plain C FMI host cannot be compiled")
    return interop_helpers.compile_c_host(tmp_path_factory.mktemp("c_host"))


@pytest.fixture(scope="session")
def fmusim() -> "fmusim_host.Fmusim":
    """fmusim, found or built once per session (under a lock: xdist workers build it once); skipped with
    the reason when it cannot be had."""
    try:
        return fmusim_host.find()
    except fmusim_host.Unavailable as exc:
        pytest.skip(str(exc))
