"""The scripts in examples/ run as a user runs them (a fresh interpreter, from another folder)."""
from __future__ import annotations

import re
import subprocess
import sys

import pytest

import orch_helpers as H
import scara_cosim


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


def test_quickstart(fmu_dir, tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, str(H.ROOT / "examples" / "quickstart.py"), "--fmus", str(fmu_dir),
                           "--out", str(out), "--stop-time", "2"], capture_output=True, text=True,
                          cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("thesis-fig13: converged")
    assert lines[1].startswith("201 rows at the plant rate")
    zoh = scara_cosim.analyze("thesis-fig13")["models"]["zoh"]
    assert lines[2] == (f"zoh model: spectral radius {zoh['spectral_radius']:.4f}, prediction converged, "
                        f"largest stable Ts = {zoh['max_stable_ts']:.4g} s")
    sweep = [re.fullmatch(r"Ts = (\S+) s: (\w+)", line) for line in lines[3:]]
    assert [m.group(1) for m in sweep] == ["0.010", "0.020", "0.030", "0.040"]
    assert sweep[0].group(2) == "converged"                  # the thesis' Fig. 13 design
    assert (out / "tracking.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [line.split()[1] for line in (out / "sweep_outcomes.txt").read_text().splitlines()] == \
        [m.group(2) for m in sweep]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]      # nothing else written in the cwd


def test_the_pd_controller_example_builds_and_its_torque_is_the_pd_law(fmu_dir, tmp_path):
    """examples/pd_controller: the one build command, then the loop of docs/foreign.md; every sampled torque is
    kp (q_d - q) + kd (v_d - qd) of the angles and rates the master gave it (a second computation, in numpy)."""
    import numpy as np
    if subprocess.run(["sh", "-c", "command -v gcc || command -v cc"], capture_output=True).returncode != 0:
        pytest.skip("no C compiler: the example FMU cannot be built")
    proc = subprocess.run([sys.executable, str(H.ROOT / "examples" / "pd_controller" / "build.py")],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "wrote PdController.fmu"
    res = scara_cosim.simulate("thesis-fig13", overrides={"experiment.stop_time": 2, "controller.kp1": 300},
                               controller_fmu=tmp_path / "PdController.fmu", fmus=fmu_dir)
    assert res.outcome == "converged"
    d = res.data
    t = d["time"]
    kp, kd, w = (300.0, 200.0), (80.0, 40.0), 1.0
    for i, (off, amp) in enumerate(((0.0, 1.0), (2.0, 1.0))):
        q_d, v_d = off - amp * np.cos(w * t), amp * w * np.sin(w * t)
        law = kp[i] * (q_d - d[f"q{i + 1}"]) + kd[i] * (v_d - d[f"qd{i + 1}"])
        assert np.allclose(d[f"tau{i + 1}"], law, rtol=1e-12, atol=1e-9)      # direct feedthrough at each t_k
    assert res.summary["sample_semantics"].startswith("direct feedthrough")
