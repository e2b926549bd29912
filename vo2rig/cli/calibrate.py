"""`vo2rig calibrate`: run the calibration cycles, fit both self-sensing models, save them."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vo2rig.cli.errors import EXIT_FAILURE, CliError
from vo2rig.daemon.paths import resolve_socket

if TYPE_CHECKING:
    from pathlib import Path

    from vo2rig.config.rig import LoadedConfig

_POLL_S = 2.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="self-sensing calibration on the configured driver")
    p.add_argument("--config", help="rig config file")
    p.add_argument("--out", help="model file to write (default: sensing.model_file)")
    p.add_argument("--runs-dir", help="where the calibration recordings go")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a sweep parameter, e.g. rate_C_per_s=0.1")
    p.add_argument("--no-minor-loops", action="store_true", help="skip the validation cycle")
    p.add_argument("--no-reversal-curves", action="store_true",
                   help="skip the FORC cycle (Preisach weights assumed, not fitted; no "
                        "deflection-temperature model: no `cascade`)")
    p.add_argument("--peak-C", metavar="C|auto",
                   help="cap every cycle's turning points at this temperature, for a stage "
                        "that cannot hold the standard 85 C at its current limit; `auto`: "
                        "the standard cycle, then once more at the peak the failed one "
                        "suggests")
    p.add_argument("--from-run", metavar="DIR",
                   help="refit from this major-loop record (a sweep run) instead of running it")
    p.add_argument("--minor-run", metavar="DIR",
                   help="with --from-run: the minor-loop record to validate on")
    p.add_argument("--forc-run", metavar="DIR",
                   help="with --from-run: the reversal-curve record (`sweep-forc`) to fit the "
                        "self-sensing Preisach weights and the deflection-temperature model on")
    p.add_argument("--daemon", action="store_true",
                   help="run the major loop through the running daemon (`start calibrate`), "
                        "wait for it, then fit on its record")
    p.add_argument("--socket", help="with --daemon: the control socket path")
    p.add_argument("--json", action="store_true",
                   help="one JSON summary on stdout (progress as JSON lines on stderr)")
    p.add_argument("--plot", metavar="FILE", help="write the Fig. 3 analogue as PNG")
    p.set_defaults(func=run)


def _peak(text: str | None) -> float | str | None:
    """--peak-C: None, "auto" or a finite temperature (its range is checked with the rig's)."""
    if text is None or text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise CliError(f"--peak-C: expected a temperature in C or `auto`, got {text!r}")
    return value


def run(args: argparse.Namespace) -> int:
    # here: experiments.calibrate costs 0.73 s; --help and usage errors answer without it
    from vo2rig.cli.progress import for_command
    from vo2rig.config.rig import load_config
    from vo2rig.experiments.calibrate import calibrate, calibrate_adapting_peak, fit_runs
    from vo2rig.experiments.definitions import parse_overrides
    from vo2rig.experiments.program_check import ProgramNotFollowed
    from vo2rig.sensing.branches import CalibrationError
    from vo2rig.sensing.calibration import plot

    if args.minor_run and not args.from_run:
        raise CliError("--minor-run needs --from-run")
    if args.from_run and args.daemon:
        raise CliError("--from-run and --daemon exclude each other")
    peak_C = _peak(args.peak_C)
    if args.peak_C is not None and (args.from_run or args.daemon):
        raise CliError("--peak-C records the cycles itself: not with --from-run or --daemon")
    loaded = load_config(args.config)
    overrides = parse_overrides(args.set)
    progress = for_command(args.json)
    try:
        if args.from_run or args.daemon:
            if args.from_run:
                major = Path(args.from_run)
            else:
                major = _through_daemon(args, loaded, overrides)
            cal = fit_runs(loaded, major, Path(args.minor_run) if args.minor_run else None,
                           out=args.out, progress=progress,
                           forc=Path(args.forc_run) if getattr(args, "forc_run", None) else None)
        else:
            how = calibrate_adapting_peak if peak_C == "auto" else calibrate
            cal = how(loaded, out=args.out, runs_dir=args.runs_dir, overrides=overrides,
                      minor_loops=not args.no_minor_loops,
                      reversal_curves=not args.no_reversal_curves,
                      peak_C=peak_C if isinstance(peak_C, float) else None,
                      progress=progress)
    except ProgramNotFollowed as exc:
        for check in exc.checks:
            for problem in check.problems:
                print(f"vo2rig: warning: {check.run}: {problem}", file=sys.stderr)
        if args.json:
            print(json.dumps({"ok": False, "program": [c.as_dict() for c in exc.checks]}))
        raise CliError("calibration failed: the temperature program was not followed (the "
                       "warnings above say how); no model was written", EXIT_FAILURE) from None
    except CalibrationError as exc:
        raise CliError(f"calibration failed: {exc}", EXIT_FAILURE) from None
    finally:
        progress.end()
    summary = {**cal.result.summary(), "model_path": str(cal.model_path),
               "major_loop_run": str(cal.major_run),
               "minor_loop_run": str(cal.minor_run) if cal.minor_run else None,
               "reversal_curves_run": str(cal.forc_run) if cal.forc_run else None,
               "actuation_model": ({k: (None if v is None else round(v, 4))
                                    for k, v in cal.actuation.items()}
                                   if cal.actuation else None),
               "program": [c.as_dict() for c in cal.checks]}
    if args.daemon:
        print(f"vo2rig: the daemon uses the model written to {cal.model_path} from its next "
              f"start (e.g. `sudo systemctl restart vo2rig`)", file=sys.stderr)
    if args.plot:
        plot(cal.result, args.plot)
        summary["plot"] = args.plot
    if args.json:
        print(json.dumps(summary))
        return 0
    print(summary_text(summary))
    return 0


def _um(value: Any) -> str:
    return "-" if value is None else f"{value:.3f}"


# the rows of the error table: self_sensing_errors' models, then the actuation model
_MODEL_ROWS = (("polynomial", "polynomial in log10 R"),
               ("preisach_assumed", "Preisach, weights assumed"),
               ("preisach_fitted", "Preisach, weights fitted"),
               ("preisach_fitted_t", "Preisach fitted, + T history"))
_SETS = (("major_loop", "major loop"), ("reversal_curves", "reversal curves"),
         ("minor_loop", "minor loops"))


def summary_text(summary: dict[str, Any]) -> str:
    """`calibrate`'s result for a person: what was written, then one table of the models'
    RMS and maximum errors on each recording (a dash: that recording was not made)."""
    runs = [(label, summary.get(key)) for label, key in (
        ("major loop", "major_loop_run"), ("minor loops", "minor_loop_run"),
        ("reversal curves", "reversal_curves_run"))]
    lines = [f"self-sensing model written to {summary['model_path']}",
             f"  {'polynomial':21s} degree {summary['degree']} in {summary['input']}",
             f"  {'hysteresis model':21s} {summary['hysteresis_model']} "
             f"({summary.get('hysteresis_model_identification') or '-'} identification"
             + (", temperature-history correction"
                if summary.get("hysteresis_model_temperature_correction") else "") + ")",
             f"  {'polynomial max error':21s} {_um(summary['max_error_heating_um'])} um "
             f"heating, {_um(summary['max_error_cooling_um'])} um cooling, "
             f"{_um(summary['mid_range_max_error_um'])} um mid-range (major loop)",
             f"  {'within 2 um':21s} {100 * (summary['within_2um_fraction'] or 0):.1f} % of "
             f"the major loop (polynomial)"]
    lines += [f"  {label + ' run':21s} {path or '-'}" for label, path in runs]
    width = 30
    head = f"{'error (um)':{width}s}" + "".join(f"{name:>18s}" for _, name in _SETS)
    sub = f"{'':{width}s}" + "".join(f"{'rms':>9s}{'max':>9s}" for _ in _SETS)
    table = ["", head, sub]
    errors = summary.get("self_sensing_errors") or {}
    sel = summary.get("self_sensing_selection")
    for key, label in _MODEL_ROWS:
        row = errors.get(key)
        if row is None:
            continue
        table.append(f"{label:{width}s}" + "".join(
            f"{_um(row.get(f'{s}_rms_error_um')):>9s}{_um(row.get(f'{s}_max_error_um')):>9s}"
            for s, _ in _SETS))
    act = summary.get("actuation_model")
    if act:  # fitted on the same cycles; its validation set is the minor loops
        keys = ("major_loop", "reversal_curves", "validation")
        table.append(f"{'deflection from temperature':{width}s}" + "".join(
            f"{_um(act.get(f'{s}_rms_error_um')):>9s}{_um(act.get(f'{s}_max_error_um')):>9s}"
            for s in keys))
    return "\n".join(lines + table + [""] + _selection_lines(sel))


def _selection_lines(sel: dict[str, Any] | None) -> list[str]:
    """Which model the loop runs with `sensing.model: calibrated`, and by how much it won."""
    if sel is None:
        return ["chosen model: none validated (no minor loops): `sensing.model: calibrated` "
                "runs the Preisach model"]
    labels = dict(_MODEL_ROWS)
    win = sel["candidates"][sel["winner"]]
    poly = sel["candidates"]["polynomial"]
    text = (f"chosen model: {labels.get(sel['winner'], sel['winner'])}, on the minor loops "
            f"(not fitted on): RMS {_um(win['validation_rms_error_um'])} um, max "
            f"{_um(win['validation_max_error_um'])} um")
    if sel["winner"] != "polynomial":
        text += (f"; the polynomial {_um(poly['validation_rms_error_um'])} / "
                 f"{_um(poly['validation_max_error_um'])} um (RMS x"
                 f"{sel['rms_ratio_to_polynomial']})")
    if sel.get("runner_up"):
        text += (f"; {_um(sel['rms_margin_to_runner_up_um'])} um RMS ahead of "
                 f"{labels.get(sel['runner_up'], sel['runner_up'])}")
    return [text]


def _through_daemon(args: argparse.Namespace, loaded: LoadedConfig,
                    overrides: dict[str, Any]) -> Path:
    """`start calibrate` on the daemon, wait for the run to end; its record's directory."""
    socket = resolve_socket(loaded, args.socket)
    reply = _ask(socket, "start", experiment="calibrate", set=overrides or None)
    run_dir = Path(reply["run_dir"])
    print(f"calibration cycle started on the daemon: {run_dir} (Ctrl-C leaves it running; "
          f"`vo2rig stop` ends it)", file=sys.stderr)
    while True:
        time.sleep(_POLL_S)
        status = _ask(socket, "status")
        if status["state"] in ("idle", "faulted") or status.get("run_dir") != str(run_dir):
            break
    # the daemon finalises the record off its loop thread: wait for the outcome on disk
    meta = run_dir / "meta.json"
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        try:
            if json.loads(meta.read_text()).get("outcome"):
                break
        except (OSError, ValueError):
            pass
        time.sleep(0.2)
    return run_dir


def _ask(socket: Path, cmd: str, **kw: Any) -> dict[str, Any]:
    # here: daemon.client costs 0.02 s; --help and usage errors answer without it
    from vo2rig.daemon.client import Client

    client = Client(socket)
    try:
        return client.request(cmd, **kw)
    finally:
        client.close()
