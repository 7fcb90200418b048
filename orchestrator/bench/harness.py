"""Benchmarks (``scara-cosim bench``): ten ratios measured in one run, one table.

1. overhead   FMI overhead (items/overhead.py)
2. floor      that overhead in units of a trivial FMU's call (items/floor.py)
3. foreign    another tool's controller in the loop against ours, per sample (items/foreign.py)
4. libcosim   a peer master (items/libcosim.py)
5. solve_ivp  a hand-written solve_ivp loop (items/solve_ivp.py)
6. growth     cost growth with the run's length (items/growth.py)
7. sweep      sweep throughput (items/sweep.py)
8. startup    start-up (items/startup.py)
9. refine     refined maps against brute force (items/refine.py)
10. early     maps with early decisions against full-length cells (items/early.py)

This module runs them: every item in its own child process (``python -m
scara_cosim.bench --item NAME``: a fresh interpreter, nothing left over from the
item before), and records the machine.  Timing rules: bench/common.py; the
report: bench/report.py.  ``run_all(quick=True)`` is a smoke version of seconds
(short runs, fewer repeats).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import IO, Any, Callable, Dict, List, Optional, Sequence, cast

from scara_cosim.bench.common import ITEMS, TITLES, Config, json_default, say
from scara_cosim.bench.items import early, floor, foreign, growth, libcosim, overhead, refine, solve_ivp, startup, sweep
from scara_cosim.bench.report import value_text
from scara_cosim.fmutools import locations

ITEM_FUNCS: Dict[str, Callable[[Config], Dict[str, Any]]] = {
    "overhead": overhead.item_overhead, "floor": floor.item_floor, "foreign": foreign.item_foreign,
    "libcosim": libcosim.item_libcosim,
    "solve_ivp": solve_ivp.item_solve_ivp,
    "growth": growth.item_growth, "sweep": sweep.item_sweep, "startup": startup.item_startup,
    "refine": refine.item_refine, "early": early.item_early}


def machine() -> Dict[str, Any]:
    """What the numbers were measured on."""
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = None
    try:
        mem = next(int(line.split()[1]) for line in Path("/proc/meminfo").read_text().splitlines()
                   if line.startswith("MemTotal")) / 2 ** 20
    except (OSError, StopIteration):
        mem = None
    from importlib import metadata
    pkgs: Dict[str, Optional[str]] = {}
    for p in ("fmpy", "pythonfmu", "numpy", "scipy", "libcosimpy"):
        try:
            pkgs[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            pkgs[p] = None
    root = locations.source_root()
    try:
        commit = subprocess.run(["git", "-C", str(root), "describe", "--always", "--dirty"], capture_output=True,
                                text=True, timeout=10).stdout.strip() or None if root is not None else None
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {"nproc": os.cpu_count(), "usable_cpus": affinity, "cpu": cpu, "mem_gb": mem,
            "python": platform.python_version(), "implementation": platform.python_implementation(),
            "system": f"{platform.system()} {platform.release()} {platform.machine()}",
            "loadavg_start": list(os.getloadavg()), "packages": pkgs, "commit": commit}


def run_item(name: str, cfg: Config) -> Dict[str, Any]:
    """One item in this process."""
    t0 = time.perf_counter()
    res = ITEM_FUNCS[name](cfg)
    res["elapsed_s"] = time.perf_counter() - t0
    res["loadavg_after"] = list(os.getloadavg())
    return res


def _item_in_child(name: str, cfg: Config) -> Dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="scara-bench-item-") as tmp:
        out = Path(tmp) / "item.json"
        cmd = [sys.executable, "-m", "scara_cosim.bench", "--item", name, "--fmus", str(cfg.fmu_dir),
               "--result", str(out)] + (["--quick"] if cfg.quick else [])
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             text=True, bufsize=1)
        tail: List[str] = []
        for line in cast(IO[str], p.stderr):    # relayed as it comes (progress lines), the last few kept
            sys.stderr.write(line)
            tail = (tail + [line.rstrip("\n")])[-6:]
        code = p.wait()
        if code != 0 or not out.is_file():
            return {"item": name, "title": TITLES[name], "error": f"exit code {code}: " + " | ".join(tail),
                    "headline": {"label": "", "value": None, "target": "", "met": None},
                    "tables": [], "notes": [], "data": {}}
        return json.loads(out.read_text())


def run_all(quick: bool = False, fmu_dir: Optional[Path] = None, items: Optional[Sequence[str]] = None,
            isolate: bool = True, command: str = "", progress: bool = True) -> Dict[str, Any]:
    """Every item (or ``items``), each in its own child process unless ``isolate`` is False;
    returns {"machine", "quick", "command", "items": [...], "elapsed_s"}."""
    from scara_cosim.errors import UserError
    from scara_cosim.fmutools.build import ensure_fmus
    from scara_cosim.fmutools.fmu_files import default_paths

    names = list(items) if items else list(ITEMS)
    bad = [n for n in names if n not in ITEMS]
    if bad:
        raise UserError(f"unknown benchmark item(s) {', '.join(bad)}; choose from {', '.join(ITEMS)}")
    fmu_dir = Path(ensure_fmus(Path(fmu_dir) if fmu_dir else None, quiet=not progress)).resolve()
    for path in default_paths(fmu_dir).values():
        if not path.is_file():
            raise UserError(f"FMU {path} does not exist (run 'scara-cosim build')")
    cfg = Config(quick, fmu_dir)
    info = machine()
    out: Dict[str, Any] = {"machine": info, "quick": quick, "command": command, "fmu_dir": str(fmu_dir),
                           "items": []}
    t0 = time.perf_counter()
    for i, name in enumerate(names, 1):
        if progress:
            say(f"[{i}/{len(names)}] {TITLES[name]} ...")
        t1 = time.perf_counter()
        if isolate:
            res = _item_in_child(name, cfg)
        else:
            res = run_item(name, cfg)
        out["items"].append(res)
        if progress:
            h = res["headline"]
            status = res.get("error") or res.get("skipped") or f"{h['label']} = {value_text(h['value'])}"
            say(f"[{i}/{len(names)}] {name}: {status}  ({time.perf_counter() - t1:.1f} s)")
    out["elapsed_s"] = time.perf_counter() - t0
    info["loadavg_end"] = list(os.getloadavg())
    return out


# -- child entry point (python -m scara_cosim.bench) -----------------------------------------
def child_main(argv: Optional[List[str]] = None) -> int:
    """``python -m scara_cosim.bench --item NAME --fmus DIR --result FILE [--quick]`` (or ``--growth-child``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "--growth-child":
        Ts, stop, fmu_dir, folder, out = argv[1:6]
        growth.growth_child(float(Ts), float(stop), Path(fmu_dir), Path(folder), Path(out))
        return 0
    ap = argparse.ArgumentParser(prog="python -m scara_cosim.bench",
                                 description="one benchmark item (used by scara-cosim bench)")
    ap.add_argument("--item", required=True, choices=ITEMS)
    ap.add_argument("--fmus", type=Path, required=True)
    ap.add_argument("--result", type=Path, required=True)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    res = run_item(a.item, Config(a.quick, a.fmus))
    a.result.write_text(json.dumps(res, default=json_default))
    return 0
