"""SSP packages of the kinds the master runs beyond FMI 2.0 Co-Simulation and Real values, read with
interop/ssp_system.py: packages the tests write (tests/interop/ssp_packages.py) around C FMUs built from their
standards (tests/kinds_fmus.py, tests/foreign_fmus.py), no download.

What is asserted, each against a second computation:

* an FMI 1.0 package (the C lag "Lag1" under the C sampled PI, Jacobi as the package reads): every row equals
  the exact sampled loop (the lag's exact discretisation and the PI law, one sample of delay), and libcosim,
  which runs FMI 1.0 packages, gives the same rows to 1e-9 of their range;
* Integer, Boolean and Enumeration connections through SSP mapping transformations (an FMI 2.0 stepper driving
  the FMI 1.0 lag and an FMI 3.0 sink): every row equals the models' definitions with the tables applied, and
  the summary shows each table;
* a Model Exchange FMU in a package (the C bouncing ball, ``implementation="ModelExchange"``, its kick bound by
  a parameter binding) under the sampled position PI: the exact piecewise-parabola solution;
* what libcosim would run differently from the package (a mapping table it ignores, an Enumeration its SSP
  parser aborts on, a Model Exchange FMU, an FMI 3.0 FMU) is refused by ``--engine libcosim`` in one line.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import foreign_fmus as F
import kinds_fmus as K
import numpy as np
import pytest
import ssp_packages as P

from scara_cosim import api
from scara_cosim.cli.main import main

pytestmark = pytest.mark.skipif(F.gcc() is None, reason="gcc is not installed: the C FMUs cannot be compiled")

BOOL_MAP = ('<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/>'
            '<ssc:MapEntry source="false" target="true"/></ssc:BooleanMappingTransformation>')
ENUM_MAP = ('<ssc:EnumerationMappingTransformation><ssc:MapEntry source="A" target="track"/>'
            '<ssc:MapEntry source="B" target="hold"/><ssc:MapEntry source="C" target="track"/>'
            '</ssc:EnumerationMappingTransformation>')
INT_MAP = ('<ssc:IntegerMappingTransformation><ssc:MapEntry source="1" target="7"/>'
           '<ssc:MapEntry source="4" target="-3"/></ssc:IntegerMappingTransformation>')


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("sspkinds")
    return {"lag": K.c_lag1_fmi1(d), "stepper": K.c_stepper(d), "sink": K.c_sink(d), "ball": K.c_ball_me(d),
            "pi": F.c_pi_controller(d / "pi", feedthrough=False),
            "pi_pos": F.c_pi_controller(d / "pipos", role="position")}


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SCARA_COSIM_CACHE", str(tmp_path / "cache"))


def run(path, folder=None, **kw):
    return api.simulate(str(path), out=folder, echo=lambda line: None, **kw)


def _component(name: str, **extra) -> dict:
    return {"component": name, "source": f"resources/{name}.fmu", **extra}


# -- FMI 1.0 -------------------------------------------------------------------------------------------------

def _lag_package(tmp_path: Path, fmus) -> Path:
    lag = _component("lag", connectors=[("u", "input", "Real", None), ("y", "output", "Real", None)])
    pi = _component("pi", connectors=[("measured", "input", "Real", None), ("command", "output", "Real", None)],
                    bindings=[P.binding({"kp": 2.0, "ki": 20.0})])
    s = {"name": "lag-loop", "elements": [lag, pi],
         "connections": [("lag", "y", "pi", "measured", ""), ("pi", "command", "lag", "u", "")]}
    return P.write(tmp_path / "lag.ssp", P.ssd(s, stop=1.0, base_step=0.01),
                   {"resources/lag.fmu": fmus["lag"], "resources/pi.fmu": fmus["pi"]})


def _lag_pi_exact(n: int, Ts: float = 0.01, T: float = 0.05, kp: float = 2.0, ki: float = 20.0,
                  r: float = 1.0, limit: float = 1000.0) -> np.ndarray:
    """(t, y, command) at t_k = k Ts of the lag T dy/dt = u - y under the delayed PI: over [t_k, t_(k+1)) the lag
    holds c_k, the PI law of the sample y_(k-1) (c_0 = 0); y_(k+1) = c_k + (y_k - c_k) exp(-Ts / T) exactly."""
    y, integ, c, out = 0.0, 0.0, 0.0, []
    decay = math.exp(-Ts / T)
    for k in range(n + 1):
        out.append((k * Ts, y, c))
        u, integ = F._pi_sample(r - y, integ, ki * Ts, kp, -limit, limit)
        y = c + (y - c) * decay
        c = u
    return np.array(out)


def test_an_fmi1_package_runs_as_its_exact_sampled_loop_and_as_libcosim_runs_it(fmus, tmp_path, need_libcosim):
    path = _lag_package(tmp_path, fmus)
    res = run(path, tmp_path / "ours")
    d, s = res.data, res.summary
    assert s["complete"] and s["algorithm"] == "jacobi", s["message"]
    assert s["components"]["lag"]["fmi_version"] == "1.0"
    exact = _lag_pi_exact(100)
    assert np.array_equal(d["time"], exact[:, 0])
    assert np.max(np.abs(d["lag.y"] - exact[:, 1])) <= 1e-12 * np.max(np.abs(exact[:, 1]))
    assert np.max(np.abs(d["pi.command"] - exact[:, 2])) <= 1e-12 * np.max(np.abs(exact[:, 2]))
    assert np.ptp(exact[:, 1]) > 0.5                              # the loop moves
    theirs = run(path, tmp_path / "lc", engine="libcosim")
    assert list(theirs.data) == list(d)
    for k in d:
        assert np.max(np.abs(theirs.data[k] - d[k])) <= 1e-9 * max(np.ptp(d[k]), 1e-300), k


# -- Integer, Boolean and Enumeration links through mapping tables --------------------------------------------

def _typed_package(tmp_path: Path, fmus) -> Path:
    s = {"name": "typed", "elements": [_component("stepper"), _component("lag"), _component("sink")],
         "connections": [("stepper", "level", "lag", "u", ""),
                         ("stepper", "odd", "lag", "enabled", BOOL_MAP),          # FMI 2.0 -> FMI 1.0 Boolean
                         ("stepper", "phase", "lag", "mode", ENUM_MAP),           # Enumeration Phase -> LagMode
                         ("stepper", "count", "sink", "count_in", INT_MAP),       # FMI 2.0 Integer -> FMI 3.0 Int32
                         ("stepper", "level", "sink", "scale", "")]}              # Real -> Float32
    return P.write(tmp_path / "typed.ssp", P.ssd(s, stop=1.0, base_step=0.05),
                   {f"resources/{k}.fmu": fmus[k] for k in ("stepper", "lag", "sink")})


def _typed_exact(n: int, P_: float = 0.05, rate: float = 10.0, T: float = 0.05) -> dict:
    """The Real columns at t_k = k P from the models' definitions (kinds_fmus) with the tables applied, Jacobi:
    what the lag and the sink output at t_k follows the inputs they were given at t_(k-1) (at t_0: those of
    the initialisation).  The lag: enabled = not odd (the Boolean table), mode track for phases A and C, hold
    for B (the Enumeration table); the sink: count_real = the Integer table of count (1 -> 7, 4 -> -3, others
    as they are) times the Float32 of level."""
    out: dict = {"stepper.level": [], "lag.y": [], "sink.count_real": []}
    y, before = 0.0, None
    for k in range(n + 1):
        count = math.floor(rate * (k * P_) + 1e-9)
        level = 0.1 * count
        now = (level, count % 2 == 1, 1 + count % 3, count)
        level_b, odd_b, phase_b, count_b = before if before is not None else now
        if before is not None and phase_b != 2:                         # B -> hold: y frozen
            target = level_b if not odd_b else 0.0                      # enabled = not odd
            y = target + (y - target) * math.exp(-P_ / T)
        out["stepper.level"].append(level)
        out["lag.y"].append(y)
        out["sink.count_real"].append({1: 7, 4: -3}.get(count_b, count_b) * float(np.float32(level_b)))
        before = now
    return {k: np.array(v) for k, v in out.items()}


def test_typed_links_through_mapping_tables_cross_fmi_versions_as_the_tables_say(fmus, tmp_path):
    res = run(_typed_package(tmp_path, fmus), tmp_path / "out")
    d, s = res.data, res.summary
    assert s["complete"], s["message"]
    assert [k for k in d if k != "time"] == ["stepper.level", "lag.y", "sink.count_real"]
    exact = _typed_exact(20)
    for k, values in exact.items():
        tol = 1e-12 if k == "lag.y" else 0.0
        assert np.max(np.abs(d[k] - values)) <= tol, (k, d[k], values)
    assert {7 * float(np.float32(0.1)), -3 * float(np.float32(0.4))} <= set(d["sink.count_real"])   # both entries
    step = np.diff(d["lag.y"])
    assert np.any(step == 0.0) and np.any(step > 0.0) and np.any(step < 0.0)      # held, tracking, disabled
    assert s["connections"] == {
        "lag.u": "stepper.level", "lag.enabled": "stepper.odd mapped true -> false, false -> true",
        "lag.mode": "stepper.phase mapped 1 -> 1, 2 -> 2, 3 -> 1",
        "sink.count_in": "stepper.count mapped 1 -> 7, 4 -> -3", "sink.scale": "stepper.level"}


# -- a Model Exchange FMU -------------------------------------------------------------------------------------

def test_a_model_exchange_fmu_in_a_package_equals_its_exact_solution(fmus, tmp_path):
    """The C bouncing ball (FMI 2.0 Model Exchange: a state event at the floor, a time event for the kick, both
    from a parameter binding) under the sampled position PI (kp 3, ki 0), Gauss-Seidel from system.toml: the
    PI's command of h(t_k) acts over [t_k, t_(k+1)), as in kinds_fmus.ball_exact."""
    ball = _component("ball", implementation="ModelExchange",
                      bindings=[P.binding({"kick_time": K.KICK_TIME, "kick": K.KICK})])
    pi = _component("pi", bindings=[P.binding({"Ts": 0.02, "kp": 3.0, "ki": 0.0})])
    s = {"name": "ball-loop", "elements": [ball, pi],
         "connections": [("ball", "h", "pi", "measured", ""), ("pi", "command", "ball", "a", "")]}
    path = P.write(tmp_path / "ball.ssp", P.ssd(s, stop=2.0, base_step=0.02),
                   {"resources/ball.fmu": fmus["ball"], "resources/pi.fmu": fmus["pi_pos"]})
    (tmp_path / "ball.toml").write_text('algorithm = "gauss-seidel"\n', encoding="utf-8")
    res = run(path)
    d = res.data
    assert res.summary["complete"], res.summary["message"]
    exact = K.ball_exact(100, 0.02)
    assert np.array_equal(d["time"], exact[:, 0]) and exact[-1, 3] >= 3        # three bounces and the kick
    assert np.max(np.abs(d["ball.h"] - exact[:, 1])) < 1e-9
    assert np.max(np.abs(d["ball.v"] - exact[:, 2])) < 1e-9
    assert np.max(np.abs(d["pi.command"] - exact[:, 4])) < 1e-8


# -- what libcosim would run otherwise ------------------------------------------------------------------------

@pytest.mark.parametrize("case, message", [
    ("table", "libcosim 0.11 applies no mapping transformation (the connection into lag.enabled would carry "
              "stepper.odd unmapped): run it with --engine fmpy"),
    ("enumeration", "the package writes an Enumeration (parameter binding 'mode' (SystemStructure.ssd)), on which "
                    "libcosim 0.11's SSP parser aborts the process: run it with --engine fmpy"),
    ("me", "component ball is a Model Exchange FMU, and libcosim runs Co-Simulation FMUs only: run it with "
           "--engine fmpy"),
    ("fmi3", "component sink is an FMI 3.0 FMU; libcosim 0.11 reads FMI 1.0 and 2.0 FMUs from a package: run it "
             "with --engine fmpy"),
])
def test_engine_libcosim_refuses_what_it_would_run_otherwise_in_one_line(case, message, fmus, tmp_path, capsys,
                                                                        need_libcosim):
    elements = {"table": [_component("stepper"), _component("lag")],
                "enumeration": [_component("lag", bindings=[P.binding({"mode": ("Enumeration", "hold"),
                                                                       "y0": 0.5})])],
                "me": [_component("ball")], "fmi3": [_component("sink")]}[case]
    conns = [("stepper", "odd", "lag", "enabled", BOOL_MAP)] if case == "table" else []
    s = {"name": case, "elements": elements, "connections": conns}
    files = {f"resources/{e['component']}.fmu": fmus[e["component"]] for e in elements}
    path = P.write(tmp_path / f"{case}.ssp", P.ssd(s, stop=0.1, base_step=0.05), files)
    assert main(["run", str(path), "--engine", "libcosim", "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert capsys.readouterr().err.strip() == f"scara-cosim run: error: {path}: {message}"
    assert not (tmp_path / "out").exists()
    if case == "enumeration":                  # ours runs it: the lag held at its initial output
        d = run(path).data
        assert json.dumps(list(d)) == '["time", "lag.y"]' and np.all(d["lag.y"] == 0.5)
