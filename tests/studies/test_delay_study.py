"""studies/delay.py (``scara-cosim study delay``): the bisection, and its co-simulated limits against
the analysis (issue 15)."""
from __future__ import annotations

import math

import pytest

import orch_helpers as H
from scara_cosim.cli.main import main
from scara_cosim.studies import delay


class _Fake:
    """A run whose outcome is "converged" below lambda Ts = limit: what a bisection must find."""

    def __init__(self, limit):
        self.limit, self.xs = limit, []

    def __call__(self, sc):
        x = sc.controller["lambda"] * sc.controller["Ts"]
        self.xs.append(x)
        return "converged" if x < self.limit else "chattering"


@pytest.mark.parametrize("limit,predicted", [(0.7, 0.7), (0.7, 0.2), (0.7, 3.0), (2.0, 1.0)])
def test_bisection_brackets_the_limit_wherever_the_prediction_is(limit, predicted):
    base = H.load(None, []).as_dict()
    run = _Fake(limit)
    row = delay.bisect(run, base, "thesis", 0.5, predicted, steps=8)
    assert row["note"] == "bisected" and row["lo"] < limit <= row["hi"]
    assert row["hi"] / row["lo"] < 1.05 and row["runs"] == len(run.xs)


def test_no_stable_and_no_limit_are_one_run_each():
    base = H.load(None, []).as_dict()
    row = delay.bisect(_Fake(0.0), base, "thesis", 1.0, None, steps=8)
    assert row["runs"] == 1 and row["lo"] is None and row["hi"] == 0.02
    row = delay.bisect(_Fake(100.0), base, "implicit", 0.0, math.inf, steps=8)
    assert row["runs"] == 1 and row["lo"] == delay.X_TOP and row["predicted"] == "inf"


def test_cosimulated_limits_match_the_analysis(tmp_path_factory):
    """At d = 0.5: the thesis' limit 0.334 and the predictor's 1.155 (zoh's), each bracketed by
    co-simulations of the arm within 3 % (the co-simulated limit sits at most ~1.5 % below: next to
    the limit the loop decays too slowly for any finite run).  Only these two laws are bisected here; every
    law goes through the whole study in tests/studies/test_every_law.py."""
    fmu_dir = H.built_fmus(tmp_path_factory)
    res = delay.study(None, fmu_dir, H.load(None, [], stop_time=20.0), fractions=(0.5,), steps=4,
                      with_maps=False, law_names=("thesis", "predictor"))
    pts = {p["law"]: p for p in res["points"]}
    assert list(pts) == ["thesis", "predictor"]
    for law, want in (("thesis", 0.33430), ("predictor", 2 / math.sqrt(3))):
        p = pts[law]
        assert p["note"] == "bisected", p
        assert p["lo"] < 1.03 * want and p["hi"] > 0.97 * want, p
        assert res["limits_at"][law]["0.5"] == pytest.approx(want, rel=1e-4)
    assert res["curves"]["implicit"][0] == "inf" and res["curves"]["thesis"][-1] is None


@pytest.mark.parametrize("argv,words", [
    (["--d", "0,2"], "--d '0,2' must be"),
    (["--map-cells", "1"], "--map-cells 1 must be"),
    (["--bisections", "0"], "--bisections 0 must be"),
])
def test_bad_options_exit_2_with_one_line(tmp_path, capsys, argv, words):
    assert main(["study", "delay", "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]
    assert not (tmp_path / "o").exists()
