"""An in-process ControlServer with a scripted handler, for fast tests of the socket server."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vo2rig.daemon import protocol
from vo2rig.daemon.server import ControlServer, Offload, Reply, Waiting


@dataclass
class Scripted:
    """status: immediate; runs: on the worker after `runs_s`; stop/abort: after `loop_s`."""

    runs_s: float = 0.0
    loop_s: float = 0.02
    calls: list[str] = field(default_factory=list)

    def __call__(self, req: dict[str, Any], uid: int) -> Reply:
        cmd = req["cmd"]
        self.calls.append(cmd)
        if cmd == "status":
            return protocol.ok(state="running", pad="x" * 900)
        if cmd == "runs":
            def job() -> bytes:
                time.sleep(self.runs_s)
                return protocol.ok(runs=[], offset=0, next_offset=None)
            return Offload(job)
        if cmd == "reset":
            raise RuntimeError("scripted handler bug")
        done = threading.Event()
        threading.Timer(self.loop_s, done.set).start()
        return Waiting(done, lambda ok: protocol.ok(state="stopping") if ok
                       else protocol.error("internal", "late"), 5.0)


@dataclass
class Served:
    server: ControlServer
    path: Path
    handler: Scripted
    events: list[tuple[str, dict[str, Any]]]

    def connect(self, timeout: float = 5.0) -> socket.socket:
        s = socket.socket(socket.AF_UNIX)
        s.settimeout(timeout)
        s.connect(str(self.path))
        return s

    def ask(self, data: dict[str, Any] | bytes, timeout: float = 5.0) -> dict[str, Any]:
        with self.connect(timeout) as s:
            s.sendall(data if isinstance(data, bytes) else (json.dumps(data) + "\n").encode())
            return read_reply(s)

    def timed(self, data: dict[str, Any] | bytes, timeout: float = 5.0
              ) -> tuple[float, dict[str, Any]]:
        t0 = time.monotonic()
        reply = self.ask(data, timeout)
        return time.monotonic() - t0, reply

    def event_names(self) -> list[str]:
        return [e for e, _ in self.events]


def read_reply(s: socket.socket) -> dict[str, Any]:
    buf = b""
    while not buf.endswith(b"\n"):
        chunk = s.recv(65536)
        if not chunk:
            raise ConnectionError(f"closed after {buf!r}")
        buf += chunk
    return json.loads(buf.split(b"\n")[0])


def read_replies(s: socket.socket, n: int) -> list[dict[str, Any]]:
    buf = b""
    while buf.count(b"\n") < n:
        chunk = s.recv(65536)
        if not chunk:
            break
        buf += chunk
    return [json.loads(x) for x in buf.split(b"\n") if x]


@contextlib.contextmanager
def serving(tmp: Path, handler: Scripted | None = None) -> Iterator[Served]:
    events: list[tuple[str, dict[str, Any]]] = []

    def log(event: str, **fields: Any) -> None:
        events.append((event, fields))

    path = tmp / "control.sock"
    h = handler or Scripted()
    server = ControlServer(path, h, log)
    server.start()
    try:
        yield Served(server, path, h, events)
    finally:
        server.close()
