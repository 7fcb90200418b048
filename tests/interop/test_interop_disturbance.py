"""The three-FMU system (plant, controller, TorqueDisturbance) in libcosim and in the SSP export.

libcosim steps every FMU Jacobi-style.  The disturbance has no inputs, so it hands the plant
d(t_n) over [t_n, t_(n+1)) in every master; with computation_delay = true the whole system's
outputs do not depend on the current inputs, and libcosim's rows must equal ours to 1e-9."""
from __future__ import annotations

import zipfile

import numpy as np
import pytest

from interop_helpers import col, libcosim, load, max_diff, ours, system
from scara_cosim.interop import ssp

TOL = 1e-9
DISTURBED = {
    "noise": ["disturbance.kind=noise", "disturbance.amplitude1=3", "disturbance.amplitude2=2",
              "disturbance.bandwidth=5", "disturbance.seed=4", "disturbance.t_start=0.505"],
    "sine+effects": ["disturbance.kind=sine", "disturbance.amplitude1=40", "disturbance.amplitude2=-15",
                     "disturbance.frequency=1.3", "disturbance.phase=0.4", "experiment.plant_substeps=2",
                     "controller.noise_q=1e-4", "controller.noise_seed=9", "controller.encoder_counts=8192",
                     "controller.rate_source=1", "controller.tau_max1=100", "plant.payload=2"],
}

pytestmark = pytest.mark.usefixtures("need_libcosim")


@pytest.mark.parametrize("case", DISTURBED)
def test_libcosim_runs_the_three_fmu_system_as_ours(fmu_dir, case):
    sc = load(DISTURBED[case] + ["controller.computation_delay=true"], stop_time=3.0)
    mine = ours(fmu_dir, sc, "gauss-seidel")
    assert np.array_equal(mine, ours(fmu_dir, sc, "jacobi"))
    assert np.max(np.abs(mine[:, col("d1")])) > 1.0                 # the disturbance acts
    for wiring in ("ssp", "manual") if sc.experiment["plant_substeps"] == 1 else ("ssp",):
        d, where = max_diff(libcosim(fmu_dir, sc, wiring), mine)
        print(f"{case}: libcosim ({wiring}) vs ours: max |diff| = {d:.3g} ({where})")
        assert d <= TOL, (wiring, where, d)


def test_the_ssp_of_a_disturbed_scenario_holds_three_components_and_their_connections(fmu_dir, tmp_path):
    sc = load(DISTURBED["noise"])
    s = system(sc, fmu_dir)
    out = ssp.export(s, tmp_path / "sys.ssp")
    with zipfile.ZipFile(out) as zf:
        names = set(zf.namelist())
        text = zf.read(ssp.SSD_NAME)
    assert "resources/TorqueDisturbance.fmu" in names
    assert ssp.schema_problems(text) == []
    params = ssp.read_parameters(text)
    assert params["disturbance"]["kind"] == ("Integer", "3") and params["disturbance"]["seed"] == ("Integer", "4")
    to_plant = [("disturbance", "d1", "plant", "tau_dist1"), ("disturbance", "d2", "plant", "tau_dist2")]
    assert [c for c in ssp.connections(s) if c[0] == "disturbance"] == to_plant
    for a, ca, b, cb in to_plant:
        assert f'startElement="{a}" startConnector="{ca}" endElement="{b}" endConnector="{cb}"'.encode() in text
    # without the section: two components, as before
    plain = ssp.export(system(load(), fmu_dir), tmp_path / "plain.ssp")
    with zipfile.ZipFile(plain) as zf:
        assert "resources/TorqueDisturbance.fmu" not in zf.namelist()
        assert b'name="disturbance"' not in zf.read(ssp.SSD_NAME)
