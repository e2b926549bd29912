"""`vo2rig calibrate`: run the calibration cycles, fit both self-sensing models, save them."""

from __future__ import annotations

import argparse
import json

from vo2rig.cli.errors import EXIT_FAILURE, CliError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="self-sensing calibration on the configured driver")
    p.add_argument("--config", help="rig config file")
    p.add_argument("--out", help="model file to write (default: sensing.model_file)")
    p.add_argument("--runs-dir", help="where the calibration recordings go")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a sweep parameter, e.g. rate_C_per_s=0.1")
    p.add_argument("--no-minor-loops", action="store_true", help="skip the validation cycle")
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", metavar="FILE", help="write the Fig. 3 analogue as PNG")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vo2rig.cli.progress import for_command
    from vo2rig.config.rig import load_config
    from vo2rig.experiments.calibrate import calibrate
    from vo2rig.experiments.definitions import parse_overrides
    from vo2rig.sensing.branches import CalibrationError
    from vo2rig.sensing.calibration import plot

    loaded = load_config(args.config)
    progress = for_command(args.json)
    try:
        cal = calibrate(loaded, out=args.out, runs_dir=args.runs_dir,
                        overrides=parse_overrides(args.set), minor_loops=not args.no_minor_loops,
                        progress=progress)
    except CalibrationError as exc:
        raise CliError(f"calibration failed: {exc}", EXIT_FAILURE) from None
    finally:
        progress.end()
    summary = {**cal.result.summary(), "model_path": str(cal.model_path),
               "major_loop_run": str(cal.major_run),
               "minor_loop_run": str(cal.minor_run) if cal.minor_run else None}
    if args.plot:
        plot(cal.result, args.plot)
        summary["plot"] = args.plot
    if args.json:
        print(json.dumps(summary))
        return 0
    keys = ("degree", "input", "max_error_um", "max_error_heating_um", "max_error_cooling_um",
            "mid_range_max_error_um", "within_2um_fraction", "hysteresis_model",
            "hysteresis_model_max_error_um", "polynomial_minor_loop_max_error_um",
            "hysteresis_model_minor_loop_max_error_um", "model_path")
    for k in keys:
        print(f"  {k:42s} {summary[k]}")
    return 0
