"""``scara-cosim run [SCENARIO] [--set SECTION.KEY=VALUE ...] [--stop-time T] [--out DIR] [--no-plots] [--quiet]``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scara_cosim.cli.options import add_fmus_argument, add_foreign_arguments, add_role_argument, add_set_argument
from scara_cosim.engines import ENGINES
from scara_cosim.system import scenario

HELP = """\
Co-simulate the SCARA arm (ScaraPlant.fmu) under the DSMC controller
(DsmcController.fmu) with the controller's communication step equal to its
sampling period Ts, and write a result folder:

  result.csv     time, every plant output at the plant rate, the controller outputs
  units.json     the unit of every column
  scenario.toml  every value used, defaults included (re-run it with 'run DIR/scenario.toml')
  summary.json   outcome (converged / chattering / diverged), tail errors, wall time, GUIDs, versions
  *.png          the thesis' figure set (unless --no-plots)

SCENARIO is a shipped name (%(names)s) or a path to a .toml file;
without it the thesis' Fig. 13-18 case runs (Ts = 0.01 s, lambda = 5, phi = 0.02,
gamma = 0.01, alpha = 0.5, 20 s, accurate plant). Sections of a scenario file:
[experiment] name, stop_time, plant_substeps; [master] algorithm =
"gauss-seidel" | "jacobi"; [plant] and [controller]: any FMU parameter by its
FMI name; [disturbance] (optional): the TorqueDisturbance FMU's parameters (kind = none |
step | sine | noise, amplitude1, amplitude2, t_start, frequency, phase, bandwidth, seed),
which then drives the plant's tau_dist1, tau_dist2 (result columns d1, d2). The FMUs are
built first when missing or older than their sources.

Foreign FMUs: --controller-fmu PATH or --plant-fmu PATH (or [controller] fmu = "PATH",
[plant] fmu = "PATH" in the scenario, relative to the scenario file) put an FMI 2.0 or 3.0
Co-Simulation FMU of another tool in that role. Its section's values are checked against its
model description. Connections go by name (q1, q2, qd1, qd2 to the controller, tau1, tau2 to
the plant); [connections] maps other names ("controller.angle1" = "plant.q1"), with unit
conversion from the model descriptions. A foreign controller is stepped at t_k = k Ts:
[controller] sample_period = Ts, or sample_period_parameter = "NAME" (its parameter that
holds Ts), else its DefaultExperiment stepSize. Its outcome is judged on the tracking error
against [reference] (offset1, amp1, offset2, amp2, omega: the thesis' by default) and on the
torque. result.csv then holds every output of every FMU (Real, then Integer, Boolean and Enumeration).

SSP packages: SCENARIO may be an SSP 1.0 or 2.0 package of any tool (system.ssp, an unzipped
package folder, or a .ssd file): its components (nested systems flattened, named sub.comp),
connections (through system connectors, with their transformations and unit conversions),
parameter bindings (with parameter mappings) and DefaultExperiment run with this master; every
component's Real outputs go to result.csv as COMPONENT.OUTPUT, and the outcome is completed or
failed. Each component's step comes from the package's osp: and oms: annotations, else its FMU's
DefaultExperiment stepSize (summary.json: package.steps). system.toml beside the package (or a
system file with package = "PKG.ssp") adds [roles], sample_period, [steps], [values],
[connections], [outcome], stop_time, algorithm; --set COMPONENT.NAME=VALUE, --set
steps.COMPONENT=T, --role controller=NAME do the same on the command line. A package of our
arm (export-ssp) runs as the scenario that exported it.
"""


def register(sub) -> None:
    p = sub.add_parser("run", help="co-simulate one scenario and write its result folder",
                       description=HELP % {"names": ", ".join(scenario.available())},
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", nargs="?", metavar="SCENARIO", help="scenario name, .toml path or .ssp package")
    add_set_argument(p, "override one value, e.g. --set controller.lambda=10 --set plant.integrator=1 "
                        "--set master.algorithm=jacobi (repeatable)")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="result folder (default: results/<scenario name>/, with -<engine>, -controller-<FMU>, "
                        "-plant-<FMU> or -ssp added for another engine, a foreign FMU or an SSP package); a "
                        "folder that holds another kind of result is refused")
    p.add_argument("--stop-time", type=float, default=None, metavar="T",
                   help="simulated time [s], a whole number of samples (the same as --set experiment.stop_time=T)")
    p.add_argument("--no-plots", action="store_true", help="do not write the figures")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors; no progress bar")
    add_fmus_argument(p)
    add_foreign_arguments(p)
    add_role_argument(p)
    p.add_argument("--engine", choices=ENGINES, default="fmpy",
                   help="FMI master: fmpy = this project's master (Gauss-Seidel or Jacobi, default); "
                        "libcosim = the Open Simulation Platform's fixed-step master through the exported "
                        "SSP package (Jacobi-style: scenario.toml records master.algorithm = \"jacobi\"; "
                        "needs libcosimpy; see docs/interop.md); model-exchange = ScaraPlant as an FMI 3.0 Model "
                        "Exchange FMU integrated between the communication points by the master's own solver "
                        "(scipy's DOP853 at plant.rtol, plant.atol; needs pythonfmu3; FMUs from "
                        "'build --fmi-version 3 --interface model-exchange', built when missing)")
    p.add_argument("--adaptive-stop", action="store_true",
                   help="run at least the scenario's stop_time, longer where the predicted loop is slow "
                        "(the sweep's rule: its slowest mode decays or grows by 1e6, at least 500 samples); "
                        "scenario.toml and summary.json record the stop time used (default: off)")
    p.add_argument("--max-stop-time", type=float, default=None, metavar="T",
                   help="with --adaptive-stop: the longest stop time [s] (default: 10 x the scenario's "
                        "stop_time or 20000 samples, the longer)")
    p.add_argument("--early-stop", action="store_true",
                   help="end the run as soon as its outcome is decided (the sweep's early decisions); "
                        "summary.json's early_stop says by which rule and when (default: off)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from scara_cosim import api
    from scara_cosim.api import folders, runs

    sets = list(args.sets) + ([] if args.stop_time is None else [f"experiment.stop_time={args.stop_time!r}"])
    sc = runs.load(args.scenario, sets, controller_fmu=args.controller_fmu, plant_fmu=args.plant_fmu,
                           roles=args.roles)
    out = args.out if args.out is not None else folders.default_run_folder(sc, args.engine)
    echo = (lambda line: None) if args.quiet else (lambda line: print(line, file=sys.stderr))
    try:
        res = api.simulate(sc, out=out, engine=args.engine, progress=not args.quiet, fmus=args.fmus,
                           plots=not args.no_plots, echo=echo, adaptive_stop=args.adaptive_stop,
                           max_stop_time=args.max_stop_time, early_stop=args.early_stop)
    except api.SimulationError as exc:
        print(f"scara-cosim run: {exc}", file=sys.stderr)
        print(f"  partial results (not complete) in {out}/", file=sys.stderr)
        return 1
    if not args.quiet:
        print(res.describe())
        extra = f", {len(res.figures)} figures" if res.figures else ""
        print(f"results in {out}/ (result.csv, summary.json, units.json, scenario.toml{extra})")
    return 0
