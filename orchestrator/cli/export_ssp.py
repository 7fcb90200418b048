"""``scara-cosim export-ssp [SCENARIO] [--set SECTION.KEY=VALUE ...] [--out FILE.ssp] [--fmus DIR]``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scara_cosim.cli.options import add_export_arguments
from scara_cosim.system import scenario

HELP = """\
Write the co-simulated system of one scenario as an SSP 1.0 package (System
Structure and Parameterization, Modelica Association), for other FMI tools:

  SystemStructure.ssd           components "plant" (ScaraPlant.fmu) and "controller"
                                (DsmcController.fmu); connections plant q1, q2, qd1, qd2 ->
                                controller q1, q2, qd1, qd2 and controller tau1, tau2 ->
                                plant tau1, tau2; every parameter value of the scenario
                                (defaults included) as inline ssv:ParameterSets; units;
                                a DefaultExperiment (0 .. stop_time)
  resources/ScaraPlant.fmu      the two FMUs
  resources/DsmcController.fmu

The .ssd is checked against the SSP 1.0 XML schemas before the file is written
(whole: a temporary file, then a rename). OSP annotations (read by libcosim,
ignored by other tools) give the fixed step: the plant steps Ts/plant_substeps,
the controller Ts; with a fractional delay 0 < controller.delay_fraction = d < 1
every FMU steps Ts/M, M the smallest multiple of plant_substeps with d M whole
(M <= 1000; printed), so that t_k + d Ts is a communication point. Load it in
libcosim with CosimExecution.from_ssp_file (see docs/interop.md); 'scara-cosim
run --engine libcosim' does that for you.
fmpy's own simulator applies the parameter values only when given them:
  simulate_ssp(FILE, stop_time=..., step_size=Ts/plant_substeps (Ts/M),
               parameter_set=scara_cosim.ssp_parameter_set(FILE))
The plant's disturbance inputs tau_dist1, tau_dist2 are not connectors (they stay 0).

SCENARIO is a shipped name (%(names)s) or a path to a .toml file; without it
the thesis' Fig. 13-18 case is exported. The FMUs are built first when missing
or older than their sources.
"""


def register(sub) -> None:
    p = sub.add_parser("export-ssp", help="write one scenario as an SSP 1.0 package (.ssp) for other FMI tools",
                       description=HELP % {"names": ", ".join(scenario.available())},
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_export_arguments(p, "override one value, e.g. --set controller.lambda=10 (repeatable)", "FILE.ssp",
                         "the package to write (default: <scenario name>.ssp in the current folder)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from scara_cosim import engines
    from scara_cosim.errors import UserError
    from scara_cosim.fmutools import build
    from scara_cosim.fmutools.fmu_files import default_paths
    from scara_cosim.interop import libcosim_engine, ssp, ssp_fmpy

    sc = scenario.load(args.scenario, args.sets, plant_fmu=args.plant_fmu, controller_fmu=args.controller_fmu)
    system = engines.system_of(sc)
    out = ssp.check_target(args.out if args.out is not None else Path(f"{system.name}.ssp"))
    echo = (lambda line: None) if args.quiet else (lambda line: print(line, file=sys.stderr))
    ssp.fixed_substeps(system)          # a fractional delay no fixed-step grid holds: refused before anything
    for w in system.warnings:
        echo(f"warning: {w}")
    try:
        ssp.timing(system)
    except UserError as exc:
        echo(f"warning: libcosim will not run this package: {exc}")
    enums = [f"{c}.{n}" for c, names in libcosim_engine.enumerations(system).items() for n in names]
    if enums:
        echo(f"warning: libcosim will not run this package: libcosim 0.11's SSP parser aborts on Enumeration "
             f"connectors ({', '.join(enums)}); 'scara-cosim run --engine libcosim' leaves them out")
    plant = system.by_role("plant")
    why = ssp_fmpy.initial_state_problem(plant.values) if plant is not None else None
    if why:
        echo(f"warning: {why}")
    if any(c.fmu is None for c in system.components):
        system = system.with_fmus(default_paths(build.ensure_fmus(args.fmus, args.quiet)))
    ssp.export(system, out)
    if not args.quiet:
        print(f"wrote {out} (scenario {system.name}: components {', '.join(c.name for c in system.components)}; "
              f"Ts = {system.period!r} s, stop_time = {system.stop_time!r} s)")
        M = ssp.fixed_substeps(system)
        if M != max(c.steps for c in system.components):
            d = next(c.delay for c in system.components if 0.0 < c.delay < 1.0)
            print(f"controller.delay_fraction = {d!r}: every FMU steps Ts / {M} = "
                  f"{system.period / M!r} s (fmpy's simulate_ssp: step_size={system.period / M!r})")
    return 0
