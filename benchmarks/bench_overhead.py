"""What FMI co-simulation costs over the same loop run in-process.

Runs the default scenario (thesis-fig13: Ts = 0.01 s, 20 s, adaptive plant) three ways,
alternating them round by round so that drifts of the machine hit all three alike:

  cosim+folder   runner.simulate(sc, folder, master)   FMUs, master, result folder written
  cosim          runner.simulate(sc, None, master)     FMUs and master, nothing written
  direct         orchestrator.direct.simulate_direct   the same plant and law code, no FMI

One Master is reused for every co-simulated run (fmi2Reset in between, as sweeps do);
a warm-up round is not counted.  Prints the median wall time of each, the ratios to
direct, and the plant's derivative evaluations per controller sample (for the FMU, from
its n_deriv output; for direct, from its integrator object: the two must agree).

    .venv/bin/python benchmarks/bench_overhead.py [--repeats 5] [--stop-time 20] [--fmus DIR]
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator import build, direct, runner, scenario  # noqa: E402
from orchestrator.fmu_files import default_paths  # noqa: E402
from orchestrator.master import Master  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--stop-time", type=float, default=20.0)
    ap.add_argument("--fmus", type=Path, help="folder with the two FMUs (default: built into a temporary folder)")
    args = ap.parse_args(argv)

    sc = scenario.load(None, [f"experiment.stop_time={args.stop_time!r}"])
    n_samples = int(round(sc.experiment["stop_time"] / sc.Ts))
    with tempfile.TemporaryDirectory(prefix="bench-") as tmp:
        tmp = Path(tmp)
        fmu_dir = args.fmus
        if fmu_dir is None:
            fmu_dir = tmp / "fmus"
            build.build_all(fmu_dir)
        paths = default_paths(fmu_dir)

        plants = []
        make_plant = direct.make_plant

        def recording_make_plant(p):
            plants.append(make_plant(p))
            return plants[-1]
        direct.make_plant = recording_make_plant

        times = {"cosim+folder": [], "cosim": [], "direct": []}
        evals = {"cosim+folder": set(), "cosim": set(), "direct": set()}
        with Master(paths["ScaraPlant"], paths["DsmcController"], echo=lambda line: None) as master:
            for rnd in range(args.repeats + 1):               # round 0: warm-up
                for name in times:
                    t0 = time.perf_counter()
                    if name == "direct":
                        rows = direct.simulate_direct(sc)
                        wall = time.perf_counter() - t0
                        assert len(rows) == n_samples + 1
                        n_eval = plants[-1].n_eval
                    else:
                        folder = tmp / f"out-{rnd}" if name == "cosim+folder" else None
                        s = runner.simulate(sc, folder, master)
                        wall = time.perf_counter() - t0
                        assert s["complete"] and s["outcome"] == "converged", s
                        n_eval = s["plant_derivative_evaluations"]
                    if rnd > 0:
                        times[name].append(wall)
                        evals[name].add(n_eval)
        direct.make_plant = make_plant

    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"scenario {sc.name}: Ts = {sc.Ts} s, {sc.experiment['stop_time']:g} s simulated, "
          f"{n_samples} samples, plant integrator {sc.plant['integrator']} "
          f"(rtol {sc.plant['rtol']:g}, atol {sc.plant['atol']:g}); "
          f"{args.repeats} repeats each, alternating, after one warm-up round")
    print(f"machine: {platform.machine()}, nproc {os.cpu_count()}, Python {platform.python_version()}, "
          f"{platform.system()} {platform.release()}")
    print()
    print(f"{'contender':<14} {'median [s]':>10} {'min [s]':>9} {'max [s]':>9} {'us/sample':>10} "
          f"{'x real time':>11} {'/ direct':>9} {'deriv evals/sample':>19}")
    for name, ts in times.items():
        ev = sorted(evals[name])
        ev_text = "/".join(f"{e / n_samples:.2f}" for e in ev)
        print(f"{name:<14} {med[name]:>10.4f} {min(ts):>9.4f} {max(ts):>9.4f} "
              f"{1e6 * med[name] / n_samples:>10.1f} {sc.experiment['stop_time'] / med[name]:>11.1f} "
              f"{med[name] / med['direct']:>9.2f} {ev_text:>19}")
    same = len(set().union(*evals.values())) == 1
    print()
    print(f"derivative evaluations: {'the same in every run and contender' if same else 'DIFFER between runs'}"
          f" ({sorted(set().union(*evals.values()))} in total over {n_samples} samples)")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
