"""Every benchmark in one run (a thin wrapper around ``scara-cosim bench``, orchestrator/bench/harness.py).

    .venv/bin/python benchmarks/run_all.py                      # full run, a few minutes; table on stdout
    .venv/bin/python benchmarks/run_all.py --markdown docs/benchmarks.md
    .venv/bin/python benchmarks/run_all.py --quick --json       # smoke version of seconds

Any option of ``scara-cosim bench`` is passed on (--json, --quick, --only ITEM,..., --markdown FILE,
--fmus DIR, --no-details).
"""
from __future__ import annotations

import sys

from scara_cosim import cli

if __name__ == "__main__":
    sys.exit(cli.main(["bench"] + sys.argv[1:]))
