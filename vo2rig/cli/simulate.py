"""`vo2rig simulate`: one experiment on the simulated rig, faster than real time."""

from __future__ import annotations

import argparse
import json
import sys

from vo2rig.cli.errors import EXIT_FAILURE, EXIT_UNKNOWN, CliError
from vo2rig.cli.listing import list_offered_in_help

# Table I: steady temperature and time constant after a step from 0 A.
PAPER_TABLE1 = {-0.2: (39.7, 20.8), -0.4: (49.2, 27.4), -0.6: (59.1, 22.6), -0.8: (70.1, 28.2)}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="run an experiment on the simulated rig (virtual clock)",
                       description="Run an experiment on the simulated rig, on a virtual "
                                   "clock (faster than real time), and write its run record.")
    p.add_argument("experiment", help="the experiment's name (listed below)")
    p.add_argument("--controller",
                   help="the control law (default: the experiment's, listed below)")
    p.add_argument("--seed", type=int, help="seed of the rig's noise and the program's noise")
    p.add_argument("--delta", type=float, help="time-constant uncertainty delta in [-1, 1]")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override an experiment parameter (YAML value), e.g. hold_s=20; "
                        "repeatable")
    p.add_argument("--out", help="runs directory (default: the config's, else ./runs)")
    p.add_argument("--config", help="rig config file")
    p.add_argument("--json", action="store_true", help="one JSON summary on stdout")
    p.set_defaults(func=run)
    list_offered_in_help(p)


def run(args: argparse.Namespace) -> int:
    # here: experiments.simulate costs 0.99 s; --help and usage errors answer without it
    from vo2rig.config.rig import load_config
    from vo2rig.experiments.controllers import UnknownController
    from vo2rig.experiments.definitions import check_name, parse_overrides
    from vo2rig.experiments.simulate import simulate

    check_name(args.experiment)  # a name, not a path: refused before anything is read
    overrides = parse_overrides(args.set)
    if args.delta is not None and not -1.0 <= args.delta <= 1.0:
        raise CliError(f"--delta: expected a number in [-1, 1], got {args.delta}")
    loaded = load_config(args.config)
    try:
        result = simulate(loaded, args.experiment, args.controller, seed=args.seed,
                          delta=args.delta, overrides=overrides,
                          runs_dir=args.out)
    except UnknownController as exc:
        raise CliError(str(exc), EXIT_UNKNOWN) from None
    s = result.summary()
    for w in s["warnings"]:  # before the run's figures: the program asked more than the rig has
        print(f"vo2rig simulate: warning: {w}", file=sys.stderr)
    if args.json:
        print(json.dumps(s))
    else:
        m = s["metrics"]
        print(f"{s['experiment']} with {s['controller']}: {s['outcome']} after {s['ticks']} "
              f"ticks ({s['duration_s']:.0f} s simulated) -> {s['run_dir']}")
        for k, v in {**m, **s.get("metrics_C", {})}.items():
            if v is not None:
                print(f"  {k:24s} {v:10.3f}")
        if "sysid" in s:
            print("  step      T_ss (C)  gain (C/A)  tau (s)  dead time (s)   Table I")
            for f in s["sysid"]:
                paper = PAPER_TABLE1.get(round(f["current_A"], 1))
                ref = f"{paper[0]:.1f} C, {paper[1]:.1f} s" if paper else "-"
                print(f"  {f['current_A']:+.2f} A  {f['steady_C']:8.2f}  {f['gain_C_per_A']:10.2f}"
                      f"  {f['tau_s']:7.2f}  {f['dead_time_s']:13.3f}   {ref}")
        if s["fault"]:
            print(f"  fault: {s['fault']['code']}: {s['fault']['message']}")
        if s["record_error"]:
            print(f"  record incomplete: {s['record_error']}")
    return 0 if s["outcome"] == "completed" and not s["record_error"] else EXIT_FAILURE
