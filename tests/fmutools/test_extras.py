"""fmutools/extras.py: each optional feature names the extra that installs what it needs, and that extra
(pyproject.toml) does install it; a feature whose packages are missing is refused in one line."""
from __future__ import annotations

import importlib.util
import re
import tomllib

import pytest

import orch_helpers as H
from scara_cosim.cli.main import main
from scara_cosim.fmutools import extras

PYPROJECT = tomllib.loads((H.ROOT / "pyproject.toml").read_text())
OPTIONAL = PYPROJECT["project"]["optional-dependencies"]


def _names(requirements):
    return {re.split(r"[<>=!;\[ ]", r, maxsplit=1)[0].strip().lower() for r in requirements}


@pytest.mark.parametrize("extra", sorted(extras.EXTRAS))
def test_every_feature_names_an_extra_that_installs_its_modules(extra):
    assert extra in OPTIONAL, f"pyproject.toml has no extra {extra!r}"
    installed = _names(OPTIONAL[extra])             # every module here is named as its distribution
    assert set(extras.EXTRAS[extra]) <= installed, (extra, installed)


def test_the_test_extra_holds_every_feature():
    everything = set().union(*(_names(OPTIONAL[e]) for e in extras.EXTRAS))
    assert everything <= _names(OPTIONAL["test"])


def _hide(monkeypatch, *modules):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name in modules else real(name, *a))


def test_a_missing_module_is_one_line_naming_the_extra(monkeypatch):
    _hide(monkeypatch, "scipy")
    assert extras.missing("model-exchange") == ["scipy"]
    with pytest.raises(extras.UserError) as exc:
        extras.require("model-exchange", "the engine 'model-exchange'")
    assert str(exc.value) == ("the engine 'model-exchange' needs scipy, which is not installed: "
                              "pip install 'scara-cosim[model-exchange]'")
    _hide(monkeypatch, "scipy", "pythonfmu3")
    with pytest.raises(extras.UserError, match=r"needs pythonfmu3 and scipy, which are not installed"):
        extras.require("model-exchange", "x")


def test_run_with_the_model_exchange_engine_without_scipy_exits_2_with_one_line(monkeypatch, tmp_path, capsys):
    _hide(monkeypatch, "scipy")
    out = tmp_path / "me"
    assert main(["run", "--engine", "model-exchange", "--out", str(out), "--set", "experiment.stop_time=1"]) == 2
    captured = capsys.readouterr()
    assert captured.err.splitlines() == ["scara-cosim run: error: the engine 'model-exchange' needs scipy, which is "
                                         "not installed: pip install 'scara-cosim[model-exchange]'"]
    assert captured.out == "" and not out.exists()


def test_bench_skips_the_solve_ivp_loop_without_scipy(monkeypatch, tmp_path):
    from scara_cosim.bench.common import Config
    from scara_cosim.bench.items import solve_ivp
    _hide(monkeypatch, "scipy")
    res = solve_ivp.item_solve_ivp(Config(True, tmp_path))
    assert res["skipped"] == ("the solve_ivp loop needs scipy, which is not installed: "
                              "pip install 'scara-cosim[bench]'")
    assert "error" not in res and res["headline"]["value"] is None
