"""Helpers shared by the orchestrator tests (test_scenario, test_master, test_runner, test_cli_run).

Not a conftest: each test module defines its own fixtures with these, e.g.

    @pytest.fixture(scope="module")
    def fmu_dir(tmp_path_factory):
        return orch_helpers.built_fmus(tmp_path_factory)

``built_fmus`` builds both FMUs once per test process (into a pytest temporary
folder, never into the project's fmus/) and returns that folder.
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from scara_cosim import engines
from scara_cosim.cosim import results
from scara_cosim.fmutools import build
from scara_cosim.system import scenario
from scara_cosim.system.arm import COLUMNS

ROOT = Path(__file__).resolve().parent.parent

_BUILT: Dict[str, List[build.Built]] = {}


def built(tmp_path_factory) -> List[build.Built]:
    """The FMUs (build.build_all), built once per test process into one folder that no test writes into."""
    if "fmus" not in _BUILT:
        out = tmp_path_factory.mktemp("orch_fmus")
        fmus = build.build_all(out)
        assert sorted(b.model for b in fmus) == sorted(build.MODELS)
        _BUILT["fmus"] = fmus
    return _BUILT["fmus"]


def built_fmus(tmp_path_factory) -> Path:
    """Folder holding ScaraPlant.fmu and DsmcController.fmu, built once per test process."""
    return built(tmp_path_factory)[0].path.parent


def make_master(fmu_dir: Path) -> engines.Session:
    """An engine session (our master) on the FMUs in ``fmu_dir``, printing nothing: ``m.simulate(sc, folder)``
    runs a scenario with instances reused from run to run."""
    return engines.Session("fmpy", fmu_dir)


def load(name: Optional[str] = None, sets: Iterable[str] = (), stop_time: Optional[float] = 2.0):
    """A validated scenario (default: thesis-fig13) with ``sets``; stop_time overridden unless None."""
    extra = [] if stop_time is None else [f"experiment.stop_time={stop_time!r}"]
    return scenario.load(name, extra + list(sets))


def read_csv(path: Path) -> Tuple[List[str], np.ndarray]:
    """(header, rows) of a result CSV as written."""
    with open(path, encoding="ascii") as fh:
        header = fh.readline().rstrip("\n").split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return header, data


def table(folder: Path) -> np.ndarray:
    """result.csv of ``folder`` as read back, its columns checked to be COLUMNS in order."""
    header, data = read_csv(Path(folder) / results.RESULT)
    assert header == list(COLUMNS)
    return data


def cosim(sc, folder: Path, fmu_dir: Path, master: Optional[engines.Session] = None):
    """Run ``sc`` into ``folder`` (through ``master``, else a session of its own): (summary, result.csv rows)."""
    if master is None:
        with make_master(fmu_dir) as m:
            summary = m.simulate(sc, folder)
    else:
        summary = master.simulate(sc, folder)
    assert summary["complete"] and summary["stop_reason"] == "completed", summary["message"]
    return summary, table(folder)


def run(tmp_path: Path, fmu_dir: Path, name: str, sets: Iterable[str], stop_time: Optional[float] = 2.0):
    """thesis-fig13 with ``sets`` (and ``stop_time``) run into ``tmp_path / name``: (scenario, result.csv rows)."""
    sc = load(None, sets, stop_time)
    return sc, cosim(sc, tmp_path / name, fmu_dir)[1]


def assert_equal_to(a: np.ndarray, b: np.ndarray, tol: float, columns: Sequence[str] = COLUMNS) -> None:
    """Every column of ``a`` equals ``b`` to ``tol`` (relative and absolute), naming the worst column."""
    assert a.shape == b.shape, (a.shape, b.shape)
    bad = []
    for i, name in enumerate(columns):
        d = np.abs(a[:, i] - b[:, i])
        lim = tol + tol * np.abs(b[:, i])
        if not np.all(d <= lim):
            bad.append(f"{name}: max |diff| {d.max():.3e}")
    assert not bad, "; ".join(bad)


def max_diff(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)))


def folder_files(folder: Path) -> List[str]:
    """Names in ``folder`` (hidden ones included), sorted; [] for a folder that does not exist."""
    folder = Path(folder)
    return sorted(p.name for p in folder.iterdir()) if folder.exists() else []


# -- bad scenarios: shared by test_scenario (scenario.load) and test_cli_run (the CLI) ---------

# One case per bad input: (how it is given, what is given, fragments the one-line message must contain).
# how: "file" (TOML text written to a file), "set" (one --set or a list of them), "missing" (a path
# that does not exist), "name" (a scenario name).
BAD = [
    ("file", "[experment]\nname = 'x'\n",
     ["unknown section [experment]", "did you mean 'experiment'", "allowed: experiment, master, plant, controller"]),
    ("file", "[controller]\nlamda = 3\n", ["unknown key controller.lamda", "did you mean 'lambda'"]),
    ("set", "controller.lamda=3", ["unknown key controller.lamda", "did you mean 'lambda'"]),
    ("file", "[controller]\nTs = 'fast'\n", ["controller.Ts = 'fast' must be a number in (0, inf)"]),
    ("set", "plant.integrator=0.5", ["plant.integrator = 0.5 must be an integer in {0, 1}"]),
    ("set", "controller.computation_delay=1", ["controller.computation_delay = 1 must be true or false"]),
    ("set", "experiment.plant_substeps=2.5", ["experiment.plant_substeps = 2.5 must be an integer >= 1"]),
    ("set", "controller.alpha=2.5", ["controller.alpha = 2.5 is outside (0, 2)"]),
    ("set", "controller.alpha=0", ["controller.alpha = 0 is outside (0, 2)"]),
    ("set", "plant.integrator=2", ["plant.integrator = 2 is not one of {0, 1}"]),
    ("set", "controller.Ts=nan", ["controller.Ts = nan is not a finite number"]),
    ("set", "controller.Ts=inf", ["controller.Ts = inf is not a finite number"]),
    ("set", "plant.q1_0=-inf", ["plant.q1_0 = -inf is not a finite number"]),
    ("set", "experiment.stop_time=nan", ["experiment.stop_time = nan is outside (0, inf) s"]),
    ("file", "[controller\nTs = 1\n", ["is not valid TOML", "line 1"]),
    ("file", "", ["is empty"]),
    ("file", "# nothing but a comment\n", ["is empty"]),
    ("missing", None, ["does not exist"]),
    ("name", "thesis-fig99", ["no scenario named 'thesis-fig99'", "did you mean 'thesis-fig29'", "shipped:"]),
    ("set", "controller.lambda", ["--set 'controller.lambda' must look like SECTION.KEY=VALUE"]),
    ("set", "lambda=3", ["--set 'lambda=3' must look like SECTION.KEY=VALUE"]),
    ("set", "contoller.lambda=3", ["unknown section 'contoller'", "did you mean 'controller'"]),
    ("set", "master.algorithm=jacobl", ["master.algorithm = 'jacobl' is not one of", "did you mean 'jacobi'"]),
    ("set", "experiment.stop_time=1.005", ["experiment.stop_time = 1.005 is not a whole number of samples",
                                           "controller.Ts = 0.01 s"]),
    ("set", "experiment.stop_time=0.005", ["shorter than one sample"]),
    ("set", "controller.Ts=0.013", ["experiment.stop_time = 20.0 is not a whole number of samples of controller.Ts "
                                    "= 0.013 s; the nearest that are: 19.994 or 20.007 s"]),
    ("set", "controller.Ts=1e-320", ["is not a finite number of samples"]),
    ("set", "experiment.name=a/b", ["experiment.name = 'a/b' must be"]),
    ("file", "controller = 3\n", ["[controller] must be a table"]),
    ("set", "plant.J2=-1", ["plant.J2 = -1 is outside [0, inf)"]),
    ("set", ["plant.M2=0", "plant.J2=0"], ["plant: J1, J2, M1, M2, L1, l1, l2 = ", "J22", "must be > 0"]),
    # the arm as it is built (issue 16): effects, payload, disturbance
    ("set", "controller.encoder_counts=-1", ["controller.encoder_counts = -1 is outside [0, 2147483647]"]),
    ("set", "controller.noise_q=-0.001", ["controller.noise_q = -0.001 is outside [0, inf)"]),
    ("set", "controller.tau_max2=-5", ["controller.tau_max2 = -5 is outside [0, inf)"]),
    ("set", "plant.payload=-7", ["plant: J1, J2, M1, M2, L1, l1, l2, L2, payload = ", "-7.0",
                                 "positive definite"]),
    ("set", "controller.payload=-6.3", ["controller (nominal model):", "payload", "positive definite"]),
    ("set", "disturbance.kind=7", ["disturbance.kind = 7 is not a profile", '3 or "noise"']),
    ("file", "[disturbance]\nkind = 'ramp'\n", ["disturbance.kind = 'ramp' is not a profile", '1 or "step"']),
    ("set", "disturbance.kind=stepp", ["disturbance.kind = 'stepp' is not a profile", "did you mean 'step'"]),
    ("set", "disturbance.bandwidth=0", ["disturbance.bandwidth = 0 is outside (0, inf)"]),
]
BAD_IDS = [f"{i:02d}-{how}" for i, (how, *_rest) in enumerate(BAD)]


def bad_args(how, what, tmp_path):
    """(scenario argument, --set list) for one BAD case."""
    if how == "file":
        path = tmp_path / "bad.toml"
        path.write_text(what, encoding="utf-8")
        return str(path), []
    if how == "missing":
        return str(tmp_path / "no-such.toml"), []
    if how == "name":
        return what, []
    return None, list(what) if isinstance(what, list) else [what]
