"""Talking to a running daemon over its control socket."""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

# The kind of a ClientError when no daemon answers (the others are the reply's error code).
DAEMON_DOWN = "daemon_down"


class ClientError(Exception):
    """A request that did not succeed: `code` is the daemon's error code, or DAEMON_DOWN."""

    def __init__(self, message: str, code: str) -> None:
        super().__init__(message)
        self.code = code


class Client:
    def __init__(self, path: Path, timeout_s: float = 10.0) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.settimeout(timeout_s)
        try:
            self.sock.connect(str(path))
        except (FileNotFoundError, ConnectionRefusedError):
            self.sock.close()
            raise ClientError(f"no daemon is listening on {path} (start it with `vo2rig daemon`)",
                              DAEMON_DOWN) from None
        except PermissionError:
            self.sock.close()
            raise ClientError(f"{path}: permission denied (join the service's group)",
                              DAEMON_DOWN) from None
        self._file = self.sock.makefile("rb")

    def request(self, cmd: str, **args: Any) -> dict[str, Any]:
        """Send one request; return the reply, or raise ClientError with the daemon's message."""
        self.sock.sendall((json.dumps({"cmd": cmd, **args}) + "\n").encode())
        reply = self._line()
        if not reply.get("ok"):
            err = reply.get("error") or {}
            raise ClientError(err.get("message", "request failed"), err.get("code", ""))
        return reply

    def _line(self) -> dict[str, Any]:
        try:
            line = self._file.readline()
        except TimeoutError:
            raise ClientError("the daemon did not answer in time", DAEMON_DOWN) from None
        if not line:
            raise ClientError("the daemon closed the connection", DAEMON_DOWN)
        return json.loads(line)

    def stream(self) -> Iterator[dict[str, Any]]:
        self.sock.settimeout(None)
        while True:
            yield self._line()

    def close(self) -> None:
        self._file.close()
        self.sock.close()
