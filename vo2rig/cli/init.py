"""`vo2rig init DIR [--driver NAME]`: a rig directory a lab owns.

    DIR/rig.yaml        the package's config for that driver, with its `driver.options`
                        written out from the driver's Options class: every key with its value,
                        and a comment giving its type, unit, bounds, default and description
    DIR/experiments/    copies of the package's experiments, to edit (a rig's own file wins)
    DIR/models/         empty: `vo2rig calibrate` writes the self-sensing model here
    DIR/controllers/    empty: `vo2rig design` writes the designed controllers here

Nothing is overwritten: a DIR that already holds any of these is refused. Lines a lab must
edit before the first run carry `# EDIT:`, and `vo2rig check-config` names each one.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import types
import typing
from pathlib import Path
from typing import Any

from vo2rig.cli.errors import EXIT_FAILURE, CliError

# driver -> (the package's config it starts from, the option keys a lab must set: hint)
TEMPLATES: dict[str, tuple[str, dict[str, str]]] = {
    "sim": ("rig.yaml", {}),
    "serial": ("rig-serial.yaml", {"port": "the board's serial device (udev: /dev/vo2rig-daq)"}),
    "nidaqmx": ("rig-nidaqmx.yaml", {"device": "the DAQ's name in NI MAX",
                                     "modulation_V_per_A": "the current source's "
                                     "transconductance, from its manual"}),
    "visa": ("rig-visa.yaml", {"resource": "each instrument's VISA resource "
                                           "(TCPIP::host::port::SOCKET, GPIB0::n::INSTR, ...)"}),
    "python": ("rig.yaml", {"factory": "your driver class, \"package.module:ClassName\""}),
}
EMPTY_README = {
    "models": "`vo2rig calibrate` writes this rig's self-sensing model here "
              "(self_sensing.yaml); deflection experiments need it.\n",
    "controllers": "`vo2rig design --controller NAME` writes this rig's designed controllers "
                   "here (cascade from the calibration; hinf, hinf-integral); until then the "
                   "package's are used where they fit this rig.\n",
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("init", help="make a rig directory of your own (config, experiments, "
                                    "models, controllers)")
    p.add_argument("dir", metavar="DIR", help="the directory to create (or an empty one)")
    p.add_argument("--driver", default="sim", choices=sorted(TEMPLATES),
                   help="the rig's driver (default sim: the simulated rig)")
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # here: config.builtin costs 0.01 s; --help and usage errors answer without it
    from vo2rig.config.builtin import defaults_dir

    target = Path(args.dir)
    names = ("rig.yaml", "experiments", "models", "controllers")
    if target.exists() and not target.is_dir():
        raise CliError(f"{target}: exists and is not a directory", EXIT_FAILURE)
    taken = [n for n in names if (target / n).exists()]
    if taken:
        raise CliError(f"{target}: already holds {', '.join(taken)}; nothing written (init "
                       f"never overwrites)", EXIT_FAILURE)
    template, edits = TEMPLATES[args.driver]
    text = rig_yaml(args.driver, (defaults_dir() / template).read_text(), target, edits)
    try:
        target.mkdir(parents=True, exist_ok=True)
        shutil.copytree(defaults_dir() / "experiments", target / "experiments")
        for sub, line in EMPTY_README.items():
            (target / sub).mkdir()
            (target / sub / "README").write_text(line)
        (target / "rig.yaml").write_text(text)
    except OSError as exc:
        raise CliError(f"{target}: cannot write: {exc.strerror or exc}", EXIT_FAILURE) from None
    written = [str(target / n) for n in names]
    if args.json:
        print(json.dumps({"dir": str(target), "driver": args.driver, "written": written,
                          "edit": [line.strip() for line in text.splitlines()
                                   if "# EDIT:" in line]}))
    else:
        print(f"{target}: rig directory for driver {args.driver}: rig.yaml, experiments/, "
              f"models/, controllers/")
        print(f"next: cd {target} && vo2rig check-config" +
              ("" if args.driver == "sim" else "  (it names each line to edit)"))
    return 0


# -- rig.yaml --------------------------------------------------------------------------------

def rig_yaml(driver: str, template: str, target: Path, edits: dict[str, str]) -> str:
    """`template` with its rig_id set to the directory's name and its `driver:` section
    written out from the driver's Options class."""
    # here: config.files costs 0.02 s; --help and usage errors answer without it
    from vo2rig.config.files import parse_yaml_value

    lines = template.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("driver:"))
    end = next((i for i in range(start + 1, len(lines))
                if lines[i] and not lines[i][0].isspace() and not lines[i].startswith("#")),
               len(lines))
    data = parse_yaml_value("\n".join(lines[start:end]), "vo2rig init", "driver")
    values = (data.get("driver") or {}).get("options") or {}
    block = driver_block(driver, values, edits)
    out = lines[:start] + block + [""] + lines[end:]
    rig_id = "".join(c if c.isalnum() or c in "-_." else "-" for c in target.resolve().name)
    out = [f"rig_id: {rig_id or 'my-rig'}" if line.startswith("rig_id:") else line
           for line in out]
    head = [f"# vo2rig rig directory {target.name!r}, made by `vo2rig init --driver {driver}` "
            f"from the package's {driver} config."]
    return "\n".join(head + out) + "\n"


def driver_block(driver: str, values: dict[str, Any], edits: dict[str, str]) -> list[str]:
    # here: drivers.registry costs 0.01 s; --help and usage errors answer without it
    from vo2rig.drivers.registry import PYTHON_TYPE

    if driver == PYTHON_TYPE:
        return ["driver:",
                f"  type: {PYTHON_TYPE}             # a class of your own (docs/howto/drivers.md); "
                "the config imports it: it is code",
                f'  factory: "my_lab_driver:Driver"  # EDIT: {edits["factory"]}',
                "  options: {}                # your Options class's keys"]
    # here: drivers.config costs 0.01 s; --help and usage errors answer without it
    from vo2rig.drivers.config import driver_class

    cls = driver_class(driver, None)
    lines = ["driver:", f"  type: {driver}",
             f"  options:                   # every key of {cls.__name__}.Options, "
             "with its value and what it is"]
    lines += _options(cls.Options, values, edits, "    ")
    return lines


def _dataclass_of(tp: Any) -> type | None:
    """The dataclass a field holds (`Role` or `Role | None`), else None."""
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return tp
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is typing.Union:
        inner = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(inner) == 1:
            return _dataclass_of(inner[0])
    return None


def _options(cls: type, values: dict[str, Any], edits: dict[str, str], pad: str) -> list[str]:
    # here: drivers.registry costs 0.03 s; --help and usage errors answer without it
    from vo2rig.config.schema import to_plain
    from vo2rig.drivers.registry import describe

    hints = typing.get_type_hints(cls)
    out: list[str] = []
    for info in describe(cls):
        value = values.get(info.key, info.default)
        nested = _dataclass_of(hints.get(info.key))
        comment = _comment(info)
        if nested is not None and isinstance(value, dict):
            out.append(f"{pad}{info.key}:  # {comment}")
            out += _options(nested, value, edits, pad + "  ")
            continue
        text = json.dumps(to_plain(value))
        edit = f"  # EDIT: {edits[info.key]}" if info.key in edits else ""
        out.append(f"{pad}{info.key}: {text}  # {comment}{edit}")
    return out


def _comment(info: Any) -> str:
    parts = [info.type + (f" [{info.unit}]" if info.unit else "")]
    parts.append("required" if info.required else f"default {json.dumps(info.default)}")
    parts += [x for x in (info.bounds, info.doc) if x]
    return "; ".join(parts)
