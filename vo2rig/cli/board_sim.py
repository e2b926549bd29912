"""`vo2rig board-sim`: the board's firmware image, emulated, on a pty (firmware in the loop).

    vo2rig board-sim [--link PATH] [--config F] [--image UF2] [--control FIFO]

Runs firmware_bridge/build/board/vo2rig_board.uf2 (`make -C firmware_bridge
board`) in rp2040js, with the board's converters and DAC modelled and the
simulated rig of the config as the physics, and serves its UART0 on a pty
linked at PATH (default: `driver.options.port` of the config, config/rig-serial.yaml).
Prints {"event": "ready", ...}, then one JSON status line per second
(current_A from the emulated DAC and drive pin, watchdog_tripped, frames_ok,
frames_bad, flags, lag_ms, ...). Commands, one per line, on stdin and the
optional control FIFO: those of bridge-emulator plus the board's own faults
(`help` lists them). SIGTERM or SIGINT ends it with the current at zero and
the link removed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from vo2rig.bridge.board_sim import BOARD_COMMANDS, DEFAULT_IMAGE, BoardSim, HarnessError
from vo2rig.bridge.emulator import COMMANDS
from vo2rig.cli.bridge_emulator import _make_inner, add_board_options, config_and_link, serve_board
from vo2rig.cli.errors import CliError
from vo2rig.drivers.base import DriverError


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "board-sim",
        help="run the board firmware image in an RP2040 emulator on a pseudo-terminal",
        description=__doc__.split("\n\n")[0],
        epilog="commands on stdin / the control FIFO:\n" + COMMANDS + "\n" + BOARD_COMMANDS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_board_options(p)
    p.add_argument("--image", default=str(DEFAULT_IMAGE),
                   help="firmware image, .uf2 or raw .bin (default: the built one)")
    p.add_argument("--bus-timing", action="store_true",
                   help="model SPI and I2C transfer times (slower to emulate)")
    p.add_argument("--seed", type=int, default=None, help="seed of the link fault injector")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if not args.status_interval > 0:
        raise CliError(f"--status-interval {args.status_interval}: must be positive")
    config_path, link = config_and_link(args)
    inner = _make_inner(args.inner, config_path)
    sim = BoardSim(inner, link, image=Path(args.image), status_interval_s=args.status_interval,
                   status_out=sys.stdout, seed=args.seed, bus_timing=args.bus_timing)
    try:
        sim.start()
    except HarnessError as exc:
        sim.close()
        raise CliError(f"board-sim: {exc}") from exc
    except (OSError, DriverError) as exc:
        sim.close()
        raise CliError(f"cannot serve on {link}: {exc}") from exc

    return serve_board(sim, {"inner": type(inner).__name__, "image": str(sim.image),
                             "emulator": sim.harness_info.get("mode")},
                       args.control, errors=(HarnessError,), label="board-sim")
