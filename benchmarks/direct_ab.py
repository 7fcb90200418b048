"""The direct loop (the model code alone: integrator, dynamics, law) of two git revisions, side by side;
with --cosim also their co-simulations (each revision's own FMUs, built into a temporary folder).

Each revision is exported (``git archive``) into a temporary folder; every round runs one fresh
interpreter per revision (order alternating), each timing five runs of the default scenario
(CPU time, so other users of the machine disturb it less) after one warm-up run.  Reports us
per sample (min over rounds), derivative evaluations per sample and, with --cosim, the
co-simulation (one master reused, no result folder), its overhead over the direct loop and the
result folder's extra wall time.

    .venv/bin/python benchmarks/direct_ab.py BEFORE [AFTER] [--rounds N] [--cosim] [--set KEY=VALUE ...]

AFTER defaults to the working tree.  Works for revisions before and after the package became
``scara_cosim`` (the child imports whichever layout the revision has).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r'''
import json, sys, tempfile, time
from pathlib import Path
session = None
try:
    import scara_cosim
    from scara_cosim.cosim import direct, runner
    # by the revision's files (an editable install's finder may serve a module the revision lacks)
    if (Path(scara_cosim.__file__).parent / "system" / "scenario.py").is_file():
        from scara_cosim.system import scenario
        from scara_cosim.engines import Session as session     # the one master, through an engine session
    else:                                # before the one master
        from scara_cosim.cosim import scenario
        from scara_cosim.cosim.master import Master
except ImportError:                      # before the package layout (scara_cosim)
    from orchestrator import direct, runner, scenario
    from orchestrator.master import Master
fmus = sys.argv[1]
sc = scenario.load(None, ["experiment.stop_time=20.0"] + sys.argv[2:])
n = int(round(20.0 / sc.Ts))
made = []
make = getattr(direct, "make_integrator", None) or direct.make_plant
def recording(p):
    made.append(make(p))
    return made[-1]
if hasattr(direct, "make_integrator"):
    direct.make_integrator = recording
else:
    direct.make_plant = recording
ts = []
for _ in range(6):
    t0 = time.process_time()
    direct.simulate_direct(sc)
    ts.append(time.process_time() - t0)
out = {"us_per_sample": 1e6 * min(ts[1:]) / n, "evals_per_sample": made[-1].n_eval / n}
if fmus != "-":
    if session is not None:
        from scara_cosim.fmutools.fmu_files import default_paths
        m = session("fmpy", paths=default_paths(Path(fmus)))
        run = lambda folder: m.simulate(sc, folder)
    else:
        m = Master(Path(fmus) / "ScaraPlant.fmu", Path(fmus) / "DsmcController.fmu", echo=lambda s: None)
        run = lambda folder: runner.simulate(sc, folder, m)
    cpu, folder, bare = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(6):
            t0 = time.process_time(); run(None); cpu.append(time.process_time() - t0)
            t0 = time.perf_counter(); run(Path(tmp) / "o"); folder.append(time.perf_counter() - t0)
            t0 = time.perf_counter(); run(None); bare.append(time.perf_counter() - t0)
    m.close()
    out.update(cosim_us_per_sample=1e6 * min(cpu[1:]) / n, folder_wall=min(folder[1:]), bare_wall=min(bare[1:]))
print(json.dumps(out))
'''


def _tree(rev: str, tmp: Path) -> Path:
    """The revision's files in a folder, importable: a ``scara_cosim`` folder of links for the
    package layout (orchestrator/ is scara_cosim, plant/ and controller/ its subpackages)."""
    out = tmp / rev.replace("/", "_")
    out.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    if (out / "orchestrator" / "cosim").is_dir():
        pkg = out / "_import" / "scara_cosim"
        pkg.mkdir(parents=True)
        for entry in (out / "orchestrator").iterdir():
            (pkg / entry.name).symlink_to(entry)
        for sub in ("plant", "controller"):
            (pkg / sub).symlink_to(out / sub)
        return out / "_import"
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("before")
    ap.add_argument("after", nargs="?", help="a revision (default: the working tree)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--cosim", action="store_true", help="also the co-simulations, each revision with its own FMUs")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="scara-direct-ab-") as tmp:
        trees = {"before": _tree(a.before, Path(tmp))}
        trees["after"] = _tree(a.after, Path(tmp)) if a.after else None
        fmus = {k: "-" for k in trees}
        if a.cosim:
            for label, tree in trees.items():
                fmus[label] = str(Path(tmp) / f"fmus-{label}")
                env = dict(os.environ)
                if tree is not None:
                    env["PYTHONPATH"] = str(tree)
                code = ("try:\n from scara_cosim.fmutools import build\nexcept ImportError:\n"
                        " from orchestrator import build\nimport sys\n"
                        "build.build_all(__import__('pathlib').Path(sys.argv[1]))")
                subprocess.run([sys.executable, "-c", code, fmus[label]], env=env, check=True,
                               cwd=tree or ROOT, capture_output=True)
        res = {k: [] for k in trees}
        order = list(trees)
        for r in range(a.rounds):
            for label in (order if r % 2 == 0 else order[::-1]):
                env = dict(os.environ)
                if trees[label] is not None:
                    env["PYTHONPATH"] = str(trees[label])
                p = subprocess.run([sys.executable, "-c", CHILD, fmus[label]] + a.set, env=env, capture_output=True,
                                   text=True, cwd=trees[label] or ROOT)
                if p.returncode != 0:
                    print(p.stderr[-2000:], file=sys.stderr)
                    return 1
                res[label].append(json.loads(p.stdout))
    b = min(x["us_per_sample"] for x in res["before"])
    af = min(x["us_per_sample"] for x in res["after"])
    print(f"direct loop ({' '.join(a.set) or 'default scenario'}), CPU time, min of {a.rounds} rounds, "
          f"load {os.getloadavg()[0]:.2f}:")
    print(f"  before ({a.before}): {b:.2f} us/sample, {res['before'][0]['evals_per_sample']:.2f} evaluations/sample")
    print(f"  after ({a.after or 'working tree'}): {af:.2f} us/sample, "
          f"{res['after'][0]['evals_per_sample']:.2f} evaluations/sample")
    print(f"  after / before = {af / b:.3f} ({100 * (af / b - 1):+.0f} % time)")
    if a.cosim:
        for label in ("before", "after"):
            rs = res[label]
            c = min(x["cosim_us_per_sample"] for x in rs)
            d = min(x["us_per_sample"] for x in rs)
            fw = min(x["folder_wall"] for x in rs) / min(x["bare_wall"] for x in rs)
            print(f"  {label}: co-simulation {c:.2f} us/sample (CPU), overhead {c - d:.2f} us/sample, "
                  f"cosim / direct {c / d:.2f}; result folder {100 * (fw - 1):+.0f} % (wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
