"""The API's robustness studies (the arm as it is built; docs/robustness.md): ``study_band``, ``study_chattering``,
``study_encoder``, ``study_estimators`` (``scara-cosim study band|chattering|encoder|estimators``)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, Optional, Sequence, Tuple, Union, cast


def _fmus(fmu_dir: Union[str, Path, None], quiet: bool) -> Path:
    from scara_cosim.fmutools import build
    return Path(build.ensure_fmus(None if fmu_dir is None else Path(fmu_dir), quiet))


def _folder(out: Union[str, Path, None]) -> Optional[Path]:
    """A study's output folder, created and checked to be writable (ScenarioError otherwise)."""
    if out is None:
        return None
    from scara_cosim.cosim import runner
    return runner.prepare_folder(Path(out))


def study_band(out: Union[str, Path, None] = None, ts: str = "0.005:0.1:9",
               amplitude: Sequence[float] = (1.0, 1.0), stop_time: float = 20.0,
               fmu_dir: Union[str, Path, None] = None, quiet: bool = True,
               laws: Optional[str] = None) -> Dict[str, Any]:
    """The quasi-sliding band against Ts (``scara-cosim study band``; docs/robustness.md).

    ``ts``: "START:STOP:COUNT" [s], log-spaced, at least a decade; ``amplitude``: constant
    disturbance torques (d1, d2) [N.m]; ``laws``: "all" (None) or a comma list of laws by name or number;
    ``out``: folder for band.csv/.json/.png (None: nothing written).  Returns {"rows", "fits"} (max |s|
    [rad/s] per run; slopes with standard errors and their Ts interval)."""
    from scara_cosim.studies import band
    band.check_options(ts, list(amplitude))                     # before the FMUs are built
    band.parse_laws(laws)
    fmus = _fmus(fmu_dir, quiet)
    return band.band_study(_folder(out), fmus, ts, cast(Tuple[float, float], tuple(amplitude)), stop_time, quiet,
                           laws)


def study_chattering(out: Union[str, Path, None] = None, stop_time: float = 20.0,
                     fmu_dir: Union[str, Path, None] = None, quiet: bool = True) -> Dict[str, Any]:
    """The thesis' Fig. 19 chattering under each sampling effect (``scara-cosim study chattering``).

    Returns {"rows", "explains"}: per design, setup and effect the outcome, the share of the tail
    outside the layer and max |s| / phi; per effect whether it reproduces the thesis' outcomes."""
    from scara_cosim.studies import chattering
    fmus = _fmus(fmu_dir, quiet)
    return chattering.chattering_study(_folder(out), fmus, stop_time, quiet)


def study_encoder(out: Union[str, Path, None] = None, ts: str = "0.005:0.2:9", bits: str = "8:20:2",
                  stop_time: float = 20.0, fmu_dir: Union[str, Path, None] = None,
                  quiet: bool = True) -> Dict[str, Any]:
    """max |e| over the tail [rad] and the outcome over encoder bits x Ts, rates by difference
    (``scara-cosim study encoder``)."""
    from scara_cosim.studies import encoder_map, robust_runs
    robust_runs.log_grid(ts, "--ts")
    encoder_map.parse_bits(bits)
    fmus = _fmus(fmu_dir, quiet)
    return encoder_map.encoder_study(_folder(out), fmus, ts, bits, stop_time=stop_time, quiet=quiet)


def study_delay(out: Union[str, Path, None] = None, scenario: Optional[str] = None,
                fractions: str = "0,0.25,0.5,0.75,1",
                bisections: int = 6, map_cells: int = 16, maps: bool = True, workers: int = 0,
                fmu_dir: Union[str, Path, None] = None, quiet: bool = True) -> Dict[str, Any]:
    """Each law's largest stable lambda Ts [-] against the delay fraction d [-] (``scara-cosim study delay``).

    ``fractions``: the d of the co-simulated points, "0,0.5,1"; ``bisections``: steps per point;
    ``map_cells``: N x N cells of each law's map in the delayed setup (``maps`` False: none);
    ``out``: folder for delay.json/.csv/.png (None: nothing written, no maps).  Returns
    {"curves", "points", "limits_at", "maps", ...} (docs/analysis.md)."""
    from scara_cosim.cosim import runner
    from scara_cosim.errors import UserError
    from scara_cosim.fmutools import build
    from scara_cosim.studies import delay, grid
    from scara_cosim.system import scenario as scenario_mod

    ds = delay.parse_fractions(fractions)
    if not (isinstance(bisections, int) and 1 <= bisections <= 20):
        raise UserError(f"--bisections {bisections!r} must be an integer in [1, 20]")
    if not (isinstance(map_cells, int) and 2 <= map_cells <= 100):
        raise UserError(f"--map-cells {map_cells!r} must be an integer in [2, 100]")
    grid.check_workers(workers)
    sc = scenario_mod.load(scenario, ())
    folder = None if out is None else runner.prepare_folder(Path(out))
    fmus = Path(build.ensure_fmus(None if fmu_dir is None else Path(fmu_dir), quiet))
    return delay.study(folder, fmus, sc, ds, bisections, map_cells, workers, maps, quiet, scenario)


def study_estimators(out: Union[str, Path, None] = None, ts: str = "0.005:0.2:9", lam: str = "1:60:8",
                     stop_time: float = 20.0, fmu_dir: Union[str, Path, None] = None,
                     quiet: bool = True) -> Dict[str, Any]:
    """Each rate estimator under a 12-bit encoder with noise (``scara-cosim study estimators``;
    docs/robustness.md): the thesis' five designs, the band against Ts and a Ts x lambda map.

    ``ts`` [s], ``lam`` [1/s]: "START:STOP:COUNT", log-spaced.  Returns {"designs", "band", "map",
    "summary", "answer"} (answer: the estimator to use and the Ts [s] where it stops being enough)."""
    from scara_cosim.studies import estimators, robust_runs
    robust_runs.log_grid(ts, "--ts")
    robust_runs.log_grid(lam, "--lambda")
    fmus = _fmus(fmu_dir, quiet)
    return estimators.study(_folder(out), fmus, ts, lam, stop_time, quiet)


def study_chart(band_dir: Union[str, Path], delay_dir: Union[str, Path], out: Union[str, Path, None] = None,
                ts: float = 0.0224) -> Dict[str, Any]:
    """The chart for choosing a law and Ts (``scara-cosim study chart``; docs/robustness.md section 4a): per
    law, the largest stable lambda Ts at each d of a finished ``study delay`` folder against the band at the
    Ts [s] nearest ``ts`` of a finished ``study band`` folder; chart.json and chart.png into ``out``."""
    from scara_cosim.studies import law_chart
    if not (ts > 0 and math.isfinite(ts)):
        from scara_cosim.errors import UserError
        raise UserError(f"--at-ts {ts!r} must be a sampling period > 0 [s]")
    result = law_chart.chart(Path(band_dir), Path(delay_dir), ts)
    folder = _folder(out)
    if folder is not None:
        law_chart.write(folder, result)
    return result
