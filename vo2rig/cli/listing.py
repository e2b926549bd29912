"""`vo2rig experiments` and `vo2rig controllers`: what the config offers, and where from.

Both follow the lookup of every other command: the rig's own directory first, then the
package's defaults; a rig's own file wins, and each entry says which one it is.
"""

from __future__ import annotations

import argparse
import json
import textwrap
from typing import Any


def register(sub: argparse._SubParsersAction) -> None:
    for name, helptext, func in (
            ("experiments", "list the experiments the config offers, with where each comes "
                            "from", run_experiments),
            ("controllers", "list the controllers, with the saved file each loads (the rig's "
                            "own or the package's)", run_controllers)):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("--config", help="rig config file (default: the usual lookup)")
        p.add_argument("--json", action="store_true", help="one JSON document on stdout")
        p.set_defaults(func=func)


def _print(rows: list[dict[str, Any]], key: str, as_json: bool) -> int:
    if as_json:
        print(json.dumps({key: rows}))
        return 0
    width = max((len(r["name"]) for r in rows), default=4)
    for r in rows:
        desc = r.get("description") or ""
        desc = desc if len(desc) <= 72 else desc[:71] + "..."
        print(f"{r['name']:{width}s}  {r['origin']:8s}  {desc}".rstrip())
    return 0


def run_experiments(args: argparse.Namespace) -> int:
    # here: config.rig costs 0.14 s; --help and usage errors answer without it
    from vo2rig.config.builtin import origin
    from vo2rig.config.rig import load_config
    from vo2rig.experiments import definitions as defs

    loaded = load_config(args.config)
    rows = []
    for name, path in sorted(defs.listing(defs.experiments_dir(loaded.path)).items()):
        try:
            e = defs.load_experiment(path.parent, name)
            desc = e.description.strip().splitlines()[0] if e.description.strip() else ""
            row = {"name": name, "kind": e.kind, "default_controller": e.default_controller,
                   "description": desc}
        except Exception as exc:  # a broken file is listed with why, the others still
            row = {"name": name, "error": str(exc), "description": f"BROKEN: {exc}"}
        rows.append({**row, "origin": origin(path), "path": str(path)})
    return _print(rows, "experiments", args.json)


def run_controllers(args: argparse.Namespace) -> int:
    # here: config.rig costs 0.15 s; --help and usage errors answer without it
    from vo2rig.config.builtin import find_in, origin
    from vo2rig.config.rig import load_config
    from vo2rig.control.config import CONTROLLER_NAMES, SYNTHESISED

    loaded = load_config(args.config)
    dirs = loaded.controller_dirs()
    rows = []
    for name in CONTROLLER_NAMES:
        saved = name in SYNTHESISED or name == "cascade"
        path = find_in(dirs, f"{name}.yaml") if saved else None
        if not saved:
            row = {"origin": "config", "path": None,
                   "description": "built from the config's control section"}
        elif path is None:
            row = {"origin": "missing", "path": None,
                   "description": f"run `vo2rig design --controller {name}`"}
        else:
            row = {"origin": origin(path), "path": str(path),
                   "description": f"saved in {path}"}
        rows.append({"name": name, **row})
    return _print(rows, "controllers", args.json)


_HELP_WIDTH = 79


def offered(config: str | None = None) -> tuple[list[dict[str, Any]], list[str]]:
    """The experiments of the config (the usual lookup, else `config`) with their kind,
    controllers, default controller and first description line; and every controller one
    of them runs with. Raises ConfigError for a config that cannot be read."""
    # here: config.rig costs 0.16 s; --help and usage errors answer without it
    from vo2rig.config.rig import load_config
    from vo2rig.control.config import CONTROLLER_NAMES
    from vo2rig.experiments import definitions as defs

    loaded = load_config(config, quiet=True)
    rows: list[dict[str, Any]] = []
    for name, path in sorted(defs.listing(defs.experiments_dir(loaded.path)).items()):
        try:
            e = defs.load_experiment(path.parent, name)
        except Exception as exc:  # a broken file is listed with why, the others still
            rows.append({"name": name, "controllers": (), "default_controller": None,
                         "description": f"BROKEN: {exc}"})
            continue
        lines = e.description.strip().splitlines()
        rows.append({"name": name, "controllers": e.controllers,
                     "default_controller": e.default_controller,
                     "description": lines[0] if lines else ""})
    used = {c for r in rows for c in r["controllers"]}
    extra = sorted(used - set(CONTROLLER_NAMES))
    return rows, [c for c in CONTROLLER_NAMES if c in used] + extra


def offered_text() -> str:
    """`start --help` and `simulate --help`'s list of what the config offers."""
    # here: config.schema costs 0.04 s; --help and usage errors answer without it
    from vo2rig.config.schema import ConfigError

    try:
        rows, controllers = offered()
    except ConfigError as exc:
        return f"(the experiments cannot be listed: {exc})"
    width = max((len(r["name"]) for r in rows), default=4)
    lines = ["experiments, each with its default controller (`vo2rig experiments` says more):"]
    for r in rows:
        head = f"  {r['name']:{width}s}  {r['default_controller'] or '-':15s} "
        desc = textwrap.shorten(r["description"], _HELP_WIDTH - len(head), placeholder="...")
        lines.append(f"{head}{desc}".rstrip())
    lines += textwrap.wrap("controllers (an experiment runs with those of its mode; `vo2rig "
                           "controllers` lists their files):", _HELP_WIDTH)
    lines += textwrap.wrap(", ".join(controllers), _HELP_WIDTH, initial_indent="  ",
                           subsequent_indent="  ")
    lines += textwrap.wrap("Both lists are the config's found by the usual lookup (./rig.yaml, "
                           "./config/rig.yaml, /etc/vo2rig/rig.yaml, else the built-in rig).",
                           _HELP_WIDTH)
    return "\n".join(lines)


def list_offered_in_help(parser: argparse.ArgumentParser) -> None:
    """Make `parser --help` end with the experiments and controllers the config offers: read
    when the help is printed, so other command lines never load the config for it."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    plain = parser.format_help

    def format_help() -> str:
        parser.epilog = offered_text()
        return plain()

    parser.format_help = format_help  # type: ignore[method-assign]

