"""What FMI co-simulation costs over the same loop run in-process (benchmark item 1).

The logic lives in orchestrator/bench/items/overhead.py (``item_overhead``): the default scenario
(thesis-fig13: Ts = 0.01 s, 20 s, adaptive plant) run three ways, alternating round by
round after a warm-up round (cosim+folder: an engine session's run with a result folder; cosim:
the same writing nothing, the session's master reused with fmi2Reset in between; direct:
cosim.direct.simulate_direct, the same plant and law code without FMI), the
derivative evaluations per sample of each (they must agree), and where the
co-simulation's time goes (timers around every FMU call, and a cProfile run).

    .venv/bin/python benchmarks/bench_overhead.py [--quick] [--json] [--fmus DIR]

(equivalent to ``scara-cosim bench --only overhead ...``).
"""
from __future__ import annotations

import sys

from scara_cosim import cli

if __name__ == "__main__":
    sys.exit(cli.main(["bench", "--only", "overhead"] + sys.argv[1:]))
