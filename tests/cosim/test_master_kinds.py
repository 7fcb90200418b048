"""The master on kinds of FMUs our own are not: FMI 1.0 Co-Simulation, values that are not Real (Integer,
Boolean, Enumeration, FMI 3.0's sized types) crossing FMI versions, and a Model Exchange FMU of another tool.

The FMUs share no code with ours (tests/kinds_fmus.py, tests/foreign_fmus.py; C sources in tests/foreign/),
each written from its FMI standard: "Lag1" (FMI 1.0, a first-order lag), "Stepper" (FMI 2.0, Integer,
Enumeration and Boolean outputs of the time), "Sink" (FMI 3.0, Int32, Int64, UInt8, Boolean, Enumeration and
Float32 in and out), "Ball" (FMI 2.0 and 3.0 Model Exchange, a bouncing ball with a time event), and the C sampled PI
controller.  Systems are built with the API's types (``system.model``), as an SSP package's reader builds
them.  What is asserted, each against a second, independent computation written here:

* the FMI 1.0 lag under the PI equals the exact sampled loop (the lag's exact discretisation and the PI law);
  its Integer and Boolean outputs are recorded; a refused initialisation and fmiFatal end the run in one line,
  and the FMU counts no call after its fmiFatal;
* Integer, Enumeration and Boolean values arrive across FMI 1.0, 2.0 and 3.0 (Enumeration <-> Integer, Boolean
  c_int -> bool -> char, Real -> Float32) and are recorded after each component's Real outputs; a link across
  kinds that cannot convert is refused in one line when the system is made (and by ``run``: exit code 2);
* the bouncing ball under the sampled PI equals its exact solution (piecewise parabolas, the bounces and the
  kick at their exact times), with the FMU's DefaultExperiment tolerance.
"""
from __future__ import annotations

import ctypes
import math
import zipfile
from pathlib import Path
from typing import Dict, List, Tuple

import fmpy
import foreign_fmus as F
import kinds_fmus as K
import numpy as np
import pytest

from scara_cosim import cli, engines
from scara_cosim.cosim import runner
from scara_cosim.cosim.columns import ColumnStore
from scara_cosim.errors import UserError
from scara_cosim.fmutools import foreign
from scara_cosim.fmutools.fmu_files import open_foreign
from scara_cosim.system import scenario
from scara_cosim.system.from_scenario import loop_columns
from scara_cosim.system.model import Component, Link, System, default_order

pytestmark = pytest.mark.skipif(F.gcc() is None, reason="gcc is not installed: the C FMUs cannot be compiled")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> Dict[str, Path]:
    d = tmp_path_factory.mktemp("kinds")
    return {"lag": K.c_lag1_fmi1(d), "stepper": K.c_stepper(d), "sink": K.c_sink(d), "ball": K.c_ball_me(d),
            "ball3": K.c_ball_me(d, fmi_version=3),
            "pi": F.c_pi_controller(d / "pi"), "pi_pos": F.c_pi_controller(d / "pipos", role="position")}


def _system(name: str, comps: Tuple[Component, ...], links: Tuple[Link, ...], period: float, stop: float,
            init: Tuple[str, ...]) -> System:
    return System(name, comps, links, period, stop, order=default_order(comps, links), init_order=init,
                  columns=loop_columns(comps))


def _run(session: engines.Session, system: System) -> Tuple[Dict, Dict[str, np.ndarray]]:
    store = ColumnStore(["time"] + [c.name for c in system.columns], runner.rows(system))
    summary = session.simulate(system, None, store=store)
    return summary, store.columns()


# -- FMI 1.0 Co-Simulation -----------------------------------------------------------------------------------

def test_an_fmi1_model_description_is_read_as_any_fmus(fmus):
    info = foreign.describe(fmus["lag"], "lag")
    assert info.fmi_version == "1.0" and info.model_name == "Lag1" and info.variable_step
    kinds = {n: (v.type, v.causality, v.variability) for n, v in info.variables.items()}
    assert kinds == {"u": ("Real", "input", "continuous"), "y": ("Real", "output", "continuous"),
                     "T": ("Real", "parameter", "fixed"), "K": ("Real", "parameter", "fixed"),
                     "y0": ("Real", "parameter", "fixed"), "fatal_time": ("Real", "parameter", "fixed"),
                     "mode": ("Enumeration", "input", "discrete"), "enabled": ("Boolean", "input", "discrete"),
                     "steps": ("Integer", "output", "discrete"), "holding": ("Boolean", "output", "discrete")}
    assert info.variables["mode"].items == (("track", 1), ("hold", 2))      # FMI 1.0 items count from 1
    assert info.variables["T"].start == 0.05 and info.variables["enabled"].start is True
    assert info.feedthrough == {"y": [], "steps": [], "holding": ["mode"]}   # DirectDependency
    f = open_foreign(fmus["lag"], "lag")
    assert (f.unzipdir / "binaries" / fmpy.platform / "Lag1.so").is_file()
    with pytest.raises(UserError, match=r"^ball FMU .*Lag1\.fmu is FMI 1\.0: a Model Exchange component must be "
                                        r"an FMI 2\.0 or 3\.0 Model Exchange FMU$"):
        foreign.describe(fmus["lag"], "ball", "me")


def test_an_fmi1_binary_is_looked_for_where_fmi1_puts_it(fmus, tmp_path):
    moved = tmp_path / "Lag1_moved.fmu"
    with zipfile.ZipFile(fmus["lag"]) as src, zipfile.ZipFile(moved, "w") as dst:
        for item in src.infolist():
            name = item.filename.replace(f"binaries/{fmpy.platform}/", f"binaries/{fmpy.platform_tuple}/")
            dst.writestr(name, src.read(item.filename))
    with pytest.raises(UserError, match=rf"^lag FMU .*Lag1_moved\.fmu has no binary for this platform "
                                        rf"\(binaries/{fmpy.platform}/Lag1\.so\); it has "
                                        rf"binaries/{fmpy.platform_tuple}/Lag1\.so$"):
        open_foreign(moved, "lag")


def _lag_loop(fmus, lag_values=None, stop: float = 1.0) -> System:
    lag, pi = foreign.describe(fmus["lag"], "lag"), foreign.describe(fmus["pi"], "pi")
    comps = (Component("lag", lag, dict(lag_values or {"T": 0.05}), fmus["lag"]),
             Component("pi", pi, {"kp": 2.0, "ki": 20.0}, fmus["pi"]))
    links = (Link("lag", "y", "pi", "measured"), Link("pi", "command", "lag", "u"))
    return _system("lag-under-pi", comps, links, 0.01, stop, ("lag", "pi"))


def _lag_pi_exact(n: int, Ts: float = 0.01, T: float = 0.05, kp: float = 2.0, ki: float = 20.0,
                  r: float = 1.0) -> np.ndarray:
    """(t, y, u) at t_k = k Ts: y_(k+1) = u_k + (y_k - u_k) exp(-Ts / T) (the lag's exact discretisation with u
    held), u_k the PI law of the sample y_k (its integral updated after the sample)."""
    y, integ, out = 0.0, 0.0, []
    decay = math.exp(-Ts / T)
    for k in range(n + 1):
        u, integ = F._pi_sample(r - y, integ, ki * Ts, kp, -1000.0, 1000.0)
        out.append((k * Ts, y, u))
        y = u + (y - u) * decay
    return np.array(out)


def test_the_fmi1_lag_under_the_c_pi_equals_the_exact_sampled_loop(fmus):
    system = _lag_loop(fmus)
    assert [c.name for c in system.columns] == ["y", "steps", "holding", "command"]
    assert system.exchange_order() == ("pi", "lag")      # the PI feeds its command through, the lag does not
    n = system.n_periods
    exact = _lag_pi_exact(n)
    with engines.Session("fmpy") as session:
        summary, d = _run(session, system)
        lag = session.master.inst["lag"]
        log = list(lag.messages)
        again, d2 = _run(session, system)                  # the same instances: fmiResetSlave, then anew
        assert session.master.inst["lag"] is lag and lag.state == "terminated"
        log2 = list(lag.messages)
    assert summary["complete"] and summary["stop_reason"] == "completed", summary["message"]
    assert summary["components"]["lag"]["fmi_version"] == "1.0"
    assert np.array_equal(d["time"], exact[:, 0])
    assert np.max(np.abs(d["y"] - exact[:, 1])) < 1e-12
    assert np.max(np.abs(d["command"] - exact[:, 2])) < 1e-12 * np.max(np.abs(exact[:, 2]))
    assert np.array_equal(d["steps"], np.arange(n + 1)) and np.all(d["holding"] == 0.0)
    for name in d:
        assert np.array_equal(d[name], d2[name]), name
    # FMI 1.0's printf messages formatted by fmpy's proxy and attributed, the first one logged by
    # fmiInstantiateSlave before the instance existed (its fmiComponent NULL)
    assert log[0] == "[lag OK] fmiInstantiateSlave: lag (FMI 1.0)"
    assert "[lag OK] fmiInitializeSlave: T = 0.05 s, K = 1, y0 = 0, from t = 0 s to 1 s" in log
    assert log[-1] == log2[-1] == "[lag OK] fmiTerminateSlave at t = 1 s after 100 steps"
    assert not any("fmiInstantiateSlave" in m for m in log2)        # reset, not instantiated again


def test_fmi1_failures_end_the_run_in_one_line_and_fmi_fatal_is_final(fmus):
    with engines.Session("fmpy") as session:
        s = session.simulate(_lag_loop(fmus, {"T": -1.0}), None)
        assert s["stop_reason"] == "fmu_error" and s["failure"]["call"] == "fmiInitializeSlave"
        assert s["message"] == ("lag fmiInitializeSlave failed at t = 0 s (error): [lag ERROR] fmiInitializeSlave: "
                                "T = -1 s must be > 0")
        s = session.simulate(_lag_loop(fmus, {"T": 0.05, "fatal_time": 0.05}), None)
        assert s["stop_reason"] == "fmu_error" and s["t_end"] == 0.05
        assert s["message"] == ("lag fmiDoStep failed at t = 0.05 s (fatal): [lag FATAL] fmiDoStep: fatal fault at "
                                "t = 0.05 s (fatal_time = 0.05 s)")
        fatal = session.master.inst["lag"]
        assert fatal.state == "abandoned"
        binary = session.master.files["lag"].unzipdir / "binaries" / fmpy.platform / "Lag1.so"
        lib = ctypes.CDLL(str(binary))                      # the loaded binary itself (dlopen: the same one)
        lib.Lag1_calls_after_fatal.restype = ctypes.c_int
        good = session.simulate(_lag_loop(fmus, stop=0.2), None)
        assert good["complete"], good["message"]
        assert session.master.inst["lag"] is not fatal     # a new instance for the next run
    assert lib.Lag1_calls_after_fatal() == 0                # neither terminated, reset nor freed after fmiFatal


# -- Integer, Boolean and Enumeration values across FMI versions -------------------------------------------

def _typed_system(fmus, stop: float = 1.0, extra: Tuple[Link, ...] = ()) -> System:
    info = {k: foreign.describe(fmus[k], k) for k in ("stepper", "sink", "lag")}
    comps = tuple(Component(k, info[k], {}, fmus[k]) for k in ("stepper", "sink", "lag"))
    links = (Link("stepper", "count", "sink", "count_in"),        # FMI 2.0 Integer -> FMI 3.0 Int32
             Link("stepper", "phase", "sink", "phase_code"),      # Enumeration -> Int32
             Link("stepper", "phase", "sink", "phase_in"),        # Enumeration -> Enumeration (Int64)
             Link("stepper", "odd", "sink", "odd_in"),            # Boolean (int) -> Boolean (bool)
             Link("stepper", "level", "sink", "scale"),           # Real -> Float32
             Link("sink", "mode_out", "lag", "mode"),             # FMI 3.0 Int32 -> FMI 1.0 Enumeration
             Link("sink", "even", "lag", "enabled"),              # Boolean (bool) -> FMI 1.0 Boolean (char)
             Link("stepper", "level", "lag", "u")) + extra
    return _system("typed", comps, links, 0.05, stop, ("stepper", "sink", "lag"))


def _typed_exact(n: int, P: float = 0.05, rate: float = 10.0, T: float = 0.05) -> Dict[str, List[float]]:
    """Every column at t_k = k P from the three models' definitions (kinds_fmus), the exchange at t_k as
    Gauss-Seidel makes it: the sink takes the stepper's values of t_k and its outputs follow them; the lag takes
    u, mode and enabled of t_k for its next step, and its holding output (read after its step) shows the mode
    it stepped with."""
    out: Dict[str, List[float]] = {}
    total, y, mode_before = 0, 0.0, None
    for k in range(n + 1):
        count = math.floor(rate * (k * P) + 1e-9)
        phase, odd, level = 1 + count % 3, count % 2 == 1, 0.1 * count
        scale = float(np.float32(level))
        mode = 1 + (count // 5) % 2
        row = {"level": level, "count": count, "phase": phase, "odd": float(odd), "count_real": count * scale,
               "total": total, "code8": phase, "even": float(not odd), "phase_out": phase, "mode_out": mode,
               "scale32": scale, "y": y, "steps": k, "holding": float((mode if mode_before is None else mode_before)
                                                                      == 2)}
        for name, value in row.items():
            out.setdefault(name, []).append(float(value))
        total += count
        if mode == 1:                                       # track, the input zero unless enabled
            target = level if not odd else 0.0
            y = target + (y - target) * math.exp(-P / T)
        mode_before = mode
    return out


def test_integer_boolean_and_enumeration_values_cross_fmi_versions_and_are_recorded(fmus):
    system = _typed_system(fmus)
    assert [c.name for c in system.columns] == [
        "level", "count", "phase", "odd",                                       # Real first, then the others
        "count_real", "total", "code8", "even", "phase_out", "mode_out", "scale32",
        "y", "steps", "holding"]
    exact = _typed_exact(system.n_periods)
    with engines.Session("fmpy") as session:
        summary, d = _run(session, system)
        again, d2 = _run(session, system)
    assert summary["complete"] and again["complete"], summary["message"]
    for name, values in exact.items():
        tol = 1e-12 if name == "y" else 0.0
        assert np.max(np.abs(d[name] - np.array(values))) <= tol, (name, d[name], values)
        assert np.array_equal(d[name], d2[name]), name
    assert set(d["holding"]) == {0.0, 1.0} and set(d["mode_out"]) == {1.0, 2.0}      # both modes were taken
    assert d["scale32"][2] == float(np.float32(0.1)) != 0.1                          # a Float32 as a Float32


@pytest.mark.parametrize("link, why", [
    (Link("stepper", "odd", "sink", "count_in"),
     "a Boolean output cannot drive an Integer input (a link joins Real to Real, Integer or Enumeration to Integer "
     "or Enumeration, Boolean to Boolean)"),
    (Link("stepper", "level", "lag", "mode"),
     "a Real output cannot drive an Enumeration input (a link joins Real to Real, Integer or Enumeration to Integer "
     "or Enumeration, Boolean to Boolean)"),
    (Link("sink", "total", "lag", "u"),
     "an Integer output cannot drive a Real input (a link joins Real to Real, Integer or Enumeration to Integer or "
     "Enumeration, Boolean to Boolean)"),
    (Link("stepper", "count", "sink", "phase_in", factor=2.0),
     "a transform (factor 2.0, offset 0.0) needs Real ends; these are Integer and Enumeration"),
    (Link("stepper", "level", "sink", "scale", table=((1, 2),)),
     "a mapping table needs Integer, Enumeration or Boolean ends; these are Real"),
    (Link("stepper", "odd", "sink", "odd_in", table=((1, 0),)),
     "the mapping table's value 1 is not a Boolean (the ends are Boolean and Boolean)"),
])
def test_a_link_across_kinds_that_cannot_convert_is_refused_in_one_line(fmus, link, why):
    ok = _typed_system(fmus)
    links = tuple(k for k in ok.links if (k.dst, k.dst_var) != (link.dst, link.dst_var)) + (link,)
    with pytest.raises(UserError) as exc:
        System("typed", ok.components, links, 0.05, 1.0, columns=ok.columns)
    assert str(exc.value) == f"typed: link {link.src}.{link.src_var} -> {link.dst}.{link.dst_var}: {why}"


def _typed_scenario(tmp_path: Path, fmus, count_from: str = "stepper.count") -> Path:
    path = tmp_path / "typed.toml"
    path.write_text(f'''
[experiment]
name = "typed-loop"
stop_time = 1.0

[plant]
fmu = "{fmus['lag']}"

[controller]
fmu = "{fmus['sink']}"
sample_period = 0.05

[components.stepper]
fmu = "{fmus['stepper']}"

[connections]
"controller.count_in" = "{count_from}"
"controller.phase_code" = "stepper.phase"
"controller.phase_in" = "stepper.phase"
"controller.odd_in" = "stepper.odd"
"controller.scale" = "stepper.level"
"plant.u" = "stepper.level"
"plant.mode" = "controller.mode_out"
"plant.enabled" = "controller.even"

[outcome]
rule = "none"
''', encoding="utf-8")
    return path


def test_a_scenario_of_typed_connections_writes_every_output_to_result_csv(fmus, tmp_path, capsys):
    """The same loop from a scenario file ([connections] of every kind; the FMI 1.0 lag as the plant): result.csv
    holds every component's outputs, the rows those of the API's system; a connection across kinds is refused by
    ``run`` in one line with exit code 2 and nothing written."""
    summary = engines.simulate(scenario.load(str(_typed_scenario(tmp_path, fmus))), tmp_path / "out")
    assert summary["complete"], summary["message"]
    header, *lines = (tmp_path / "out" / "result.csv").read_text().splitlines()
    assert header.split(",") == ["time", "y", "steps", "holding", "count_real", "total", "code8", "even",
                                 "phase_out", "mode_out", "scale32", "level", "count", "phase", "odd"]
    table = np.array([[float(x) for x in line.split(",")] for line in lines])
    exact = _typed_exact(20)
    for j, name in enumerate(header.split(",")[1:], start=1):
        assert np.max(np.abs(table[:, j] - np.array(exact[name]))) <= (1e-12 if name == "y" else 0.0), name
    (tmp_path / "bad").mkdir()
    bad = _typed_scenario(tmp_path / "bad", fmus, "stepper.odd")
    capsys.readouterr()
    assert cli.main(["run", str(bad), "--out", str(tmp_path / "b")]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "scara-cosim run: error: typed-loop: link stepper.odd -> controller.count_in: a Boolean output cannot drive "
        "an Integer input (a link joins Real to Real, Integer or Enumeration to Integer or Enumeration, Boolean to "
        "Boolean)"]
    assert not (tmp_path / "b").exists()


def test_a_loop_records_no_derivative_counter_of_our_plant(tmp_path):
    """Our plant's Integer output n_deriv counts its integrator's work (summary.json); in a loop under another
    tool's controller its Real outputs are columns and n_deriv is not."""
    pd = F.c_pd_controller(tmp_path)
    path = tmp_path / "pd.toml"
    path.write_text(f'[experiment]\nname = "pd"\nstop_time = 0.1\n\n[controller]\nfmu = "{pd}"\n'
                    f'sample_period = 0.01\nsample_period_parameter = "Ts"\n', encoding="utf-8")
    system = engines.system_of(scenario.load(str(path)))
    names = [c.name for c in system.columns]
    assert system.record == "loop" and "q1" in names and "tau1" in names
    assert "n_deriv" not in names and "n_deriv" in system.component("plant").other_output_names()


# -- a Model Exchange FMU of another tool ---------------------------------------------------------------------

KICK_TIME, KICK = K.KICK_TIME, K.KICK


@pytest.mark.parametrize("version", [2, 3])
def test_a_model_exchange_fmu_of_another_tool_equals_its_exact_solution(fmus, version):
    """The C bouncing ball (FMI 2.0 and 3.0 Model Exchange: a state event at the floor, a time event for the
    kick) under the C sampled PI: every row equals the exact piecewise-parabola solution, bounces included."""
    path = fmus["ball"] if version == 2 else fmus["ball3"]
    ball, pi = foreign.describe(path, "ball", "me"), foreign.describe(fmus["pi_pos"], "pi")
    assert ball.fmi_version == f"{version}.0"
    comps = (Component("ball", ball, {"kick_time": KICK_TIME, "kick": KICK}, path, interface="me"),
             Component("pi", pi, {"Ts": 0.02, "kp": 3.0, "ki": 0.0}, fmus["pi_pos"]))
    links = (Link("ball", "h", "pi", "measured"), Link("pi", "command", "ball", "a"))
    system = _system("ball", comps, links, 0.02, 2.0, ("ball", "pi"))
    assert [c.name for c in system.columns] == ["h", "v", "bounces", "command"]
    with engines.Session("fmpy") as session:
        summary, d = _run(session, system)
        inst = session.master.inst["ball"]
        assert (inst.rtol, inst.atol) == (K.BALL_TOLERANCE, K.BALL_TOLERANCE * 1e-3)   # its DefaultExperiment's
    assert summary["complete"], summary["message"]
    exact = K.ball_exact(system.n_periods, 0.02)
    assert np.array_equal(d["time"], exact[:, 0])
    assert np.array_equal(d["bounces"], exact[:, 3]) and d["bounces"][-1] >= 3
    assert np.max(np.abs(d["h"] - exact[:, 1])) < 1e-9
    assert np.max(np.abs(d["v"] - exact[:, 2])) < 1e-9
    assert np.max(np.abs(d["command"] - exact[:, 4])) < 1e-8
    # the time event was taken at its time, between two communication points (formatted by fmpy's proxy)
    kick = [m for m in inst.messages if "kick at" in m]
    assert len(kick) == 1 and kick[0].startswith("[ball OK] kick at t = 0.31 s: v = ")
