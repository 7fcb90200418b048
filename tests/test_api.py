"""The Python API's entry: ``import scara_cosim`` is cheap, load_scenario validates as --set does."""
from __future__ import annotations

import subprocess
import sys

import pytest

import scara_cosim
from scara_cosim import cli
from scara_cosim.system import scenario


def test_import_is_cheap_and_names_are_lazy():
    code = ("import sys, scara_cosim, scara_cosim.plant.dynamics, scara_cosim.fmi_runtime.shell\n"
            "heavy = [m for m in ('numpy', 'fmpy', 'matplotlib', 'scara_cosim.api', 'scara_cosim.cosim') "
            "if m in sys.modules]\n"
            "print(heavy)\n"
            "scara_cosim.load_scenario\n"
            "print('scara_cosim.api' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True).stdout
    assert out.split("\n")[:2] == ["[]", "True"]


def test_public_names():
    assert set(scara_cosim.__all__) >= {"load_scenario", "ScenarioError", "Scenario"}
    assert {"load_scenario", "ScenarioError"} <= set(dir(scara_cosim))
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        _ = scara_cosim.simulat


def test_load_scenario_by_name_path_and_default(tmp_path):
    assert scara_cosim.load_scenario().name == "thesis-fig13"
    sc = scara_cosim.load_scenario("thesis-fig25", {"controller.lambda": 10, "plant.integrator": 1})
    assert (sc.name, sc.controller["lambda"], sc.plant["integrator"]) == ("thesis-fig25", 10.0, 1)
    assert sc.as_dict() == scenario.load("thesis-fig25", ["controller.lambda=10", "plant.integrator=1"]).as_dict()
    path = tmp_path / "mine.toml"
    path.write_text(sc.to_toml())
    again = scara_cosim.load_scenario(path)
    assert again.as_dict() == sc.as_dict()


@pytest.mark.parametrize("key,value,set_text", [
    ("controller.alpha", 2, "controller.alpha=2"),
    ("controller.lamda", 1.0, "controller.lamda=1.0"),
    ("plant.integrator", 0.5, "plant.integrator=0.5"),
    ("control.Ts", 0.01, "control.Ts=0.01"),
    ("experiment.stop_time", -1.0, "experiment.stop_time=-1.0"),
])
def test_overrides_are_refused_with_the_cli_message(key, value, set_text, capsys):
    with pytest.raises(scara_cosim.ScenarioError) as exc:
        scara_cosim.load_scenario(None, {key: value})
    assert cli.main(["run", "--set", set_text, "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    message = str(exc.value).replace(f"override {key!r}", f"--set {set_text!r}")
    assert err == f"scara-cosim run: error: {message}"


def test_an_override_must_name_section_and_key():
    with pytest.raises(scara_cosim.ScenarioError, match="must be named SECTION.KEY"):
        scara_cosim.load_scenario(None, {"lambda": 1.0})
