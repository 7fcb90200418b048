"""SSP export: the package's entries, its .ssd against the SSP 1.0 schemas and by structure, the CLI."""
from __future__ import annotations

import math
import zipfile

import fmpy
import pytest
from lxml import etree

from interop_helpers import load, system
from scara_cosim import cli
from scara_cosim.errors import UserError
from scara_cosim.interop import ssp

NS = ssp.NS
SETS = ["controller.lambda=7.5", "controller.computation_delay=true", "controller.Ts=0.02",
        "plant.integrator=1", "plant.M2=0.75", "plant.q1_0=-0.25", "experiment.plant_substeps=4"]


@pytest.fixture(scope="module")
def package(fmu_dir, tmp_path_factory):
    """A package of thesis-fig13 with overrides of every parameter type: (scenario, path, .ssd root)."""
    sc = load(SETS, stop_time=2.0)
    path = ssp.export(system(sc, fmu_dir), tmp_path_factory.mktemp("ssp") / "system.ssp")
    with zipfile.ZipFile(path) as zf:
        root = etree.fromstring(zf.read(ssp.SSD_NAME))
    return sc, path, root


def test_package_holds_the_ssd_and_both_fmus_byte_for_byte(package, fmu_dir):
    _, path, _ = package
    with zipfile.ZipFile(path) as zf:
        assert sorted(zf.namelist()) == ["SystemStructure.ssd", "resources/DsmcController.fmu",
                                         "resources/ScaraPlant.fmu"]
        for model in ("ScaraPlant", "DsmcController"):
            assert zf.read(f"resources/{model}.fmu") == (fmu_dir / f"{model}.fmu").read_bytes()


def test_ssd_is_valid_against_the_ssp_schemas(package):
    sc, path, root = package
    with zipfile.ZipFile(path) as zf:
        text = zf.read(ssp.SSD_NAME)
    assert ssp.schema_problems(text) == []
    assert etree.QName(root).namespace == NS["ssd"] and root.get("version") == "1.0"
    # fmpy's own SSP reader (which validates too) reads the same system
    from fmpy.ssp.ssd import read_ssd
    sd = read_ssd(str(path))
    assert [(e.name, e.source) for e in sd.system.elements] == [
        ("plant", "resources/ScaraPlant.fmu"), ("controller", "resources/DsmcController.fmu")]
    assert [(c.startElement, c.startConnector, c.endElement, c.endConnector)
            for c in sd.system.connections] == list(ssp.connections(system(sc)))


@pytest.mark.parametrize("damage", ["no version", "unknown element", "bad real", "element order"])
def test_schema_check_finds_damage(package, damage):
    """The validator is not a formality: each damaged copy is reported."""
    _, _, root = package
    root = etree.fromstring(etree.tostring(root))
    if damage == "no version":
        del root.attrib["version"]
    elif damage == "unknown element":
        etree.SubElement(root.find("ssd:System", NS), f"{{{NS['ssd']}}}Gadget")
    elif damage == "bad real":      # inside the inline ssv:ParameterSet (lax content of the .ssd schema)
        root.find(".//ssv:Parameter/ssv:Real", NS).set("value", "ten")
    else:
        root.append(root.find("ssd:System", NS))     # System must come first
    assert ssp.schema_problems(etree.tostring(root))


def test_components_connectors_match_the_fmus(package, fmu_dir):
    sc, _, root = package
    links = system(sc).links
    comps = root.findall("ssd:System/ssd:Elements/ssd:Component", NS)
    assert [(c.get("name"), c.get("source"), c.get("type")) for c in comps] == [
        ("plant", "resources/ScaraPlant.fmu", "application/x-fmu-sharedlibrary"),
        ("controller", "resources/DsmcController.fmu", "application/x-fmu-sharedlibrary")]
    for comp, model in zip(comps, ("ScaraPlant", "DsmcController")):
        md = fmpy.read_model_description(str(fmu_dir / f"{model}.fmu"))
        # every variable but the disturbance inputs, which no connection drives (ssp.system_structure)
        hidden = {"plant": {"tau_dist1", "tau_dist2"}, "controller": set()}[comp.get("name")]
        driven = {k.dst_var for k in links if k.dst == comp.get("name")}
        assert {v.name for v in md.modelVariables if v.causality == "input"} - driven == hidden
        want = [(v.name, v.causality, v.type, v.unit or None) for v in md.modelVariables if v.name not in hidden]
        got = []
        for c in comp.findall("ssd:Connectors/ssd:Connector", NS):
            (typed,) = list(c)
            got.append((c.get("name"), c.get("kind"), etree.QName(typed).localname, typed.get("unit")))
            assert c.get("description")
        assert got == want


def test_every_input_connector_is_connected(package):
    """What fmpy's simulate_ssp needs (it wires an unconnected input to the previous input's source)."""
    _, _, root = package
    ends = {(c.get("endElement"), c.get("endConnector"))
            for c in root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)}
    inputs = {(comp.get("name"), c.get("name")) for comp in root.findall(".//ssd:Component", NS)
              for c in comp.findall("ssd:Connectors/ssd:Connector", NS) if c.get("kind") == "input"}
    assert inputs and inputs == ends
    assert root.find("ssd:System/ssd:Connectors", NS) is None      # no system-level connectors (libcosim)


def test_connections_are_the_six_signals(package):
    _, _, root = package
    got = [(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
           for c in root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)]
    assert got == [("plant", "q1", "controller", "q1"), ("plant", "q2", "controller", "q2"),
                   ("plant", "qd1", "controller", "qd1"), ("plant", "qd2", "controller", "qd2"),
                   ("controller", "tau1", "plant", "tau1"), ("controller", "tau2", "plant", "tau2")]


def test_parameter_values_are_the_scenarios_with_their_types(package):
    sc, _, root = package
    with_text = ssp.read_parameters(etree.tostring(root))
    for comp, values in (("plant", sc.plant), ("controller", sc.controller)):
        params = with_text[comp]
        assert set(params) == set(values)                 # every parameter, defaults included
        for name, value in values.items():
            kind, text = params[name]
            if isinstance(value, bool):
                assert (kind, text) == ("Boolean", "true" if value else "false")
            elif isinstance(value, int):
                assert kind == "Integer" and int(text) == value
            else:
                assert kind == "Real" and float(text) == value      # round trip, bit for bit
    assert with_text["controller"]["lambda"] == ("Real", "7.5")
    assert with_text["controller"]["computation_delay"] == ("Boolean", "true")
    assert with_text["plant"]["integrator"] == ("Integer", "1")
    assert with_text["plant"]["q1_0"] == ("Real", "-0.25")


def test_units_are_defined_once_with_the_fmus_base_units(package, fmu_dir):
    _, _, root = package
    defined = {}
    for u in root.findall("ssd:Units/ssc:Unit", NS):
        b = u.find("ssc:BaseUnit", NS)
        defined[u.get("name")] = {k: int(v) for k, v in b.attrib.items()}
    used = {t.get("unit") for t in root.iter(f"{{{NS['ssc']}}}Real") if t.get("unit")}
    assert used and used <= set(defined)
    for model in ("ScaraPlant", "DsmcController"):
        md = fmpy.read_model_description(str(fmu_dir / f"{model}.fmu"))
        for unit in md.unitDefinitions:
            exps = {k: getattr(unit.baseUnit, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                    if getattr(unit.baseUnit, k)}
            assert defined[unit.name] == exps, unit.name


def test_default_experiment_and_step_annotations(package):
    sc, _, root = package
    exp = root.find("ssd:DefaultExperiment", NS)
    assert float(exp.get("startTime")) == 0.0 and float(exp.get("stopTime")) == 2.0
    base = float(exp.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
                 .get("baseStepSize"))
    hints = {c.get("name"): float(c.find("ssd:Annotations/ssc:Annotation/osp:StepSizeHint", NS).get("value"))
             for c in root.findall(".//ssd:Component", NS)}
    # libcosim truncates seconds * 1e9 to integer nanoseconds: these must land exactly
    assert int(base * 1e9) == 5_000_000                 # Ts / plant_substeps = 0.02 / 4
    assert int(hints["plant"] * 1e9) == 5_000_000
    assert int(hints["controller"] * 1e9) == 20_000_000
    assert math.isclose(base, 0.005, rel_tol=1e-15)


@pytest.mark.parametrize("ns", [1, 7, 15, 65_000, 15_700_000, 10_000_000, 20_000_000, 123_456_789, 3_000_000_000])
def test_osp_seconds_truncates_to_the_exact_nanosecond(ns):
    d = ssp.osp_seconds(ns)
    assert int(d * 1e9) == ns
    assert abs(d - ns / 1e9) <= 4 * math.ulp(ns / 1e9)


def test_plain_decimal_seconds_would_lose_a_nanosecond():
    """Why osp_seconds exists: libcosim would read "0.0157" (a Ts of 15.7 ms) as 15699999 ns."""
    assert int(0.0157 * 1e9) == 15_699_999
    assert ssp.osp_seconds(15_700_000) == math.nextafter(0.0157, 1.0)


def test_timing_refuses_what_libcosim_cannot_step_exactly():
    with pytest.raises(UserError, match=r"controller.Ts = 1.5e-09 s is not a whole number of nanoseconds"):
        ssp.timing(system(load(["controller.Ts=1.5e-9"], stop_time=3e-9)))
    with pytest.raises(UserError, match=r"plant_substeps = 3 is not a whole number of nanoseconds"):
        ssp.timing(system(load(["experiment.plant_substeps=3"])))
    s = system(load(["experiment.plant_substeps=4", "controller.Ts=0.05"], stop_time=1.0))
    t = ssp.timing(s)
    assert t.period_ns == t.base_ns * t.every(s.component("controller"))      # the controller steps Ts
    assert (t.base_ns, t.period_ns, t.n_samples, t.n_steps, t.stop_ns) == (
        12_500_000, 50_000_000, 20, 80, 1_000_000_000)


def test_export_is_deterministic_and_leaves_no_temporary_file(fmu_dir, tmp_path):
    sc = load(SETS, stop_time=2.0)
    a = ssp.export(system(sc, fmu_dir), tmp_path / "a.ssp")
    b = ssp.export(system(sc, fmu_dir), tmp_path / "b.ssp")
    assert a.read_bytes() == b.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.ssp", "b.ssp"]


def test_export_failure_writes_nothing(tmp_path):
    with pytest.raises(UserError, match="does not exist"):
        ssp.export(system(load(), tmp_path / "no-fmus"), tmp_path / "x.ssp")
    assert list(tmp_path.iterdir()) == []


# -- the command -----------------------------------------------------------------

def test_cli_writes_the_package(fmu_dir, tmp_path, capsys):
    out = tmp_path / "fig29.ssp"
    code = cli.main(["export-ssp", "thesis-fig29", "--set", "controller.alpha=0.4", "--fmus", str(fmu_dir),
                     "--out", str(out)])
    assert code == 0
    assert f"wrote {out}" in capsys.readouterr().out
    with zipfile.ZipFile(out) as zf:
        text = zf.read(ssp.SSD_NAME)
    assert ssp.schema_problems(text) == []
    params = ssp.read_parameters(text)
    assert params["controller"]["alpha"] == ("Real", "0.4")
    assert params["controller"]["lambda"] == ("Real", "10.0")       # from thesis-fig29.toml
    assert etree.fromstring(text).get("name") == "thesis-fig29"


@pytest.mark.parametrize("args, message", [
    (["--out", "{tmp}/system.zip"], "--out {tmp}/system.zip: an SSP package must be a file ending in .ssp"),
    (["--out", "{tmp}/missing/system.ssp"], "the folder {tmp}/missing does not exist"),
    (["--out", "{tmp}"], "an SSP package must be a file ending in .ssp"),
    (["no-such-scenario", "--out", "{tmp}/s.ssp"], "no scenario named 'no-such-scenario'"),
    (["--set", "controller.alpha=3", "--out", "{tmp}/s.ssp"], "controller.alpha = 3 is outside (0, 2)"),
    (["--fmus", "{tmp}/none", "--out", "{tmp}/s.ssp"], "FMU {tmp}/none/ScaraPlant.fmu does not exist"),
])
def test_cli_bad_input_is_one_line_exit_2_and_writes_nothing(args, message, fmu_dir, tmp_path, capsys):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if "--fmus" not in args:
        args += ["--fmus", str(fmu_dir)]
    code = cli.main(["export-ssp"] + args)
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("scara-cosim export-ssp: error: ")
    assert message.replace("{tmp}", str(tmp_path)) in lines[0]
    assert list(tmp_path.iterdir()) == []


def test_cli_help_explains(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["export-ssp", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for phrase in ("SSP 1.0", "SystemStructure.ssd", "resources/ScaraPlant.fmu", "from_ssp_file", "--out"):
        assert phrase in text


def test_cli_warns_when_libcosim_cannot_run_the_package(fmu_dir, tmp_path, capsys):
    out = tmp_path / "s.ssp"
    code = cli.main(["export-ssp", "--set", "experiment.plant_substeps=3", "--fmus", str(fmu_dir),
                     "--out", str(out)])
    assert code == 0 and out.is_file()
    assert "warning: libcosim will not run this package" in capsys.readouterr().err
