"""Every control law in every study and figure that takes a law, at smoke sizes (short runs, 2 x 2 grids).

A law without a linear model (super-twisting) has no predicted boundary: its maps are drawn from the
co-simulation alone and say so on the figure; the linear laws' maps carry the predicted lines.
"""
from __future__ import annotations

import json

import pytest

import orch_helpers as H
from scara_cosim import api
from scara_cosim.analysis import laws
from scara_cosim.cli.main import main
from scara_cosim.plots.common import pyplot
from scara_cosim.studies import map_agreement, sweep_map

PNG = b"\x89PNG\r\n\x1a\n"
LAWS = list(range(len(laws.LAWS)))


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


@pytest.fixture(scope="module")
def delay_dir(fmu_dir, tmp_path_factory):
    """study delay at smoke size (one d, one bisection, 2 x 2 maps, 1 s runs), every law: its folder."""
    out = tmp_path_factory.mktemp("delay") / "study"
    res = api.study_delay(out, fractions="0", bisections=1, map_cells=2, workers=1, fmus=fmu_dir, stop_time=1.0)
    assert {p["law"] for p in res["points"]} == set(laws.LAWS)
    return out


@pytest.fixture(scope="module")
def band_dir(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("band") / "study"
    res = api.study_band(out, ts="0.01:0.1:3", stop_time=1.0, fmus=fmu_dir, laws="all")
    assert {f["law"] for f in res["fits"]} == set(LAWS)
    return out


def _is_png(path):
    return path.is_file() and path.read_bytes()[:8] == PNG and path.stat().st_size > 5000


def _drawn(folder):
    """(contour sets, notes) that sweep_map.draw puts on an axes for the sweep in ``folder`` (notes: its texts
    other than the thesis scenarios' labels)."""
    plt = pyplot()
    fig, ax = plt.subplots()
    try:
        sweep_map.draw(ax, folder)
        from matplotlib.contour import ContourSet
        return [c for c in ax.get_children() if isinstance(c, ContourSet)], [t.get_text() for t in ax.texts
                                                                                  if not t.get_text().startswith("fig")]
    finally:
        plt.close(fig)


def test_the_delay_study_draws_every_laws_map(delay_dir):
    assert _is_png(delay_dir / "delay_limits.png") and _is_png(delay_dir / "delay_maps.png")
    table = json.loads((delay_dir / "delay.json").read_text())
    assert set(table["maps"]) == set(laws.LAWS)
    assert all(sum(c.values()) == 4 for c in table["maps"].values())            # 2 x 2 cells each
    for law in laws.LAWS:
        contours, texts = _drawn(delay_dir / "maps" / law)
        if law in laws.LINEAR:
            assert contours and not texts, law                                  # the predicted lines
        else:
            assert not contours and texts == [f"law {law} is not linear: no predicted boundary "
                                              "(co-simulation only)"]


@pytest.mark.parametrize("law", LAWS)
def test_a_sweep_map_of_every_law(fmu_dir, tmp_path, law):
    out = tmp_path / "sweep"
    table = api.sweep(grid={"controller.Ts": (0.01, 0.1, 2), "controller.lambda": (2, 10, 2)}, setup="delayed",
                      overrides={"experiment.stop_time": 1, "controller.law": law}, out=out, fmus=fmu_dir,
                      workers=1, adaptive_stop=False)
    assert len(table) == 4 and all(r["status"] == "done" for r in table)
    assert _is_png(sweep_map.plot_map(out))
    meta = json.loads((out / "sweep.json").read_text())
    why = sweep_map.no_prediction(meta["scenario"], meta["grid"])
    agree = map_agreement.agreement(out)
    if laws.LAWS[law] in laws.LINEAR:
        assert why is None and agree["cells"] == 4 and agree["unpredicted"] == 0
    else:
        assert why == "law super-twisting is not linear: no predicted boundary"
        assert agree["cells"] == 0 and agree["unpredicted"] == 4


def test_the_band_study_and_the_chart_take_every_law(band_dir, delay_dir, tmp_path):
    assert _is_png(band_dir / "band_laws.png")
    res = api.study_chart(band_dir, delay_dir, tmp_path / "chart", ts=0.01)
    assert [r["law"] for r in res["rows"]] == LAWS
    assert _is_png(tmp_path / "chart" / "chart.png")
    st = res["rows"][-1]
    assert st["name"] == "super-twisting" and st["limits"]["0"]["source"] == "co-simulation"


@pytest.mark.parametrize("law", LAWS)
def test_a_run_of_every_law_draws_the_thesis_figures(fmu_dir, tmp_path, law):
    res = api.simulate(overrides={"experiment.stop_time": 1, "controller.law": law}, out=tmp_path / "run",
                       fmus=fmu_dir, plots=True)
    assert res.outcome == "converged" and len(res.figures) == 6
    assert all(_is_png(f) for f in res.figures)


@pytest.mark.parametrize("law", LAWS)
def test_analyze_every_law(capsys, law):
    code = main(["analyze", "--law", str(law), "--json"])
    out, err = capsys.readouterr()
    if laws.LAWS[law] in laws.LINEAR:
        assert code == 0 and err == ""
        assert json.loads(out)["models"]
    else:
        assert code == 2 and out == ""
        assert err.splitlines() == ["scara-cosim analyze: error: controller.law 'super-twisting' is not linear "
                                    "inside a layer: no linear analysis (its conditions are warnings of the "
                                    "scenario, its limits co-simulated by study delay)"]

