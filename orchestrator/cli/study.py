"""``scara-cosim study {band,chattering,encoder,estimators,delay,chart}``: what the sampling period does to robustness
(the arm as it is built), and each law's stability limit against the computation delay (the other laws)."""
from __future__ import annotations

import argparse
from pathlib import Path

from scara_cosim.cli.options import add_fmus_argument

HELP = """\
Studies of many co-simulations, each writing its tables and figures into --out DIR
(default results/study-NAME/). 'scara-cosim study NAME --help' tells one study's options.

  band        the quasi-sliding band max |s| against Ts, every control law (docs/robustness.md)
  chattering  which sampling effect makes the thesis' Fig. 19 chatter (docs/robustness.md)
  encoder     max |e| over encoder bits x Ts, rates by difference (docs/robustness.md)
  estimators  which rate estimator a 12-bit arm needs (docs/robustness.md)
  delay       each law's limit lambda Ts against the computation delay d (docs/analysis.md)
  chart       a finished band and delay study side by side: choosing a law and Ts

How long each took with its defaults on two cores shared with other work (CPU time in brackets):
band 3 min (53 s), chattering 52 s (11 s), encoder 41 s (8 s), estimators 2.5 min (58 s),
delay 7.5 min (3.5 min), chart about a second.
"""

STUDIES = {
    "band": ("the quasi-sliding band against Ts, every law", """\
max |s| and max |e| over the tail under a constant and a slowly varying disturbance
torque, for Ts on a log grid (>= a decade), set point and moving reference, thesis
and continuous setups, every control law (--law); log-log slopes with their
standard error and Ts interval, beside the derived band s = Ts delta / beta
(expected slope 1 for laws 0-2, 2 for 3-4).
-> band.csv, band.json, band.png, band_laws.png (every law on one figure)

example:
  scara-cosim study band --ts 0.005:0.1:9 --amplitude 1,1 --law 0,3,4
"""),
    "chattering": ("the thesis' Fig. 19 chattering under each sampling effect", """\
The thesis' five designs, ideal and under each sampling effect (encoder, rate by
difference, noise, saturation), in the Euler model and on the accurate plant: which
effect makes Fig. 19 chatter as the thesis describes it, and does it keep the
other four outcomes?
-> chattering.csv, chattering.json, chattering.md, chattering.png

example:
  scara-cosim study chattering --out results/chattering
"""),
    "encoder": ("max |e| over encoder bits x Ts", """\
max |e| over the tail and the outcome over encoder bits x Ts, rates by backward
difference. -> encoder.csv, encoder.json, encoder.png

example:
  scara-cosim study encoder --bits 8:20:2 --ts 0.005:0.2:9
"""),
    "estimators": ("which rate estimator a 12-bit arm needs", """\
Each rate source (measured, difference, sliding-mode observer, linear observer,
Levant) under a 12-bit encoder with noise: the five designs, the band against Ts
(--ts) and a Ts x lambda map (--ts, --lambda); which estimator to use and where it
stops being enough.
-> estimators.json, estimators.md, estimators_*.csv, estimators_band.png, estimators_map.png

example:
  scara-cosim study estimators --ts 0.005:0.2:9 --lambda 1:60:8
"""),
    "delay": ("each law's limit lambda Ts against the computation delay", """\
The largest stable lambda Ts of the inside loop (the converged region) against the
computation delay d in [0, 1], one curve per linear law (thesis, implicit,
predictor, disturbance-estimate; analysis, model zoh_fractional; super-twisting,
not linear: points only), with points from co-simulations that bisect Ts at the
scenario's lambda; and every law's stability map (Ts x lambda) side by side in the
delayed setup (the super-twisting map without predicted lines: no linear model).
-> delay.json, delay.csv, delay_limits.png, delay_maps.png, maps/<law>/

examples:
  scara-cosim study delay
  scara-cosim study delay --d 0,0.25,0.5,0.75,1 --map-cells 40
"""),
    "chart": ("a finished band and delay study side by side", """\
From a finished band and delay study (--band DIR --delay DIR): per law and d, the
largest stable lambda Ts against the band at one Ts (--at-ts).
-> chart.json, chart.png

example:
  scara-cosim study chart --band results/study-band --delay results/study-delay
"""),
}


def register(sub) -> None:
    p = sub.add_parser("study", help="studies: band vs Ts, the thesis' chattering, encoder map, limit vs delay",
                       description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    studies = p.add_subparsers(dest="name", metavar="NAME")
    studies.required = True
    for name, (short, text) in STUDIES.items():
        q = studies.add_parser(name, help=short, description=text,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
        q.add_argument("--out", type=Path, metavar="DIR", help=f"output folder (default: results/study-{name}/)")
        _options(q, name)
        if name != "chart":
            add_fmus_argument(q)
            q.add_argument("--quiet", action="store_true", help="no progress line")
        have = {a.dest for a in q._actions}
        q.set_defaults(func=run, **{k: v for k, v in (("scenario", None), ("stop_time", None)) if k not in have})


def _options(q: argparse.ArgumentParser, name: str) -> None:
    """The options of study ``name``."""
    if name == "chart":
        q.add_argument("--band", type=Path, metavar="DIR", help="a finished study band folder (band.json)")
        q.add_argument("--delay", type=Path, metavar="DIR", help="a finished study delay folder (delay.json)")
        q.add_argument("--at-ts", type=float, default=0.0224, metavar="TS",
                       help="the Ts [s] whose band is charted (the band grid's nearest; default 0.0224)")
        return
    if name == "delay":
        q.add_argument("scenario", nargs="?", metavar="SCENARIO",
                       help="base scenario for lambda, alpha, gamma, phi and the stop time (default: thesis-fig13)")
        q.add_argument("--stop-time", type=float, default=None, metavar="T",
                       help="the shortest simulated time of every run [s] (default: the scenario's, 20 s); "
                            "runs near a limit are longer")
        q.add_argument("--d", default="0,0.25,0.5,0.75,1", metavar="D1,D2,...",
                       help="the delay fractions of the co-simulated points (default 0,0.25,0.5,0.75,1)")
        q.add_argument("--bisections", type=int, default=6, metavar="N",
                       help="bisection steps in log lambda Ts per point (default 6)")
        q.add_argument("--map-cells", type=int, default=16, metavar="N",
                       help="N x N cells per map (Ts 0.005-0.2 s log x lambda 1-60; default 16)")
        q.add_argument("--no-maps", action="store_true", help="skip Figure 2 (the laws' sweeps)")
        q.add_argument("--workers", type=int, default=0, metavar="N",
                       help="local worker processes of the maps (0: all cores)")
        return
    q.add_argument("--stop-time", type=float, default=20.0, metavar="T",
                   help="simulated time of every run [s] (default 20)")
    if name in ("band", "encoder", "estimators"):
        default = "0.005:0.1:9" if name == "band" else "0.005:0.2:9"
        q.add_argument("--ts", metavar="START:STOP:COUNT", default=default,
                       help=f"Ts grid [s], log-spaced (default {default}" + (", at least a decade)" if name == "band"
                                                                           else ")"))
    if name == "band":
        q.add_argument("--amplitude", metavar="A1,A2", default="1,1",
                       help="the constant disturbance torques [N.m] (default 1,1)")
        q.add_argument("--law", default="all", metavar="all|LAW,...",
                       help="the laws, all (default) or a comma list of names or numbers (e.g. 0,3,4)")
    if name == "encoder":
        q.add_argument("--bits", metavar="FIRST:LAST:STEP", default="8:20:2",
                       help="the encoder resolutions in bits (default 8:20:2; the ideal row is added)")
    if name == "estimators":
        q.add_argument("--lambda", dest="lam", default="1:60:8", metavar="START:STOP:COUNT",
                       help="the lambda grid of the map [1/s], log-spaced (default 1:60:8)")


def run(args: argparse.Namespace) -> int:
    from scara_cosim import api
    from scara_cosim.errors import UserError

    if args.stop_time is not None and not (args.stop_time > 0 and args.stop_time < 1e5):
        raise UserError(f"--stop-time {args.stop_time!r} must be in (0, 1e5) s")
    out = args.out or Path(f"results/study-{args.name}")
    if args.name == "chart":
        _chart(api, args, out)
    elif args.name == "delay":
        _delay(api, args, out)
    elif args.name == "band":
        try:
            amp = tuple(float(x) for x in args.amplitude.split(","))
        except ValueError:
            raise UserError(f"--amplitude {args.amplitude!r} must be two numbers A1,A2 [N.m], e.g. 1,1") from None
        res = api.study_band(out, ts=args.ts, amplitude=amp, stop_time=args.stop_time,
                             fmus=args.fmus, progress=not args.quiet, laws=args.law)
        for f in res["fits"]:
            head = (f"law {f['law']} (expected slope {f['expected_slope']}), {f['setup']:10s} {f['reference']:8s} "
                    f"{f['disturbance']:8s} s{f['joint']}: ")
            if f["measured_slope"] is None:
                print(head + f"no slope: {f['left_out']} of the runs below {band_floor()} or diverged "
                             f"(largest max |s| {f['largest_s']!r} rad/s)")
                continue
            print(head + f"slope s {f['measured_slope']:.4f} +- {f['measured_slope_stderr']:.4f}, e "
                  f"{f['e_slope']:.4f} +- {f['e_slope_stderr']:.4f} on Ts {f['ts_interval'][0]:.4g}.."
                  f"{f['ts_interval'][1]:.4g} s ({f['points']} points; thesis' derived band: slope "
                  f"{f['derived_slope']:.4f}, measured / derived {f['measured_over_derived_min']:.3g}.."
                  f"{f['measured_over_derived_max']:.3g})")
    elif args.name == "chattering":
        res = api.study_chattering(out, stop_time=args.stop_time, fmus=args.fmus, progress=not args.quiet)
        for e in res["explains"]:
            if e["fig19_chatters"]:
                print(f"{e['effect']} ({e['setup']} setup): Fig. 19 chatters as the thesis describes; "
                      f"{e['matched']}/5 thesis outcomes (not: {', '.join(e['mismatched']) or '-'})")
        if not any(e["all_five"] for e in res["explains"]):
            print("no effect reproduces all five of the thesis' outcomes")
    elif args.name == "estimators":
        res = api.study_estimators(out, ts=args.ts, lam=args.lam, stop_time=args.stop_time,
                                   fmus=args.fmus, progress=not args.quiet)
        for s in res["summary"]:
            print(f"{s['estimator']:22s} thesis outcomes kept {s['thesis_outcomes_kept']}, enough up to Ts = "
                  + ", ".join(f"{c['enough_up_to_Ts']} s ({k})" for k, c in s["conditions"].items()))
        for cond, a in res["answer"].items():
            print(f"a 12-bit arm, {cond}: use the {a['estimator']} (rate_source {a['rate_source']}), enough up to "
                  f"Ts = {a['enough_up_to_Ts']} s, not at {a['not_enough_at_Ts']} s")
    else:
        res = api.study_encoder(out, ts=args.ts, bits=args.bits, stop_time=args.stop_time,
                                fmus=args.fmus, progress=not args.quiet)
        print(f"{len(res['rows'])} runs: {sum(r['thesis_like'] for r in res['rows'])} chatter out of the layer")
    print(f"results in {out}/")
    return 0


def _chart(api, args: argparse.Namespace, out: Path) -> None:
    from scara_cosim.errors import UserError
    if args.band is None or args.delay is None:
        raise UserError("study chart needs --band DIR (a study band folder) and --delay DIR (a study delay folder)")
    res = api.study_chart(args.band, args.delay, out, ts=args.at_ts)
    for r in res["rows"]:
        lims = ", ".join(f"d={d}: {_limit_text(v)}" for d, v in r["limits"].items())
        bands = ", ".join(f"{k} {v:.3g}" for k, v in r["band_rad_s"].items() if v is not None)
        print(f"{r['law']} {r['name']:14s} limit lambda Ts {lims}; band at Ts = {res['Ts']:.4g} s [rad/s]: {bands}")


def _limit_text(v) -> str:
    lim = v["limit"]
    text = "none" if lim is None else ("no limit" if lim == "inf" else f"{lim:.4g}")
    return f"{text} ({v['source']})"


def band_floor() -> float:
    """The band below which the band study fits nothing [rad/s]."""
    from scara_cosim.studies import band
    return band.BAND_FLOOR


def _delay(api, args: argparse.Namespace, out: Path) -> None:
    res = api.study_delay(out, scenario=args.scenario, fractions=args.d, bisections=args.bisections,
                          map_cells=args.map_cells, maps=not args.no_maps, workers=args.workers,
                          fmus=args.fmus, progress=not args.quiet, stop_time=args.stop_time)
    for law, lims in res["limits_at"].items():
        pts = {p["d"]: p for p in res["points"] if p["law"] == law}
        text = ", ".join(f"d={d}: {('none' if v is None else v if isinstance(v, str) else f'{v:.4g}')} "
                         f"[co-sim {_bracket(pts.get(float(d)))}]" for d, v in lims.items())
        print(f"{law:9s} limit lambda Ts: {text}")


def _bracket(p) -> str:
    if p is None:
        return "-"
    lo, hi = p["lo"], p["hi"]
    if lo is not None and hi is not None:
        return f"{lo:.4g}..{hi:.4g}"
    return p["note"]
