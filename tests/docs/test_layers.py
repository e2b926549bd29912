"""The architecture page's layer table names every package and module of vo2rig, and the
same layers as the import contract (`.importlinter`) that `lint-imports` checks."""

from __future__ import annotations

import configparser
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PAGE = REPO / "docs" / "explanation" / "architecture.md"
PACKAGE = REPO / "vo2rig"


def _table_rows() -> list[str]:
    """The first cells of the table under "## The import contract"."""
    text = PAGE.read_text(encoding="utf-8")
    section = text.split("\n## The import contract\n", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| `")]
    assert rows, f"{PAGE}: no layer table under 'The import contract'"
    return [re.split(r"(?<!\\)\|", row)[1] for row in rows]


def table_names() -> list[str]:
    return [name for cell in _table_rows() for name in re.findall(r"`([\w.]+)`", cell)]


def contract_names() -> list[str]:
    ini = configparser.ConfigParser()
    ini.read(REPO / ".importlinter", encoding="utf-8")
    layers = ini["importlinter:contract:layers"]["layers"]
    return [name.strip().removeprefix("vo2rig.") for line in layers.splitlines()
            for name in line.split("|") if name.strip()]


def vo2rig_parts() -> list[str]:
    """Every package under vo2rig/ (a folder with __init__.py) and top-level module."""
    packages = [p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()]
    modules = [p.stem for p in PACKAGE.glob("*.py") if p.stem not in ("__init__", "__main__")]
    return sorted(packages + modules)


def test_the_layer_table_names_every_package_and_module() -> None:
    named = table_names()
    missing = [part for part in vo2rig_parts()
               if part not in named and not any(n.startswith(part + ".") for n in named)]
    assert not missing, (f"{PAGE.relative_to(REPO)}: the layer table under 'The import "
                         f"contract' does not name {', '.join(missing)}; add a row or a name "
                         "(and the layer in .importlinter)")


def test_the_layer_table_is_the_import_contracts() -> None:
    assert table_names() == contract_names(), (
        f"{PAGE.relative_to(REPO)}'s layer table and .importlinter's layers differ")
