"""`vo2rig web`: the live view in the browser (a separate process; needs the `web` extra)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vo2rig.cli.errors import EXIT_FAILURE, EXIT_USAGE, CliError
from vo2rig.config.schema import ConfigError
from vo2rig.daemon.paths import resolve_socket


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("web", help="serve a live view of the daemon in the browser")
    p.add_argument("--config", help="rig config file (the socket, runs directory, experiments)")
    p.add_argument("--socket", help="the daemon's control socket path")
    p.add_argument("--listen", default="127.0.0.1:8765", metavar="HOST:PORT",
                   help="address to serve on (default 127.0.0.1:8765, loopback only; port 0: "
                   "any free port, printed)")
    p.add_argument("--runs-dir", help="the runs directory to list (default: the config's, "
                   "else the daemon's)")
    p.add_argument("--read-only-open", action="store_true",
                   help="let anyone who reaches the address watch without the token "
                   "(at most 16 such streams, 4 more kept for browsers with the token; "
                   "start/stop/abort/reset still need it)")
    p.set_defaults(func=cmd_web)


def cmd_web(args: argparse.Namespace) -> int:
    try:
        from vo2rig.web.serve import ListenError, parse_listen, serve
    except ImportError as exc:
        raise CliError(f"`vo2rig web` needs the web extra: pip install 'vo2rig[web]' "
                       f"({exc.name} is missing)", EXIT_USAGE) from None
    try:
        parse_listen(args.listen)
    except ListenError as exc:
        raise CliError(str(exc), EXIT_USAGE) from None
    loaded = config_error = None
    try:
        # the sections the view reads: the driver (a factory is code) is never imported here
        from vo2rig.config.rig import load_view_config

        loaded = load_view_config(args.config)
    except ConfigError as exc:
        if args.config:
            raise
        config_error = f"no experiment list: {exc}"
    runs_dir = Path(args.runs_dir) if args.runs_dir else None
    experiments = None
    rig = curve = reach = None
    controller_dirs: tuple[Path, ...] = ()
    if loaded is not None:
        # here: experiments.definitions costs 0.21 s; --help and usage errors answer without it
        from vo2rig.experiments.definitions import experiments_dir
        from vo2rig.sensing.model_file import load_models

        experiments = experiments_dir(loaded.path)
        rig, controller_dirs = loaded.rig, loaded.controller_dirs()
        try:  # the peak temperature of a deflection experiment comes from the calibration
            model_path = loaded.resolve(loaded.rig.sensing.model_file)
            models = load_models(model_path) if model_path.exists() else None
        except ConfigError as exc:
            print(f"vo2rig web: note: {exc}: deflection experiments show no peak temperature",
                  file=sys.stderr)
            models = None
        curve = models.feedforward_arrays() if models is not None else None
        # here: experiments.reach costs 0.45 s; --help and usage errors answer without it
        from vo2rig.experiments.reach import RigReach

        # the current each program needs on this rig (the profile's saturation warning)
        reach = RigReach.from_config(loaded.rig, models)
        if runs_dir is None and loaded.rig.recording.runs_dir:
            runs_dir = loaded.resolve(loaded.rig.recording.runs_dir)
    try:
        return serve(resolve_socket(loaded, args.socket), args.listen, runs_dir, experiments,
                     config_error, args.read_only_open, rig, controller_dirs, curve, reach)
    except ListenError as exc:  # the address is taken or not ours
        raise CliError(str(exc), EXIT_FAILURE) from None
