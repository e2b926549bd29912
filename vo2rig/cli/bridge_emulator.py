"""`vo2rig bridge-emulator`: serve an emulated DAQ board on a pty for hardware-in-the-loop runs.

    vo2rig bridge-emulator [--link PATH] [--config F] [--inner SPEC] [--control FIFO]

The link defaults to the `driver.options.port` of the config (default
config/rig-serial.yaml). The board's physics come from the simulated rig of
that config, or from `--inner module:function`, a factory called with the
config path that returns a Driver. Prints {"event": "ready", ...} once the
link exists, then one JSON status line per second; fault-injection commands
are read one per line from stdin and from the optional control FIFO (`help`
lists them). SIGTERM or SIGINT ends it with the current at zero and the link
removed.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
import signal
import stat
import sys
from pathlib import Path
from typing import Any, Protocol

from vo2rig.bridge.config import SerialDriverConfig
from vo2rig.bridge.emulator import COMMANDS, PtyEmulator
from vo2rig.cli.errors import CliError
from vo2rig.config.builtin import defaults_dir
from vo2rig.config.files import read_yaml
from vo2rig.config.schema import ConfigError, build
from vo2rig.drivers.base import Driver, DriverError

DEFAULT_CONFIG = "rig-serial.yaml"  # the package's (vo2rig.defaults), when --config is not given
# The board's physics by default: the simulated rig of the config, on the wall clock.
SIM_SPEC = "vo2rig.cli.bridge_emulator:sim_from_config"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "bridge-emulator",
        help="emulate the DAQ board on a pseudo-terminal (hardware in the loop)",
        description=__doc__.split("\n\n")[0],
        epilog="commands on stdin / the control FIFO:\n" + COMMANDS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_board_options(p)
    p.add_argument("--seed", type=int, default=None, help="seed of the fault injector")
    p.set_defaults(func=run)


def add_board_options(p: argparse.ArgumentParser) -> None:
    """The options an emulated board takes (`bridge-emulator` and `board-sim`): its pty link,
    its config, its physics, its control FIFO and its status lines."""
    p.add_argument("--link", help="symlink to create to the pty "
                   "(default: driver.options.port of --config)")
    p.add_argument("--config", help=f"rig config (default: {DEFAULT_CONFIG})")
    p.add_argument("--inner", default="sim",
                   help="the board's physics: 'sim' (the simulated rig of --config) or "
                        "module:function returning a Driver")
    p.add_argument("--control", help="also read commands from this FIFO (created if missing)")
    p.add_argument("--status-interval", type=float, default=1.0, metavar="S",
                   help="seconds between status lines (default 1)")


def _read_config(path: str) -> Any:
    """The rig config's data by the config reader's rules; None if there is no such file."""
    if not Path(path).exists():
        return None
    data, _ = read_yaml(path)
    return data


def _load_driver_config(path: str, required: bool) -> SerialDriverConfig | None:
    """The config's serial driver options; None if absent and not `required`."""
    data = _read_config(path)
    if data is None:
        return None
    driver = data.get("driver") if isinstance(data, dict) else None
    if not isinstance(driver, dict) or driver.get("type") != "serial":
        if not required:
            return None
        raise ConfigError(path, "driver.type", "expected 'serial' (its port is the link to "
                          "serve), or pass --link")
    return build(SerialDriverConfig, driver.get("options") or {}, path, "driver.options")


def sim_from_config(config_path: str) -> Driver:
    """The simulated rig built from the config's `plant` and `channels` sections.

    Only those two sections are read (the `driver` section names the serial
    port this emulator serves), so the emulated board has the same physics,
    seed included, as an in-process simulated run of the same config.
    """
    # here: drivers.sim costs 0.03 s; --help and usage errors answer without it
    from vo2rig.clock import WallClock
    from vo2rig.drivers.sim import SimDriver
    from vo2rig.plant.config import PlantConfig
    from vo2rig.sensing.config import ChannelsConfig

    data = _read_config(config_path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(config_path, "", "expected a mapping at the top level")
    plant = build(PlantConfig, data.get("plant") or {}, config_path, "plant")
    channels = build(ChannelsConfig, data.get("channels") or {}, config_path, "channels")
    return SimDriver(plant=plant, channels=channels, clock=WallClock())


def _make_inner(spec: str, config_path: str) -> Driver:
    target = SIM_SPEC if spec == "sim" else spec
    module_name, _, attr = target.partition(":")
    if not attr:
        raise CliError(f"--inner {spec!r}: expected 'sim' or module:function")
    try:
        factory = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise CliError(f"--inner {spec!r}: cannot load {target}: {exc}") from exc
    inner = factory(config_path)
    if not isinstance(inner, Driver):
        raise CliError(f"--inner {spec!r}: {target} returned {type(inner).__name__}, not a Driver")
    return inner


def _open_fifo(path: str) -> int:
    try:
        if not os.path.exists(path):
            os.mkfifo(path, 0o600)
        elif not stat.S_ISFIFO(os.stat(path).st_mode):
            raise CliError(f"--control {path}: exists and is not a FIFO")
        # O_RDWR keeps the FIFO open when writers come and go, so we never see EOF.
        return os.open(path, os.O_RDWR | os.O_NONBLOCK)
    except OSError as exc:
        raise CliError(f"--control {path}: {exc.strerror or exc}") from exc


def config_and_link(args: argparse.Namespace) -> tuple[str, str]:
    """The rig config an emulated board reads and the pty path it serves (`--link`, else
    the config's `driver.options.port`)."""
    config_path = args.config or str(defaults_dir() / DEFAULT_CONFIG)
    if args.config and not Path(config_path).exists():
        raise CliError(f"{config_path}: no such file")
    cfg = _load_driver_config(config_path, required=not args.link)
    link = args.link or (cfg.port if cfg else None)
    if not link:
        raise CliError(f"no --link given and no {config_path} naming driver.options.port")
    if "://" in link:
        raise CliError(f"the link must be a path, not the URL {link!r}")
    return config_path, link


def run(args: argparse.Namespace) -> int:
    config_path, link = config_and_link(args)
    inner = _make_inner(args.inner, config_path)
    emu = PtyEmulator(inner, link, status_interval_s=args.status_interval, status_out=sys.stdout,
                      seed=args.seed)
    try:
        emu.start()
    except (OSError, DriverError) as exc:
        raise CliError(f"cannot serve on {link}: {exc}") from exc

    return serve_board(emu, {"inner": type(inner).__name__}, args.control)


class ServedEmulator(Protocol):
    """An emulator the command line serves: the board on a pty, the LAN instruments."""

    def add_control_fd(self, fd: int) -> None: ...
    def serve(self) -> None: ...
    def stop(self) -> None: ...
    def close(self) -> None: ...


def serve_board(emu: PtyEmulator, ready: dict[str, Any], control: str | None,
                errors: tuple[type[Exception], ...] = (), label: str = "") -> int:
    """Serve the board `emu`; its `ready` line names the link and the pty (serve_emulator)."""
    return serve_emulator(emu, {"link": str(emu.link), "pty": emu.pty_name, **ready}, control,
                          errors, label)


def serve_emulator(emu: ServedEmulator, ready: dict[str, Any], control: str | None,
                   errors: tuple[type[Exception], ...] = (), label: str = "") -> int:
    """Serve `emu` until SIGTERM/SIGINT, with commands from stdin and the `--control` FIFO.

    Prints the `ready` JSON line once serving and the `stopped` line at the end, whatever
    ends it; an error in `errors` becomes one CLI message.
    """

    def stop(signum: int, frame: object) -> None:
        emu.stop()

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    fifo = -1
    stdin_fd, stdin_blocking = -1, True
    try:
        if sys.stdin is not None and not sys.stdin.closed:
            with contextlib.suppress(OSError, ValueError):
                stdin_fd = sys.stdin.fileno()
                stdin_blocking = os.get_blocking(stdin_fd)
                emu.add_control_fd(stdin_fd)
        if control:
            fifo = _open_fifo(control)
            emu.add_control_fd(fifo)
        print(json.dumps({"event": "ready", **ready}), flush=True)
        try:
            emu.serve()
        except errors as exc:
            raise CliError(f"{label}: {exc}") from exc
    finally:
        emu.close()
        if fifo >= 0:
            os.close(fifo)
        if stdin_fd >= 0:  # the terminal is shared with the shell: leave it as we found it
            with contextlib.suppress(OSError):
                os.set_blocking(stdin_fd, stdin_blocking)
        print(json.dumps({"event": "stopped", "current_A": 0.0}), flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """`python -m vo2rig.cli.bridge_emulator ...`: this command alone, with the CLI's errors."""
    parser = argparse.ArgumentParser(prog="vo2rig")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["bridge-emulator", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args) or 0)
    except (ConfigError, CliError) as exc:
        print(f"vo2rig: {exc}", file=sys.stderr)
        return getattr(exc, "exit_code", 2)


if __name__ == "__main__":
    raise SystemExit(main())
