"""Any SSP package read into a System (interop/ssp_system.py) and run by the master: packages the tests write
(tests/interop/ssp_packages.py) around FMUs that share no code with ours (tests/foreign_fmus.py).

What is asserted, each against a second computation:

* a DC motor under a sampled PI, read from a package with no roles: every sample equals the exact
  zero-order-hold solution of the motor's ODE under the PI law (Jacobi: one sample of delay; Gauss-Seidel
  from system.toml: none), the columns are COMPONENT.OUTPUT, the outcome "completed";
* the same loop written with a nested system, system connectors and a system-level parameter, with a
  parameter mapping, as SSP 2.0, as a package folder and as a bare .ssd: the same rows, bit for bit;
* a LinearTransformation and a unit conversion: the steady state they imply (integral action);
* roles, [connections], sample_period and [outcome] from system.toml: the outcome on the named signal;
* libcosim runs the package to the same samples (1e-9 relative to their range);
* step sizes: osp:StepSizeHint in whole base steps (libcosim's reading), oms:FixedStepMaster, the FMU's
  DefaultExperiment; the summary says which;
* Integer, Boolean and Enumeration connections become links of their kind, a mapping transformation the
  link's table (tests/interop/test_ssp_kinds.py runs such packages, FMI 1.0 and Model Exchange ones);
* what the master cannot run (an FMI 1.0 Model Exchange FMU, an interface the FMU has not, no binary for
  this platform, a mapping table it cannot apply) and what is wrong: one line, exit 2, nothing written, the
  package member named.
"""
from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import foreign_fmus as F
import numpy as np
import pytest
import ssp_packages as P

from scara_cosim import api
from scara_cosim.cli.main import main
from scara_cosim.errors import ScenarioError, UserError
from scara_cosim.interop import ssp_flat, ssp_source, ssp_system

needs_gcc = pytest.mark.skipif(F.gcc() is None, reason="gcc is not installed: the C FMUs cannot be compiled")
T, STOP = 0.01, 1.0
N = int(round(STOP / T))


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    if F.gcc() is None:
        pytest.skip("gcc is not installed: the C FMUs cannot be compiled")
    d = tmp_path_factory.mktemp("sspsys")
    return {"motor": F.py_dc_motor(d / "m"), "pi": F.c_pi_controller(d / "p", feedthrough=False),
            "pi_ft": F.c_pi_controller(d / "pf"), "pi_pos": F.c_pi_controller(d / "pp", role="position")}


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SCARA_COSIM_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


MOTOR = {"component": "motor", "source": "resources/motor.fmu",
         "connectors": [("voltage", "input", "Real", None), ("speed", "output", "Real", None)]}
PI = {"component": "pi", "source": "resources/pi.fmu",
      "connectors": [("measured", "input", "Real", None), ("command", "output", "Real", None)]}


def flat_loop(tr: str = "") -> dict:
    return {"name": "loop", "elements": [MOTOR, PI],
            "connections": [("motor", "speed", "pi", "measured", tr), ("pi", "command", "motor", "voltage", "")]}


def nested_loop() -> dict:
    """The PI inside a system "ctrl" with connectors y (in) and u (out); its set point from a parameter
    connector of the top system, bound there."""
    ctrl = {"name": "ctrl", "connectors": [("y", "input", "Real", None), ("u", "output", "Real", None),
                                           ("r", "input", "Real", None)],
            "elements": [PI],
            "connections": [("", "y", "pi", "measured", ""), ("pi", "command", "", "u", ""),
                            ("", "r", "pi", "reference", "")]}
    return {"name": "top", "connectors": [("setpoint", "parameter", "Real", None)],
            "bindings": [P.binding({"setpoint": 1.0})],
            "elements": [MOTOR, ctrl],
            "connections": [("motor", "speed", "ctrl", "y", ""), ("ctrl", "u", "motor", "voltage", ""),
                            ("", "setpoint", "ctrl", "r", "")]}


def package(tmp_path: Path, fmus, system: dict, name: str = "loop.ssp", pi: str = "pi", extra=None,
            **kw) -> Path:
    files = {"resources/motor.fmu": fmus["motor"], "resources/pi.fmu": fmus[pi], **(extra or {})}
    return P.write(tmp_path / name, P.ssd(system, stop=STOP, base_step=T, **kw), files)


def run(path, folder=None, *sets, **kw):
    return api.simulate(str(path), overrides=list(sets) or None, out=folder, echo=lambda line: None, **kw)


@needs_gcc
def test_a_package_of_another_field_runs_with_no_roles_as_its_exact_sampled_solution(fmus, tmp_path):
    res = run(package(tmp_path, fmus, flat_loop()), tmp_path / "out")
    d = res.data
    exact = F.motor_loop(T, N + 1, delay=1)      # Jacobi: the PI's command of y(t_k) acts from t_(k+1)
    assert np.array_equal(d["time"], np.arange(N + 1) * T)
    assert [k for k in d if k != "time"] == ["motor.current", "motor.speed", "motor.angle", "pi.command"]
    for name in ("current", "speed", "angle"):
        scale = max(1.0, float(np.max(np.abs(exact[name]))))
        assert np.max(np.abs(d[f"motor.{name}"] - exact[name])) <= 1e-8 * scale, name
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert (s["outcome"], s["algorithm"], s["stop_reason"]) == ("completed", "jacobi", "completed")
    assert s["package"]["steps"] == {"motor": {"step": T, "source": "osp:FixedStepAlgorithm baseStepSize"},
                                     "pi": {"step": T, "source": "osp:FixedStepAlgorithm baseStepSize"}}
    assert s["connections"] == {"pi.measured": "motor.speed", "motor.voltage": "pi.command"}
    # scenario.toml runs it again, to the same rows
    again = run(tmp_path / "out" / "scenario.toml")
    assert all(np.array_equal(again.data[k], d[k]) for k in d)


@needs_gcc
def test_gauss_seidel_from_system_toml_passes_the_command_at_once(fmus, tmp_path):
    path = package(tmp_path, fmus, flat_loop(), pi="pi_ft")
    (tmp_path / "loop.toml").write_text('algorithm = "gauss-seidel"\n', encoding="utf-8")
    d = run(path).data
    exact = F.motor_loop(T, N + 1)               # the PI first, its command of y(t_k) over [t_k, t_k+1)
    assert np.max(np.abs(d["motor.speed"] - exact["speed"])) <= 1e-8 * max(1.0, np.max(np.abs(exact["speed"])))


@needs_gcc
def test_three_components_at_two_rates_equal_the_exact_cascade(fmus, tmp_path):
    """A position PI (every 4th step: its osp:StepSizeHint, its Ts bound in the package) over the speed PI
    over the motor: three components that take inputs; Gauss-Seidel (system.toml) in the data's order
    gives the exact sampled cascade."""
    outer = {"component": "outer", "source": "resources/pos.fmu", "hint": 4 * T,
             "bindings": [P.binding({"Ts": 4 * T})],
             "connectors": [("measured", "input", "Real", None), ("command", "output", "Real", None)]}
    inner = dict(PI, connectors=PI["connectors"] + [("reference", "input", "Real", None)])
    system = {"name": "cascade", "elements": [MOTOR, inner, outer],
              "connections": [("motor", "speed", "pi", "measured", ""), ("pi", "command", "motor", "voltage", ""),
                              ("motor", "angle", "outer", "measured", ""),
                              ("outer", "command", "pi", "reference", "")]}
    motor = dict(MOTOR, connectors=MOTOR["connectors"] + [("angle", "output", "Real", None)])
    system["elements"][0] = motor
    path = P.write(tmp_path / "cascade.ssp", P.ssd(system, stop=2.0, base_step=T),
                   {"resources/motor.fmu": fmus["motor"], "resources/pi.fmu": fmus["pi_ft"],
                    "resources/pos.fmu": fmus["pi_pos"]})
    (tmp_path / "cascade.toml").write_text('algorithm = "gauss-seidel"\n', encoding="utf-8")
    s = ssp_system.load(path)
    assert {c.name: c.steps for c in s.components} == {"motor": 4, "pi": 4, "outer": 1} and s.period == 4 * T
    d = run(path).data
    n = int(round(2.0 / T))
    exact = F.motor_loop(T, n + 1, outer={}, ratio=4)
    for name in ("angle", "speed"):
        scale = max(1.0, float(np.max(np.abs(exact[name]))))
        assert np.max(np.abs(d[f"motor.{name}"] - exact[name])) <= 1e-8 * scale, name


@needs_gcc
def test_nested_systems_connectors_and_a_system_parameter_flatten_to_the_same_run(fmus, tmp_path):
    flat = run(package(tmp_path, fmus, flat_loop(), "flat.ssp")).data
    nested = run(package(tmp_path, fmus, nested_loop(), "nested.ssp"), tmp_path / "n").data
    assert list(nested) == ["time", "motor.current", "motor.speed", "motor.angle", "ctrl.pi.command"]
    for a, b in zip(("motor.speed", "pi.command"), ("motor.speed", "ctrl.pi.command")):
        assert np.array_equal(flat[a], nested[b]), a
    s = json.loads((tmp_path / "n" / "summary.json").read_text())
    assert s["connections"] == {"ctrl.pi.measured": "motor.speed", "motor.voltage": "ctrl.pi.command"}
    system = ssp_system.load(tmp_path / "nested.ssp")
    assert system.component("ctrl.pi").values["reference"] == 1.0       # the system parameter, as a start value


@needs_gcc
def test_ssp_2_0_a_package_folder_and_a_bare_ssd_run_the_same(fmus, tmp_path):
    one = run(package(tmp_path, fmus, nested_loop(), "one.ssp")).data
    two = run(package(tmp_path, fmus, nested_loop(), "two.ssp", version="2.0")).data
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(tmp_path / "one.ssp") as z:
        z.extractall(folder)
    three = run(folder).data
    shutil.copy(folder / "SystemStructure.ssd", folder / "other.ssd")
    four = run(folder / "other.ssd").data
    for other in (two, three, four):
        assert list(other) == list(one) and all(np.array_equal(other[k], one[k]) for k in one)
    assert ssp_system.load(tmp_path / "two.ssp").source.version == "2.0"


@needs_gcc
def test_a_parameter_mapping_sets_the_mapped_value_through_its_transformation(fmus, tmp_path):
    """kp = 2 * 25 + 50 = 100 (the PI's default) through the mapping, ki from the .ssv by its own name: the run
    equals the defaults' run; a kp mapped to 50 gives another loop, that of kp = 50 set directly."""
    ssv = P.parameter_set({"gain": 25.0, "ki": 200.0}, root=True)
    ssm = P.mapping_file([("gain", "kp", '<ssc:LinearTransformation factor="2" offset="50"/>')])
    pi = dict(PI, bindings=[P.binding(source="resources/pi.ssv", mapping="resources/pi.ssm")])
    system = dict(flat_loop(), elements=[MOTOR, pi])
    mapped = package(tmp_path, fmus, system, "mapped.ssp",
                     extra={"resources/pi.ssv": ssv, "resources/pi.ssm": ssm})
    assert ssp_system.load(mapped).component("pi").values == {"kp": 100.0, "ki": 200.0}
    plain = run(package(tmp_path, fmus, flat_loop(), "plain.ssp")).data
    assert np.array_equal(run(mapped).data["motor.speed"], plain["motor.speed"])
    inline = dict(PI, bindings=[P.binding({"g": 12.5}, mapping='<ssm:MappingEntry source="g" target="kp">'
                                          '<ssc:LinearTransformation factor="4"/></ssm:MappingEntry>')])
    half = package(tmp_path, fmus, dict(flat_loop(), elements=[MOTOR, inline]), "half.ssp")
    direct = run(package(tmp_path, fmus, flat_loop(), "direct.ssp"), None, "pi.kp=50.0").data
    assert np.array_equal(run(half).data["motor.speed"], direct["motor.speed"])
    assert not np.array_equal(direct["motor.speed"], plain["motor.speed"])


@needs_gcc
def test_a_linear_transformation_and_a_unit_conversion_shift_the_steady_state(fmus, tmp_path):
    """The PI drives what it measures to its set point 1 rad/s: measured = speed + 0.5 settles the speed at
    0.5 rad/s; a measured connector in rpm (declared by the package) reads 60 / (2 pi) x the speed: the speed
    settles at 1 rpm = 2 pi / 60 rad/s."""
    shifted = run(package(tmp_path, fmus, flat_loop('<ssc:LinearTransformation factor="1.0" offset="0.5"/>'),
                          "shift.ssp"), None, "experiment.stop_time=8").data
    assert abs(shifted["motor.speed"][-1] - 0.5) < 1e-4
    rpm = P.unit("rpm", factor=2 * np.pi / 60, rad=1, s=-1) + P.unit("rad/s", rad=1, s=-1)
    motor = dict(MOTOR, connectors=[("voltage", "input", "Real", None), ("speed", "output", "Real", "rad/s")])
    pi = dict(PI, connectors=[("measured", "input", "Real", "rpm"), ("command", "output", "Real", None)])
    path = package(tmp_path, fmus, dict(flat_loop(), elements=[motor, pi]), "rpm.ssp", units=rpm)
    link = next(k for k in ssp_system.load(path).links if k.dst == "pi")
    assert link.factor == pytest.approx(60 / (2 * np.pi), rel=1e-15) and link.offset == 0.0
    # gains divided by the conversion factor: the loop of the defaults, settled where measured = 1 rpm
    d = run(path, None, "experiment.stop_time=8", f"pi.kp={100 * 2 * np.pi / 60!r}",
            f"pi.ki={200 * 2 * np.pi / 60!r}").data
    assert abs(d["motor.speed"][-1] - 2 * np.pi / 60) < 1e-4


@needs_gcc
def test_unconnected_inputs_keep_their_start_values_and_are_named_in_a_note(fmus, tmp_path):
    lines = []
    api.simulate(str(package(tmp_path, fmus, flat_loop())), echo=lines.append)
    assert "note: inputs nothing drives keep their start values: motor.load_torque, pi.reference" in lines
    system = ssp_system.load(tmp_path / "loop.ssp")
    assert "reference" not in system.component("pi").values       # the FMU's own start (its set point 1) stays


@needs_gcc
def test_roles_connections_sample_period_and_outcome_from_system_toml(fmus, tmp_path):
    """The package leaves the loop open (only the command is connected): system.toml closes it, names the
    controller, its sample period and the outcome; the speed tracks its set point (converged)."""
    open_loop = dict(flat_loop(), connections=[("pi", "command", "motor", "voltage", "")])
    path = P.write(tmp_path / "open.ssp", P.ssd(open_loop, stop=4.0),
                   {"resources/motor.fmu": fmus["motor"], "resources/pi.fmu": fmus["pi"]})
    (tmp_path / "open.toml").write_text(
        'sample_period = 0.01\n[roles]\ncontroller = "pi"\nplant = "motor"\n[steps]\nmotor = 0.005\n'
        '[connections]\n"pi.measured" = "motor.speed"\n'
        '[outcome]\ntracked = ["motor.speed"]\nreference = [1.0]\ncommands = ["pi.command"]\n', encoding="utf-8")
    res = run(path, tmp_path / "o")
    s = res.summary
    assert s["outcome"] == "converged" and s["sample_period"] == 0.01
    assert s["package"]["steps"]["pi"] == {"step": 0.01, "source": "sample_period"}
    assert s["package"]["steps"]["motor"]["source"] == "steps in open.toml"
    assert np.all(res.data["motor.speed_ref"] == 1.0)
    assert np.array_equal(res.data["motor.speed_error"], res.data["motor.speed"] - 1.0)
    assert res.data["time"][1] == 0.005


@needs_gcc
def test_libcosim_runs_the_package_to_the_same_samples(fmus, tmp_path, need_libcosim):
    """(libcosim reads no nested system: "No such node (<xmlattr>.source)"; the flat package then.)"""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    path = package(tmp_path, fmus, flat_loop())
    ours = run(path).data
    try:
        ex = CosimExecution.from_ssp_file(str(path))
    except AssertionError:
        from libcosimpy._internal import get_last_error_message
        raise AssertionError(get_last_error_message()) from None
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    motor = index["motor"]
    vr = {v.name.decode(): v.reference for v in ex.slave_variables(motor)}["speed"]
    got = []
    for _ in range(N):
        ex.step()
        got.append(obs.last_real_values(motor, [vr])[0])
    a, b = ours["motor.speed"][1:], np.array(got)
    assert np.max(np.abs(a - b)) <= 1e-9 * np.ptp(b)


@needs_gcc
def test_engine_libcosim_runs_the_package_as_libcosim_reads_it(fmus, tmp_path, need_libcosim, capsys):
    """--engine libcosim: libcosim reads the package itself, into the same result folder (the same columns
    and rows); a --set value reaches it as an initial value; a nested package is refused in one line."""
    path = package(tmp_path, fmus, flat_loop())
    ours = run(path, None, "pi.kp=50.0").data
    theirs = run(path, tmp_path / "lc", "pi.kp=50.0", engine="libcosim").data
    assert list(theirs) == list(ours) and np.array_equal(theirs["time"], ours["time"])
    for k in ours:
        assert np.max(np.abs(theirs[k] - ours[k])) <= 1e-9 * max(np.ptp(ours[k]), 1e-300), k
    assert json.loads((tmp_path / "lc" / "summary.json").read_text())["engine"]["wiring"] == "package"
    nested = package(tmp_path, fmus, nested_loop(), "nested.ssp")
    assert main(["run", str(nested), "--engine", "libcosim", "--out", str(tmp_path / "n"), "--quiet"]) == 2
    assert capsys.readouterr().err.strip() == (f"scara-cosim run: error: {nested}: libcosim 0.11 reads no nested "
                                               f"system (its components need a source): run it with --engine fmpy")
    assert not (tmp_path / "n").exists()


def test_steps_from_the_annotations_and_the_fmus_default_experiment(tmp_path):
    a = P.paper_fmu(tmp_path / "a.fmu", "A", [("y", "output", "Real", 0.0), ("u", "input", "Real", 0.0)], step=0.004)
    b = P.paper_fmu(tmp_path / "b.fmu", "B", [("y", "output", "Real", 0.0), ("u", "input", "Real", 0.0)], step=0.002)
    comps = [{"component": "a", "source": "a.fmu", "hint": 0.0035}, {"component": "b", "source": "b.fmu"}]
    sys_ = {"name": "s", "elements": comps, "connections": [("a", "y", "b", "u", ""), ("b", "y", "a", "u", "")]}
    # with a base step: a's hint in whole base steps (floor(3.5) = 3 x 1 ms, as libcosim), b the base step
    with_base = ssp_system.load(P.write(tmp_path / "x.ssp", P.ssd(sys_, stop=0.012, base_step=0.001),
                                        {"a.fmu": a, "b.fmu": b}))
    assert with_base.source.steps == {"a": (0.003, "osp:StepSizeHint (whole base steps)"),
                                      "b": (0.001, "osp:FixedStepAlgorithm baseStepSize")}
    assert (with_base.period, [c.steps for c in with_base.components]) == (0.003, [1, 3])
    # without: a's hint as it is, b its FMU's DefaultExperiment stepSize; the period their common multiple
    plain = ssp_system.load(P.write(tmp_path / "y.ssp", P.ssd(sys_, stop=0.028), {"a.fmu": a, "b.fmu": b}))
    assert plain.source.steps == {"a": (0.0035, "osp:StepSizeHint"), "b": (0.002, "DefaultExperiment stepSize "
                                                                                  "of b.fmu")}
    assert plain.period == pytest.approx(0.014) and [c.steps for c in plain.components] == [4, 7]
    oms = dict(sys_, elements=[{"component": "a", "source": "a.fmu"}, {"component": "b", "source": "b.fmu"}],
               annotations='<ssd:Annotations><ssc:Annotation type="org.openmodelica"><oms:Annotations '
                           'xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd">'
                           '<oms:SimulationInformation><oms:FixedStepMaster description="oms-ma" stepSize="0.005"/>'
                           '</oms:SimulationInformation></oms:Annotations></ssc:Annotation></ssd:Annotations>')
    om = ssp_system.load(P.write(tmp_path / "z.ssp", P.ssd(oms, stop=0.01), {"a.fmu": a, "b.fmu": b}))
    assert om.source.steps["a"] == (0.005, "oms:FixedStepMaster stepSize")
    # no step anywhere: the message names what to give
    c = P.paper_fmu(tmp_path / "c.fmu", "C", [("y", "output", "Real", 0.0)], step=None)
    bare = P.write(tmp_path / "w.ssp", P.ssd({"name": "s", "elements": [{"component": "c", "source": "c.fmu"}]},
                                             stop=0.1), {"c.fmu": c})
    with pytest.raises(UserError) as err:
        ssp_system.load(bare)
    assert str(err.value) == (f"{bare}: no step size for component c: the package has no osp:StepSizeHint or "
                              f"FixedStepAlgorithm baseStepSize and its FMU c.fmu no DefaultExperiment stepSize: "
                              f"give steps.c = T in system.toml (or --set steps.c=T), or a base step for every "
                              f"component: step_size = T (--set experiment.step_size=T)")
    assert ssp_system.load(bare, ["steps.c=0.02"]).source.steps["c"] == (0.02, "--set")
    given = ssp_system.load(bare, ["experiment.step_size=0.025"]).source      # the base step, as libcosim's
    assert given.steps["c"] == (0.025, "--set experiment.step_size") and given.libcosim_step() == 25_000_000


def _typed_package(tmp_path: Path, kind: str, tr: str = "") -> Path:
    enum = {"Mode": [("off", 0), ("on", 1), ("boost", 2)]}
    src_var = ("m", "output", "Enumeration", 1, "Mode") if kind == "Enumeration" else ("m", "output", kind, None)
    a = P.paper_fmu(tmp_path / "a.fmu", "A", [src_var, ("y", "output", "Real", 0.0)], enumerations=enum)
    dst = "Integer" if kind == "Enumeration" else kind
    b = P.paper_fmu(tmp_path / "b.fmu", "B", [("m_in", "input", dst, None), ("y", "output", "Real", 0.0)])
    s = {"name": "s", "elements": [{"component": "a", "source": "a.fmu"}, {"component": "b", "source": "b.fmu"}],
         "connections": [("a", "m", "b", "m_in", tr)]}
    return P.write(tmp_path / f"{kind}.ssp", P.ssd(s, stop=0.1, base_step=0.01), {"a.fmu": a, "b.fmu": b})


@pytest.mark.parametrize("kind", ["Integer", "Boolean", "Enumeration"])
def test_other_typed_connections_become_links_of_their_kind(kind, tmp_path):
    path = _typed_package(tmp_path, kind)
    with ssp_source.Source(path) as src:
        hop = ssp_flat.read(src).hops[0]
    assert (hop.src, hop.dst) == (("a", "m"), ("b", "m_in"))
    link = ssp_system.load(path).links[0]
    assert (link.src, link.src_var, link.dst, link.dst_var, link.identity) == ("a", "m", "b", "m_in", True)


ENUM_MAP = ('<ssc:EnumerationMappingTransformation><ssc:MapEntry source="on" target="off"/>'
            '<ssc:MapEntry source="off" target="{target}"/></ssc:EnumerationMappingTransformation>')


def _mapped_package(tmp_path: Path, tr: str, kind: str = "Enumeration") -> Path:
    enum = {"Mode": [("off", 0), ("on", 1)]}
    declared = ("Mode",) if kind == "Enumeration" else ()
    a = P.paper_fmu(tmp_path / "a.fmu", "A", [("m", "output", kind, 1, *declared)], enumerations=enum)
    b = P.paper_fmu(tmp_path / "b.fmu", "B", [("m_in", "input", kind, 0, *declared)], enumerations=enum)
    s = {"name": "s", "elements": [{"component": "a", "source": "a.fmu"}, {"component": "b", "source": "b.fmu"}],
         "connections": [("a", "m", "b", "m_in", tr)]}
    return P.write(tmp_path / "map.ssp", P.ssd(s, stop=0.1, base_step=0.01), {"a.fmu": a, "b.fmu": b})


def test_a_mapping_transformation_is_the_links_table(tmp_path):
    path = _mapped_package(tmp_path, ENUM_MAP.format(target="on"))
    with ssp_source.Source(path) as src:
        assert ssp_flat.read(src).hops[0].table == ((1, 0), (0, 1))
    link = ssp_system.load(path).links[0]
    assert link.table == ((1, 0), (0, 1)) and not link.identity
    assert [link.mapped(x) for x in (0, 1, 2)] == [1, 0, 2]          # a value the table does not list: as it is


@pytest.mark.parametrize("tr, kind, message", [
    (ENUM_MAP.format(target="boost"), "Enumeration",
     "the mapping transformation into b.m_in (from a.m): the target value 'boost' is no item of its enumeration "
     "(off, on) (the connection joins Enumeration to Enumeration)"),
    ('<ssc:IntegerMappingTransformation><ssc:MapEntry source="1" target="2"/></ssc:IntegerMappingTransformation>',
     "Real", "the mapping transformation into b.m_in (from a.m): a mapping table maps Integer, Enumeration or "
             "Boolean values, not Real ones"),
])
def test_a_mapping_table_the_master_cannot_apply_is_one_line(tr, kind, message, tmp_path, capsys, cache):
    path = _mapped_package(tmp_path, tr, kind)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert capsys.readouterr().err.strip() == f"scara-cosim run: error: {path}: {message}"
    assert not (tmp_path / "out").exists() and not any(ssp_source.cache_root().glob("*"))


def _one(tmp_path: Path, fmu: Path, name: str = "p.ssp", **comp) -> Path:
    s = {"name": "s", "elements": [{"component": "c", "source": "resources/c.fmu", **comp}]}
    return P.write(tmp_path / name, P.ssd(s, stop=0.1, base_step=0.01), {"resources/c.fmu": fmu})


@pytest.mark.parametrize("case, message", [
    ("fmi1-me", r"component c \(resources/c.fmu\) is an FMI 1.0 Model Exchange FMU: the master integrates FMI 2.0 "
                r"and 3.0 Model Exchange FMUs \(export it from its tool as an FMI 2.0 FMU, or as a Co-Simulation "
                r"FMU\)$"),
    ("cs-asked", r"component c \(resources/c.fmu\) asks for Co-Simulation, which its FMU does not have \(give "
                 r'implementation="ModelExchange" or "any" in the .ssd\)$'),
    ("windows", r"component c \(resources/c.fmu\) has no binary for this platform \(binaries/linux64/C.so; it has "
                r"win64\): only its tool can build one, ask for the FMU with a linux64 binary$"),
])
def test_what_the_master_cannot_run_is_one_line_naming_the_member(case, message, tmp_path, capsys, cache):
    fmu = P.paper_fmu(tmp_path / "c.fmu", "C", [("y", "output", "Real", 0.0)],
                      fmi_version="1.0" if case == "fmi1-me" else "2.0", cs=case == "windows", me=case != "windows",
                      binary="win64" if case == "windows" else "linux64")
    path = _one(tmp_path, fmu, implementation="CoSimulation" if case == "cs-asked" else None)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(cache) not in err[0]
    assert err[0].startswith(f"scara-cosim run: error: {path}: ")
    import re
    assert re.search(message, err[0]), err[0]
    assert not (tmp_path / "out").exists() and not any(ssp_source.cache_root().glob("*"))


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace('version="1.0">', 'version="3.0">', 1), r"SystemStructure.ssd: SSP version '3.0' \(readable"),
    (lambda s: s.replace("<ssd:Elements>", "<ssd:Elements><ssd:SignalDictionaryReference name=\"d\" "
                         "dictionary=\"x\"/>", 1), r"signal dictionar"),
    (lambda s: s.replace('source="resources/c.fmu"', 'source="../c.fmu"'), r"'\.\.', which could point outside"),
])
def test_a_bad_package_is_one_line(edit, message, tmp_path):
    fmu = P.paper_fmu(tmp_path / "c.fmu", "C", [("y", "output", "Real", 0.0)])
    path = _one(tmp_path, fmu)
    with zipfile.ZipFile(path) as z:
        text = z.read("SystemStructure.ssd").decode()
    P.write(path, edit(text), {"resources/c.fmu": fmu})
    with pytest.raises(UserError, match=message):
        ssp_system.load(path)


def test_a_system_level_binding_names_the_system_and_its_connectors(tmp_path):
    """A system-level name that matches nothing of the system is said (a shared parameter set may hold more
    than the system has: OMSimulator's embrace package), naming the system, its connectors and elements."""
    fmu = P.paper_fmu(tmp_path / "c.fmu", "C", [("y", "output", "Real", 0.0), ("k", "parameter", "Real", 1.0)])
    s = {"name": "s", "connectors": [("gain", "parameter", "Real", None)],
         "bindings": [P.binding({"gian": 2.0, "c.k": 3.0})],
         "elements": [{"component": "c", "source": "c.fmu"}]}
    path = P.write(tmp_path / "b.ssp", P.ssd(s, stop=0.1, base_step=0.01), {"c.fmu": fmu})
    system = ssp_system.load(path)
    assert system.warnings == [f"{path}: SystemStructure.ssd: 1 parameter(s) bound on the top system name neither "
                               f"one of its connectors (gain) nor ELEMENT.NAME of one of its elements (c), not "
                               f"applied: 'gian'"]
    assert system.component("c").values == {"k": 3.0}
    bad = dict(s, bindings=[P.binding({"c.kk": 3.0})])
    with pytest.raises(UserError) as err:
        ssp_system.load(P.write(tmp_path / "g.ssp", P.ssd(bad, stop=0.1, base_step=0.01), {"c.fmu": fmu}))
    assert str(err.value).endswith("SystemStructure.ssd: parameter binding 'c.kk': component c's FMU C has no "
                                   "variable 'kk'")


def test_the_cache_is_bounded_and_cleaned(tmp_path, cache, capsys):
    fmu = P.paper_fmu(tmp_path / "c.fmu", "C", [("y", "output", "Real", 0.0)])
    paths = [_one(tmp_path, fmu, f"p{i}.ssp", hint=h) for i, h in enumerate((0.01, 0.02, 0.05))]
    for p in paths:
        ssp_system.load(p)
    entries = ssp_source.entries()
    assert len(entries) == 3 and all((e / "resources/c.fmu").is_file() for e, _, _ in entries)
    old = entries[0][0]
    import os
    import time
    os.utime(old, (time.time() - 40 * 86400,) * 2)                     # unused for 40 days
    assert ssp_source.prune() == [old]
    size = entries[1][2]
    assert len(ssp_source.prune(max_bytes=size)) == 1                  # the least recently used goes
    assert main(["cache", "clean"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("removed 1 extracted package") and not any(ssp_source.cache_root().glob("*"))


@needs_gcc
def test_a_sweep_of_the_packages_sample_period_maps_the_analytic_stability_limit(fmus, tmp_path, capsys):
    """The speed loop under the one-sample-delay PI (Jacobi, the delayed build): its critical sample period is
    where the spectral radius of its exact sampled loop (foreign_fmus.loop_matrix, delay 1) crosses 1; the
    map over controller.Ts, each cell judged on motor.speed, converges below it and diverges above it."""
    critical = F.critical_sample_period(lambda T: F.spectral_radius(F.loop_matrix(T, delay=1)))
    path = P.write(tmp_path / "motor.ssp", P.ssd(flat_loop()), {"resources/motor.fmu": fmus["motor"],
                                                                 "resources/pi.fmu": fmus["pi"]})
    (tmp_path / "motor.toml").write_text(
        'stop_time = 6.0\nsample_period_parameter = "Ts"\n[roles]\ncontroller = "pi"\n[steps]\nmotor = 0.002\n'
        '[outcome]\ntracked = ["motor.speed"]\nreference = [1.0]\ncommands = ["pi.command"]\nbound = 100.0\n'
        '[values]\n"pi.command_min" = -1e12\n"pi.command_max" = 1e12\n', encoding="utf-8")
    assert 0.03 < critical < 0.05
    grid = "controller.Ts=0.02:0.06:5"
    assert main(["sweep", str(path), "--grid", grid, "--out", str(tmp_path / "map"), "--quiet"]) == 0
    assert "5 cells:" in capsys.readouterr().out
    import csv
    rows = list(csv.DictReader(open(tmp_path / "map" / "sweep.csv")))
    outcomes = {float(r["controller.Ts"]): r["outcome"] for r in rows}
    assert all(o == "converged" for ts, o in outcomes.items() if ts < 0.9 * critical), outcomes
    assert all(o == "diverged" for ts, o in outcomes.items() if ts > 1.1 * critical), outcomes
    assert (tmp_path / "map" / "map.png").is_file()
    # each cell's step followed the swept period
    s = ssp_system.load(path, ["controller.Ts=0.05"], whole_stop=True)
    assert s.source.steps["pi"] == (0.05, "controller parameter Ts") and s.stop_time == pytest.approx(6.0)


def test_a_system_file_with_more_than_roles_reads_even_a_package_of_our_models_as_a_system(tmp_path):
    """The dead end of the roles file (it took [roles] only): beside a package holding one of our models,
    a system.toml with [connections] (or any other key) reads the package as any package."""
    fmu = P.paper_fmu(tmp_path / "p.fmu", "ScaraPlant", [("q1", "output", "Real", 0.0), ("u", "input", "Real", 0.0)])
    other = P.paper_fmu(tmp_path / "c.fmu", "C", [("y", "output", "Real", 0.0), ("x", "input", "Real", 0.0)])
    s = {"name": "s", "elements": [{"component": "arm", "source": "p.fmu"}, {"component": "c", "source": "c.fmu"}]}
    path = P.write(tmp_path / "ours.ssp", P.ssd(s, stop=0.1, base_step=0.01), {"p.fmu": fmu, "c.fmu": other})
    (tmp_path / "ours.toml").write_text('[roles]\ncontroller = "c"\n[connections]\n"c.x" = "arm.q1"\n'
                                        '"arm.u" = "c.y"\n', encoding="utf-8")
    system = api.load_package(str(path))
    with pytest.raises(ScenarioError, match="an SSP package of another tool is a system, not a scenario"):
        api.load_scenario(str(path))
    assert [(k.src, k.src_var, k.dst, k.dst_var) for k in system.links] == [("arm", "q1", "c", "x"),
                                                                           ("c", "y", "arm", "u")]
    assert system.component("c").role == "controller"
