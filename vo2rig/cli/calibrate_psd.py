"""`vo2rig calibrate-psd`: PSD sensitivity and offset from two known deflections."""

from __future__ import annotations

import argparse
import json

from vo2rig.cli.errors import EXIT_FAILURE, CliError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate-psd", help="PSD sensitivity and offset from two known "
                                             "deflections (0 um at 20 C, 70 um at 85 C)")
    p.add_argument("--config", help="rig config file")
    p.add_argument("--low-C", dest="low_C", type=float, default=20.0,
                   help="temperature of the first known deflection (default 20)")
    p.add_argument("--low-um", dest="low_um", type=float, default=0.0,
                   help="deflection at --low-C (side view; default the paper's 0 um at 20 C)")
    p.add_argument("--high-C", dest="high_C", type=float, default=85.0,
                   help="temperature of the second known deflection (default 85)")
    p.add_argument("--high-um", dest="high_um", type=float, default=70.0,
                   help="deflection at --high-C (default the paper's 70 um at 85 C)")
    p.add_argument("--rate-C-per-s", dest="rate", type=float, default=0.05,
                   help="ramp rate between the two temperatures, C/s (default 0.05)")
    p.add_argument("--hold-s", dest="hold_s", type=float, default=60.0,
                   help="hold at --high-C and again back at --low-C, s (default 60)")
    p.add_argument("--settle-s", dest="settle_s", type=float, default=120.0,
                   help="settling at --low-C before the ramp, s (default 120)")
    p.add_argument("--average-s", dest="average_s", type=float, default=20.0,
                   help="the PSD is averaged over the last this many seconds of each hold")
    p.add_argument("--out", help="file to write (default: channels.psd.calibration_file, "
                                 "else calibration/psd.yaml beside the config)")
    p.add_argument("--runs-dir", help="where the recording goes")
    p.add_argument("--json", action="store_true", help="one JSON result on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # here: experiments.psd costs 1.02 s; --help and usage errors answer without it
    from vo2rig.config.rig import load_config
    from vo2rig.config.schema import to_plain
    from vo2rig.experiments.psd import calibrate_psd
    from vo2rig.sensing.branches import CalibrationError

    loaded = load_config(args.config)
    try:
        res = calibrate_psd(loaded, low=(args.low_C, args.low_um),
                            high=(args.high_C, args.high_um), rate_C_per_s=args.rate,
                            hold_s=args.hold_s, settle_s=args.settle_s,
                            average_s=args.average_s, out=args.out, runs_dir=args.runs_dir)
    except CalibrationError as exc:
        raise CliError(f"PSD calibration failed: {exc}", EXIT_FAILURE) from None
    cal = res.calibration
    configured = loaded.rig.channels.psd.calibration_file
    hint = None if configured else (f"set channels.psd.calibration_file: {res.path} in "
                                    f"{loaded.path} to use it")
    if args.json:
        print(json.dumps({**to_plain(cal), "path": str(res.path), "run_dir": str(res.run_dir),
                          "hint": hint}))
        return 0
    print(f"  sensitivity_V_per_um  {cal.sensitivity_V_per_um:.6g}")
    print(f"  offset_V              {cal.offset_V:.6g}")
    for p in cal.points:
        print(f"  {p.deflection_um:g} um at {p.temperature_C:.2f} C: {p.psd_V:.5g} V "
              f"(sd {1000 * p.psd_sd_V:.3g} mV, {p.samples} samples)")
    print(f"  written to            {res.path}")
    if hint:
        print(f"  {hint}")
    return 0
