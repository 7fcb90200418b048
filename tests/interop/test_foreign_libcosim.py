"""libcosim as the master of a loop with a foreign FMU, and the SSP package of such a loop.

The FMUs come from tests/foreign_fmus.py (written without scara_cosim).  libcosim steps
Jacobi-style, so each of its runs is compared with our master's ``master.algorithm = "jacobi"``
run of the same loop: every column of result.csv to TOL.  What differs is known: libcosim counts
integer nanoseconds and hands the FMUs t = n_ns / 1e9 (differences of 1e-11 N.m in our DSMC's
torque, through its 1/Ts gains); and at t = 0 libcosim's initialisation has already passed the
first torque to the plant, so the plant's accelerations qdd1, qdd2 (outputs that depend on the
torque input) in the first row are those under tau(0), ours those before it: row 0 of those two
columns is left out of the comparison, and checked against the next row's value instead.

The degree PD is connected through [connections] with unit conversion: the SSP package carries
it as ssc:LinearTransformation (factor 180/pi for the angles and rates, 1000 for the torques), and
libcosim applies it: its loop is the C PD's loop (rad, N.m) to rounding.
"""
from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path
from typing import Dict

import foreign_fmus as F
import numpy as np
import pytest
from lxml import etree

from scara_cosim import api, cli, engines
from scara_cosim.errors import ScenarioError
from scara_cosim.interop import ssp

needs_gcc = pytest.mark.skipif(F.gcc() is None, reason="gcc is not installed: the C FMUs cannot be compiled")
TOL = 1e-9            # |libcosim - our Jacobi| in any column (nanosecond times: 1e-11 N.m in tau)
STOP = 3.0            # s
FEEDTHROUGH = ("qdd1", "qdd2")      # our plant's outputs that depend on the torque input directly
DEG_CONNECTIONS = {"controller.angle1": "plant.q1", "controller.angle2": "plant.q2",
                   "controller.rate1": "plant.qd1", "controller.rate2": "plant.qd2",
                   "plant.tau1": "controller.torque1", "plant.tau2": "controller.torque2"}
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}


@pytest.fixture(scope="module")
def foreign(tmp_path_factory):
    d = tmp_path_factory.mktemp("foreign")
    out = {"deg": F.py_pd_controller_deg(d / "deg"), "arm": F.py_rk4_plant(d / "arm")}
    if F.gcc() is not None:
        out.update(pd=F.c_pd_controller(d / "pd"), pd3=F.c_pd_controller(d / "pd3", fmi_version=3))
    return out


@pytest.fixture(scope="module")
def deg_toml(tmp_path_factory, foreign) -> Path:
    d = tmp_path_factory.mktemp("deg_scenario")
    (d / "DegPd.fmu").write_bytes(foreign["deg"].read_bytes())
    text = (f"[experiment]\nstop_time = {STOP}\n[controller]\nfmu = \"DegPd.fmu\"\n"
            "sample_period_parameter = \"period\"\n[connections]\n"
            + "".join(f"\"{k}\" = \"{v}\"\n" for k, v in DEG_CONNECTIONS.items()))
    (d / "deg.toml").write_text(text)
    return d / "deg.toml"


def simulate(fmu_dir: Path, engine: str, scenario=None, sets: Dict[str, object] = None, **fmus) -> api.Result:
    over = {"experiment.stop_time": STOP, **(sets or {})}
    if engine == "jacobi":
        over["master.algorithm"] = "jacobi"
    return api.simulate(scenario, overrides=over, engine="fmpy" if engine == "jacobi" else engine, fmus=fmu_dir,
                        echo=lambda line: None, **fmus)


def compare(a: api.Result, b: api.Result) -> float:
    """max |a - b| over every column (row 0 of the feedthrough columns checked apart): the same
    columns, the same times."""
    assert list(a.data) == list(b.data)
    assert np.array_equal(a.data["time"], b.data["time"])
    worst = 0.0
    for name, col in a.data.items():
        other = b.data[name]
        first = 1 if name in FEEDTHROUGH else 0
        worst = max(worst, float(np.max(np.abs(col[first:] - other[first:]))))
    for name in FEEDTHROUGH:
        if name in a.data:           # libcosim's row 0 is under tau(0) already; ours before it
            assert b.data[name][0] == 0.0 and a.data[name][0] != 0.0
            assert a.data[name][0] == pytest.approx(a.data[name][1], rel=1e-4)
    return worst


@needs_gcc
@pytest.mark.usefixtures("need_libcosim")
def test_run_engine_libcosim_with_the_c_pd(fmu_dir, foreign, tmp_path, capsys):
    """``scara-cosim run --engine libcosim --controller-fmu PdController.fmu``: the result folder of
    a libcosim run, whose rows are our Jacobi run's."""
    out = tmp_path / "run"
    code = cli.main(["run", "--engine", "libcosim", "--controller-fmu", str(foreign["pd"]), "--set",
                     f"experiment.stop_time={STOP}", "--fmus", str(fmu_dir), "--out", str(out), "--quiet",
                     "--no-plots"])
    _, err = capsys.readouterr()
    assert code == 0, err
    s = json.loads((out / "summary.json").read_text())
    assert s["engine"]["name"] == "libcosim" and s["complete"] is True and s["outcome"] == "converged"
    assert s["components"]["controller"]["model_name"] == "PdController"
    assert 'algorithm = "jacobi"' in (out / "scenario.toml").read_text()
    header = (out / "result.csv").read_text().split("\n", 1)[0].split(",")
    rows = np.loadtxt(out / "result.csv", delimiter=",", skiprows=1, ndmin=2)
    lc = api.Result(None, s, {}, columns={name: rows[:, i] for i, name in enumerate(header)})
    ours = simulate(fmu_dir, "jacobi", controller_fmu=foreign["pd"])
    d = compare(lc, ours)
    print(f"\nC PD: libcosim vs our Jacobi master: max |diff| = {d:.3g}")
    assert d <= TOL
    assert lc.summary["max_abs_e_tail"] == pytest.approx(ours.summary["max_abs_e_tail"], rel=1e-9)


@needs_gcc
@pytest.mark.usefixtures("need_libcosim")
def test_degree_pd_through_connections_in_libcosim(fmu_dir, foreign, deg_toml, tmp_path):
    """The degree PD's loop in libcosim: the package converts units with ssc:LinearTransformation,
    libcosim applies it (else the controller would read radians as degrees), and the loop is our
    Jacobi run of it and the C PD's libcosim loop."""
    sc = api.load_scenario(deg_toml)
    package = ssp.export(engines.system_of(sc).with_fmus({"ScaraPlant": fmu_dir / "ScaraPlant.fmu"}),
                         tmp_path / "deg.ssp")
    with zipfile.ZipFile(package) as zf:
        root = etree.fromstring(zf.read(ssp.SSD_NAME))
    lt = "ssc:LinearTransformation"
    factors = {(c.get("startConnector"), c.get("endConnector")): float(c.find(lt, NS).get("factor"))
               for c in root.iterfind(".//ssd:Connection", NS) if c.find(lt, NS) is not None}
    assert factors == pytest.approx({("q1", "angle1"): 180 / math.pi, ("q2", "angle2"): 180 / math.pi,
                                     ("qd1", "rate1"): 180 / math.pi, ("qd2", "rate2"): 180 / math.pi,
                                     ("torque1", "tau1"): 1000.0, ("torque2", "tau2"): 1000.0}, rel=1e-15)
    lc = simulate(fmu_dir, "libcosim", deg_toml)
    ours = simulate(fmu_dir, "jacobi", deg_toml)
    d = compare(lc, ours)
    print(f"\ndegree PD: libcosim vs our Jacobi master: max |diff| = {d:.3g}")
    assert d <= TOL
    pd = simulate(fmu_dir, "libcosim", controller_fmu=foreign["pd"])
    assert np.max(np.abs(lc.data["q1"] - pd.data["q1"])) < 1e-12
    assert np.max(np.abs(lc.data["q2"] - pd.data["q2"])) < 1e-12
    assert np.max(np.abs(1000.0 * lc.data["torque1"] - pd.data["tau1"])) < 1e-9
    assert lc.summary["outcome"] == pd.summary["outcome"] == "converged"


@pytest.mark.usefixtures("need_libcosim")
def test_dsmc_on_the_textbook_arm_in_libcosim_is_our_jacobi_run(fmu_dir, foreign):
    """Our DSMC controller on the separately written RK4 arm: libcosim's run is our Jacobi master's."""
    lc = simulate(fmu_dir, "libcosim", plant_fmu=foreign["arm"])
    ours = simulate(fmu_dir, "jacobi", plant_fmu=foreign["arm"])
    d = compare(lc, ours)
    print(f"\nDSMC on TextbookArm: libcosim vs our Jacobi master: max |diff| = {d:.3g}")
    assert d <= TOL
    assert lc.summary["outcome"] == ours.summary["outcome"]
    assert lc.summary["outcome_rule"].startswith("sliding")


@needs_gcc
@pytest.mark.usefixtures("need_libcosim")
@pytest.mark.parametrize("args,pattern", [
    (["--controller-fmu", "{pd3}"], r"^FMU .*PdController_fmi3\.fmu is an FMI 3\.0 FMU: libcosim 0\.11 needs the "
                                    r"FMI 2\.0 FMUs \(PdController is another tool's FMU: export it from that tool "
                                    r"as FMI 2\.0\)$"),
    (["--controller-fmu", "{pd}", "--set", "controller.law=\"P\""],
     r"^controller\.law = 2: libcosim 0\.11 cannot set Enumeration parameters \(its SSP parser aborts on them\); "
     r"leave it at the start value 1 of PdController\.fmu, or run with --engine fmpy$"),
])
def test_what_libcosim_cannot_run_is_refused_in_one_line(fmu_dir, foreign, tmp_path, capsys, args, pattern):
    import re
    out = tmp_path / "run"
    args = [a.format(pd=foreign["pd"], pd3=foreign["pd3"]) for a in args]
    code = cli.main(["run", "--engine", "libcosim", *args, "--fmus", str(fmu_dir), "--out", str(out)])   # not quiet
    stdout, err = capsys.readouterr()
    assert code == 2 and stdout == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("scara-cosim run: error: "), err
    assert re.search(pattern, lines[0][len("scara-cosim run: error: "):]), lines[0]
    assert not out.exists()
    with pytest.raises(ScenarioError, match=pattern):          # the API: the same line
        api.simulate(None, overrides=[a for a in args[2:] if a != "--set"],
                     controller_fmu=Path(args[1]), engine="libcosim", fmus=fmu_dir, out=tmp_path / "api")
    assert not (tmp_path / "api").exists()


@needs_gcc
def test_export_ssp_of_a_foreign_controller_validates_and_holds_the_fmu(fmu_dir, foreign, tmp_path, capsys):
    """``export-ssp --controller-fmu``: a package valid against the SSP 1.0 schemas that holds the
    foreign FMU itself; its Enumeration parameter (law) names its type, declared in
    ssd:Enumerations; the warning says libcosim would not run it."""
    out = tmp_path / "pd.ssp"
    code = cli.main(["export-ssp", "--controller-fmu", str(foreign["pd"]), "--set", "experiment.stop_time=2",
                     "--fmus", str(fmu_dir), "--out", str(out)])
    stdout, err = capsys.readouterr()
    assert code == 0, err
    assert stdout.startswith(f"wrote {out} (scenario thesis-fig13: components plant, controller;")
    assert ("warning: libcosim will not run this package: libcosim 0.11's SSP parser aborts on Enumeration "
            "connectors (controller.law)") in err
    with zipfile.ZipFile(out) as zf:
        names = sorted(zf.namelist())
        ssd = zf.read(ssp.SSD_NAME)
        assert zf.read("resources/controller-PdController.fmu") == foreign["pd"].read_bytes()
    assert names == [ssp.SSD_NAME, "resources/ScaraPlant.fmu", "resources/controller-PdController.fmu"]
    assert ssp.schema_problems(ssd) == []
    root = etree.fromstring(ssd)
    law = root.find(".//ssd:Component[@name='controller']/ssd:Connectors/ssd:Connector[@name='law']", NS)
    assert law.find("ssc:Enumeration", NS).get("name") == "PdLaw"
    items = root.findall("ssd:Enumerations/ssc:Enumeration[@name='PdLaw']/ssc:Item", NS)
    assert [(i.get("name"), i.get("value")) for i in items] == [("PD", "1"), ("P", "2")]
    comp = root.find(".//ssd:Component[@name='controller']", NS)
    assert comp.get("source") == "resources/controller-PdController.fmu"


def test_export_ssp_of_the_degree_pd_validates(fmu_dir, deg_toml, tmp_path, capsys):
    """The degree PD's package: valid, the pythonfmu FMU inside, the unit conversions on the
    connections, no libcosim warning (no Enumeration)."""
    out = tmp_path / "deg.ssp"
    code = cli.main(["export-ssp", str(deg_toml), "--fmus", str(fmu_dir), "--out", str(out)])
    _, err = capsys.readouterr()
    assert code == 0, err
    assert "libcosim will not run" not in err
    with zipfile.ZipFile(out) as zf:
        assert ssp.schema_problems(zf.read(ssp.SSD_NAME)) == []
        assert zf.read("resources/controller-DegPd.fmu") == (deg_toml.parent / "DegPd.fmu").read_bytes()
        root = etree.fromstring(zf.read(ssp.SSD_NAME))
    assert len(root.findall(".//ssd:Connection/ssc:LinearTransformation", NS)) == 6
