"""`vo2rig check-config`: validate a rig config and exit 0, or print why and exit 2."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check-config", help="validate the rig config")
    p.add_argument("--config", help="rig config file (default: lookup order in the README)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vo2rig.config.rig import load_config
    loaded = load_config(args.config)
    drv = loaded.rig.driver
    kind = "simulated" if drv.simulated else "hardware"
    print(f"{loaded.path}: ok (rig {loaded.rig.rig_id}, driver {drv.name}, {kind})")
    return 0
