"""Talking to a running daemon over its control socket.

Every failure of the socket (no daemon, a full backlog, a timeout, a connection closed or reset,
a reply that is not a JSON line) is a CliError with one message and the exit code for it; the
CLI never shows a traceback for them.
"""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from vo2rig.cli.errors import (
    EXIT_BUSY,
    EXIT_DAEMON_DOWN,
    EXIT_FAILURE,
    EXIT_FAULTED,
    EXIT_UNKNOWN,
    EXIT_USAGE,
    CliError,
)
from vo2rig.daemon import protocol

EXIT_FOR_CODE = {
    "busy": EXIT_BUSY,
    "too_many_clients": EXIT_BUSY,
    "faulted": EXIT_FAULTED,
    "unknown_experiment": EXIT_UNKNOWN,
    "unknown_controller": EXIT_UNKNOWN,
    "invalid_parameter": EXIT_USAGE,
    "bad_request": EXIT_USAGE,
    "too_large": EXIT_USAGE,
    "not_running": EXIT_FAILURE,
}
_BACKLOG_WAIT_S = 2.0  # a full listen backlog is retried this long before giving up
_MAX_REPLY_BYTES = 16 * 1024 * 1024


class Client:
    def __init__(self, path: Path, timeout_s: float = 10.0) -> None:
        self.path = path
        self.sock = self._connect(path, timeout_s)
        self._file = self.sock.makefile("rb")

    @staticmethod
    def _connect(path: Path, timeout_s: float) -> socket.socket:
        give_up = time.monotonic() + min(timeout_s, _BACKLOG_WAIT_S)
        while True:
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            sock.settimeout(timeout_s)
            try:
                sock.connect(str(path))
                return sock
            except BlockingIOError:  # EAGAIN: the daemon's listen backlog is full
                sock.close()
                if time.monotonic() >= give_up:
                    raise CliError(f"the daemon on {path} is not accepting connections (its "
                                   "backlog is full); try again", EXIT_DAEMON_DOWN) from None
                time.sleep(0.05)
            except (FileNotFoundError, ConnectionRefusedError):
                sock.close()
                raise CliError(f"no daemon is listening on {path} (start it with "
                               "`vo2rig daemon`)", EXIT_DAEMON_DOWN) from None
            except PermissionError:
                sock.close()
                raise CliError(f"{path}: permission denied (join the service's group)",
                               EXIT_DAEMON_DOWN) from None
            except TimeoutError:
                sock.close()
                raise CliError(f"the daemon on {path} did not accept the connection in time",
                               EXIT_DAEMON_DOWN) from None
            except OSError as exc:
                sock.close()
                raise CliError(f"{path}: cannot connect: {exc.strerror or exc}",
                               EXIT_DAEMON_DOWN) from None

    def request(self, cmd: str, **args: Any) -> dict[str, Any]:
        """Send one request; return the reply, or raise CliError with the daemon's message."""
        try:
            self.sock.sendall((json.dumps({"cmd": cmd, **args}) + "\n").encode())
        except TimeoutError:
            raise CliError("the daemon did not take the request in time",
                           EXIT_DAEMON_DOWN) from None
        except OSError:
            pass  # closed on us: it may have said why (e.g. too many clients), read that
        reply = self._line()
        if not reply.get("ok"):
            err = reply.get("error") or {}
            raise CliError(str(err.get("message", "request failed")),
                           EXIT_FOR_CODE.get(str(err.get("code", "")), EXIT_FAILURE))
        return reply

    def runs(self, limit: int | None = None) -> list[dict[str, Any]]:
        """The run list, newest first: every page (or the first `limit` runs)."""
        if limit is not None and limit < 1:
            raise CliError("--limit must be at least 1", EXIT_USAGE)
        out: list[dict[str, Any]] = []
        offset = 0
        while True:
            want = protocol.RUNS_PAGE_MAX if limit is None else limit - len(out)
            reply = self.request("runs", limit=min(want, protocol.RUNS_PAGE_MAX), offset=offset)
            out += reply["runs"]
            nxt = reply.get("next_offset")
            if nxt is None or (limit is not None and len(out) >= limit):
                return out
            offset = nxt

    def _line(self) -> dict[str, Any]:
        try:
            line = self._file.readline(_MAX_REPLY_BYTES)
        except TimeoutError:
            raise CliError("the daemon did not answer in time", EXIT_DAEMON_DOWN) from None
        except OSError:
            line = b""
        if not line:
            raise CliError("the daemon closed the connection", EXIT_DAEMON_DOWN)
        try:
            reply = json.loads(line)
        except ValueError:
            reply = None
        if not isinstance(reply, dict):
            raise CliError("the daemon sent a malformed reply", EXIT_DAEMON_DOWN)
        return reply

    def stream(self) -> Iterator[dict[str, Any]]:
        self.sock.settimeout(None)
        while True:
            yield self._line()

    def close(self) -> None:
        self._file.close()
        self.sock.close()
