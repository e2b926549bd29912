"""`vo2rig instrument-emulator`: LAN instruments on 127.0.0.1 for the `visa` driver.

    vo2rig instrument-emulator [--config F] [--port N] [--control FIFO]

Serves the instruments the config's `driver.options` roles name (default
config/rig-visa.yaml), each as a raw SCPI socket on the port of its
`TCPIP::127.0.0.1::PORT::SOCKET` resource, speaking its dialect; `--port N`
moves them so that the lowest is N. They measure the simulated rig of that
config (its `plant` and `channels` sections, seed included) on the wall
clock; the current source's output drives it. Prints {"event": "ready", ...}
with the resources once listening, then one JSON status line per second;
fault commands are read one per line from stdin and the optional control
FIFO (`help` lists them). SIGTERM or SIGINT ends it with every output off.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from vo2rig.cli.bridge_emulator import serve_emulator, sim_from_config
from vo2rig.cli.errors import CliError
from vo2rig.config.builtin import defaults_dir
from vo2rig.config.files import read_yaml
from vo2rig.config.schema import ConfigError, build
from vo2rig.instruments.config import VisaOptions
from vo2rig.instruments.transport import COMMANDS
from vo2rig.sensing.config import ChannelsConfig

DEFAULT_CONFIG = "rig-visa.yaml"  # the package's (vo2rig.defaults), when --config is not given


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "instrument-emulator",
        help="emulate the visa driver's LAN instruments (raw SCPI sockets on 127.0.0.1)",
        description=__doc__.split("\n\n")[0],
        epilog="commands on stdin / the control FIFO:\n" + COMMANDS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", help=f"rig config with driver.type visa (default: "
                                     f"{DEFAULT_CONFIG})")
    p.add_argument("--port", type=int, default=None, metavar="N",
                   help="serve the lowest instrument on port N, the others shifted alike "
                        "(default: the ports of the config's resources)")
    p.add_argument("--control", help="also read commands from this FIFO (created if missing)")
    p.add_argument("--status-interval", type=float, default=1.0, metavar="S",
                   help="seconds between status lines (default 1)")
    p.add_argument("--seed", type=int, default=None, help="seed of the garbage generator")
    p.set_defaults(func=run)


def _load(path: str) -> tuple[VisaOptions, ChannelsConfig]:
    if not Path(path).exists():
        raise CliError(f"{path}: no such file")
    data, _ = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(path, "", "expected a mapping at the top level")
    driver = data.get("driver")
    if not isinstance(driver, dict) or driver.get("type") != "visa":
        raise ConfigError(path, "driver.type", "expected 'visa' (its roles name the "
                                               "instruments to emulate)")
    opts = build(VisaOptions, driver.get("options") or {}, path, "driver.options")
    channels = build(ChannelsConfig, data.get("channels") or {}, path, "channels")
    return opts, channels


def run(args: argparse.Namespace) -> int:
    # here: instruments.emulator costs 0.03 s; --help and usage errors answer without it
    from vo2rig.instruments.emulator import build_emulator, socket_port

    path = args.config or str(defaults_dir() / DEFAULT_CONFIG)
    opts, channels = _load(path)
    try:
        ports = [socket_port(r.resource) for r in opts.roles().values()]
    except ValueError as exc:
        raise ConfigError(path, "driver.options", str(exc)) from None
    shift = 0 if args.port is None else args.port - min(ports)
    if not (min(ports) + shift >= 1 and max(ports) + shift <= 65535):
        raise CliError(f"--port {args.port}: the instruments' ports would leave 1..65535")
    if not 0 < args.status_interval <= 3600:
        raise CliError("--status-interval: expected a number > 0 and <= 3600")
    emu = build_emulator(opts, channels, sim_from_config(path), port_shift=shift,
                         status_interval_s=args.status_interval, status_out=sys.stdout,
                         seed=args.seed)
    try:
        emu.start()
    except OSError as exc:
        raise CliError(f"cannot listen on 127.0.0.1 ports "
                       f"{sorted({p + shift for p in ports})}: {exc.strerror or exc}") from exc
    return serve_emulator(emu, {"config": path, **emu.ready_fields()}, args.control)
