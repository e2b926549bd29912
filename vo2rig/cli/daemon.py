"""`vo2rig daemon` and the commands that talk to it: start, stop, abort, reset, status, runs,
watch. The daemon and these commands find the socket the same way (see `resolve_socket`)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from vo2rig.cli.errors import CliError
from vo2rig.cli.listing import list_offered_in_help
from vo2rig.config.schema import ConfigError
from vo2rig.daemon.client import DAEMON_DOWN, Client, ClientError, wait_settled
from vo2rig.daemon.paths import resolve_socket


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("daemon", help="run the 8 Hz loop and serve the control socket")
    p.add_argument("--config", help="rig config file")
    p.add_argument("--socket", help="control socket path")
    p.add_argument("--runs-dir", help="directory for run records")
    p.add_argument("--clock-speed", type=float, default=1.0, metavar="N",
                   help="simulated driver only: run the loop's clock (and the simulated rig) N "
                        "times faster than real time, 1..100 (tests, demonstrations)")
    p.set_defaults(func=run_daemon)

    def client_parser(name: str, help_: str) -> argparse.ArgumentParser:
        c = sub.add_parser(name, help=help_)
        c.add_argument("--socket", help="control socket path")
        c.add_argument("--config", help="rig config file (to find the socket)")
        return c

    c = client_parser("start", "start an experiment on the running daemon")
    c.add_argument("experiment", help="the experiment's name (listed below)")
    c.add_argument("--controller",
                   help="the control law (default: the experiment's, listed below)")
    c.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                   help="override an experiment parameter (YAML value), e.g. hold_s=20; "
                        "repeatable")
    c.add_argument("--seed", type=int,
                   help="seed of the program's noise (default: a fresh one, in the record)")
    c.set_defaults(func=cmd_start)
    list_offered_in_help(c)
    for name, help_ in (("stop", "stop the experiment (ramp to zero, record 'stopped')"),
                        ("abort", "abort the experiment (zero current at once)"),
                        ("reset", "clear a latched fault")):
        c = client_parser(name, help_)
        c.set_defaults(func=cmd_simple, command_name=name)
    c = client_parser("set", "move a hold run's setpoint (um, or C in temperature mode)")
    c.add_argument("value", type=_finite, help="the new setpoint, in the run's unit")
    c.add_argument("--wait", action="store_true",
                   help="return once settled (exit 0); a fault exits 6, a timeout 1")
    c.add_argument("--tolerance-um", type=_finite, metavar="UM",
                   help="settled within this of the setpoint (default: the run's "
                        "settle_tolerance_um)")
    c.add_argument("--tolerance-C", type=_finite, metavar="C", dest="tolerance_C",
                   help="temperature mode: settled within this (default: settle_tolerance_C)")
    c.add_argument("--timeout-s", type=_finite, default=120.0, metavar="S",
                   help="with --wait: give up after this many seconds (default 120)")
    c.set_defaults(func=cmd_set)
    c = client_parser("status", "the daemon's state, last sample and loop timing")
    c.add_argument("--json", action="store_true", help="the status as JSON on stdout")
    c.set_defaults(func=cmd_status)
    c = client_parser("runs", "list run records (from the runs directory when no daemon is up)")
    c.add_argument("--json", action="store_true", help="the list as JSON on stdout")
    c.add_argument("--limit", type=_positive, help="at most this many, newest first")
    c.add_argument("--offset", type=_count, default=0, help="skip this many newest first")
    c.add_argument("--runs-dir", help="read this runs directory (no daemon needed)")
    c.set_defaults(func=cmd_runs)
    c = client_parser("watch", "stream live samples, one line per tick (Ctrl-C ends)")
    c.set_defaults(func=cmd_watch)


def _client(args: argparse.Namespace) -> Client:
    loaded = None
    if not args.socket:
        # here: config.rig costs 0.17 s; --help and usage errors answer without it
        from vo2rig.config.rig import load_config

        try:
            loaded = load_config(args.config)
        except ConfigError:  # the socket may still be found from the environment
            loaded = None
    return Client(resolve_socket(loaded, args.socket))


def run_daemon(args: argparse.Namespace) -> int:
    # here: daemon.service costs 0.65 s; --help and usage errors answer without it
    from vo2rig.config.rig import load_config
    from vo2rig.daemon.server import SocketPathError
    from vo2rig.daemon.service import Daemon
    from vo2rig.logs import event_logger

    loaded = load_config(args.config)
    daemon = Daemon(loaded, resolve_socket(loaded, args.socket), args.runs_dir,
                    event_logger("daemon"), clock_speed=args.clock_speed)
    try:
        return daemon.run()
    except SocketPathError as exc:  # refused before the driver was opened; nothing removed
        raise CliError(str(exc), exc.exit_code) from None


def cmd_start(args: argparse.Namespace) -> int:
    # here: experiments.definitions costs 0.10 s; --help and usage errors answer without it
    from vo2rig.experiments.definitions import check_name, parse_overrides

    check_name(args.experiment)  # the daemon checks it too; this one needs no daemon
    overrides = parse_overrides(args.set)
    reply = _client(args).request("start", experiment=args.experiment,
                                  controller=args.controller, set=overrides or None,
                                  seed=args.seed)
    print(f"started {reply['experiment']} with {reply['controller']}: {reply['run_dir']}")
    for w in reply.get("warnings") or ():  # the program asks more current than the rig has
        print(f"vo2rig start: warning: {w}", file=sys.stderr)
    return 0


def cmd_simple(args: argparse.Namespace) -> int:
    reply = _client(args).request(args.command_name)
    print(f"{args.command_name}: state {reply['state']}")
    return 0


def _finite(text: str) -> float:
    try:
        x = float(text) if len(text) <= 32 else math.nan
    except ValueError:
        x = math.nan
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"expected a number, got {text[:32]!r}")
    return x


def cmd_set(args: argparse.Namespace) -> int:
    client = _client(args)
    reply = client.request("set", value=args.value, tolerance_um=args.tolerance_um,
                           tolerance_C=args.tolerance_C)
    print(f"setpoint {reply['seq']}: {reply['setpoint']:g} {reply['unit']}")
    if args.wait:
        s = wait_settled(lambda: client.request("status"), reply["seq"], args.timeout_s)
        print(f"settled: {s['last']['deflection_self_um']:.3f} um self-sensed, "
              f"{s['last']['temperature_C']:.2f} C")
    return 0


def _fmt(x: Any, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def cmd_status(args: argparse.Namespace) -> int:
    # here: `vo2rig --help` imports every command's module; it draws no bar
    from vo2rig.cli.progress import bar, duration

    s = _client(args).request("status")
    s.pop("ok", None)
    if args.json:
        print(json.dumps(s))
        return 0
    unit = s.get("reference_unit") or "um"
    print(f"state      {s['state']}")
    if s["experiment"]:
        mode = f" ({s['mode']} mode, reference in {unit})" if s.get("mode") else ""
        print(f"experiment {s['experiment']} with {s['controller']}{mode}")
        print(f"progress   {bar(s['progress'] or 0)} {100 * (s['progress'] or 0):3.0f} %  "
              f"{duration(s['elapsed_s'])} elapsed, {duration(s.get('remaining_s'))} left")
    hold = s.get("hold")
    if hold:
        verdict = ("settled" if hold["settled"] else
                   f"settling ({hold['within_s']:.1f} of {hold['dwell_s']:g} s within "
                   f"{hold['tolerance']:g} {hold['unit']})")
        print(f"setpoint   {hold['target']:g} {hold['unit']} (#{hold['seq']}, reference "
              f"{hold['reference']:.2f}): {verdict}")
    if s["run_dir"]:
        print(f"run        {s['run_dir']}")
    last = s["last"]
    print(f"last       t {last['t_s']:.2f} s  ref {_fmt(last['reference_um'], '.2f')} {unit}  "
          f"self {_fmt(last['deflection_self_um'], '.2f')} um  "
          f"psd {_fmt(last['deflection_actual_um'], '.2f')} um  "
          f"T {_fmt(last['temperature_C'], '.2f')} C  "
          f"I {last['current_cmd_A']:+.3f} A (measured {_fmt(last['current_meas_A'], '+.3f')} A)")
    loop = s["loop"]
    print(f"loop       lateness p99 {loop['lateness_p99_ms']:.2f} ms, compute p99 "
          f"{loop['compute_p99_ms']:.3f} ms, {loop['overruns']} overruns")
    drift = s.get("sensing_drift")
    if drift and drift.get("flagged"):
        print(f"drift      sensing_drift: self-sensed minus PSD RMS {drift['rms_um']} um over "
              f"{drift['window_s']:g} s, above {drift['threshold_um']} um: recalibrate "
              "(vo2rig calibrate)")
    if s["fault"]:
        print(f"fault      {s['fault']['code']}: {s['fault']['message']}  (vo2rig reset)")
    return 0


def _count(text: str, least: int = 0) -> int:
    try:
        n = int(text) if len(text) <= 8 else -1
    except ValueError:
        n = -1
    if not least <= n <= 1_000_000:
        raise argparse.ArgumentTypeError(
            f"expected a whole number {least}..1000000, got {text[:20]!r}")
    return n


def _positive(text: str) -> int:
    return _count(text, least=1)


def _offline_runs(args: argparse.Namespace) -> tuple[Path, list[dict[str, Any]]]:
    """The records read from the runs directory itself: --runs-dir, else the config's
    (the daemon's lookup), and that directory. Live or interrupted is told by the records'
    writer locks. A directory that is not there is a CliError (exit 2) saying so."""
    # here: recording.catalog costs 0.02 s; --help and usage errors answer without it
    from vo2rig.recording.catalog import list_runs, resolve_runs_dir

    configured = None
    if not args.runs_dir:
        # here: config.rig costs 0.13 s; --help and usage errors answer without it
        from vo2rig.config.rig import load_config

        loaded = load_config(args.config)
        if loaded.rig.recording.runs_dir:
            configured = loaded.resolve(loaded.rig.recording.runs_dir)
    runs_dir = resolve_runs_dir(args.runs_dir, configured)
    if not runs_dir.is_dir():
        what = "not a directory" if runs_dir.exists() else "no such directory"
        if args.runs_dir:
            raise CliError(f"--runs-dir {runs_dir}: {what}")
        shown = runs_dir if runs_dir.is_absolute() else f"./{runs_dir}"
        raise CliError(f"no daemon answers and there is no runs directory to read ({shown}: "
                       f"{what}); start the daemon, or name one with --runs-dir")
    try:
        return runs_dir, list_runs(runs_dir, args.limit, args.offset)
    except OSError as exc:
        raise CliError(f"{runs_dir}: cannot read the runs directory: {exc.strerror}") from None


def cmd_runs(args: argparse.Namespace) -> int:
    where = "the daemon's runs directory"
    if args.runs_dir:
        runs_dir, runs = _offline_runs(args)
        where = str(runs_dir)
    else:
        try:
            client = _client(args)
        except ClientError as exc:
            if exc.code != DAEMON_DOWN:
                raise
            runs_dir, runs = _offline_runs(args)
            where = str(runs_dir)
        else:
            runs = client.runs(args.limit, args.offset)
    if args.json:
        print(json.dumps(runs))
        return 0
    if not runs:
        skipped = f" past the {args.offset} skipped" if args.offset else ""
        print(f"no run records in {where}{skipped}")
        return 0
    for r in runs:
        print(f"{r['run_id']:50s} {r['outcome'] or 'running':11s} {r['run_dir']}")
    return 0


def watch_header(unit: str | None) -> str:
    """The column header of `watch`: the reference's unit is the running experiment's."""
    ref = f"ref_{unit or 'um'}"
    return (f"     t_s {ref:>8s}  self_um   psd_um      T_C    I_cmd_A   I_meas_A  state")


class _RunBar:
    """On a terminal, `watch` keeps a progress bar of the running experiment below its lines."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.bar: Any = None
        self.origin = 0.0  # elapsed_s - t_s at the status that began the bar

    def begin(self, status: dict[str, Any]) -> None:
        self.close()
        if not self.enabled or not status.get("duration_s") or status.get("elapsed_s") is None:
            return
        # here: tqdm costs 0.08 s, only a drawn bar needs it
        from tqdm import tqdm

        self.origin = status["elapsed_s"] - status["last"]["t_s"]
        self.bar = tqdm(total=status["duration_s"], desc=status["experiment"], file=sys.stderr,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} s "
                                   "[{elapsed} elapsed, {remaining} left]", leave=False)

    def update(self, t_s: float) -> None:
        if self.bar is not None:
            self.bar.update(min(self.bar.total, max(0.0, self.origin + t_s)) - self.bar.n)

    def write(self, line: str) -> None:
        if self.bar is not None:
            self.bar.write(line, file=sys.stdout)
        else:
            print(line, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _status_once(client: Client) -> dict[str, Any]:
    """A status on a connection of its own (the client's is streaming samples)."""
    other = Client(client.path)
    try:
        return other.request("status")
    finally:
        other.close()


def cmd_watch(args: argparse.Namespace) -> int:
    client = _client(args)
    status = _status_once(client)
    client.request("subscribe")
    runbar = _RunBar(sys.stdout.isatty() and sys.stderr.isatty())
    print(watch_header(status.get("reference_unit")), flush=True)
    active = status["state"] in ("running", "stopping")
    if active:
        runbar.begin(status)
    try:
        for s in client.stream():
            now_active = s["state"] in ("running", "stopping")
            if now_active and not active:  # a run began: its unit, its length
                runbar.close()
                status = _status_once(client)
                print(watch_header(status.get("reference_unit")), flush=True)
                runbar.begin(status)
            elif active and not now_active:
                runbar.close()
            active = now_active
            runbar.write(f"{s['t_s']:8.2f} {_fmt(s['reference'], '8.2f')} "
                         f"{_fmt(s['deflection_self_um'], '8.2f')} "
                         f"{_fmt(s['deflection_actual_um'], '8.2f')} "
                         f"{_fmt(s['temperature_C'], '8.2f')} "
                         f"{s['current_cmd_A']:+10.4f} {_fmt(s['current_meas_A'], '+10.4f'):>10}  "
                         f"{s['state']}")
            runbar.update(s["t_s"])
    except KeyboardInterrupt:
        pass
    except BrokenPipeError:
        sys.stderr.close()
    finally:
        runbar.close()
        client.close()
    return 0
