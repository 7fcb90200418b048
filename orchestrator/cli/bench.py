"""``scara-cosim bench [--json] [--quick] [--only ITEM,...] [--markdown FILE] [--fmus DIR]``."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from scara_cosim.cli.options import add_fmus_argument
from scara_cosim.errors import UserError

ITEMS = ("overhead", "floor", "foreign", "libcosim", "solve_ivp", "growth", "sweep", "startup",
         "refine", "early")   # = harness.ITEMS

HELP = """\
Measure, in one run, ten ratios and print them as one table (then the details):

  1 overhead   the default scenario co-simulated / the same code in-process (target <= 1.05),
               and where the co-simulation's time goes (FMU calls vs the master's Python)
  2 floor      that overhead per sample / (6 x the cost of one call into a trivial pythonfmu
               FMU, built at bench time), and each of our calls against it (target <= 1.5)
  3 foreign    the default scenario with another tool's controller (a native C PD compiled at
               bench time with gcc) / with ours, wall time per controller sample (target <= 1.15);
               our controller given by path; each loop in units of its FMI calls at the floor
  4 libcosim   libcosim / our master on the same FMUs and step (target >= 3)
  5 solve_ivp  a hand-written solve_ivp sampled-data loop / ours at equal accuracy (target >= 5)
  6 growth     time per sample and peak RSS at 20, 200, 2000 s (Ts = 0.01) and 20, 200 s (Ts = 1 ms)
  7 sweep      cells/s: 1 vs 2 workers, instance reuse vs re-instantiation; the big map (1,600 cells)
  8 startup    scara-cosim --help and a 1 s run as subprocesses, import-time breakdown
  9 refine     sweep --refine: the three setups' 160 x 160 maps against brute force (cached in the
               user cache, computed once: minutes), cells run, wall; 40 x 40; cells run vs N
 10 early      the 40 x 40 map and the refined 160 x 160 map with early decisions and with
               --no-early-stop, side by side: cells/s, CPU per cell, agreement cell by cell

Contenders are timed side by side, alternating, after a warm-up round; medians
are reported.  Each item runs in its own child process.  The full run takes a
few minutes; --quick is a smoke version of seconds (its numbers are not the
benchmark).  A progress line per item goes to stderr.  See docs/benchmarks.md.
"""


def register(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks: FMI overhead, libcosim, solve_ivp, growth, sweeps, start-up",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print the full result as JSON instead of the table")
    p.add_argument("--quick", action="store_true", help="short runs and few repeats: a smoke test of seconds")
    p.add_argument("--only", metavar="ITEM,...", help=f"run only these items ({', '.join(ITEMS)})")
    p.add_argument("--markdown", type=Path, metavar="FILE",
                   help="also write the table and the machine into FILE (the generated block between its "
                        "bench markers is replaced, the rest of the file kept), e.g. docs/benchmarks.md")
    add_fmus_argument(p)
    p.add_argument("--no-details", action="store_true", help="print the summary table only")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from scara_cosim.bench import harness, report
    from scara_cosim.bench.common import json_default

    items = None
    if args.only:
        items = [s.strip() for s in args.only.split(",") if s.strip()]
        bad = [s for s in items if s not in ITEMS]
        if bad:
            raise UserError(f"--only: unknown item(s) {', '.join(bad)}; choose from {', '.join(ITEMS)}")
    command = " ".join(["scara-cosim bench"] + (["--quick"] if args.quick else []) + (["--json"] if args.json else [])
                       + ([f"--only {args.only}"] if args.only else [])
                       + ([f"--fmus {args.fmus}"] if args.fmus else [])
                       + ([f"--markdown {args.markdown}"] if args.markdown else []))
    result = harness.run_all(quick=args.quick, fmu_dir=args.fmus, items=items, command=command)
    if args.markdown is not None:
        report.write_markdown(result, args.markdown)
    if args.json:
        print(json.dumps(result, indent=1, default=json_default))
    else:
        sys.stdout.write(report.format_text(result, details=not args.no_details))
    failed = [it["item"] for it in result["items"] if it.get("error")]
    if failed:
        print(f"scara-cosim bench: item(s) {', '.join(failed)} failed (see above)", file=sys.stderr)
        return 1
    return 0
