"""What every benchmark item uses: the configuration, side-by-side timing, statistics, tables, a recording sink.

Timing rules (the machine is shared and noisy): the contenders of an item are
measured side by side in the same process (or the same parent), alternating
round by round (``alternate``: the order rotates every round), after one
warm-up round that is not counted; medians are reported, with min and max.
Nothing here asserts on speed: a target that is missed is reported as missed.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Sequence

if TYPE_CHECKING:
    from scara_cosim.engines import Session

ITEMS = ("overhead", "floor", "foreign", "libcosim", "solve_ivp", "growth", "sweep", "startup", "refine", "early")
TITLES = {
    "overhead": "FMI overhead (co-simulation / direct in-process loop)",
    "floor": "FMI overhead in units of pythonfmu's floor (a trivial FMU's call)",
    "foreign": "Another tool's controller in the loop (native C PD / ours, per sample)",
    "libcosim": "Peer master (libcosim / ours, same FMUs and step)",
    "solve_ivp": "Hand-written solve_ivp loop / ours, at equal accuracy",
    "growth": "Cost growth with run length (time per sample, peak RSS)",
    "sweep": "Sweep throughput (cells per second)",
    "startup": "Start-up (subprocesses, end to end)",
    "refine": "Refined stability maps against brute force",
    "early": "Maps with early decisions against full-length cells",
}


@dataclass
class Config:
    """One bench run's settings: quick (smoke-test sizes) or full, and the FMU folder."""

    quick: bool
    fmu_dir: Path

    def pick(self, full: Any, quick: Any) -> Any:
        return quick if self.quick else full

    @property
    def paths(self) -> Dict[str, Path]:
        from scara_cosim.fmutools.fmu_files import default_paths
        return default_paths(self.fmu_dir)


def say(text: str) -> None:
    print(f"bench: {text}", file=sys.stderr, flush=True)


def median(xs: Sequence[float]) -> float:
    import statistics  # not at the top: the CLI imports ITEMS from here for its --help
    return float(statistics.median(xs)) if xs else float("nan")


def stats(xs: Sequence[float]) -> Dict[str, Any]:
    return {"median": median(xs), "min": min(xs) if xs else None, "max": max(xs) if xs else None,
            "n": len(xs), "all": list(xs)}


def alternate(contenders: Dict[str, Callable[[], float]], repeats: int, warmup: int = 1) -> Dict[str, List[float]]:
    """Run every contender once per round (each returns its own wall time in seconds), the
    starting contender rotating from round to round; the first ``warmup`` rounds are not kept."""
    names = list(contenders)
    times: Dict[str, List[float]] = {n: [] for n in names}
    for rnd in range(warmup + repeats):
        shift = rnd % len(names)
        for name in names[shift:] + names[:shift]:
            wall = contenders[name]()
            if rnd >= warmup:
                times[name].append(wall)
    return times


def table(caption: str, columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> Dict[str, Any]:
    return {"caption": caption, "columns": list(columns), "rows": [[_cell(v) for v in r] for r in rows]}


def _cell(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if v != v:
            return "-"
        a = abs(v)
        if a == 0:
            return "0"
        if a >= 1e5 or a < 1e-3:
            return f"{v:.2e}"
        if a >= 100:
            return f"{v:.0f}"
        if a >= 10:
            return f"{v:.1f}"
        return f"{v:.3g}" if a < 1 else f"{v:.2f}"
    return str(v)


def default_scenario(sets: Sequence[str] = ()):
    from scara_cosim.system import scenario
    return scenario.load(None, list(sets))


def n_samples(sc) -> int:
    return int(round(sc.experiment["stop_time"] / sc.Ts))


class Recorder:
    """A master sink that keeps every row: time, then the system's columns (for our arm: the plant's,
    the controller's and the disturbance's outputs, system.arm.COLUMNS)."""

    def __init__(self):
        self.rows: List[tuple] = []

    def __call__(self, t, row) -> bool:
        self.rows.append((t,) + tuple(row))
        return True

    def array(self):
        import numpy as np
        return np.array(self.rows)


def quiet(line: str) -> None:
    pass


def session(cfg: Config, engine: str = "fmpy") -> "Session":
    """An engine session (engines.Session) on the bench's FMUs, printing nothing: one master whose
    instances are reused (reset) from run to run, as a sweep's worker has it."""
    from scara_cosim import engines
    return engines.Session(engine, paths=cfg.paths, echo=quiet)


def vm_rss_kb(pid: "int | str" = "self") -> int:
    """Resident set size [KiB] of process ``pid`` now (Linux /proc; 0 where unavailable)."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0



def json_default(x: Any) -> Any:
    if isinstance(x, set):
        return sorted(x)
    if isinstance(x, Path):
        return str(x)
    if hasattr(x, "item"):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")

