"""Any loop through the one master: more than two components, other rates, a plant without q1/q2.

The FMUs share no code with ours (tests/foreign_fmus.py, tests/foreign/): a native C quantising sensor, a
pythonfmu DC motor written from the textbook, a native C sampled PI controller.  What is asserted:

* a plant from another field (the DC motor) under the PI runs from a scenario with [connections] and
  [outcome]: its samples equal the exact zero-order-hold solution of the motor's ODE under the PI law (a
  second, independent computation), the outcome is judged on the named signal (converged below the
  analytic critical sample period, diverged above it);
* two controllers at two rates (an outer position PI at 4 x the inner speed PI's period): the schedule's
  period is the common one, and the samples equal the exact cascade;
* a sensor between our arm and the C PD controller: the sensor's outputs are the quantised plant outputs
  of the same instant, the PD's torque is the PD law of the quantised values; it sweeps (an axis on the
  sensor's parameter) and runs in libcosim through its SSP package as our Jacobi run does;
* several disturbance sources: two TorqueDisturbance FMUs, one per joint, give the run of one that drives both.
"""
from __future__ import annotations

import math
from pathlib import Path

import foreign_fmus as F
import numpy as np
import pytest

from orch_helpers import built_fmus
from scara_cosim import api, engines
from scara_cosim.cosim import plan as plan_mod
from scara_cosim.system import scenario

needs_gcc = pytest.mark.skipif(F.gcc() is None, reason="gcc is not installed: the C FMUs cannot be compiled")


@pytest.fixture(scope="module")
def ours(tmp_path_factory):
    return built_fmus(tmp_path_factory)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    if F.gcc() is None:
        pytest.skip("gcc is not installed: the C FMUs cannot be compiled")
    d = tmp_path_factory.mktemp("anyloop")
    return {"motor": F.py_dc_motor(d / "motor"), "pi": F.c_pi_controller(d / "pi"),
            "pi_pos": F.c_pi_controller(d / "pipos", role="position"), "quantiser": F.c_quantiser(d / "q"),
            "pd": F.c_pd_controller(d / "pd")}


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _motor_scenario(tmp_path: Path, fmus, Ts: float, stop: float, limit: float = 1000.0, bound: float = 1e6
                    ) -> Path:
    return _write(tmp_path, "motor", f'''
[experiment]
name = "dc-motor-speed"
stop_time = {stop!r}

[plant]
fmu = "{fmus['motor']}"

[controller]
fmu = "{fmus['pi']}"
sample_period = {Ts!r}
sample_period_parameter = "Ts"
command_min = {-limit!r}
command_max = {limit!r}

[connections]
"controller.measured" = "plant.speed"
"plant.voltage" = "controller.command"

[outcome]
tracked = ["plant.speed"]
reference = [1.0]
commands = ["controller.command"]
bound = {bound!r}
''')


@needs_gcc
def test_a_plant_from_another_field_equals_its_exact_sampled_solution(ours, fmus, tmp_path):
    Ts, stop = 0.01, 2.0
    res = api.simulate(str(_motor_scenario(tmp_path, fmus, Ts, stop)), fmus=ours, echo=lambda line: None)
    d = res.data
    n = int(round(stop / Ts))
    exact = F.motor_loop(Ts, n + 1)            # the ZOH solution of the motor under the PI (delay 0)
    assert np.array_equal(d["time"], np.arange(n + 1) * Ts)
    for name in ("speed", "current", "angle"):
        scale = max(1.0, float(np.max(np.abs(exact[name]))))
        assert np.max(np.abs(d[name] - exact[name])) <= 1e-8 * scale, name       # RK4 at h_max 1e-3 s: ~1e-10
    assert np.max(np.abs(d["command"][:-1] - exact["command"][:-1])) <= 1e-6 * np.max(np.abs(exact["command"]))
    # judged on the named signal: its reference and error columns, and the outcome
    assert np.all(d["speed_ref"] == 1.0)
    assert np.array_equal(d["speed_error"], d["speed"] - 1.0)
    s = res.summary
    assert s["outcome"] == "converged" and s["outcome_rule"].startswith("tracking")
    assert s["max_abs_e_tail"] < 1e-3                # speed = its set point once settled (integral action)
    assert "q1" not in d and "tau1" not in d


@needs_gcc
def test_the_outcome_of_the_other_field_follows_its_critical_sample_period(ours, fmus, tmp_path):
    """The speed loop's critical sample period is 0.16960 s (the spectral radius of its exact sampled loop):
    at 0.8 x it converges, at 1.5 x (radius 1.056 per sample) it diverges: the speed passes the bound of 100 rad/s
    that [outcome] gives (the command unlimited: the linear loop; a saturating one ends in a bounded
    oscillation instead)."""
    critical = F.critical_sample_period(lambda T: F.spectral_radius(F.loop_matrix(T)))
    assert math.isclose(critical, 0.16960, rel_tol=1e-3)
    outcomes = {}
    for factor in (0.8, 1.5):
        Ts = round(factor * critical, 4)
        folder = tmp_path / f"f{factor}"
        folder.mkdir()
        path = _motor_scenario(folder, fmus, Ts, round(200 * Ts, 6), limit=1e12, bound=100.0)
        res = api.simulate(str(path), fmus=ours, echo=lambda line: None)
        outcomes[factor] = res.summary["outcome"]
    assert outcomes == {0.8: "converged", 1.5: "diverged"}


@needs_gcc
def test_two_controllers_at_two_rates_equal_the_exact_cascade(ours, fmus, tmp_path):
    inner, stop = 0.01, 2.0
    path = _write(tmp_path, "cascade", f'''
[experiment]
name = "cascade"
stop_time = {stop!r}

[plant]
fmu = "{fmus['motor']}"

[controller]
fmu = "{fmus['pi']}"
sample_period = {inner!r}
sample_period_parameter = "Ts"

[components.outer]
fmu = "{fmus['pi_pos']}"
Ts = {4 * inner!r}
step = {4 * inner!r}

[connections]
"outer.measured" = "plant.angle"
"controller.reference" = "outer.command"
"controller.measured" = "plant.speed"
"plant.voltage" = "controller.command"

[outcome]
tracked = ["plant.angle"]
reference = [1.0]
commands = ["controller.command"]
''')
    sc = scenario.load(str(path))
    system = engines.system_of(sc)
    assert math.isclose(system.period, 4 * inner) and {c.name: c.steps for c in system.components} == {
        "plant": 4, "controller": 4, "outer": 1}
    assert system.exchange_order().index("outer") < system.exchange_order().index("controller")
    res = api.simulate(str(path), fmus=ours, echo=lambda line: None)
    d = res.data
    n = int(round(stop / inner))
    exact = F.motor_loop(inner, n + 1, outer={}, ratio=4)
    assert np.array_equal(d["time"], np.arange(n + 1) * inner)
    for name in ("angle", "speed"):
        scale = max(1.0, float(np.max(np.abs(exact[name]))))
        assert np.max(np.abs(d[name] - exact[name])) <= 1e-8 * scale, name
    assert res.summary["outcome"] == "converged"
    assert abs(d["angle"][-1] - 1.0) < 2e-2            # the angle at its reference (within 2 % by 1.22 s)


def _sensor_scenario(tmp_path: Path, fmus, resolution: float = 0.001) -> Path:
    return _write(tmp_path, "sensor", f'''
[experiment]
name = "quantised-pd"
stop_time = 1.0

[controller]
fmu = "{fmus['pd']}"
sample_period = 0.01
sample_period_parameter = "Ts"

[components.sensor]
fmu = "{fmus['quantiser']}"
resolution_angle = {resolution!r}
resolution_rate = 0.01

[connections]
"sensor.in_q1" = "plant.q1"
"sensor.in_q2" = "plant.q2"
"sensor.in_qd1" = "plant.qd1"
"sensor.in_qd2" = "plant.qd2"
"controller.q1" = "sensor.q1"
"controller.q2" = "sensor.q2"
"controller.qd1" = "sensor.qd1"
"controller.qd2" = "sensor.qd2"
''')


def _q(x, r):
    return np.where(x >= 0, np.floor(x / r + 0.5), -np.floor(-x / r + 0.5)) * r


@needs_gcc
def test_a_sensor_between_the_arm_and_another_controller(ours, fmus, tmp_path):
    res = api.simulate(str(_sensor_scenario(tmp_path, fmus)), fmus=ours, echo=lambda line: None)
    d = res.data
    # column names: the shared ones prefixed by component
    for name in ("plant.q1", "sensor.q1", "sensor.qd2", "tau1", "q1_d", "e1"):
        assert name in d, name
    # the sensor read the plant's outputs at the same instant (Gauss-Seidel: sensor, then controller)
    assert np.array_equal(d["sensor.q1"], _q(d["plant.q1"], 0.001))
    assert np.array_equal(d["sensor.qd2"], _q(d["plant.qd2"], 0.01))
    # the PD's torque is its law of the quantised values (pd_core.h), at the sample instants
    t = d["time"]
    qd1 = 0.0 - 1.0 * np.cos(t)
    vd1 = 1.0 * np.sin(t)
    tau1 = 400.0 * (qd1 - d["sensor.q1"]) + 80.0 * (vd1 - d["sensor.qd1"])
    assert np.max(np.abs(d["tau1"] - tau1)) <= 1e-9 * np.max(np.abs(tau1))
    assert res.summary["outcome"] == "converged"
    comps = res.summary["components"]
    assert set(comps) == {"plant", "controller", "sensor"} and comps["plant"]["foreign"] is False


@needs_gcc
def test_the_sensor_loop_sweeps_over_the_sensors_parameter(ours, fmus, tmp_path):
    """--no-early-stop: each cell is the single run of its values; with early decisions (the default) a
    loop that no model predicts has 10 x its stop time as its budget, and its outcome is that of the
    single run of the budget."""
    grid = ["sensor.resolution_angle=0.0005:0.05:3"]
    tables = {early: list(api.sweep(str(_sensor_scenario(tmp_path, fmus)), grid=grid, fmus=ours, progress=False,
                                    early_stop=early)) for early in (False, True)}
    rows = tables[False]
    assert [r["sensor.resolution_angle"] for r in rows] == pytest.approx([0.0005, 0.02525, 0.05])
    single = api.simulate(str(_sensor_scenario(tmp_path, fmus, 0.05)), fmus=ours, echo=lambda line: None)
    assert rows[-1]["outcome"] == single.summary["outcome"]
    assert rows[-1]["max_abs_e_tail"] == single.summary["max_abs_e_tail"]
    cell = tables[True][-1]
    assert cell["budget"] == pytest.approx(10 * single.summary["stop_time"]) and cell["stop_time"] <= cell["budget"]
    long = api.simulate(str(_sensor_scenario(tmp_path, fmus, 0.05)), overrides={"experiment.stop_time": cell["budget"]},
                        fmus=ours, echo=lambda line: None)
    assert cell["outcome"] == long.summary["outcome"], (cell, long.summary["outcome"])


@needs_gcc
def test_the_sensor_loop_in_libcosim_is_our_jacobi_run(ours, fmus, tmp_path):
    pytest.importorskip("libcosimpy")
    from scara_cosim.interop import libcosim_engine
    if libcosim_engine.available():
        pytest.skip(libcosim_engine.available())
    path = _sensor_scenario(tmp_path, fmus)
    jac = api.simulate(str(path), overrides={"master.algorithm": "jacobi"}, fmus=ours, echo=lambda line: None)
    lib = api.simulate(str(path), engine="libcosim", fmus=ours, echo=lambda line: None)
    for name in ("plant.q1", "plant.q2", "sensor.q1", "tau1", "tau2"):
        scale = max(1.0, float(np.max(np.abs(jac.data[name]))))
        assert np.max(np.abs(lib.data[name] - jac.data[name])) <= 1e-9 * scale, name


def test_several_disturbance_sources_give_the_run_of_one(ours, tmp_path):
    """Two TorqueDisturbance FMUs, one stepping joint 1 and one joint 2, give the plant what one disturbance
    stepping both gives it: the same plant and controller columns, bit for bit."""
    dist = Path(ours) / "TorqueDisturbance.fmu"
    common = '''
[experiment]
name = "two-sources"
stop_time = 2.0
'''
    one = _write(tmp_path, "one", common + '''
[disturbance]
kind = "step"
amplitude1 = 30.0
amplitude2 = -20.0
t_start = 0.5
''')
    two = _write(tmp_path, "two", common + f'''
[disturbance]
kind = "step"
amplitude1 = 30.0
amplitude2 = 0.0
t_start = 0.5

[components.gust]
fmu = "{dist}"
kind = "step"
amplitude1 = 0.0
amplitude2 = -20.0
t_start = 0.5

[connections]
"plant.tau_dist2" = "gust.d2"
''')
    a = api.simulate(str(one), fmus=ours, echo=lambda line: None).data
    b = api.simulate(str(two), fmus=ours, echo=lambda line: None).data
    for name in ("q1", "q2", "qd1", "qd2", "tau1", "tau2", "s1", "s2"):
        assert np.array_equal(a[name], b[name] if name in b else b[f"plant.{name}"]), name
    assert np.max(np.abs(a["q2"])) > 0.0


def test_a_three_component_loop_has_one_schedule(ours, fmus, tmp_path):
    """The sensor loop's schedule: at each sample instant the sensor, then the controller, then the plant."""
    system = engines.system_of(scenario.load(str(_sensor_scenario(tmp_path, fmus))))
    assert system.exchange_order()[:3] == ("sensor", "controller", "plant")
    plan = plan_mod.make(system)
    names = [c.name for c in system.components]
    order = [names[i] for i, _ in plan.points[0].sets]
    assert order == ["sensor", "controller", "plant"]
    assert {names[i] for i in plan.points[0].rereads} == {"sensor", "controller"}
