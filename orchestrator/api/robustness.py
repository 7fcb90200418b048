"""The API's studies: the robustness of the arm as it is built (docs/robustness.md): ``study_band``,
``study_chattering``, ``study_encoder``, ``study_estimators``, ``study_chart``; and each law's limit against
the computation delay (docs/analysis.md): ``study_delay`` (``scara-cosim study NAME``)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, Optional, Sequence, Tuple, Union, cast

from scara_cosim.api.keywords import FMU_DIR, QUIET, renamed

PathArg = Union[str, Path, None]


def _fmus(fmus: PathArg, progress: bool) -> Path:
    from scara_cosim.fmutools import build
    return Path(build.ensure_fmus(None if fmus is None else Path(fmus), not progress))


def _folder(out: PathArg) -> Optional[Path]:
    """A study's output folder, created and checked to be writable (ScenarioError otherwise)."""
    if out is None:
        return None
    from scara_cosim.cosim import runner
    return runner.prepare_folder(Path(out))


@renamed({**FMU_DIR, **QUIET})
def study_band(out: PathArg = None, ts: str = "0.005:0.1:9", amplitude: Sequence[float] = (1.0, 1.0),
               stop_time: float = 20.0, *, fmus: PathArg = None, progress: bool = False,
               laws: Optional[str] = None) -> Dict[str, Any]:
    """The quasi-sliding band against Ts (``scara-cosim study band``; docs/robustness.md).

    Args:
        out: folder for band.csv, band.json, band.png and band_laws.png (None: nothing written).
        ts: the Ts grid "START:STOP:COUNT" [s], log-spaced, at least a decade.
        amplitude: the constant disturbance torques (d1, d2) [N.m] (also the slow sine's amplitude).
        stop_time: simulated time of every run [s].
        fmus: a folder with the three FMUs (default: the project's, built when missing or stale).
        progress: a progress line per run on stderr.
        laws: "all" (None) or a comma list of laws by name or number, e.g. "0,3,4".

    Returns:
        {"rows", "fits"}: max |s| [rad/s] and max |e| [rad] per run; per law, setup, reference, disturbance
        and joint the log-log slope with its standard error and Ts interval [s], beside the derived band.

    Raises:
        ScenarioError: a bad grid, amplitude or law (one line), before anything is built or written.
    """
    from scara_cosim.studies import band
    band.check_options(ts, list(amplitude))                     # before the FMUs are built
    band.parse_laws(laws)
    folder = _fmus(fmus, progress)
    return band.band_study(_folder(out), folder, ts, cast(Tuple[float, float], tuple(amplitude)), stop_time,
                           not progress, laws)


@renamed({**FMU_DIR, **QUIET})
def study_chattering(out: PathArg = None, stop_time: float = 20.0, *, fmus: PathArg = None,
                     progress: bool = False) -> Dict[str, Any]:
    """The thesis' Fig. 19 chattering under each sampling effect (``scara-cosim study chattering``).

    Args:
        out: folder for chattering.csv, .json, .md and .png (None: nothing written).
        stop_time: simulated time of every run [s].
        fmus: a folder with the three FMUs (default: the project's, built when missing or stale).
        progress: a progress line per run on stderr.

    Returns:
        {"rows", "explains"}: per design, setup and effect the outcome, the share of the tail outside the
        layer [-] and max |s| / phi [-]; per effect whether it reproduces the thesis' outcomes.
    """
    from scara_cosim.studies import chattering
    folder = _fmus(fmus, progress)
    return chattering.chattering_study(_folder(out), folder, stop_time, not progress)


@renamed({**FMU_DIR, **QUIET})
def study_encoder(out: PathArg = None, ts: str = "0.005:0.2:9", bits: str = "8:20:2", stop_time: float = 20.0,
                  *, fmus: PathArg = None, progress: bool = False) -> Dict[str, Any]:
    """max |e| over the tail and the outcome over encoder bits x Ts, rates by backward difference
    (``scara-cosim study encoder``).

    Args:
        out: folder for encoder.csv, encoder.json and encoder.png (None: nothing written).
        ts: the Ts grid "START:STOP:COUNT" [s], log-spaced.
        bits: the encoder resolutions "FIRST:LAST:STEP" [bits]; the ideal (unquantised) row is added.
        stop_time: simulated time of every run [s].
        fmus: a folder with the three FMUs (default: the project's, built when missing or stale).
        progress: a progress line per run on stderr.

    Returns:
        {"rows", ...}: per bits and Ts the outcome and max |e| over the tail [rad].

    Raises:
        ScenarioError: a bad grid (one line), before anything is built or written.
    """
    from scara_cosim.studies import encoder_map, robust_runs
    robust_runs.log_grid(ts, "--ts")
    encoder_map.parse_bits(bits)
    folder = _fmus(fmus, progress)
    return encoder_map.encoder_study(_folder(out), folder, ts, bits, stop_time=stop_time, quiet=not progress)


@renamed({**FMU_DIR, **QUIET})
def study_delay(out: PathArg = None, scenario: Optional[str] = None, fractions: str = "0,0.25,0.5,0.75,1",
                bisections: int = 6, map_cells: int = 16, maps: bool = True, workers: int = 0, *,
                fmus: PathArg = None, progress: bool = False, stop_time: Optional[float] = None) -> Dict[str, Any]:
    """Each law's largest stable lambda Ts against the delay fraction d (``scara-cosim study delay``;
    docs/analysis.md).

    Args:
        out: folder for delay.json, delay.csv, delay_limits.png, delay_maps.png and maps/LAW/ (None:
            nothing written, and no maps).
        scenario: the base scenario (name or .toml path) for lambda, alpha, gamma, phi and the stop time
            (None: thesis-fig13).
        fractions: the delay fractions d [-] of the co-simulated points, e.g. "0,0.5,1", each in [0, 1].
        bisections: bisection steps in log lambda Ts per point, 1 to 20.
        map_cells: N x N cells of each law's map in the delayed setup (Ts 0.005-0.2 s x lambda 1-60 1/s),
            2 to 100.
        maps: False: no maps (Figure 2).
        workers: local worker processes of the maps (0: all cores).
        fmus: a folder with the three FMUs (default: the project's, built when missing or stale).
        progress: a progress line per point and a bar per map on stderr.
        stop_time: the shortest simulated time of every run [s] (default: the scenario's); each run is
            made longer where its predicted loop is slow (studies/adaptive_stop.py).

    Returns:
        {"curves", "points", "limits_at", "maps", "figures", ...}: the analysed limit [-] of each linear law
        on a grid of d, the co-simulated brackets [-] of every law, and the maps' outcome counts.

    Raises:
        ScenarioError: a bad option (one line), before anything is built or written.
    """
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
    sets = [] if stop_time is None else [f"experiment.stop_time={stop_time!r}"]
    sc = scenario_mod.load(scenario, sets)
    folder = None if out is None else runner.prepare_folder(Path(out))
    fmu_dir = Path(build.ensure_fmus(None if fmus is None else Path(fmus), not progress))
    return delay.study(folder, fmu_dir, sc, ds, bisections, map_cells, workers, maps, not progress, scenario)


@renamed({**FMU_DIR, **QUIET})
def study_estimators(out: PathArg = None, ts: str = "0.005:0.2:9", lam: str = "1:60:8", stop_time: float = 20.0,
                     *, fmus: PathArg = None, progress: bool = False) -> Dict[str, Any]:
    """Each rate estimator under a 12-bit encoder with noise (``scara-cosim study estimators``;
    docs/robustness.md): the thesis' five designs, the band against Ts and a Ts x lambda map.

    Args:
        out: folder for estimators.json, .md, estimators_*.csv and the two figures (None: nothing written).
        ts: the Ts grid "START:STOP:COUNT" [s], log-spaced.
        lam: the lambda grid of the map "START:STOP:COUNT" [1/s], log-spaced.
        stop_time: simulated time of every run [s].
        fmus: a folder with the three FMUs (default: the project's, built when missing or stale).
        progress: a progress line per run on stderr.

    Returns:
        {"designs", "band", "map", "summary", "answer"}; answer: the estimator to use and the Ts [s] where
        it stops being enough.

    Raises:
        ScenarioError: a bad grid (one line), before anything is built or written.
    """
    from scara_cosim.studies import estimators, robust_runs
    robust_runs.log_grid(ts, "--ts")
    robust_runs.log_grid(lam, "--lambda")
    folder = _fmus(fmus, progress)
    return estimators.study(_folder(out), folder, ts, lam, stop_time, not progress)


def study_chart(band_dir: Union[str, Path], delay_dir: Union[str, Path], out: PathArg = None,
                ts: float = 0.0224) -> Dict[str, Any]:
    """The chart for choosing a law and Ts (``scara-cosim study chart``; docs/robustness.md section 4a).

    Args:
        band_dir: a finished ``study band`` folder (band.json).
        delay_dir: a finished ``study delay`` folder (delay.json).
        out: folder for chart.json and chart.png (None: nothing written).
        ts: the sampling period [s] whose band is charted (the band grid's nearest).

    Returns:
        {"Ts", "lambda", "beta", "rows"}: per law, its largest stable lambda Ts [-] at each d of the delay
        study and its bands [rad/s] at Ts.

    Raises:
        ScenarioError: a folder without its study's table, or ts <= 0 (one line).
    """
    from scara_cosim.studies import law_chart
    if not (ts > 0 and math.isfinite(ts)):
        from scara_cosim.errors import UserError
        raise UserError(f"--at-ts {ts!r} must be a sampling period > 0 [s]")
    result = law_chart.chart(Path(band_dir), Path(delay_dir), ts)
    folder = _folder(out)
    if folder is not None:
        law_chart.write(folder, result)
    return result
