"""One FMU instance's lifecycle (cosim/instance.py) and native FMUs' messages (cosim/formatted_log.py).

The native FMU is the C PD controller of tests/foreign (no code shared with ours), which checks its call
sequence as strict FMUs do: fmi2Terminate outside the stepping state, or after fmi2Error, is logged as
"fmi2Terminate: Illegal call sequence." and refused; a proper fmi2Terminate logs "terminated at t = ...".

* every instance is terminated once, and nothing is called that its state forbids: a clean run logs no
  refusal, and the CLI with --quiet prints nothing at all;
* after fmi2Error the instance is freed without fmi2Terminate;
* fmpy's logger-proxy slot: a process that used fmpy's ``instantiate_fmu(logger=...)`` and freed those FMUs
  before ``simulate`` with a native FMU must not call the freed callbacks (it crashed the process), and the
  native FMU's messages reach our instance, none of them the user's loggers.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import foreign_fmus as F
import pytest

from orch_helpers import built_fmus
from scara_cosim import api
from scara_cosim.cosim import instance

ROOT = Path(__file__).resolve().parents[2]
needs_gcc = pytest.mark.skipif(F.gcc() is None, reason="gcc is not installed: the C FMUs cannot be compiled")


@pytest.fixture(scope="module")
def ours(tmp_path_factory):
    return built_fmus(tmp_path_factory)


@pytest.fixture(scope="module")
def pd(tmp_path_factory):
    if F.gcc() is None:
        pytest.skip("gcc is not installed: the C FMUs cannot be compiled")
    return F.c_pd_controller(tmp_path_factory.mktemp("pd"))


@needs_gcc
def test_a_clean_run_terminates_each_instance_once(ours, pd):
    res = api.simulate(None, overrides={"experiment.stop_time": 0.2}, controller_fmu=pd, fmus=ours,
                       echo=lambda line: None)
    log = res.summary["fmu_log"]
    assert "[controller OK] terminated at t = 0.2 s" in log, log
    assert not [m for m in log if "Illegal call sequence" in m], log


@needs_gcc
def test_after_fmi2_error_the_instance_is_freed_without_terminate(ours, tmp_path):
    bad = F.bad_controller(tmp_path / "e", "error")
    seen = []
    with pytest.raises(api.SimulationError, match=r"controller fault at t = 0\.05 s"):
        api.simulate(None, overrides={"experiment.stop_time": 0.2}, controller_fmu=bad, fmus=ours,
                     echo=seen.append)
    assert not [m for m in seen if "Illegal call sequence" in m], seen


@needs_gcc
def test_the_cli_prints_nothing_for_a_quiet_clean_run_with_a_native_fmu(ours, pd, tmp_path):
    cmd = [sys.executable, "-m", "scara_cosim.cli", "run", "--controller-fmu", str(pd), "--fmus", str(ours),
           "--quiet", "--no-plots", "--set", "experiment.stop_time=0.3", "--out", str(tmp_path / "r")]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr
    assert (done.stdout, done.stderr) == ("", "")
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert "[controller OK] terminated at t = 0.3 s" in summary["fmu_log"]


class _Fake:
    """An fmpy slave that records the calls the instance makes."""

    def __init__(self, fail_terminate: int = 0):
        self.calls = []
        self.fail_terminate = fail_terminate

    def __getattr__(self, name):
        def call(*args, **kwargs):
            self.calls.append(name)
            if name == "terminate" and self.fail_terminate:
                from fmpy.fmi1 import FMICallException
                raise FMICallException("fmi2Terminate", self.fail_terminate)
        return call


def _inst(state: str, slave: _Fake) -> instance._Slave:
    inst = instance._Slave.__new__(instance._Slave)
    inst.slave, inst.state, inst.name, inst.messages = slave, state, "x", []
    return inst


@pytest.mark.parametrize("state,calls", [
    (instance.INSTANTIATED, ["freeInstance"]),
    (instance.INITIALISING, ["freeInstance"]),
    (instance.STEPPING, ["terminate", "freeInstance"]),
    (instance.TERMINATED, ["freeInstance"]),
    (instance.ERROR, ["freeInstance"]),
    (instance.ABANDONED, []),
    (instance.FREED, []),
])
def test_close_makes_only_the_calls_fmi_allows_from_each_state(state, calls):
    slave = _Fake()
    inst = _inst(state, slave)
    inst.close()
    inst.close()                    # a second close calls nothing more
    assert slave.calls == calls
    assert not inst.alive


def test_terminate_is_called_once_and_a_fatal_terminate_abandons():
    slave = _Fake()
    inst = _inst(instance.STEPPING, slave)
    inst.terminate()
    inst.terminate()
    assert slave.calls == ["terminate"] and inst.state == instance.TERMINATED
    fatal = _Fake(fail_terminate=4)
    inst = _inst(instance.STEPPING, fatal)
    inst.close()
    assert fatal.calls == ["terminate"] and inst.state == instance.ABANDONED and inst in instance._ABANDONED


def test_failed_statuses_set_the_state():
    inst = _inst(instance.STEPPING, _Fake())
    inst.failed(2)                  # a discarded step: still stepping (stepFailed), may be terminated
    assert inst.state == instance.STEPPING
    inst.failed(3)
    assert inst.state == instance.ERROR
    with pytest.raises(RuntimeError, match="abandoned"):
        inst.failed(4)
        inst.reset()


# -- fmpy's logger-proxy slot ----------------------------------------------------------------------------

_REPRODUCER = textwrap.dedent('''
    import gc, json, sys
    from fmpy import extract, instantiate_fmu, read_model_description
    import scara_cosim

    pd, fmus = sys.argv[1], sys.argv[2]
    md = read_model_description(pd)
    unzipped = extract(pd)
    heard = {"a": [], "b": []}

    def user_fmu(key):
        """An fmpy user's native FMU with its own logger: it logs 'terminated' through fmpy's proxy."""
        fmu = instantiate_fmu(unzipped, md, logger=lambda *a: heard[key].append(a[4].decode()), debug_logging=True)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.terminate()
        return fmu

    a = user_fmu("a")
    b = user_fmu("b")              # b's logger is in the proxy's slot now
    b.freeInstance(); del b        # the slot's own first, then the other: both callbacks freed
    a.freeInstance(); del a
    gc.collect()
    # what the freed callbacks' memory holds next: callbacks that only record that they were called
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE
    stale = []
    spies = [fmi2CallbackLoggerTYPE(lambda *a: stale.append(a[4].decode())) for _ in range(64)]
    logs = []
    for _ in range(2):
        res = scara_cosim.simulate(None, overrides={"experiment.stop_time": 0.2}, controller_fmu=pd, fmus=fmus,
                                   echo=lambda line: None)
        logs.append(res.summary["fmu_log"])
        gc.collect()
    print(json.dumps({"heard": heard, "logs": logs, "stale": stale}))
''')


@needs_gcc
def test_fmpy_loggers_freed_before_a_run_are_never_called(ours, pd, tmp_path):
    """8 processes, each with two freed fmpy loggers before two runs with a native FMU: none crashes, the
    native FMU's messages reach our instance, and nothing calls the freed loggers' memory (the callbacks
    made after them, which take that memory, hear nothing)."""
    script = tmp_path / "reproducer.py"
    script.write_text(_REPRODUCER)
    env = dict(os.environ, PYTHONFAULTHANDLER="1")
    procs = [subprocess.Popen([sys.executable, str(script), str(pd), str(ours)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env) for _ in range(8)]
    outs = [p.communicate(timeout=900) for p in procs]
    codes = [p.returncode for p in procs]
    assert codes == [0] * 8, [err[-2000:] for (_, err), c in zip(outs, codes) if c != 0]
    for out, _ in outs:
        got = json.loads(out.strip().splitlines()[-1])
        assert got["heard"] == {"a": ["terminated at t = 0 s"], "b": ["terminated at t = 0 s"]}
        assert got["stale"] == []
        for log in got["logs"]:
            assert "[controller OK] terminated at t = 0.2 s" in log, log
