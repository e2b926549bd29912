"""The pins of the lock files (requirements/test.txt, requirements/uv.txt) and of `pip freeze`.

`make venv` installs uv from requirements/uv.txt and then, with it, requirements/test.txt:
the venv holds exactly the pins of both (`venv_pins`), pip aside.
"""

from __future__ import annotations

import re
from pathlib import Path

LOCK = Path(__file__).resolve().parents[1] / "requirements" / "test.txt"
UV_LOCK = LOCK.with_name("uv.txt")
_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)")


def pins(text: str) -> dict[str, str]:
    """`name==version` lines (hash and comment lines ignored), names normalised (PEP 503)."""
    out: dict[str, str] = {}
    for line in text.splitlines():
        m = _PIN.match(line)
        if m:
            out[re.sub(r"[-_.]+", "-", m.group(1)).lower()] = m.group(2)
    return out


def venv_pins() -> dict[str, str]:
    """What `make venv` installs: the lock's pins and the installer's own (uv)."""
    return {**pins(LOCK.read_text()), **pins(UV_LOCK.read_text())}


def differences(installed: dict[str, str], locked: dict[str, str]) -> list[str]:
    """What keeps an environment from being exactly the lock (pip itself is the venv's)."""
    installed = {k: v for k, v in installed.items() if k != "pip"}
    out = [f"{n}: locked {v}, installed {installed.get(n, 'nothing')}"
           for n, v in sorted(locked.items()) if installed.get(n) != v]
    out += [f"{n}=={v} installed, not in the lock" for n, v in sorted(installed.items())
            if n not in locked]
    return out
