"""Item `floor`: the cost of one FMI call into a pythonfmu FMU that does nothing, and our
per-sample FMI overhead in units of it.

A trivial FMU (one Real input u, one Real output y; do_step copies u to y; get_real and
set_real overridden to return / store the value directly) is built with pythonfmu in a
temporary folder at bench time, and its fmi2SetReal / fmi2DoStep / fmi2GetReal are timed
through the functions ``cosim.master`` calls ours through (``master._raw``: fmpy's raw
ctypes functions, called with the GIL held), with preallocated arrays and the status checked.
In the same child process, alternating round by round, the default scenario is co-simulated
(an engines.Session, instances reused, no result folder) and run in-process (cosim.direct).  Headline:
(co-simulation - direct) per sample / (6 x floor per call).
"""
from __future__ import annotations

import ctypes
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Any, Dict, List

from scara_cosim.bench.common import (
    TITLES,
    Config,
    alternate,
    default_scenario,
    median,
    n_samples,
    session,
    stats,
    table,
)

PROBE = '''\
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class {name}(Fmi2Slave):
    author = "scara-cosim bench"
    description = "The floor of a pythonfmu FMI call: one input copied to one output"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.y = self.u
        return True
{methods}'''

# get_real / set_real as the floor has them; "wide" serves n values (the one variable repeated)
METHODS = {
    "overridden": '''
    def get_real(self, vrs):
        return [self.y]

    def set_real(self, vrs, values):
        self.u = values[0]
''',
    "pythonfmu default": "",
    "wide": '''
    def get_real(self, vrs):
        return [self.y] * len(vrs)

    def set_real(self, vrs, values):
        self.u = values[0]
''',
}
CLASS = {"overridden": "FloorProbe", "pythonfmu default": "FloorProbeDefault", "wide": "FloorProbeWide"}


def build_probe(folder: Path, variant: str) -> Path:
    """Build the trivial FMU (``variant`` of METHODS) into ``folder`` with pythonfmu; its path."""
    from pythonfmu.builder import FmuBuilder

    name = CLASS[variant]
    src = folder / f"{name.lower()}-src" / f"{name.lower()}.py"
    src.parent.mkdir(parents=True)
    src.write_text(PROBE.format(name=name, methods=METHODS[variant]))
    modules, path = set(sys.modules), list(sys.path)
    try:
        return Path(FmuBuilder.build_FMU(src, dest=folder))
    finally:                          # the builder imports the script: keep this process clean
        for m in set(sys.modules) - modules:
            if m.startswith("floorprobe"):
                sys.modules.pop(m, None)
        sys.path[:] = path


def _as_master_calls(slave: Any, name: str) -> Any:
    """The FMI function ``name`` of ``slave`` exactly as cosim.master fetches its own (fmpy's raw
    ctypes function, called with the GIL held: fmutools/gil_calls.py)."""
    from scara_cosim.cosim import master

    return master._raw(slave, name)


class Probe:
    """One instance of the trivial FMU, initialised, called through fmpy's raw functions."""

    def __init__(self, fmu: Path, unzipdir: Path):
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave

        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(unzipdir)
        md = read_model_description(str(fmu))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName="floor")
        self.slave.instantiate()
        # a pythonfmu binary like ours: its exit-time heap write is avoided the same way
        # (docs/reliability.md section 8; fmutools/pythonfmu_exit.py)
        from scara_cosim.fmutools import pythonfmu_exit
        pythonfmu_exit.release_state(self.slave.dll)
        pythonfmu_exit.install()
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()
        self.vr_u, self.vr_y = vr["u"], vr["y"]
        self.t = 0.0

    def calls(self, n: int) -> Dict[str, float]:
        """Seconds per call of setReal, doStep, getReal (one value each), n of each, in this order
        per iteration, each call timed alone (the timer's own cost subtracted)."""
        set_, step, get = (_as_master_calls(self.slave, f) for f in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal"))
        c = self.slave.component
        vu, vy = (ctypes.c_uint * 1)(self.vr_u), (ctypes.c_uint * 1)(self.vr_y)
        buf = (ctypes.c_double * 1)()
        h, t = 1e-3, self.t
        pc = time.perf_counter
        ts = td = tg = 0.0
        for i in range(n):
            buf[0] = float(i)
            t0 = pc()
            if set_(c, vu, 1, buf) > 1:
                raise RuntimeError("floor probe: fmi2SetReal failed")
            t1 = pc()
            if step(c, t, h, 1) > 1:
                raise RuntimeError("floor probe: fmi2DoStep failed")
            t2 = pc()
            if get(c, vy, 1, buf) > 1:
                raise RuntimeError("floor probe: fmi2GetReal failed")
            t3 = pc()
            t += h
            ts += t1 - t0
            td += t2 - t1
            tg += t3 - t2
        if buf[0] != float(n - 1):
            raise RuntimeError("floor probe: the output is not the input copied")
        self.t = t
        e = 0.0
        for _ in range(n):
            t0 = pc()
            t1 = pc()
            e += t1 - t0
        return {"fmi2SetReal": (ts - e) / n, "fmi2DoStep": (td - e) / n, "fmi2GetReal": (tg - e) / n}

    def wide(self, n: int, width: int) -> Dict[str, float]:
        """Seconds per getReal / setReal of ``width`` values (the one variable repeated)."""
        set_, get = (_as_master_calls(self.slave, f) for f in ("fmi2SetReal", "fmi2GetReal"))
        c = self.slave.component
        vu = (ctypes.c_uint * width)(*([self.vr_u] * width))
        vy = (ctypes.c_uint * width)(*([self.vr_y] * width))
        buf = (ctypes.c_double * width)()
        pc = time.perf_counter
        t0 = pc()
        for _ in range(n):
            set_(c, vu, width, buf)
        t1 = pc()
        for _ in range(n):
            get(c, vy, width, buf)
        t2 = pc()
        return {"set": (t1 - t0) / n, "get": (t2 - t1) / n}

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()


def item_floor(cfg: Config) -> Dict[str, Any]:
    import pythonfmu  # noqa: F401  (the installed one before any FMU is loaded: see fmu_files.open_fmu)

    from scara_cosim.bench.items.overhead import fmu_call_split
    from scara_cosim.cosim import direct

    n_calls = cfg.pick(20000, 2000)
    repeats = cfg.pick(7, 2)
    stop = cfg.pick(20.0, 2.0)
    sc = default_scenario([f"experiment.stop_time={stop!r}"])
    n = n_samples(sc)
    widths = (1, 2, 4, 8, 11)
    with tempfile.TemporaryDirectory(prefix="scara-bench-floor-") as tmpname:
        tmp = Path(tmpname)
        probes = {v: Probe(build_probe(tmp / f"fmu-{i}", v), tmp / f"x-{i}") for i, v in enumerate(CLASS)}
        per_call: Dict[str, Dict[str, List[float]]] = {v: {} for v in CLASS if v != "wide"}
        per_width: Dict[int, Dict[str, List[float]]] = {w: {"get": [], "set": []} for w in widths}
        try:
            with session(cfg) as master:
                def floor_round(variant):
                    def go():
                        t0 = time.perf_counter()
                        for k, v in probes[variant].calls(n_calls).items():
                            per_call[variant].setdefault(k, []).append(v)
                        return time.perf_counter() - t0
                    return go

                def wide_round():
                    t0 = time.perf_counter()
                    for w in widths:
                        for k, v in probes["wide"].wide(n_calls, w).items():
                            per_width[w][k].append(v)
                    return time.perf_counter() - t0

                def cosim():
                    t0 = time.perf_counter()
                    s = master.simulate(sc, None)
                    wall = time.perf_counter() - t0
                    if not s["complete"]:
                        raise RuntimeError(f"co-simulation did not complete: {s['message']}")
                    return wall

                def direct_run():
                    t0 = time.perf_counter()
                    direct.simulate_direct(sc)
                    return time.perf_counter() - t0

                times = alternate({"floor": floor_round("overridden"),
                                   "floor, pythonfmu's get/set": floor_round("pythonfmu default"),
                                   "floor, n values": wide_round,
                                   "cosim": cosim, "direct": direct_run}, repeats)
                inside, calls, _wall = fmu_call_split(master, sc)
        finally:
            for p in probes.values():
                p.close()
    # the warm-up round's floor figures are dropped like its times
    for d in list(per_call.values()) + list(per_width.values()):
        for k in d:
            d[k] = d[k][-repeats:]
    floor = {k: median(v) for k, v in per_call["overridden"].items()}
    floor_call = sum(floor.values()) / len(floor)
    cos, dire = median(times["cosim"]), median(times["direct"])
    overhead = (cos - dire) / n
    head = overhead / (6 * floor_call)
    default = {k: median(v) for k, v in per_call["pythonfmu default"].items()}
    rows = [[k, 1e6 * floor[k], 1e6 * default[k]] for k in floor]
    rows.append(["mean of the three (the floor)", 1e6 * floor_call, 1e6 * sum(default.values()) / 3])
    wrows = [[w, 1e6 * median(per_width[w]["get"]), 1e6 * median(per_width[w]["set"])] for w in widths]
    ours = [[k, calls[k], 1e6 * v / max(calls[k], 1),
             1e6 * v / max(calls[k], 1) / (1e6 * floor.get(k.split(" ", 1)[1], floor_call))]
            for k, v in sorted(inside.items())]
    return {
        "item": "floor", "title": TITLES["floor"],
        "headline": {"label": "overhead / (6 x floor)", "value": head, "target": "<= 1.5", "met": head <= 1.5},
        "data": {"n_calls": n_calls, "repeats": repeats, "samples": n, "stop_time": stop,
                 "floor_us": {k: 1e6 * v for k, v in floor.items()}, "floor_per_call_us": 1e6 * floor_call,
                 "pythonfmu_default_us": {k: 1e6 * v for k, v in default.items()},
                 "per_value_us": {str(w): {"get": r[1], "set": r[2]} for w, r in zip(widths, wrows)},
                 "cosim_us_per_sample": 1e6 * cos / n, "direct_us_per_sample": 1e6 * dire / n,
                 "overhead_us_per_sample": 1e6 * overhead, "ratio": head,
                 "times": {k: stats(v) for k, v in times.items()},
                 "our_calls_us": {k: 1e6 * v / max(calls[k], 1) for k, v in inside.items()}},
        "tables": [
            table(f"the trivial FMU, {n_calls} calls of each per round, {repeats} rounds (median), each call timed "
                  f"alone; us per call", ["call", "get/set overridden", "pythonfmu's get/set"], rows),
            table("the same calls moving n values (the one variable repeated): us per call",
                  ["n", "getReal", "setReal"], wrows),
            table(f"our calls (timers around every FMU call, one untimed run of {stop:g} s) against the floor",
                  ["call", "calls", "us per call", "/ floor"], ours),
        ],
        "notes": [f"overhead = co-simulation {1e6 * cos / n:.1f} - direct {1e6 * dire / n:.1f} = "
                  f"{1e6 * overhead:.1f} us per sample (an engines.Session without a result folder, "
                  f"reused instances; cosim.direct), measured side by side with the floor in this process; "
                  f"6 calls per sample at the floor = {6e6 * floor_call:.1f} us."],
    }
