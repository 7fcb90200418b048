"""``scara-cosim build [--out DIR]``: build the two FMUs."""
from __future__ import annotations

import argparse
from pathlib import Path

from orchestrator import build
from orchestrator.errors import UserError


def register(sub) -> None:
    p = sub.add_parser("build", help="build ScaraPlant.fmu and DsmcController.fmu",
                       description="Build fmus/ScaraPlant.fmu and fmus/DsmcController.fmu (FMI 2.0 "
                                   "Co-Simulation, pythonfmu) with complete model descriptions. "
                                   "The same source always gives the same FMU (GUID from the content).")
    p.add_argument("--out", type=Path, default=build.DEFAULT_OUT, metavar="DIR",
                   help=f"where to write the FMUs (default: {build.DEFAULT_OUT})")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        build.main(args.out)
    except build.BuildError as exc:
        raise UserError(str(exc)) from None
    return 0
