"""``scara-cosim sweep``: stability maps over one or two parameters."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scara_cosim.cli.options import add_fmus_argument, add_foreign_arguments, add_role_argument, add_set_argument
from scara_cosim.cosim import setups
from scara_cosim.errors import UserError
from scara_cosim.studies import early_compare

HELP = """\
Sweep one or two plant/controller parameters over a grid; every cell is a
co-simulation classified as 'run' classifies it (converged, chattering,
diverged). Writes into DIR (default results/sweep-<scenario>-<setup>/):

  sweep.csv   one row per cell: the parameters, outcome, tail error and sliding
              variable, time of divergence, wall time, status (done, failed, or
              inferred: a cell a refined sweep did not co-simulate)
  sweep.json  the grid, setup and base scenario (checked by --resume)
  map.png     the outcomes as a heat map, the analytic stability boundary of the
              setup's model drawn over it, the thesis' scenarios marked

Setups: thesis (Euler plant, model 'euler'), continuous (accurate plant, 'zoh',
the default), delayed (computation_delay = true, 'zoh_delay'). Each cell's
stop_time is rounded up to a whole number of samples, and by default made
longer where the cell's predicted loop is slow (spectral radius near 1): long
enough for its slowest mode to decay or grow by 1e6, at most --max-stop-time
(default: 10 x the scenario's or 20000 samples, the longer); sweep.csv records
the stop_time each cell used.
--no-adaptive-stop runs every cell for the scenario's stop_time.
Each cell ends as soon as its outcome is decided (early decisions: the tail
test applied to the latest 20 % of the cell's stop time, with margins; a loop
of another tool's FMU, which no model describes, gets the longest stop time to
decide in); sweep.csv's stop_time is then when it stopped, budget the stop time
it had, decided_by the rule that ended it (growth, switching, floor, decay,
smooth; bound: a divergence bound; tail: it ran to its stop time).
--no-early-stop runs every cell to its stop time (sweep.csv as before, without
those columns). --compare-full checks the early decisions on this map: it also
sweeps every cell to its stop time, into DIR/full-length/, and writes
DIR/agreement.csv, every cell whose early outcome differs from its full-length
one (id, parameters, both outcomes, decided_by, stop_time, budget), and prints
the fraction of cells that agree.
--refine LEVELS (two axes): co-simulate every 2^LEVELS-th point of each axis
and every cell on the lines through them, then, level by level, only where
co-simulated outcomes differ; the cells between are inferred (sweep.csv column
'cell': ran | inferred, 'inferred_from': the corner cells; lighter in map.png).
A region smaller than 2^LEVELS steps inside one coarse block can be missed.
controller.law and controller.delay_fraction are parameters like any other.

examples:
  scara-cosim sweep --grid controller.Ts=0.005:0.2:40 --grid controller.lambda=1:60:40 --log controller.Ts
  scara-cosim sweep --grid controller.Ts=0.01:0.3:30 --setup thesis --workers 2
  scara-cosim sweep --grid controller.Ts=0.005:0.2:160 --grid controller.lambda=1:60:160 --log controller.Ts \
      --setup thesis --refine 5 --show-cosimulated     (a 160 x 160 map, about a tenth of it co-simulated)
  scara-cosim sweep ... --scheduler tcp://10.0.0.5:8786     (a Dask cluster; pip install 'scara-cosim[dask]')

SSP packages: SCENARIO may be a package of any tool (system.ssp, a folder, a .ssd): --grid
COMPONENT.NAME=START:STOP:COUNT sweeps a parameter of a component (by its name, or by its role:
controller.Ts), or its step (controller.step); with roles.controller and sample_period_parameter
in system.toml the controller's step follows its sample-period parameter. Each cell is judged on
the signals [outcome] names (tracking: converged, chattering, diverged; else completed or
failed); sweep.csv, sweep.json and map.png as above (no setup, no analytic boundary).
  scara-cosim sweep motor.ssp --grid controller.Ts=0.02:0.3:15
"""


def register(sub) -> None:
    p = sub.add_parser("sweep", help="stability map: co-simulate a grid of parameters",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", nargs="?", metavar="SCENARIO", help="base scenario name or .toml path "
                   "(default: thesis-fig13)")
    p.add_argument("--grid", action="append", default=[], metavar="SECTION.KEY=START:STOP:COUNT",
                   help="a swept parameter (once or twice), both ends included")
    p.add_argument("--log", action="append", default=[], metavar="SECTION.KEY",
                   help="space that grid logarithmically")
    add_set_argument(p, "override a base value (as in 'run')")
    p.add_argument("--setup", choices=setups.NAMES, default="continuous",
                   help="experimental setup (default: continuous)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=0, metavar="N", help="local worker processes (default: all cores)")
    g.add_argument("--scheduler", metavar="ADDRESS", help="run on the Dask cluster at ADDRESS (tcp://HOST:PORT)")
    p.add_argument("--out", type=Path, metavar="DIR", help="sweep folder")
    p.add_argument("--resume", action="store_true", help="complete an interrupted sweep in DIR")
    add_fmus_argument(p)
    add_foreign_arguments(p)
    add_role_argument(p)
    p.add_argument("--no-reuse", action="store_true",
                   help="re-instantiate the FMUs for every cell (slower; for benchmarks)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="do not draw map.png")
    p.add_argument("--refine", type=int, default=None, metavar="LEVELS",
                   help="adaptive refinement of a two-axis grid: co-simulate a coarse grid (every 2^LEVELS-th "
                        "point, its lines) and then only where outcomes differ; infer the rest")
    p.add_argument("--show-cosimulated", action="store_true",
                   help="mark the co-simulated cells in map.png (useful with --refine)")
    p.add_argument("--no-adaptive-stop", action="store_true",
                   help="run every cell for the scenario's stop_time (default: longer near stability limits)")
    p.add_argument("--no-early-stop", action="store_true",
                   help="run every cell to its stop time (default: end a cell once its outcome is decided)")
    p.add_argument("--compare-full", action="store_true",
                   help="also sweep every cell to its stop time (into DIR/full-length/) and list in "
                        "DIR/agreement.csv every cell whose early outcome differs")
    p.add_argument("--max-stop-time", type=float, default=None, metavar="T",
                   help="longest adaptive stop time of a cell [s] (default: 10 x the scenario's stop_time "
                        "or 20000 samples, the longer)")
    p.set_defaults(func=run)


def _package_sweep(args: argparse.Namespace) -> int:
    from scara_cosim.studies import package_sweep
    path = Path(args.scenario)
    out = args.out if args.out is not None else Path("results") / f"sweep-{path.stem}"
    rows = package_sweep.sweep(path, args.grid, args.log, args.sets, args.roles, out, progress=not args.quiet)
    names = [g.split("=", 1)[0].strip() for g in args.grid]
    if not args.no_plots:
        package_sweep.plot(out, rows, names, title=f"{path.name}: " + " x ".join(names))
    counts: dict = {}
    for r in rows:
        counts[r["outcome"] or r["stop_reason"]] = counts.get(r["outcome"] or r["stop_reason"], 0) + 1
    print(f"{len(rows)} cells: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
          + f"; results in {out}/ (sweep.csv" + ("" if args.no_plots else ", map.png") + ")")
    return 0


def run(args: argparse.Namespace) -> int:
    from scara_cosim import api
    from scara_cosim.studies import grid

    if args.scenario is not None:
        from scara_cosim.interop import ssp_system
        if ssp_system.is_package(args.scenario) and not ssp_system.has_our_models(Path(args.scenario)):
            return _package_sweep(args)

    if args.compare_full and args.no_early_stop:
        raise UserError("--compare-full compares early decisions with full-length cells: it cannot go with "
                        "--no-early-stop")
    out = args.out
    if out is None:      # the default folder is named after the base scenario: the request is checked first
        fmus = {k: str(v) for k, v in (("plant_fmu", args.plant_fmu), ("controller_fmu", args.controller_fmu))
                if v is not None}
        _, base = grid.plan(args.grid, args.log, args.scenario, args.sets, args.setup, args.workers, None, fmus)
        out = Path("results") / f"sweep-{base.name}-{args.setup}"
    def swept(folder: Path, early: bool):
        return api.sweep(args.scenario, grid=args.grid, log=args.log, overrides=args.sets, setup=args.setup,
                         out=folder, resume=args.resume, workers=args.workers, scheduler=args.scheduler,
                         fmus=args.fmus, progress=not args.quiet, reuse=not args.no_reuse,
                         adaptive_stop=not args.no_adaptive_stop, max_stop_time=args.max_stop_time,
                         controller_fmu=args.controller_fmu, plant_fmu=args.plant_fmu,
                         refine=args.refine, early_stop=early)
    try:
        table = swept(out, not args.no_early_stop)
        full = swept(out / early_compare.FULL_DIR, False) if args.compare_full else None
    except KeyboardInterrupt:
        print(f"scara-cosim sweep: interrupted; every finished cell is in {out}/sweep.csv"
              + (f" and {out / early_compare.FULL_DIR}/sweep.csv" if args.compare_full else "")
              + ": complete it with the same command and --resume", file=sys.stderr)
        return 130
    if not args.no_plots:
        from scara_cosim.studies import sweep_map
        sweep_map.plot_map(out, show_cosimulated=args.show_cosimulated)
    ran = "" if args.refine is None else f" ({sum(r.get('cell') == 'ran' for r in table)} co-simulated)"
    print(f"{len(table)} cells{ran}: " + ", ".join(f"{v} {k}" for k, v in sorted(table.counts.items()))
          + f"; results in {out}/ (sweep.csv" + ("" if args.no_plots else ", map.png") + ")")
    if full is not None:
        names = [g.split("=", 1)[0].strip() for g in args.grid]
        result = early_compare.compare({r["id"]: r for r in table}, {r["id"]: r for r in full}, names)
        print(early_compare.summary_line(result, early_compare.write_report(out, result, names)))
    return 0
