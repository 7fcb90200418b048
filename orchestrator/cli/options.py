"""Options that several subcommands share."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Optional


def add_fmus_argument(p: argparse.ArgumentParser) -> None:
    """The --fmus DIR option that every command driving the FMUs shares."""
    p.add_argument("--fmus", type=Path, metavar="DIR",
                   help="folder with ScaraPlant.fmu and DsmcController.fmu (default: the checkout's fmus/, "
                        "or the user cache outside a checkout; built when missing or older than their sources)")


def add_set_argument(p: argparse.ArgumentParser, help: str) -> None:
    """The repeatable --set SECTION.KEY=VALUE option (``args.sets``), read as scenario.load reads it."""
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.KEY=VALUE", help=help)


def add_role_argument(p: argparse.ArgumentParser) -> None:
    """The repeatable --role ROLE=COMPONENT option of SSP packages (``args.roles``)."""
    p.add_argument("--role", dest="roles", action="append", default=[], metavar="ROLE=COMPONENT",
                   help="an SSP package's component in a role: controller=NAME or plant=NAME (repeatable; "
                        "also [roles] in system.toml)")


def add_export_arguments(p: argparse.ArgumentParser, set_help: str, out_metavar: str, out_help: str,
                         out_default: Optional[Path] = None) -> None:
    """The options of the commands that write one scenario as a file for other tools (export-ssp,
    export-fmu): SCENARIO, --set, --out FILE, --fmus, --quiet."""
    p.add_argument("scenario", nargs="?", metavar="SCENARIO", help="scenario name or .toml path")
    add_set_argument(p, set_help)
    p.add_argument("--out", type=Path, metavar=out_metavar, default=out_default, help=out_help)
    add_fmus_argument(p)
    add_foreign_arguments(p)
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")


def add_foreign_arguments(p: argparse.ArgumentParser) -> None:
    """--controller-fmu PATH and --plant-fmu PATH: an FMU of another tool in that role."""
    p.add_argument("--controller-fmu", type=Path, metavar="PATH", default=None,
                   help="a controller FMU of another tool in place of DsmcController.fmu (FMI 1.0, 2.0 or "
                        "3.0 Co-Simulation; its parameters are checked against its model description)")
    p.add_argument("--plant-fmu", type=Path, metavar="PATH", default=None,
                   help="a plant FMU of another tool in place of ScaraPlant.fmu (FMI 1.0, 2.0 or 3.0 "
                        "Co-Simulation)")
