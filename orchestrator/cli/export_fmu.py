"""``scara-cosim export-fmu [SCENARIO] [--set SECTION.KEY=VALUE ...] [--out FILE.fmu] [--fmus DIR]``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scara_cosim.cli.options import add_export_arguments
from scara_cosim.errors import UserError
from scara_cosim.system import scenario

HELP = """\
Write the whole co-simulated system of one scenario as ONE FMU (FMI 3.0
Co-Simulation), for tools that import a single FMU (Simulink, OMEdit, Dymola,
fmpy.simulate_fmu): fmpy's container FMU holding ScaraPlant.fmu and
DsmcController.fmu and their six connections.

  parameters   plant.<name>, controller.<name> (disturbance.<name>): every scenario
               value as start value
  outputs      q1 q2 qd1 qd2 qdd1 qdd2 E_kin E_pot E_total x_tip y_tip tau1 tau2 s1 s2
               (d1 d2 with a [disturbance] section, whose TorqueDisturbance.fmu is
               nested too, driving the plant's tau_dist1, tau_dist2)
  fixed step   Ts / plant_substeps (the sampling period); communication steps must be
               whole multiples of it

The nested FMUs are the FMI 3.0 builds (built with pythonfmu3, the 'fmi3' extra:
pip install 'scara-cosim[fmi3]'), so a host with logging on gets their messages;
FMI 2.0 FMUs passed with --fmus are nested as they are, with a warning: fmpy's
container hands nested FMI 2.0 FMUs a callback table that does not outlive their
instantiation, and a host with logging on crashes at their first message.

The container's master is Jacobi-style: with controller.computation_delay = true
it equals our run of the scenario; with false each torque arrives one sample late
(a warning says so). The nested FMUs need a Python host, or FMUs built with
'scara-cosim build --fmi-version 3 --standalone-host' (pass them with --fmus) for a host that is
not Python. Run it:  fmpy.simulate_fmu("ScaraClosedLoop.fmu")  (docs/interop.md)

SCENARIO is a shipped name (%(names)s) or a path to a .toml file; without it
the thesis' Fig. 13-18 case is exported. Without --fmus the FMI 3.0 FMUs (fmi3/
of the default FMU folder) are built first when missing or older than their sources.
"""


def register(sub) -> None:
    p = sub.add_parser("export-fmu", help="write one scenario's closed loop as one FMU (fmpy container, FMI 3.0)",
                       description=HELP % {"names": ", ".join(scenario.available())},
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_export_arguments(p, "override one value, e.g. --set controller.computation_delay=true (repeatable)",
                         "FILE.fmu", "the FMU to write (default: ScaraClosedLoop.fmu in the current folder)",
                         Path("ScaraClosedLoop.fmu"))
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from scara_cosim import engines
    from scara_cosim.fmutools import build_fmi3
    from scara_cosim.fmutools.fmu_files import default_paths
    from scara_cosim.interop import container, ssp

    sc = scenario.load(args.scenario, args.sets, plant_fmu=args.plant_fmu, controller_fmu=args.controller_fmu)
    system = engines.system_of(sc)
    out = container.check_target(args.out)
    echo = (lambda line: None) if args.quiet else (lambda line: print(line, file=sys.stderr))
    ssp.fixed_substeps(system)          # a fractional delay no fixed-step grid holds: refused before anything
    for w in system.warnings + container.warnings_for(system):
        echo(f"warning: {w}")
    if any(c.fmu is None for c in system.components):
        try:                            # FMI 3.0 nested unless --fmus says otherwise
            fmu_dir = build_fmi3.ensure_fmus(args.fmus, args.quiet)
        except UserError as exc:
            raise UserError(f"{exc}; or nest FMI 2.0 FMUs with --fmus DIR (a host with logging on then crashes at "
                            f"their first message)") from None
        system = system.with_fmus(default_paths(fmu_dir))
    container.export(system, out)
    for w in container.nesting_warnings(system):
        echo(f"warning: {w}")
    if not args.quiet:
        print(f"wrote {out} (scenario {system.name}: FMI 3.0 container of "
              f"{', '.join(c.name for c in system.components)}; fixed step "
              f"{system.period / ssp.fixed_substeps(system)!r} s, stop_time = {system.stop_time!r} s)")
    return 0
