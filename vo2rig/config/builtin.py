"""Where files are looked for: the lab's rig directory first, then the package's defaults.

The built-in rig directory is the package data `vo2rig.defaults` (the simulated rig's config
and model, experiments, controllers, plant families, campaigns), found with
`importlib.resources`, so it is there wherever vo2rig is installed. A search path is a tuple
of directories, the rig's own first; a file found in the rig's own directory wins, and a
"not found" names every place tried.
"""

from __future__ import annotations

import importlib.resources
from collections.abc import Iterable, Sequence
from pathlib import Path

DEFAULTS_PACKAGE = "vo2rig.defaults"


def defaults_dir() -> Path:
    """The built-in rig directory (a real directory: vo2rig is never imported from a zip)."""
    root = importlib.resources.files(DEFAULTS_PACKAGE)
    if not isinstance(root, Path):  # pragma: no cover - a zipped install
        raise RuntimeError(f"{DEFAULTS_PACKAGE} is not a directory on disk: {root!r}")
    return root


def search_path(own: Path, sub: str) -> tuple[Path, ...]:
    """`own` (the rig's directory for `sub`), then the package's `sub`, without repeats."""
    builtin = defaults_dir() / sub
    out = [own]
    if not _same(own, builtin):
        out.append(builtin)
    return tuple(out)


def _same(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return False


def find_in(dirs: Sequence[Path], filename: str) -> Path | None:
    """The first `dir/filename` that is a file, or None."""
    for d in dirs:
        p = d / filename
        if p.is_file():
            return p
    return None


def origin(path: Path) -> str:
    """'built-in' for a file of the package's defaults, else 'rig' (the rig's own)."""
    try:
        path.resolve().relative_to(defaults_dir().resolve())
    except (ValueError, OSError):
        return "rig"
    return "built-in"


def tried(places: Iterable[Path | str]) -> str:
    return "looked in " + ", ".join(str(p) for p in places)
