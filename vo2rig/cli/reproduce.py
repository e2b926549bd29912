"""`vo2rig reproduce` (Tables II-IV side by side) and `vo2rig report` (figures from runs)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from vo2rig.cli.errors import CliError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reproduce", help="step, multisine, multisine-noise x 4 controllers",
        description="The paper's three experiments with its controllers and ours on the "
                    "simulated rig: Tables II-IV beside the paper's, and one figure per "
                    "comparison (<experiment>.png: PID against Eq. (11) as in the paper; "
                    "-feedforward-off.png: the same pair without the feedforward; "
                    "-synthesised.png: PID against the H-infinity laws synthesised here).")
    p.add_argument("--config", help="rig config file")
    p.add_argument("--out", default="out/reproduce", help="directory for runs, table, figures")
    p.add_argument("--seed", type=int, default=1,
                   help="seed of the rig's and the programs' noise, the same for every run "
                        "(default 1)")
    p.add_argument("--quick", action="store_true", help="shortened experiments (for tests)")
    p.add_argument("--no-feedforward-comparison", action="store_true",
                   help="skip the second table with the feedforward switched off")
    p.add_argument("--no-figures", action="store_true",
                   help="tables only (the figures, one per comparison, take a second each)")
    p.add_argument("--workers", type=int,
                   help="processes the runs and the figures are spread over (default: all "
                        "cores; 1: one after another in this process); the results and "
                        "their order are the same for any number")
    p.add_argument("--json", action="store_true",
                   help="one JSON result on stdout (progress as JSON lines on stderr)")
    p.set_defaults(func=run_reproduce)
    r = sub.add_parser("report", help="figures from run records, overlaid")
    r.add_argument("run_dirs", nargs="+", metavar="RUN_DIR",
                   help="run records to draw, overlaid (runs/<run id>)")
    r.add_argument("--out", default="out/report.png", metavar="FILE.png",
                   help="figure to write (default out/report.png)")
    r.set_defaults(func=run_report)


def run_reproduce(args: argparse.Namespace) -> int:
    # here: experiments.reproduce costs 0.94 s; --help and usage errors answer without it
    from vo2rig.cli.progress import for_command
    from vo2rig.config.rig import load_config
    from vo2rig.experiments.reproduce import (
        extra_table,
        markdown_table,
        reproduce,
        write_outputs,
    )

    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise CliError(f"--workers: expected 1 .. 1024, got {args.workers}")
    workers = args.workers or os.cpu_count() or 1
    loaded = load_config(args.config)
    out = Path(args.out)
    progress = for_command(args.json)
    try:
        result = reproduce(loaded, out, quick=args.quick, seed=args.seed,
                           feedforward_off_too=not args.no_feedforward_comparison,
                           reference_yaml=loaded.path.parent / "paper-results.yaml",
                           progress=progress, workers=workers)
    finally:
        progress.end()
    files = write_outputs(result, out, figures=not args.no_figures, workers=workers)
    result["files"] = files
    if args.json:
        print(json.dumps(result))
        return 0
    print(markdown_table(result, "on"))
    if not args.no_feedforward_comparison:
        print(markdown_table(result, "off"))
    print(extra_table(result))
    for name, path in files.items():
        print(f"{name}: {path}")
    return 0


def run_report(args: argparse.Namespace) -> int:
    # here: experiments.report costs 0.23 s; --help and usage errors answer without it
    from vo2rig.experiments.report import report_figure
    from vo2rig.recording import load_run

    dirs = [Path(d) for d in args.run_dirs]
    for d in dirs:
        load_run(d)  # a bad directory is a one-line ConfigError, before any plotting
    try:
        path = report_figure(dirs, Path(args.out))
    except ImportError as exc:
        raise CliError("report needs matplotlib: pip install 'vo2rig[plot]'") from exc
    print(f"report: {path}")
    return 0
