"""The `daemon:` section of the rig config."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DaemonConfig:
    # None: --socket, else $RUNTIME_DIRECTORY/control.sock (systemd), else ./run/control.sock
    socket_path: str | None = None
