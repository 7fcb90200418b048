"""Scenario files: defaults from the FMU tables, --set, validation messages, the scenario.toml round trip."""
from __future__ import annotations

import math
import tomllib

import pytest

import orch_helpers as H
from scara_cosim.controller import variables as controller_vars
from scara_cosim.cosim import results
from scara_cosim.errors import UserError
from scara_cosim.fmi_runtime import spec
from scara_cosim.plant import variables as plant_vars
from scara_cosim.system import scenario


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


def _same_values(a: dict, b: dict) -> None:
    """Every section, key, value and type equal (True is not 1, 1 is not 1.0 here)."""
    assert a.keys() == b.keys()
    for section in a:
        assert a[section].keys() == b[section].keys(), section
        for key, va in a[section].items():
            vb = b[section][key]
            assert type(va) is type(vb) and va == vb, (section, key, va, vb)


def test_defaults_are_the_fmu_tables():
    sc = scenario.resolve({})
    assert sc.plant == spec.defaults(plant_vars.TABLE)
    assert sc.controller == spec.defaults(controller_vars.TABLE)
    assert sc.master == {"algorithm": "gauss-seidel"}
    assert sc.experiment["stop_time"] == 20.0 and sc.experiment["plant_substeps"] == 1
    assert type(sc.plant["integrator"]) is int and type(sc.controller["computation_delay"]) is bool


def test_no_scenario_is_thesis_fig13():
    sc = scenario.load()
    assert sc.name == "thesis-fig13"
    assert (sc.Ts, sc.controller["lambda"], sc.controller["phi"], sc.controller["gamma"],
            sc.controller["alpha"]) == (0.01, 5.0, 0.02, 0.01, 0.5)
    assert sc.experiment["stop_time"] == 20.0 and sc.plant["integrator"] == 0


@pytest.mark.parametrize("name", scenario.available())
def test_every_shipped_scenario_round_trips(name, tmp_path):
    sc = scenario.load(name)
    path = tmp_path / "scenario.toml"
    path.write_text(sc.to_toml(), encoding="utf-8")
    again = scenario.load(str(path))
    _same_values(again.as_dict(), sc.as_dict())
    assert again.name == name


def test_round_trip_keeps_overrides_and_awkward_values(tmp_path):
    sets = ['experiment.description="quotes \\" and \\\\ backslash, unicode \u03bb, tab\\t"',
            "experiment.name=my.run_1-a", "experiment.plant_substeps=3", "master.algorithm=jacobi",
            "plant.integrator=1", "plant.fc1=0.1", "plant.q1_0=-1e-300", "plant.rtol=3e-13",
            "controller.computation_delay=true", "controller.Ts=0.02", "controller.lambda=1e3",
            "controller.alpha=1.9999999999999998", "experiment.stop_time=0.3"]
    sc = scenario.load(None, sets)
    assert sc.name == "my.run_1-a" and sc.experiment["description"].endswith("tab\t")
    path = tmp_path / "s.toml"
    path.write_text(sc.to_toml(), encoding="utf-8")
    _same_values(scenario.load(str(path)).as_dict(), sc.as_dict())


def test_written_scenario_toml_reloads_and_reruns_identically(tmp_path, fmu_dir):
    sc = H.load(None, ["controller.lambda=7", "plant.fc2=0.05", "experiment.plant_substeps=2",
                       "controller.computation_delay=true"], 1.0)
    first, _ = H.cosim(sc, tmp_path / "a", fmu_dir)
    written = tmp_path / "a" / results.SCENARIO
    raw = tomllib.loads(written.read_text(encoding="utf-8"))
    _same_values(raw, sc.as_dict())          # the file itself holds every value, defaults included
    again = scenario.load(str(written))
    _same_values(again.as_dict(), sc.as_dict())
    H.cosim(again, tmp_path / "b", fmu_dir)
    assert (tmp_path / "a" / "result.csv").read_bytes() == (tmp_path / "b" / "result.csv").read_bytes()
    assert (tmp_path / "b" / results.SCENARIO).read_text() == written.read_text()


def test_set_parses_toml_values_else_text():
    assert scenario.parse_set("controller.lambda=10") == ("controller", "lambda", 10)
    assert scenario.parse_set("controller.computation_delay=true") == ("controller", "computation_delay", True)
    assert scenario.parse_set("experiment.name=fig13b") == ("experiment", "name", "fig13b")
    assert scenario.parse_set(" plant . fc1 = 1e-3 ") == ("plant", "fc1", 1e-3)
    s, k, v = scenario.parse_set("controller.Ts=nan")
    assert (s, k) == ("controller", "Ts") and math.isnan(v)


def test_set_overrides_the_file_and_int_becomes_float():
    sc = scenario.load("thesis-fig29", ["controller.lambda=3", "controller.Ts=1"])
    assert sc.controller["lambda"] == 3.0 and type(sc.controller["lambda"]) is float
    assert sc.controller["phi"] == 0.05          # the file's value stays
    assert sc.name == "thesis-fig29"


def test_design_warnings_are_kept_not_errors():
    sc = scenario.load(None, ["controller.phi=0.01", "controller.gamma=0.02"])
    assert any("phi > gamma" in w for w in sc.warnings)


BAD, BAD_IDS, bad_args = H.BAD, H.BAD_IDS, H.bad_args


@pytest.mark.parametrize("how,what,fragments", BAD, ids=BAD_IDS)
def test_bad_scenario_is_one_line_user_error(how, what, fragments, tmp_path):
    name, sets = bad_args(how, what, tmp_path)
    with pytest.raises(UserError) as exc:
        scenario.load(name, sets)
    msg = str(exc.value)
    assert "\n" not in msg
    for f in fragments:
        assert f in msg, (f, msg)


def test_folder_as_scenario_is_not_a_file(tmp_path):
    with pytest.raises(UserError, match="is not a file"):
        scenario.load(str(tmp_path))


def test_the_stop_times_a_refusal_suggests_are_whole_numbers_of_samples():
    for stop in (19.994, 20.007):
        sc = scenario.load(None, ["controller.Ts=0.013", f"experiment.stop_time={stop!r}"])
        assert sc.experiment["stop_time"] == stop
