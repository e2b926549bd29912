"""The web process's one link to the daemon: at most two control-socket connections.

- The *stream* connection subscribes once and reads every tick line as it comes (a thread
  blocked in `readline`); each line goes to the listeners (the HTTP side's fan-out). Reading
  promptly is what keeps the daemon from dropping it (`_MAX_OUTPUT_BYTES` in the server).
- The *control* connection is shared, under a lock, by the status poll (`STATUS_EVERY_S`)
  and the HTTP commands (start, stop, abort, reset): one request in flight at a time, so
  however many browsers are open the daemon sees one client asking at most a few times a
  second. HTTP status reads the cached reply; it never costs a daemon request.

Both reconnect (every `RETRY_S`) when the daemon goes away or restarts. The web process
thus holds two of the daemon's `MAX_CLIENTS` ordinary slots and never a reserve slot, and
never sends faster than the daemon's per-client budget: it cannot keep another client's
`stop` from getting through.
"""

from __future__ import annotations

import contextlib
import socket
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vo2rig.daemon.client import DAEMON_DOWN, Client, ClientError

STATUS_EVERY_S = 0.5
RETRY_S = 1.0
_CONTROL_TIMEOUT_S = 15.0  # a start prepares the run (loads, synthesises): seconds at most
_COMMAND_WAIT_S = 20.0  # an HTTP command waits this long for the control connection

Listener = Callable[[dict[str, Any]], None]


class DaemonLink:
    def __init__(self, socket_path: Path, status_every_s: float = STATUS_EVERY_S) -> None:
        self.socket_path = socket_path
        self.status_every_s = status_every_s
        self._lock = threading.Lock()  # the control connection: one request at a time
        self._control: Client | None = None
        self._stream: Client | None = None
        self._listeners: list[Listener] = []
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.status: dict[str, Any] | None = None  # the last status reply (without "ok")
        self.down: str | None = "not connected yet"  # why the daemon is not answering
        self.status_seq = 0  # bumped whenever `status` or `down` changes

    # -- life cycle ---------------------------------------------------------------------------

    def start(self) -> None:
        for target, name in ((self._poll, "vo2rig-web-status"), (self._read, "vo2rig-web-stream")):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)

    def close(self) -> None:
        self._stop.set()
        for c in (self._stream, self._control):
            if c is not None:
                with contextlib.suppress(OSError):
                    c.sock.shutdown(socket.SHUT_RDWR)  # wakes the thread blocked in readline
        for t in self._threads:
            t.join(timeout=3.0)
        with self._lock:
            self._close_control()

    def add_listener(self, fn: Listener) -> None:
        self._listeners.append(fn)

    # -- commands (HTTP worker threads) -------------------------------------------------------

    def request(self, cmd: str, **args: Any) -> dict[str, Any]:
        """One request on the control connection; ClientError as the client raises it."""
        if not self._lock.acquire(timeout=_COMMAND_WAIT_S):
            raise ClientError("the daemon link is busy with another request; try again", "busy")
        try:
            if self._control is None:
                self._control = Client(self.socket_path, timeout_s=_CONTROL_TIMEOUT_S)
            try:
                reply = self._control.request(cmd, **args)
            except ClientError as exc:
                if exc.code == DAEMON_DOWN:
                    self._close_control()
                raise
        finally:
            self._lock.release()
        reply.pop("ok", None)
        return reply

    def _close_control(self) -> None:
        if self._control is not None:
            with contextlib.suppress(OSError):
                self._control.close()
            self._control = None

    # -- the threads --------------------------------------------------------------------------

    def _set(self, status: dict[str, Any] | None, down: str | None) -> None:
        if status != self.status or down != self.down:
            self.status, self.down = status, down
            self.status_seq += 1

    def _poll(self) -> None:
        while not self._stop.is_set():
            try:
                self._set(self.request("status"), None)
            except ClientError as exc:
                if exc.code == DAEMON_DOWN:
                    self._set(None, str(exc))
            except Exception as exc:  # the poll goes on whatever one reply was
                self._set(None, f"{type(exc).__name__}: {exc}")
            self._stop.wait(self.status_every_s)

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                self._stream = Client(self.socket_path, timeout_s=5.0)
                self._stream.request("subscribe")
                for line in self._stream.stream():
                    if self._stop.is_set():
                        break
                    for fn in list(self._listeners):
                        fn(line)
            except ClientError:
                pass
            except Exception:  # a bad line or listener: reconnect, go on
                pass
            finally:
                if self._stream is not None:
                    with contextlib.suppress(OSError):
                        self._stream.close()
                    self._stream = None
            self._stop.wait(RETRY_S)

