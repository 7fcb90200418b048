"""The ``scara-cosim`` command line: one entry point, one subcommand per job.

Each subcommand lives in its own module of this package (``cli/run.py`` for
``run``, ...), which provides ``register(subparsers)`` (adds its parser and sets
``func``) and holds no domain rule: it parses, calls the layers below, prints.  Exit codes: 0 success, 1 an internal
fault or a run that failed, 2 bad input (one line on stderr, no traceback),
130 interrupted.  Every error is one line on stderr, ``scara-cosim CMD: error: ...``:
argparse's too (without its usage block), an output that cannot be written (a
full disk, a read-only folder: exit 2), and an internal fault (exit 1; its
traceback only with SCARA_COSIM_TRACEBACK=1).
"""
from __future__ import annotations

import argparse
import errno
import importlib
import os
import sys
import traceback
from typing import List, Optional

from scara_cosim.errors import UserError

# subcommand -> module that registers it (imported only when needed, to keep --help fast)
COMMANDS = {
    "build": "scara_cosim.cli.build",
    "run": "scara_cosim.cli.run",
    "plot": "scara_cosim.cli.plot",
    "sweep": "scara_cosim.cli.sweep",
    "reproduce": "scara_cosim.cli.reproduce",
    "analyze": "scara_cosim.cli.analyze",
    "export-ssp": "scara_cosim.cli.export_ssp",
    "export-fmu": "scara_cosim.cli.export_fmu",
    "bench": "scara_cosim.cli.bench",
    "study": "scara_cosim.cli.study",
    "identify": "scara_cosim.cli.identify",
    "cache": "scara_cosim.cli.cache",
}

DESCRIPTION = """\
FMI 2.0 co-simulation of a two-link SCARA arm under discrete-time sliding mode
control (DSMC). The plant and the controller are separate Co-Simulation FMUs;
the controller's communication step is its sampling period Ts.

examples:
  scara-cosim build                       build ScaraPlant.fmu and DsmcController.fmu
  scara-cosim run                         the thesis' Fig. 13-18 case (Ts = 0.01 s, lambda = 5)
  scara-cosim run thesis-fig25 --set controller.alpha=0.3
  scara-cosim analyze --lambda 5 --ts 0.05
"""


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are one line (no usage block); subcommand parsers inherit it."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


# an output that cannot be written: the user's to fix (exit 2), with a hint
_WRITE_ERRORS = {errno.ENOSPC: "free some space or choose another output folder",
                 errno.EDQUOT: "free some space or choose another output folder",
                 errno.EFBIG: "choose another output folder",
                 errno.EROFS: "choose a writable output folder",
                 errno.EACCES: "choose a writable output folder",
                 errno.EPERM: "choose a writable output folder"}


def make_parser() -> argparse.ArgumentParser:
    """The full parser, every subcommand registered."""
    parser = _Parser(prog="scara-cosim", description=DESCRIPTION,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in COMMANDS.values():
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
    except OSError as exc:
        if exc.errno not in _WRITE_ERRORS:
            return _internal_error(args.command, exc)
        where = f" {exc.filename}" if exc.filename else ""
        print(f"scara-cosim {args.command}: error: cannot write{where}: {exc.strerror}; "
              f"{_WRITE_ERRORS[exc.errno]}", file=sys.stderr)
        return 2
    except Exception as exc:
        return _internal_error(args.command, exc)
    return int(code or 0)


def _internal_error(command: str, exc: BaseException) -> int:
    """An exception nobody expected: one line naming it (exit 1); the traceback on request."""
    if os.environ.get("SCARA_COSIM_TRACEBACK"):
        traceback.print_exc()
    text = " ".join(str(exc).split())[:500] or "(no message)"
    print(f"scara-cosim {command}: internal error: {type(exc).__name__}: {text} (a bug: please report "
          f"it; SCARA_COSIM_TRACEBACK=1 prints where it happened)", file=sys.stderr)
    return 1
