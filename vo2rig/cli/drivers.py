"""`vo2rig drivers [--json]`: the installed drivers, where each comes from, its options."""

from __future__ import annotations

import argparse
import json

from vo2rig.cli.check_config import note_factory_imports


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("drivers", help="list the installed drivers and their options")
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    p.add_argument("--config", help="also describe the driver this rig config names "
                   "(a `type: python` class included: its module is imported, so its code "
                   "runs, and named on stderr)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # here: drivers.registry costs 0.11 s; --help and usage errors answer without it
    from vo2rig.drivers.registry import PYTHON_TYPE, info_for, installed

    infos = installed()
    if args.config:
        # here: config.rig costs 0.18 s; --help and usage errors answer without it
        from vo2rig.config.rig import load_config

        with note_factory_imports("drivers"):
            section = load_config(args.config).rig.driver
        if section.type == PYTHON_TYPE:
            infos.append(info_for(section))
    if args.json:
        print(json.dumps({"drivers": [i.as_dict() for i in infos]}, indent=2))
        return 0
    for info in infos:
        kind = ("simulated" if info.simulated else "hardware") if info.error is None else "BROKEN"
        print(f"{info.name}  ({kind})  {info.target}  from {info.origin}")
        if info.error:
            print(f"    cannot be loaded: {info.error}")
        for o in info.options:
            default = "required" if o.required else f"default {json.dumps(o.default)}"
            extra = "; ".join(x for x in (o.bounds, o.doc) if x)
            unit = f" [{o.unit}]" if o.unit else ""
            print(f"    {o.key}{unit}: {o.type}, {default}" + (f"  ({extra})" if extra else ""))
    print(f"(and `type: {PYTHON_TYPE}` with `factory: \"package.module:ClassName\"` for a class "
          f"of your own: docs/howto/drivers.md)")
    return 0
