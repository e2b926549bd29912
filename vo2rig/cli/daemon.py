"""`vo2rig daemon` and the commands that talk to it: start, stop, abort, reset, status, runs,
watch. The daemon and these commands find the socket the same way (see `resolve_socket`)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from vo2rig.cli.errors import CliError
from vo2rig.config.schema import ConfigError
from vo2rig.daemon.client import Client
from vo2rig.daemon.paths import resolve_socket


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("daemon", help="run the 8 Hz loop and serve the control socket")
    p.add_argument("--config", help="rig config file")
    p.add_argument("--socket", help="control socket path")
    p.add_argument("--runs-dir", help="directory for run records")
    p.set_defaults(func=run_daemon)

    def client_parser(name: str, help_: str) -> argparse.ArgumentParser:
        c = sub.add_parser(name, help=help_)
        c.add_argument("--socket", help="control socket path")
        c.add_argument("--config", help="rig config file (to find the socket)")
        return c

    c = client_parser("start", "start an experiment on the running daemon")
    c.add_argument("experiment")
    c.add_argument("--controller")
    c.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                   help="override an experiment parameter (YAML value)")
    c.add_argument("--seed", type=int)
    c.set_defaults(func=cmd_start)
    for name, help_ in (("stop", "stop the experiment (ramp to zero, record 'stopped')"),
                        ("abort", "abort the experiment (zero current at once)"),
                        ("reset", "clear a latched fault")):
        c = client_parser(name, help_)
        c.set_defaults(func=cmd_simple, command_name=name)
    c = client_parser("status", "the daemon's state, last sample and loop timing")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=cmd_status)
    c = client_parser("runs", "list run records")
    c.add_argument("--json", action="store_true")
    c.add_argument("--limit", type=int)
    c.set_defaults(func=cmd_runs)
    c = client_parser("watch", "stream live samples, one line per tick (Ctrl-C ends)")
    c.set_defaults(func=cmd_watch)


def _client(args: argparse.Namespace) -> Client:
    loaded = None
    if not args.socket:
        from vo2rig.config.rig import load_config

        try:
            loaded = load_config(args.config)
        except ConfigError:  # the socket may still be found from the environment
            loaded = None
    return Client(resolve_socket(loaded, args.socket))


def run_daemon(args: argparse.Namespace) -> int:
    from vo2rig.config.rig import load_config
    from vo2rig.daemon.server import SocketPathError
    from vo2rig.daemon.service import Daemon
    from vo2rig.logs import event_logger

    loaded = load_config(args.config)
    daemon = Daemon(loaded, resolve_socket(loaded, args.socket), args.runs_dir,
                    event_logger("daemon"))
    try:
        return daemon.run()
    except SocketPathError as exc:  # refused before the driver was opened; nothing removed
        raise CliError(str(exc), exc.exit_code) from None


def cmd_start(args: argparse.Namespace) -> int:
    from vo2rig.experiments.definitions import parse_overrides

    overrides = parse_overrides(args.set)
    reply = _client(args).request("start", experiment=args.experiment,
                                  controller=args.controller, set=overrides or None,
                                  seed=args.seed)
    print(f"started {reply['experiment']} with {reply['controller']}: {reply['run_dir']}")
    return 0


def cmd_simple(args: argparse.Namespace) -> int:
    reply = _client(args).request(args.command_name)
    print(f"{args.command_name}: state {reply['state']}")
    return 0


def _fmt(x: Any, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def cmd_status(args: argparse.Namespace) -> int:
    s = _client(args).request("status")
    s.pop("ok", None)
    if args.json:
        print(json.dumps(s))
        return 0
    print(f"state      {s['state']}")
    if s["experiment"]:
        print(f"experiment {s['experiment']} with {s['controller']}, "
              f"{_fmt(s['elapsed_s'], '.1f')} s, {100 * (s['progress'] or 0):.0f} %")
    if s["run_dir"]:
        print(f"run        {s['run_dir']}")
    last = s["last"]
    print(f"last       t {last['t_s']:.2f} s  ref {_fmt(last['reference_um'], '.2f')}  "
          f"self {_fmt(last['deflection_self_um'], '.2f')} um  "
          f"psd {_fmt(last['deflection_actual_um'], '.2f')} um  "
          f"T {_fmt(last['temperature_C'], '.2f')} C  I {last['current_A']:+.3f} A")
    loop = s["loop"]
    print(f"loop       lateness p99 {loop['lateness_p99_ms']:.2f} ms, compute p99 "
          f"{loop['compute_p99_ms']:.3f} ms, {loop['overruns']} overruns")
    if s["fault"]:
        print(f"fault      {s['fault']['code']}: {s['fault']['message']}  (vo2rig reset)")
    return 0


def cmd_runs(args: argparse.Namespace) -> int:
    runs = _client(args).runs(args.limit)
    if args.json:
        print(json.dumps(runs))
        return 0
    for r in runs:
        print(f"{r['run_id']:50s} {r['outcome'] or 'running':10s} {r['run_dir']}")
    return 0


def cmd_watch(args: argparse.Namespace) -> int:
    client = _client(args)
    client.request("subscribe")
    print("     t_s   ref_um  self_um   psd_um      T_C        I_A  state", flush=True)
    try:
        for s in client.stream():
            print(f"{s['t_s']:8.2f} {_fmt(s['reference'], '8.2f')} "
                  f"{_fmt(s['deflection_self_um'], '8.2f')} "
                  f"{_fmt(s['deflection_actual_um'], '8.2f')} {_fmt(s['temperature_C'], '8.2f')} "
                  f"{s['current_A']:+10.4f}  {s['state']}", flush=True)
    except KeyboardInterrupt:
        pass
    except BrokenPipeError:
        sys.stderr.close()
    finally:
        client.close()
    return 0
