"""main.COMMANDS names the module of every sub-command: the partial parser that a command line
builds (one module imported) is the full one's, for that command."""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys

import pytest

from vo2rig.cli.main import COMMAND_MODULES, COMMANDS, build_parser


def _choices(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_the_table_is_what_the_modules_register() -> None:
    seen: dict[str, str] = {}
    for name in COMMAND_MODULES:
        sub = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(name).register(sub)
        seen.update(dict.fromkeys(sub.choices, name))
    assert seen == COMMANDS
    assert set(_choices(build_parser())) == set(COMMANDS)


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_commands_own_parser_is_the_full_ones(command: str) -> None:
    own = _choices(build_parser(command))[command].format_help()
    assert own == _choices(build_parser())[command].format_help()


@pytest.mark.subprocess
def test_a_command_line_imports_only_its_commands_module() -> None:
    code = ("import sys; from vo2rig.cli.main import main\n"
            "try: main(['check-config', '--config', sys.argv[1]])\n"
            "except SystemExit: pass\n"
            "print(sorted(m for m in sys.modules if m.startswith('vo2rig.cli.')))")
    out = subprocess.run([sys.executable, "-c", code, "/nonexistent.yaml"],
                         capture_output=True, text=True, timeout=60).stdout
    loaded = eval(out.strip().splitlines()[-1])  # a list literal printed by the child
    assert "vo2rig.cli.check_config" in loaded and "vo2rig.cli.web" not in loaded
    assert "vo2rig.cli.daemon" not in loaded and "vo2rig.cli.bridge_emulator" not in loaded
