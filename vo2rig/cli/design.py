"""`vo2rig design --controller NAME [--json] [--plot FILE] [--config F]`.

Builds one controller (`hinf`/`hinf-integral`: synthesises it and saves it
under `control.controllers_dir`, relative to the config file's directory) and
reports its robustness figures, its difference equations at the loop period and
the sampled closed loop. The config is found as for every command (`--config`,
`$VO2RIG_CONFIG`, `./rig.yaml`, `./config/rig.yaml`, `/etc/vo2rig/rig.yaml`,
else the built-in simulated rig) and checked whole, like `check-config` does (a
controller is designed for a rig: its sample time is the loop's period, its
limits within the safety limits); its `control:` section is the design's. With
no config anywhere the built-in rig (the paper's setup) is analysed, and a
design that would save a controller is refused: it saves into a rig directory
(`vo2rig init`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from vo2rig.cli.errors import EXIT_FAILURE, EXIT_UNKNOWN, CliError
from vo2rig.config.schema import ConfigError, did_you_mean
from vo2rig.control.config import CONTROLLER_NAMES, SYNTHESISED, ControlConfig


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "design",
        help="synthesise/analyse a controller (robustness figures, discrete form)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--controller", required=True, metavar="NAME",
                   help=f"one of: {', '.join(CONTROLLER_NAMES)}")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE", help="write Bode/singular-value plots (PNG, PDF...)")
    p.add_argument("--config", metavar="F", default=None,
                   help="rig config, checked whole; its `control:` section is used (default: "
                        "the usual lookup; the paper's defaults if there is none)")
    p.add_argument("--controllers-dir", metavar="DIR", default=None,
                   help="where saved controllers live (default: control.controllers_dir, "
                        "relative to the config file)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # here: control.design costs 2.86 s; --help and usage errors answer without it
    from vo2rig.control.design import design
    from vo2rig.control.synthesis import SynthesisError

    name = args.controller
    if name not in CONTROLLER_NAMES:
        raise CliError(
            f"unknown controller {name!r} (expected one of: {', '.join(CONTROLLER_NAMES)})"
            f"{did_you_mean(name, CONTROLLER_NAMES)}",
            EXIT_UNKNOWN,
        )
    cfg, base, builtin = _control_config(args.config)
    if builtin and args.controllers_dir is None and name in (*SYNTHESISED, "cascade"):
        # a design is saved: never into the installed package's own controllers
        raise ConfigError("", "", f"design --controller {name} saves the controller, and the "
                          f"built-in simulated rig belongs to the installed package: make a "
                          f"rig directory with `vo2rig init DIR` and run this there, or pass "
                          f"--controllers-dir DIR")
    controllers_dir = args.controllers_dir
    if controllers_dir is None:
        p = Path(cfg.controllers_dir)
        controllers_dir = p if p.is_absolute() else base / p
    if name == "cascade":
        return _design_cascade(args, cfg, controllers_dir)
    try:
        res = design(name, cfg, controllers_dir=controllers_dir)
    except SynthesisError as exc:
        raise CliError(f"design {name}: {exc}", EXIT_FAILURE) from None
    if args.plot:
        # here: control.plots costs 4.12 s; --help and usage errors answer without it
        from vo2rig.control.plots import write_design_plot

        try:
            write_design_plot(args.plot, name, cfg, res.continuous, res.discrete, res.analysis,
                              res.gamma)
        except OSError as exc:
            raise CliError(f"cannot write plot {args.plot}: {exc.strerror}", EXIT_FAILURE) from None
        res.report["plot"] = str(args.plot)
    if args.json:
        print(json.dumps(res.report, allow_nan=False))
    else:
        print(format_summary(res.report))
    return 0


def _design_cascade(args: argparse.Namespace, cfg: ControlConfig, controllers_dir: Path) -> int:
    """`cascade`: from the rig's calibration (its model file's hysteresis model)."""
    # here: control.design costs 3.51 s; --help and usage errors answer without it
    from vo2rig.config.rig import load_config
    from vo2rig.control.design import design_cascade_file
    from vo2rig.experiments.bench import load_sensing_models
    from vo2rig.experiments.controllers import actuation_params

    loaded = load_config(args.config, quiet=True)  # announced by _control_config
    models = load_sensing_models(loaded)
    res = design_cascade_file(cfg, actuation_params(models), controllers_dir=controllers_dir)
    if args.json:
        print(json.dumps(res.report, allow_nan=False))
        return 0
    r = res.report
    same = " (unchanged: it held this controller)" if r.get("file_written") is False else ""
    print("\n".join([
        "controller cascade",
        f"  outer integral gain        {r['gains']['outer_ki']:.4g} per tick",
        f"  preview                    {r['preview_ticks']} ticks",
        f"  robust-stability bound     {r['robust_stability_bound']:.4g} (small gain, "
        f"hysteresis gain +-{r['uncertainty']['hysteresis_gain']:g}, over delta and stage "
        "gain)",
        f"  closed loop max |pole|     {r['closed_loop_max_pole_abs']:.4f} nominal, "
        f"{r['closed_loop_max_pole_abs_worst']:.4f} worst",
        f"  robustly stable            {r['robustly_stable']}",
        f"  saved                      {r['saved_to']}{same}",
    ]))
    return 0


def _control_config(explicit: str | None) -> tuple[ControlConfig, Path, bool]:
    """(control section of the whole, validated rig config; the directory paths are relative
    to; whether it is the built-in simulated rig, the paper's setup, found when there is no
    config anywhere)."""
    # here: config.rig costs 0.12 s; --help and usage errors answer without it
    from vo2rig.config.rig import load_config

    loaded = load_config(explicit)
    return loaded.rig.control, loaded.path.parent, loaded.builtin


def _f(v: Any, fmt: str = ".4g", unit: str = "") -> str:
    return "n/a" if v is None else f"{v:{fmt}}{unit}"


def format_summary(r: dict[str, Any]) -> str:
    d = r["discrete"]
    ss = r["steady_state"]
    w = r["worst_delta"]
    paper = r.get("paper", {})

    def vs(key: str) -> str:
        return f"   (paper {paper[key]})" if key in paper else ""

    lines = [
        f"controller {r['controller']}",
        f"  gamma                      {_f(r['gamma'])}{vs('gamma') if r['gamma'] else ''}",
        f"  ||M11||_inf (rob. stab.)   {_f(r['m11_hinf'])}{vs('m11_hinf')}",
        f"  mu peak (rob. perf.)       {_f(r['mu_peak'])}{vs('mu_peak')}",
        f"  nominal performance        {_f(r['nominal_performance'])}",
        f"  gain / phase margin        {_f(r['gain_margin_db'], '.1f', ' dB')} / "
        f"{_f(r['phase_margin_deg'], '.1f', ' deg')}  (continuous, Pade dead time)",
        f"  sampled loop margins       {_f(d['gain_margin_db'], '.1f', ' dB')} / "
        f"{_f(d['phase_margin_deg'], '.1f', ' deg')}  (exact dead time)",
        f"  discrete controller        {d['method']}, {d['sample_time_s']:g} s, order "
        f"{d['order']}, max |pole| {d['max_pole_abs']:.4f}",
        f"  closed loop max |pole|     {r['closed_loop_max_pole_abs']:.4f} nominal, "
        f"{r['closed_loop_max_pole_abs_worst_delta']:.4f} worst delta "
        f"(at {w['closed_loop_max_pole_abs_at_delta']:+g})",
        f"  worst over delta           perf {_f(w['performance'])}, GM "
        f"{_f(w['gain_margin_db'], '.1f', ' dB')}, PM {_f(w['phase_margin_deg'], '.1f', ' deg')}",
    ]
    if ss["integrating"]:
        lines.append("  steady state               integral action: zero error on the linear plant")
    else:
        lines.append(
            f"  steady state               DC gain {ss['dc_gain_A_per_um']:.4g} A/um; "
            f"{100 * ss['error_fraction_of_reference_step']:.1f} % of a step left; holding "
            f"{ss['hold_current_A']:g} A without feedforward costs "
            f"{abs(ss['hold_error_um_without_feedforward']):.1f} um"
        )
    lines.append(f"  num (z)                    {d['num']}")
    lines.append(f"  den (z)                    {d['den']}")
    if r.get("saved_to"):
        same = " (unchanged: it held this controller)" if r.get("file_written") is False else ""
        lines.append(f"  saved                      {r['saved_to']}{same}")
    if r.get("plot"):
        lines.append(f"  plot                       {r['plot']}")
    return "\n".join(lines)
