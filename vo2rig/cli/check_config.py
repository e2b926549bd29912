"""`vo2rig check-config`: validate a rig config and exit 0, or print why and exit 2.

It opens no hardware, but a `type: python` driver's module is imported (its class declares
the options): its code runs, and a note on stderr says which module from which file."""

from __future__ import annotations

import argparse
import contextlib
import sys
from typing import TYPE_CHECKING

from vo2rig.config.trust import announcing_imports

if TYPE_CHECKING:
    from vo2rig.config.rig import LoadedConfig


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check-config", help="validate the rig config (opens no hardware; a "
                       "`type: python` driver's module is imported, so its code runs, and "
                       "named on stderr)")
    p.add_argument("--config", help="rig config file (default: $VO2RIG_CONFIG, ./rig.yaml, "
                   "./config/rig.yaml, /etc/vo2rig/rig.yaml, else the built-in simulated rig)")
    p.set_defaults(func=run)


def note_factory_imports(command: str) -> contextlib.AbstractContextManager[None]:
    """Within: a note on stderr before a factory module is imported (its code runs)."""
    def say(module: str, path: str) -> None:
        print(f"vo2rig: note: {command} imports factory module {module} from {path} (a "
              f"config that names a factory is code: it runs as this user)", file=sys.stderr)

    return announcing_imports(say)


def run(args: argparse.Namespace) -> int:
    # here: sensing.psd_calibration costs 0.11 s; --help and usage errors answer without it
    from vo2rig.config.rig import load_config
    from vo2rig.sensing.psd_calibration import calibrated_channels

    with note_factory_imports("check-config"):
        loaded = load_config(args.config)
    calibrated_channels(loaded.rig.channels, loaded.resolve)  # the PSD calibration file, if named
    drv = loaded.rig.driver
    kind = "simulated" if drv.simulated else "hardware"
    print(f"{loaded.path}: ok (rig {loaded.rig.rig_id}, driver {drv.name}, {kind})")
    _note_edits(loaded)
    _note_model(loaded)
    return 0


def _note_edits(loaded: LoadedConfig) -> None:
    """The lines `vo2rig init` marked for the lab to edit (`# EDIT: what`), one note each."""
    for n, line in enumerate(loaded.text.splitlines(), 1):
        if "# EDIT:" in line:
            key = line.split("#", 1)[0].strip()
            print(f"vo2rig: note: {loaded.path}:{n}: edit before the first run: {key}  "
                  f"({line.split('# EDIT:', 1)[1].strip()})", file=sys.stderr)


def _note_model(loaded: LoadedConfig) -> None:
    """Say so when the self-sensing model would not be used on this rig (not an error)."""
    # here: sensing.model_file costs 0.05 s; --help and usage errors answer without it
    from vo2rig.sensing.model_file import load_models, rig_id_refusal

    sensing = loaded.rig.sensing
    path = loaded.resolve(sensing.model_file)
    if not path.exists():
        print(f"vo2rig: note: no self-sensing model at {path}: deflection experiments need "
              f"`vo2rig calibrate` first", file=sys.stderr)
        return
    refusal = rig_id_refusal(load_models(path), loaded.rig.rig_id, sensing.accept_model_rig_id,
                             str(path))
    if refusal is not None:
        print(f"vo2rig: note: {refusal}", file=sys.stderr)
