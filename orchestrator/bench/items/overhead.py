"""Item 1, FMI overhead: the default scenario co-simulated against the same code in-process.

An engine session (engines.Session: our master, its instances reused) against ``cosim.direct`` (the same
plant and law code, no FMI); where the co-simulation's time goes: timers around
every FMU call, and a cProfile run, both separate from the timed runs.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Dict, Optional, Tuple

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

OTHER = "other (run set-up and summary: fmpy, importlib.metadata, ...)"


def _categorise(filename: str, funcname: str) -> Optional[str]:
    """Which part of the stack a profiled function belongs to (None: a builtin, attributed to its caller).

    Source files are recognised in a checkout (orchestrator/...) and installed (scara_cosim/...), and
    the FMUs' bundled copies by their names (scara_<package>_<module>_<build id>)."""
    f = filename.replace("\\", "/")
    if f == "~" or (f.startswith("<") and not f.startswith("<loop of")):
        return None
    base = f.rsplit("/", 1)[-1]
    if "pythonfmu" in f or "fmi_runtime" in f or base.startswith(("scara_plant_fmu", "scara_controller_fmu")) \
            or f.endswith(("plant/fmu.py", "controller/fmu.py")):
        return "FMU Python shell (pythonfmu, fmu.py, fmi_runtime/shell.py)"
    if any(w in base for w in ("integrator", "dynamics", "dsmc", "signals", "runtime")):
        return "model code (integrator, dynamics, DSMC law, runtime)"
    if f.startswith("<loop of"):        # the master's loop, generated code (cosim/loop.py): ctypes calls its own time
        return "FMI call boundary (ctypes + pythonfmu C++ wrapper) and the generated loop"
    if f.endswith("cosim/direct.py"):
        return "direct loop (cosim/direct.py)"
    if "orchestrator/" in f or "/scara_cosim/" in f or "/numpy/" in f:
        return "master loop and result sink (scara_cosim, numpy)"
    return OTHER


def profile_breakdown(fn: Callable[[], Any]) -> Dict[str, Any]:
    """cProfile ``fn()``; own (tottime) seconds by part of the stack, builtins attributed to their callers."""
    import cProfile
    import pstats

    pr = cProfile.Profile()
    t0 = time.perf_counter()
    pr.enable()
    fn()
    pr.disable()
    wall = time.perf_counter() - t0
    st = pstats.Stats(pr).stats     # type: ignore[attr-defined]  # the raw table (not in typeshed)
    memo: Dict[Any, Dict[str, float]] = {}

    def dist(func, seen=()) -> Dict[str, float]:
        """The parts a function's own time belongs to: its own, or (builtins, generated code such as a
        namedtuple's __new__) its callers', weighted by the time spent below each call edge."""
        if func in memo:
            return memo[func]
        cat = _categorise(func[0], func[2])
        if cat is not None:
            d = {cat: 1.0}
        else:
            callers = st[func][4] if func in st else {}
            weights = {c: (v[3] or v[1]) for c, v in callers.items() if c not in seen and c != func}
            total_w = sum(weights.values())
            if not weights or total_w <= 0 or len(seen) > 20:
                d = {OTHER: 1.0}
            else:
                d = {}
                for c, w in weights.items():
                    for k, x in dist(c, seen + (func,)).items():
                        d[k] = d.get(k, 0.0) + x * w / total_w
        if not seen:
            memo[func] = d
        return d

    parts: Dict[str, float] = {}
    for func, (_cc, _nc, tt, _ct, _callers) in st.items():
        for k, x in dist(func).items():
            parts[k] = parts.get(k, 0.0) + tt * x
    total = sum(parts.values())
    return {"profiled_wall_s": wall, "profiled_total_s": total,
            "parts": {k: {"s": v, "share": v / total if total else 0.0}
                      for k, v in sorted(parts.items(), key=lambda kv: -kv[1])}}


def fmu_call_split(sess, sc) -> Tuple[Dict[str, float], Dict[str, int], float]:
    """One run of ``sc`` through the session ``sess`` with a timer around every FMU call of the master's
    loop (the raw calls ``cosim.master.calls_of`` hands the generated loop, each wrapped): (seconds inside
    each kind of call, keyed "component call", e.g. "plant fmi2DoStep"; how many calls; the run's wall time)."""
    from scara_cosim.cosim import loop as loop_mod, master as master_mod

    inside: Dict[str, float] = {}
    calls: Dict[str, int] = {}
    orig = master_mod.calls_of
    pc = time.perf_counter

    def timed(fn, key):
        def call(*args):
            t0 = pc()
            r = fn(*args)
            inside[key] = inside.get(key, 0.0) + pc() - t0
            calls[key] = calls.get(key, 0) + 1
            return r
        return call

    def timed_calls_of(inst):
        c = orig(inst)
        get, set_, step = (f"{inst.name} {n}" for n in c.names)
        return loop_mod.Calls(c.handle, timed(c.get, get), timed(c.set, set_), timed(c.step, step), fmi3=c.fmi3,
                              flags=c.flags, names=c.names)

    def forget() -> None:            # the master keeps each system's loop: built again with (then without) timers
        loops = getattr(sess.master, "_loops", None)
        if loops is not None:
            loops.clear()

    master_mod.calls_of = timed_calls_of
    forget()
    try:
        t0 = time.perf_counter()
        s = sess.simulate(sc, None)
        wall = time.perf_counter() - t0
    finally:
        master_mod.calls_of = orig
        forget()
    assert s["complete"], s["message"]
    return inside, calls, wall


def item_overhead(cfg: Config) -> Dict[str, Any]:
    from scara_cosim.cosim import direct

    stop = cfg.pick(20.0, 2.0)
    repeats = cfg.pick(7, 2)
    sc = default_scenario([f"experiment.stop_time={stop!r}"])
    n = n_samples(sc)
    plants: list = []
    make_integrator = direct.make_integrator

    def recording_make_integrator(p):
        plants.append(make_integrator(p))
        return plants[-1]

    evals: Dict[str, set] = {"cosim": set(), "cosim+folder": set(), "direct": set()}
    direct.make_integrator = recording_make_integrator
    try:
        with tempfile.TemporaryDirectory(prefix="scara-bench-") as tmp, session(cfg) as master:
            def cosim(folder=None, key="cosim"):
                t0 = time.perf_counter()
                s = master.simulate(sc, folder)
                wall = time.perf_counter() - t0
                if not (s["complete"] and s["stop_reason"] == "completed"):
                    raise RuntimeError(f"co-simulation did not complete: {s['message']}")
                evals[key].add(s["plant_derivative_evaluations"])
                return wall

            def direct_run():
                t0 = time.perf_counter()
                rows = direct.simulate_direct(sc)
                wall = time.perf_counter() - t0
                assert len(rows) == n + 1
                evals["direct"].add(plants[-1].n_eval)
                return wall

            times = alternate({"cosim": cosim,
                               "cosim+folder": lambda: cosim(Path(tmp) / "out", "cosim+folder"),
                               "direct": direct_run}, repeats)

            # where the time goes 1: timers around every FMU call (a separate, untimed run)
            inside, calls, instrumented = fmu_call_split(master, sc)
            # where the time goes 2: cProfile (separate, untimed)
            prof_cosim = profile_breakdown(lambda: master.simulate(sc, None))
        prof_direct = profile_breakdown(lambda: direct.simulate_direct(sc))
    finally:
        direct.make_integrator = make_integrator

    med = {k: median(v) for k, v in times.items()}
    ratio = med["cosim"] / med["direct"]
    in_fmu = sum(inside.values())
    all_evals = set().union(*evals.values())
    rows = [[name, med[name], min(ts), max(ts), 1e6 * med[name] / n, med[name] / med["direct"],
             "/".join(f"{e / n:.2f}" for e in sorted(evals[name]))] for name, ts in times.items()]
    split_rows = [[k, v, calls[k], 1e6 * v / max(calls[k], 1), v / instrumented]
                  for k, v in sorted(inside.items(), key=lambda kv: -kv[1])]
    split_rows.append(["all FMU calls", in_fmu, sum(calls.values()), None, in_fmu / instrumented])
    split_rows.append(["master's own Python (the rest)", instrumented - in_fmu, None, None,
                       (instrumented - in_fmu) / instrumented])
    prof_rows = [[k, v["s"], v["share"]] for k, v in prof_cosim["parts"].items()]
    prof_d_rows = [[k, v["s"], v["share"]] for k, v in prof_direct["parts"].items()]
    return {
        "item": "overhead", "title": TITLES["overhead"],
        "headline": {"label": "cosim / direct", "value": ratio, "target": "<= 1.05", "met": ratio <= 1.05},
        "data": {"scenario": sc.name, "stop_time": stop, "samples": n, "repeats": repeats,
                 "times": {k: stats(v) for k, v in times.items()},
                 "ratio_cosim_folder": med["cosim+folder"] / med["direct"],
                 "folder_extra": med["cosim+folder"] / med["cosim"] - 1.0,
                 "deriv_evals": sorted(all_evals), "deriv_evals_agree": len(all_evals) == 1,
                 "inside_fmu_calls_s": inside, "fmu_calls": calls, "instrumented_wall_s": instrumented,
                 "inside_fmu_share": in_fmu / instrumented,
                 "master_own_s_est": med["cosim"] - in_fmu,
                 "profile_cosim": prof_cosim, "profile_direct": prof_direct},
        "tables": [
            table(f"{sc.name}: Ts = {sc.Ts} s, {stop:g} s, {n} samples; {repeats} repeats, alternating, "
                   f"after a warm-up round", ["contender", "median s", "min s", "max s", "us/sample",
                                              "/ direct", "deriv evals/sample"], rows),
            table(f"co-simulation split, timers around each FMU call (one untimed run, {instrumented:.3f} s)",
                   ["part", "s", "calls", "us/call", "share"], split_rows),
            table(f"co-simulation, cProfile own time by part (profiled run {prof_cosim['profiled_wall_s']:.3f} s; "
                   f"the profiler inflates Python calls, so read shares, not seconds)", ["part", "s", "share"],
                   prof_rows),
            table(f"direct loop, cProfile own time by part (profiled run {prof_direct['profiled_wall_s']:.3f} s)",
                   ["part", "s", "share"], prof_d_rows),
        ],
        "notes": [f"cosim = session.simulate(sc, None): one engines.Session, its master's instances reused "
                  f"(fmi2Reset between runs); "
                  f"cosim+folder also writes the result folder ({med['cosim+folder'] / med['direct']:.2f} x direct, "
                  f"{100 * (med['cosim+folder'] / med['cosim'] - 1):+.0f} % over cosim; target <= +10 %; the CSV "
                  f"is formatted by orjson, scenario.toml and units.json reach the disk in threads during the run, "
                  f"result.csv while summary.json is written); "
                  f"direct = cosim.direct.simulate_direct (same plant and law code, no FMI).",
                  f"derivative evaluations {'agree' if len(all_evals) == 1 else 'DIFFER'} between contenders: "
                  f"{sorted(all_evals)} over {n} samples."],
    }

