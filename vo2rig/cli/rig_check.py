"""`vo2rig rig-check`: read every channel of the configured rig and, with --pulse, heat briefly."""

from __future__ import annotations

import argparse
import json
import sys

from vo2rig.cli.errors import EXIT_FAILURE, EXIT_OK, CliError
from vo2rig.experiments.pulse_limits import PULSE_MAX_A, PULSE_MAX_S


def _bounded(lo: float, hi: float, what: str) -> type:
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            x = float("nan")
        if not lo < x <= hi:
            raise argparse.ArgumentTypeError(f"expected {what} in ({lo:g}, {hi:g}], got "
                                             f"{text[:20]!r}")
        return x
    return parse  # type: ignore[return-value]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rig-check", help="check a rig's channels (and, with --pulse, its "
                                         "heating direction) before its first run")
    p.add_argument("--config", help="rig config file")
    p.add_argument("--pulse", action="store_true",
                   help="then apply a small heating pulse: the RTD must rise, the film "
                        "resistance fall, and the current return to zero")
    p.add_argument("--seconds", type=_bounded(0, 60, "seconds"), default=3.0,
                   help="how long to read the channels at zero current (default 3)")
    p.add_argument("--pulse-A", dest="pulse_A", type=_bounded(0, PULSE_MAX_A, "amperes"),
                   default=0.3, help="pulse magnitude, heating (default 0.3; at most "
                   f"{PULSE_MAX_A:g} and safety.current_limit_A)")
    p.add_argument("--pulse-s", dest="pulse_s", type=_bounded(0, PULSE_MAX_S, "seconds"),
                   default=20.0, help="pulse duration (default 20)")
    p.add_argument("--json", action="store_true", help="one JSON report on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # here: experiments.rigcheck costs 1.06 s; --help and usage errors answer without it
    from vo2rig.config.rig import load_config
    from vo2rig.experiments.rigcheck import rig_check

    loaded = load_config(args.config)
    if args.pulse and loaded.rig.safety.current_limit_A <= 0:
        raise CliError("safety.current_limit_A is zero: no pulse possible")
    phase = None if args.json else (lambda text: print(f"rig-check: {text}", file=sys.stderr))
    rep = rig_check(loaded, pulse=args.pulse, seconds=args.seconds, pulse_A=args.pulse_A,
                    pulse_s=args.pulse_s, on_phase=phase)
    if args.json:
        print(json.dumps(rep.as_dict()))
    else:
        for c in rep.checks:
            print(f"  {'ok  ' if c.ok else 'FAIL'}  {c.name:30s} {c.value}")
            if not c.ok:
                print(f"        {c.message}")
        print(f"rig-check: {'all checks passed' if rep.ok else 'FAILED'} ({loaded.path}, "
              f"rig {loaded.rig.rig_id}, {rep.clock} clock)")
    return EXIT_OK if rep.ok else EXIT_FAILURE
