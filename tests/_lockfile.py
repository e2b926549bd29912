"""The pins of a lock file (requirements/test.txt) and of `pip freeze`, as name -> version."""

from __future__ import annotations

import re
from pathlib import Path

LOCK = Path(__file__).resolve().parents[1] / "requirements" / "test.txt"
_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)")


def pins(text: str) -> dict[str, str]:
    """`name==version` lines (hash and comment lines ignored), names normalised (PEP 503)."""
    out: dict[str, str] = {}
    for line in text.splitlines():
        m = _PIN.match(line)
        if m:
            out[re.sub(r"[-_.]+", "-", m.group(1)).lower()] = m.group(2)
    return out


def differences(installed: dict[str, str], locked: dict[str, str]) -> list[str]:
    """What keeps an environment from being exactly the lock (pip itself is the venv's)."""
    installed = {k: v for k, v in installed.items() if k != "pip"}
    out = [f"{n}: locked {v}, installed {installed.get(n, 'nothing')}"
           for n, v in sorted(locked.items()) if installed.get(n) != v]
    out += [f"{n}=={v} installed, not in the lock" for n, v in sorted(installed.items())
            if n not in locked]
    return out
