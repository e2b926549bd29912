"""Where the daemon and its clients meet: the control socket path, found the same way by both."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


def resolve_socket(loaded: Any | None, explicit: str | None) -> Path:
    """--socket, else the config, else $RUNTIME_DIRECTORY/control.sock, else ./run/control.sock."""
    if explicit:
        return Path(explicit)
    if loaded is not None and loaded.rig.daemon.socket_path:
        return loaded.resolve(loaded.rig.daemon.socket_path)
    runtime = os.environ.get("RUNTIME_DIRECTORY")
    if runtime:
        return Path(runtime.split(":")[0]) / "control.sock"
    return Path("run") / "control.sock"
