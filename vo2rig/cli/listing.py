"""`vo2rig experiments` and `vo2rig controllers`: what the config offers, and where from.

Both follow the lookup of every other command: the rig's own directory first, then the
package's defaults; a rig's own file wins, and each entry says which one it is.
"""

from __future__ import annotations

import argparse
import json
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
