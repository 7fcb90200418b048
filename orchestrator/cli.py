"""The ``scara-cosim`` command line: one entry point, one subcommand per job.

Each subcommand lives in its own module, which provides ``register(subparsers)``
(adds its parser and sets ``func``).  Exit codes: 0 success, 1 an internal
fault or a run that failed, 2 bad input (one line on stderr, no traceback),
130 interrupted.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import List, Optional

from orchestrator.errors import UserError

# subcommand -> module that registers it (imported only when needed, to keep --help fast)
COMMANDS = {
    "build": "orchestrator.cmd_build",
    "run": "orchestrator.cmd_run",
    "plot": "orchestrator.cmd_plot",
    "sweep": "orchestrator.cmd_sweep",
    "reproduce": "orchestrator.cmd_reproduce",
    "analyze": "orchestrator.cmd_analyze",
    "export-ssp": "orchestrator.cmd_export_ssp",
}

DESCRIPTION = """\
FMI 2.0 co-simulation of a two-link SCARA arm under discrete-time sliding mode
control (DSMC). The plant and the controller are separate Co-Simulation FMUs;
the controller's communication step is its sampling period Ts.

examples:
  scara-cosim build                       build fmus/ScaraPlant.fmu and fmus/DsmcController.fmu
  scara-cosim run                         the thesis' Fig. 13-18 case (Ts = 0.01 s, lambda = 5)
  scara-cosim run thesis-fig25 --set controller.alpha=0.3
  scara-cosim analyze --lambda 5 --ts 0.05
"""


def make_parser() -> argparse.ArgumentParser:
    """The full parser, every subcommand registered."""
    parser = argparse.ArgumentParser(prog="scara-cosim", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, module in COMMANDS.items():
        mod = importlib.import_module(module)
        mod.register(sub)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Parse ``argv`` and run the subcommand; returns the exit code."""
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
    except UserError as exc:
        print(f"scara-cosim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"scara-cosim {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:           # e.g. `scara-cosim analyze --json | head`
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
