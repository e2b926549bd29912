"""Talking to a running daemon over its control socket."""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from vo2rig.cli.errors import (
    EXIT_BUSY,
    EXIT_DAEMON_DOWN,
    EXIT_FAILURE,
    EXIT_FAULTED,
    EXIT_RECORD_IO,
    EXIT_UNKNOWN,
    EXIT_USAGE,
    CliError,
)

EXIT_FOR_CODE = {
    "busy": EXIT_BUSY,
    "faulted": EXIT_FAULTED,
    "unknown_experiment": EXIT_UNKNOWN,
    "unknown_controller": EXIT_UNKNOWN,
    "invalid_parameter": EXIT_USAGE,
    "bad_request": EXIT_USAGE,
    "not_running": EXIT_FAILURE,
    "record_io": EXIT_RECORD_IO,
}


class Client:
    def __init__(self, path: Path, timeout_s: float = 10.0) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.settimeout(timeout_s)
        try:
            self.sock.connect(str(path))
        except (FileNotFoundError, ConnectionRefusedError):
            self.sock.close()
            raise CliError(f"no daemon is listening on {path} (start it with `vo2rig daemon`)",
                           EXIT_DAEMON_DOWN) from None
        except PermissionError:
            self.sock.close()
            raise CliError(f"{path}: permission denied (join the service's group)",
                           EXIT_DAEMON_DOWN) from None
        self._file = self.sock.makefile("rb")

    def request(self, cmd: str, **args: Any) -> dict[str, Any]:
        """Send one request; return the reply, or raise CliError with the daemon's message."""
        self.sock.sendall((json.dumps({"cmd": cmd, **args}) + "\n").encode())
        reply = self._line()
        if not reply.get("ok"):
            err = reply.get("error") or {}
            raise CliError(err.get("message", "request failed"),
                           EXIT_FOR_CODE.get(err.get("code", ""), EXIT_FAILURE))
        return reply

    def _line(self) -> dict[str, Any]:
        try:
            line = self._file.readline()
        except TimeoutError:
            raise CliError("the daemon did not answer in time", EXIT_DAEMON_DOWN) from None
        if not line:
            raise CliError("the daemon closed the connection", EXIT_DAEMON_DOWN)
        return json.loads(line)

    def stream(self) -> Iterator[dict[str, Any]]:
        self.sock.settimeout(None)
        while True:
            yield self._line()

    def close(self) -> None:
        self._file.close()
        self.sock.close()
