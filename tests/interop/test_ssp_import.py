"""An SSP 1.0 package read into a SystemDescription (interop/ssp_import.py), and every bad package refused.

Our export-ssp package of every shipped scenario reads back to the scenario's own values (types
kept: a Boolean stays a bool, an Integer an int), its roles and step sizes; a hand-written SSD (units
that convert, a .ssv file, a system-level binding with a prefix, a LinearTransformation, a roles TOML)
reads to what it declares; each bad package is one line, and nothing is written.
"""
from __future__ import annotations

import math
import zipfile
from pathlib import Path
from typing import Callable, Dict, Optional

import pytest

from interop_helpers import system
from scara_cosim.errors import UserError
from scara_cosim.fmutools.fmu_files import default_paths
from scara_cosim.interop import ssp, ssp_import, ssp_roles
from scara_cosim.interop.ssp_archive import SSD_NAME
from scara_cosim.system import scenario


def _package(fmu_dir: Path, out: Path, name=None, sets=()) -> Path:
    return ssp.export(system(scenario.load(name, list(sets)), fmu_dir), out)


@pytest.fixture(scope="module")
def ours(fmu_dir, tmp_path_factory) -> Path:
    """Our package of thesis-fig13 (two components, six connections)."""
    return _package(fmu_dir, tmp_path_factory.mktemp("ours") / "fig13.ssp", "thesis-fig13")


# -- our own packages ------------------------------------------------------------------

@pytest.mark.parametrize("name", scenario.available())
def test_our_package_of_each_shipped_scenario_reads_back_to_its_values(name, fmu_dir, tmp_path):
    sc = scenario.load(name)
    path = _package(fmu_dir, tmp_path / f"{name}.ssp", name)
    d = ssp_import.read(path, tmp_path / "work")
    s = system(sc)
    comps = tuple(c.name for c in s.components)
    assert comps == (("plant", "controller") + (("disturbance",) if sc.disturbance is not None else ()))
    assert tuple(d.components) == comps and d.name == sc.name and d.system == "scara"
    values = {ssp.PLANT: sc.plant, ssp.CONTROLLER: sc.controller, ssp.DISTURBANCE: sc.disturbance}
    for comp in comps:
        got = d.parameters(comp)
        assert got == values[comp]
        assert [type(v) for v in got.values()] == [type(values[comp][k]) for k in got]     # bool, int, float kept
        c = d.components[comp]
        assert c.fmi_version == "2.0" and c.model_name == ssp.MODELS[comp] and c.source == ssp.SOURCES[comp]
        assert c.fmu == tmp_path / "work" / ssp.SOURCES[comp]
        assert c.fmu.read_bytes() == default_paths(fmu_dir)[ssp.MODELS[comp]].read_bytes()
    assert [(c.start[0], c.start[1], c.end[0], c.end[1]) for c in d.connections] == list(ssp.connections(s))
    assert all(c.identity for c in d.connections)
    r = d.roles
    assert (r.controller, r.plant, r.disturbances) == ("controller", "plant", comps[2:])
    assert r.sample_period == sc.Ts and r.plant_substeps == ssp.fixed_substeps(s) == sc.experiment["plant_substeps"]
    assert r.plant_step == sc.Ts / r.plant_substeps and r.source == "package"
    assert d.start_time == 0.0 and d.stop_time == round(sc.experiment["stop_time"] / sc.Ts) * sc.Ts
    assert d.units["N.m"].exponents == (1, 2, -2, 0, 0, 0, 0, 0)


def test_steps_are_read_back_as_the_decimals_libcosim_reads(fmu_dir, tmp_path):
    """export-ssp writes Ts / m a few ulps above the decimal when it is whole nanoseconds (libcosim
    truncates): read back as the decimal; otherwise as written; a fractional delay's finer grid too."""
    sets = ["controller.Ts=0.0157", "experiment.stop_time=1.57"]
    d = ssp_import.read(_package(fmu_dir, tmp_path / "two.ssp", None, sets + ["experiment.plant_substeps=2"]))
    hint = d.components["plant"].step_size_hint
    assert hint == ssp.osp_seconds(7850000) and hint != 0.00785
    assert (d.roles.sample_period, d.roles.plant_step, d.roles.plant_substeps) == (0.0157, 0.00785, 2)
    d = ssp_import.read(_package(fmu_dir, tmp_path / "three.ssp", None, sets + ["experiment.plant_substeps=3"]))
    assert (d.roles.sample_period, d.roles.plant_step, d.roles.plant_substeps) == (0.0157, 0.0157 / 3, 3)
    assert d.components["plant"].fmu is None
    frac = ssp_import.read(_package(fmu_dir, tmp_path / "frac.ssp", None,
                                    ["controller.delay_fraction=0.3", "controller.law=2"]))
    assert frac.roles.sample_period == 0.01 and frac.roles.plant_substeps == 10     # Ts from the Ts binding


def test_nothing_is_written_without_work(ours, tmp_path):
    before = sorted(p.name for p in ours.parent.iterdir())
    ssp_import.read(ours)
    assert sorted(p.name for p in ours.parent.iterdir()) == before


# -- a package written by hand -----------------------------------------------------------

HAND = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="by-hand"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">
  <ssd:System name="loop">
    <ssd:ParameterBindings>
      <ssd:ParameterBinding prefix="arm.">
        <ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="system">
            <ssv:Parameters>
              <ssv:Parameter name="b1"><ssv:Real value="0.3"/></ssv:Parameter>
            </ssv:Parameters>
          </ssv:ParameterSet>
        </ssd:ParameterValues>
      </ssd:ParameterBinding>
    </ssd:ParameterBindings>
    <ssd:Elements>
      <ssd:Component name="arm" source="fmus/arm.fmu">
        <ssd:Connectors>
          <ssd:Connector name="q1" kind="output"><ssc:Real unit="rad"/></ssd:Connector>
          <ssd:Connector name="q2" kind="output"/>
          <ssd:Connector name="qd1" kind="output"/>
          <ssd:Connector name="qd2" kind="output"/>
          <ssd:Connector name="tau1" kind="input"/>
          <ssd:Connector name="tau2" kind="input"/>
          <ssd:Connector name="tau_dist1" kind="input"/>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="arm">
                <ssv:Parameters>
                  <ssv:Parameter name="M2"><ssv:Real value="0.7" unit="kg"/></ssv:Parameter>
                  <ssv:Parameter name="integrator"><ssv:Integer value="1"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
        <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">
          <osp:StepSizeHint value="0.005"/></ssc:Annotation></ssd:Annotations>
      </ssd:Component>
      <ssd:Component name="ctrl" type="application/x-fmu-sharedlibrary" source="./fmus/ctrl.fmu">
        <ssd:Connectors>
          <ssd:Connector name="q1" kind="input"><ssc:Real unit="deg"/></ssd:Connector>
          <ssd:Connector name="q2" kind="input"/>
          <ssd:Connector name="qd1" kind="input"/>
          <ssd:Connector name="qd2" kind="input"/>
          <ssd:Connector name="tau1" kind="output"/>
          <ssd:Connector name="tau2" kind="output"/>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="params/ctrl.ssv"/>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="gust" source="fmus/gust.fmu">
        <ssd:Connectors><ssd:Connector name="d1" kind="output"/></ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="arm" startConnector="q1" endElement="ctrl" endConnector="q1"/>
      <ssd:Connection startElement="ctrl" startConnector="q2" endElement="arm" endConnector="q2"/>
      <ssd:Connection startElement="arm" startConnector="qd1" endElement="ctrl" endConnector="qd1"/>
      <ssd:Connection startElement="arm" startConnector="qd2" endElement="ctrl" endConnector="qd2"/>
      <ssd:Connection startElement="ctrl" startConnector="tau1" endElement="arm" endConnector="tau1">
        <ssc:LinearTransformation factor="2.0" offset="0.5"/>
      </ssd:Connection>
      <ssd:Connection startElement="ctrl" startConnector="tau2" endElement="arm" endConnector="tau2"/>
      <ssd:Connection startElement="gust" startConnector="d1" endElement="arm" endConnector="tau_dist1"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:Units>
    <ssc:Unit name="rad"><ssc:BaseUnit rad="1"/></ssc:Unit>
    <ssc:Unit name="deg"><ssc:BaseUnit rad="1" factor="0.017453292519943295"/></ssc:Unit>
  </ssd:Units>
  <ssd:DefaultExperiment startTime="0.0" stopTime="3.0"/>
</ssd:SystemStructureDescription>
"""

SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet version="1.0" name="ctrl"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon">
  <ssv:Parameters>
    <ssv:Parameter name="Ts"><ssv:Real value="0.02" unit="s"/></ssv:Parameter>
    <ssv:Parameter name="ref_amp1"><ssv:Real value="90" unit="deg"/></ssv:Parameter>
    <ssv:Parameter name="computation_delay"><ssv:Boolean value="true"/></ssv:Parameter>
  </ssv:Parameters>
  <ssv:Units>
    <ssc:Unit name="deg"><ssc:BaseUnit rad="1" factor="0.017453292519943295"/></ssc:Unit>
  </ssv:Units>
</ssv:ParameterSet>
"""


def _write(path: Path, fmu_dir: Path, ssd: str = HAND, ssv: str = SSV, extra: Optional[Dict[str, bytes]] = None,
           drop=()) -> Path:
    """The hand-written package with the FMUs of ``fmu_dir`` (FMI 2.0 or 3.0) at fmus/arm, ctrl, gust.fmu."""
    p = default_paths(fmu_dir)
    entries = {SSD_NAME: ssd.encode(), "params/ctrl.ssv": ssv.encode(), "fmus/arm.fmu": p["ScaraPlant"].read_bytes(),
               "fmus/ctrl.fmu": p["DsmcController"].read_bytes(), "fmus/gust.fmu": p["TorqueDisturbance"].read_bytes(),
               **(extra or {})}
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in entries.items():
            if name not in drop:
                zf.writestr(name, data)
    return path


def test_a_hand_written_package_reads_to_what_it_declares(fmu_dir, tmp_path):
    d = ssp_import.read(_write(tmp_path / "hand.ssp", fmu_dir), tmp_path / "work")
    assert list(d.components) == ["arm", "ctrl", "gust"] and d.stop_time == 3.0
    assert d.components["ctrl"].source == "fmus/ctrl.fmu" and d.components["gust"].fmu.is_file()
    assert d.parameters("arm") == {"b1": 0.3, "M2": 0.7, "integrator": 1}
    ctrl = d.parameters("ctrl")
    assert ctrl["Ts"] == 0.02 and ctrl["computation_delay"] is True
    assert ctrl["ref_amp1"] == 0.017453292519943295 * 90.0          # deg -> the FMU's rad
    assert {b.source for b in d.bindings if b.component == "ctrl"} == {"params/ctrl.ssv"}
    by_end = {c.end: c for c in d.connections}
    assert by_end[("ctrl", "q1")].factor == 1.0 / 0.017453292519943295        # rad -> deg as declared
    assert by_end[("ctrl", "q2")].start == ("arm", "q2")        # written end -> start: oriented by the kinds
    assert (by_end[("arm", "tau1")].factor, by_end[("arm", "tau1")].offset) == (2.0, 0.5)
    assert by_end[("arm", "tau_dist1")].start == ("gust", "d1") and by_end[("arm", "tau2")].identity
    r = d.roles                 # our models by name; Ts from the controller's binding, plant step from its hint
    assert (r.controller, r.plant, r.disturbances) == ("ctrl", "arm", ("gust",))
    assert (r.sample_period, r.plant_step, r.plant_substeps) == (0.02, 0.005, 4)


def test_fmi3_components_read_the_same(tmp_path_factory, fmu_dir, tmp_path):
    """The hand-written package with the FMI 3.0 builds of the same FMUs: Float64 / Int32 variables take
    the SSP types Real / Integer, and every value, connection and role is the FMI 2.0 package's."""
    from scara_cosim.fmutools import build_fmi3

    fmi3 = tmp_path_factory.mktemp("fmi3")
    build_fmi3.build_all(fmi3)
    d3 = ssp_import.read(_write(tmp_path / "hand3.ssp", fmi3))
    d2 = ssp_import.read(_write(tmp_path / "hand2.ssp", fmu_dir))
    assert {c.fmi_version for c in d3.components.values()} == {"3.0"}
    assert d3.components["arm"].variables["integrator"].type == "Integer"
    assert d3.components["arm"].guid.startswith("{") and d3.components["arm"].model_identifier == "ScaraPlant"
    assert d3.bindings == d2.bindings and d3.connections == d2.connections and d3.roles == d2.roles


def test_a_roles_file_beside_the_package_decides(fmu_dir, tmp_path):
    path = _write(tmp_path / "hand.ssp", fmu_dir)
    (tmp_path / "hand.toml").write_text('[roles]\ncontroller = "ctrl"\nplant = "arm"\nsample_period = 0.01\n'
                                        'plant_step = 0.0025\n')
    r = ssp_import.read(path).roles
    assert (r.sample_period, r.plant_substeps, r.source) == (0.01, 4, str(tmp_path / "hand.toml"))
    (tmp_path / "hand.toml").write_text('[roles]\ncontroler = "ctrl"\n')
    with pytest.raises(UserError, match=r"unknown key roles.controler \(allowed: controller, plant, "):
        ssp_import.read(path)


@pytest.mark.parametrize("text, message", [
    ('[roles]\ncontroller = "brain"\n', r"roles.controller = 'brain' is no component of the package "
                                         r"\(components: arm, ctrl, gust\)"),
    ('[roles]\ndisturbances = "gust"\n', r"roles.disturbances must be a list of component names"),
    ('[roles]\nsample_period = -1\n', r"roles.sample_period = -1 must be a number of seconds > 0"),
    ('[roles]\nplant_step = 0.003\n', r"the plant step 0.003 s does not divide the sample period 0.02 s"),
    ('[other]\n', r"a roles file has one table, \[roles\] \(got other\)"),
    ('[roles\n', r"cannot read the roles file"),
    ('[roles]\ncontroller = "ctrl"\nplant = "gust"\n', r"roles.plant = 'gust' has no connected input \(the "
                                                       r"controller and the plant take inputs\); supported: one"),
    ('[roles]\ndisturbances = []\n', r"3 of the 3 components are not named in roles.disturbances \(arm, ctrl, "
                                      r"gust\); supported"),
])
def test_a_bad_roles_file_is_one_line(text, message, fmu_dir, tmp_path):
    path = _write(tmp_path / "hand.ssp", fmu_dir)
    (tmp_path / "roles.toml").write_text(text)            # given explicitly (one beside without [roles] is
    with pytest.raises(UserError, match=message) as err:  # not a roles file: see the next test)
        ssp_import.read(path, tmp_path / "work", tmp_path / "roles.toml")
    assert "\n" not in str(err.value) and not (tmp_path / "work").exists()


def test_a_toml_beside_the_package_without_roles_is_not_a_roles_file(fmu_dir, tmp_path):
    """A scenario file of the package's name beside it (deg.toml beside deg.ssp) is left alone."""
    path = _write(tmp_path / "hand.ssp", fmu_dir)
    (tmp_path / "hand.toml").write_text("[experiment]\nstop_time = 1.0\n")
    assert ssp_import.read(path).roles.source == "package"


def test_roles_of_foreign_models_come_from_the_step_size_hints():
    """Two components that are not ours: the larger StepSizeHint is the sampled controller; equal
    hints are refused with the roles file to write."""
    models = {"a": "Foo", "b": "Bar", "src": "Wind"}
    inputs = {"a": True, "b": True, "src": False}
    r = ssp_roles.decide("x.ssp", models, inputs, {"a": 0.001, "b": 0.05, "src": None}, None, {}, None)
    assert (r.controller, r.plant, r.disturbances, r.sample_period, r.plant_substeps) == ("b", "a", ("src",), 0.05, 50)
    with pytest.raises(UserError, match=r"^x.ssp: cannot tell which of a and b is the sampled controller .* "
                                        r"write x.toml with \[roles\] controller"):
        ssp_roles.decide("x.ssp", models, inputs, {"a": 0.01, "b": 0.01}, None, {}, None)
    toml = (Path("x.toml"), {"controller": "b", "plant": "a"})
    with pytest.raises(UserError, match=r"^x.ssp: no sample period for the controller b: give it an "
                                        r"osp:StepSizeHint in the package or sample_period in \[roles\] of x.toml$"):
        ssp_roles.decide("x.ssp", models, inputs, {}, None, {}, toml)
    r = ssp_roles.decide("x.ssp", models, inputs, {"b": 0.02}, 0.005, {}, toml)     # baseStepSize: the plant step
    assert (r.sample_period, r.plant_step, r.plant_substeps, r.source) == (0.02, 0.005, 4, "x.toml")


# -- bad packages ------------------------------------------------------------------------

def _sub(old: str, new: str) -> Callable[[str], str]:
    def edit(text: str) -> str:
        assert old in text, old
        return text.replace(old, new, 1)
    return edit


THIRD = ('<ssd:Component name="arm2" source="fmus/arm.fmu"><ssd:Connectors>'
         '<ssd:Connector name="tau1" kind="input"/></ssd:Connectors></ssd:Component>'
         '<ssd:Component name="gust"')
BAD = {
    "no SSD": (dict(drop=(SSD_NAME,)), r"no SystemStructure.ssd at the root of the archive"),
    "not well-formed": (dict(ssd=HAND[:400]), r"SystemStructure.ssd is not well-formed XML"),
    "schema": (dict(ssd=_sub('<ssd:Elements>', '<ssd:Elements><ssd:Nonsense/>')(HAND)),
               r"SystemStructure.ssd fails the SSP 1.0 schemas \(line \d+: .*Nonsense"),
    "schema of an inline set": (dict(ssd=_sub('<ssv:Real value="0.3"/>', '<ssv:Real/>')(HAND)),
                                r"fails the SSP 1.0 schemas \(line \d+: .*value"),
    "schema of a .ssv": (dict(ssv=_sub('version="1.0" name="ctrl"', 'name="ctrl"')(SSV)),
                         r"params/ctrl.ssv fails the SSP 1.0 schema"),
    "source missing": (dict(drop=("fmus/gust.fmu",)),
                       r"component gust has source 'fmus/gust.fmu', which is not in the archive"),
    "ssv missing": (dict(drop=("params/ctrl.ssv",)), r"has source 'params/ctrl.ssv', which is not in the archive"),
    "source with ..": (dict(ssd=_sub('source="fmus/gust.fmu"', 'source="../gust.fmu"')(HAND)),
                       r"component gust has source '../gust.fmu', '..', which could point outside"),
    "absolute source": (dict(ssd=_sub('source="fmus/gust.fmu"', 'source="/tmp/gust.fmu"')(HAND)),
                        r"component gust has source '/tmp/gust.fmu', an absolute path"),
    "URI source": (dict(ssd=_sub('source="fmus/gust.fmu"', 'source="file:///tmp/gust.fmu"')(HAND)),
                   r"'file:///tmp/gust.fmu', a drive or a URI scheme"),
    "entry with ..": (dict(extra={"../evil.txt": b"x"}), r"archive entry '../evil.txt' is '..', .* nothing extracted"),
    "absolute entry": (dict(extra={"/tmp/evil.txt": b"x"}), r"archive entry '/tmp/evil.txt' is an absolute path"),
    "no such connector": (dict(ssd=_sub('endElement="ctrl" endConnector="qd2"', 'endElement="ctrl" endConnector="qd3"')
                               (HAND)),
                          r"connection arm.qd2 -> ctrl.qd3: component ctrl has no connector 'qd3' "
                          r"\(its connectors: q1"),
    "no such component": (dict(ssd=_sub('startElement="gust"', 'startElement="wind"')(HAND)),
                          r"connection wind.d1 -> arm.tau_dist1: no component 'wind'"),
    "connector the FMU lacks": (dict(ssd=_sub('name="d1" kind', 'name="d7" kind')(HAND)),
                                r"component gust declares connector 'd7', which its FMU TorqueDisturbance"),
    "unknown variable": (dict(ssv=_sub('name="ref_amp1"', 'name="ref_amp9"')(SSV)),
                         r"parameter binding ctrl.ref_amp9 \(in params/ctrl.ssv\): the FMU DsmcController has no "
                         r"variable 'ref_amp9'$"),
    "unknown variable, system level": (dict(ssd=_sub('name="b1"', 'name="b9"')(HAND)),
                                       r"parameter binding arm.b9 \(in SystemStructure.ssd\): the FMU ScaraPlant "
                                       r"has no variable 'b9'"),
    "binding to an output": (dict(ssd=_sub('name="b1"', 'name="q1"')(HAND)),
                             r"parameter binding arm.q1 .*: q1 has causality output in ScaraPlant \(bindable: "),
    "wrong type": (dict(ssd=_sub('<ssv:Integer value="1"/>', '<ssv:Real value="1"/>')(HAND)),
                   r"parameter binding arm.integrator .* is a Real value, but integrator is of type Integer"),
    "units that do not convert (binding)": (dict(ssv=_sub('value="90" unit="deg"', 'value="90" unit="s"')(SSV)),
                                            r"parameter binding ctrl.ref_amp1 .*: unit 's' .* does not convert to "
                                            r"'rad' .*: their base units differ"),
    "units that do not convert (connection)": (dict(ssd=_sub('<ssc:Real unit="deg"/>', '<ssc:Real unit="s"/>')(HAND)),
                                               r"connection arm.q1 -> ctrl.q1: unit 'rad' .* does not convert to 's'"),
    "undeclared unit": (dict(ssd=_sub('<ssc:Real unit="deg"/>', '<ssc:Real unit="grad"/>')(HAND)),
                        r"connection arm.q1 -> ctrl.q1: unit 'grad' is not declared"),
    "input to input": (dict(ssd=_sub('startElement="arm" startConnector="q1"', 'startElement="arm" '
                                     'startConnector="tau2"')(HAND)),
                       r"connection arm.tau2 -> ctrl.q1 joins connectors of kinds input and input "
                       r"\(supported: an output to an input\)"),
    "driven twice": (dict(ssd=_sub('endElement="arm" endConnector="tau_dist1"',
                                   'endElement="arm" endConnector="tau2"')(HAND)),
                     r"input arm.tau2 is driven twice"),
    "three plants": (dict(ssd=_sub('<ssd:Component name="gust"', THIRD)(_sub(
        '<ssd:Connection startElement="ctrl" startConnector="tau2"',
        '<ssd:Connection startElement="ctrl" startConnector="tau1" endElement="arm2" endConnector="tau1"/>'
        '<ssd:Connection startElement="ctrl" startConnector="tau2"')(HAND))),
        r"3 of the 4 components take inputs \(arm, ctrl, arm2\); supported: one sampled controller, one plant"),
    "a component feeding itself": (dict(ssd=_sub('startElement="ctrl" startConnector="tau2"',
                                                 'startElement="arm" startConnector="q2"')(HAND)),
        r"connection arm.q2 -> arm.tau2: component arm feeds itself \(an algebraic loop\); supported"),
    "system connector": (dict(ssd=_sub('startElement="gust" startConnector="d1"', 'startConnector="d1"')(HAND)),
                         r"connection .d1 -> arm.tau_dist1: a connection to the system's own connector 'd1' is not "
                         r"supported"),
    "nested system": (dict(ssd=_sub('<ssd:Component name="gust"', '<ssd:System name="inner"/><ssd:Component '
                                    'name="gust"')(HAND)),
                      r"the system holds a System \(inner\): not supported"),
    "a parameter mapping": (dict(ssd=_sub('<ssd:ParameterBinding source="params/ctrl.ssv"/>',
                                          '<ssd:ParameterBinding source="params/ctrl.ssv"><ssd:ParameterMapping '
                                          'source="m.ssm"/></ssd:ParameterBinding>')(HAND)),
                            r"component ctrl has a ParameterMapping: not supported"),
    "an SSD component": (dict(ssd=_sub('<ssd:Component name="gust" source="fmus/gust.fmu">',
                                       '<ssd:Component name="gust" source="fmus/gust.fmu" '
                                       'type="application/x-ssp-definition">')(HAND)),
                         r"component gust is of type 'application/x-ssp-definition': only FMU components"),
    "Model Exchange": (dict(ssd=_sub('<ssd:Component name="gust" source="fmus/gust.fmu">',
                                     '<ssd:Component name="gust" source="fmus/gust.fmu" '
                                     'implementation="ModelExchange">')(HAND)),
                       r"component gust asks for Model Exchange: only Co-Simulation is supported"),
    "not an FMU": (dict(extra={"fmus/gust.fmu": b"not a zip"}),
                   r"component gust: fmus/gust.fmu is not an FMU fmpy can read"),
}


@pytest.mark.parametrize("case", BAD, ids=list(BAD))
def test_a_bad_package_is_one_line_and_nothing_is_written(case, fmu_dir, tmp_path):
    kwargs, message = BAD[case]
    pkg_dir = tmp_path / "pkg"
    pkg_dir.mkdir()
    path = _write(pkg_dir / "bad.ssp", fmu_dir, **kwargs)
    work = tmp_path / "work"
    with pytest.raises(UserError) as err:
        ssp_import.read(path, work)
    text = str(err.value)
    assert "\n" not in text and text.startswith(f"{path}: "), text
    assert __import__("re").search(message, text), text
    assert not work.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["pkg"]
    assert sorted(p.name for p in pkg_dir.iterdir()) == ["bad.ssp"]


def test_not_a_zip_and_no_file_are_one_line(tmp_path):
    (tmp_path / "text.ssp").write_text("<ssd:SystemStructureDescription/>")
    with pytest.raises(UserError, match=r"text.ssp: not an SSP package \(not a zip archive\)$"):
        ssp_import.read(tmp_path / "text.ssp", tmp_path / "work")
    with pytest.raises(UserError, match=r"SSP package .*none.ssp does not exist$"):
        ssp_import.read(tmp_path / "none.ssp", tmp_path / "work")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["text.ssp"]


def test_a_symbolic_link_entry_is_refused(fmu_dir, tmp_path):
    path = _write(tmp_path / "link.ssp", fmu_dir)
    with zipfile.ZipFile(path, "a") as zf:
        info = zipfile.ZipInfo("fmus/link")
        info.external_attr = (0o120777 << 16)
        zf.writestr(info, "/etc/passwd")
    with pytest.raises(UserError, match=r"archive entry 'fmus/link' is a symbolic link: refused, nothing extracted"):
        ssp_import.read(path, tmp_path / "work")
    assert not (tmp_path / "work").exists()


def test_unit_conversion_with_an_offset():
    from scara_cosim.interop.ssp_units import Unit, conversion
    table = {"K": Unit("K", (0, 0, 0, 0, 1, 0, 0, 0)), "degC": Unit("degC", (0, 0, 0, 0, 1, 0, 0, 0), 1.0, 273.15)}
    f, o = conversion("degC", "K", table, "x")
    assert f * 20.0 + o == 293.15
    f, o = conversion("K", "degC", table, "x")
    assert math.isclose(f * 293.15 + o, 20.0, rel_tol=0, abs_tol=1e-12)
