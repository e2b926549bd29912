"""The control socket server: one I/O thread multiplexing every client with select.

Nothing a client does can stall the loop or other clients: sockets are
non-blocking, requests are size-limited and parsed before anything acts on
them, a client that sends half a line and goes quiet just holds a buffer, and a
subscriber that does not read its stream is dropped once its backlog is full.
The loop thread's only contact is `publish(line)`, a deque append.
"""

from __future__ import annotations

import collections
import contextlib
import os
import selectors
import socket
import struct
import threading
from collections.abc import Callable
from pathlib import Path

from vo2rig.daemon import protocol

_MAX_BACKLOG_BYTES = 256 * 1024  # unread bytes a subscriber may accumulate before it is dropped
_POLL_S = 0.05  # how often published samples are fanned out to subscribers

Handler = Callable[[dict, int], bytes]


class _Client:
    __slots__ = ("sock", "inbuf", "outbuf", "subscribed", "uid")

    def __init__(self, sock: socket.socket, uid: int) -> None:
        self.sock = sock
        self.inbuf = bytearray()
        self.outbuf = bytearray()
        self.subscribed = False
        self.uid = uid


def peer_uid(sock: socket.socket) -> int:
    try:
        creds = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
        return struct.unpack("3i", creds)[1]
    except OSError:
        return -1


class ControlServer:
    def __init__(self, path: Path, handler: Handler, log: Callable[..., None]) -> None:
        self.path = path
        self.handler = handler
        self.log = log
        self._sel = selectors.DefaultSelector()
        self._clients: dict[int, _Client] = {}
        self._published: collections.deque[bytes] = collections.deque(maxlen=64)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._listener = self._bind(path)
        self.requests = 0
        self.rejected = 0
        self.subscribers = 0  # read by the loop thread: publish only when someone listens

    @staticmethod
    def _bind(path: Path) -> socket.socket:
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.exists() or path.is_symlink():
            probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                probe.connect(str(path))
            except OSError:
                path.unlink()  # a stale socket from a process that died
            else:
                probe.close()
                raise OSError(f"{path}: another vo2rig daemon is already listening")
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
        old = os.umask(0o117)  # the socket file is created 0660: owner and the service group
        try:
            sock.bind(str(path))
        finally:
            os.umask(old)
        os.chmod(path, 0o660)
        sock.listen(16)
        sock.setblocking(False)
        return sock

    def start(self) -> None:
        self._sel.register(self._listener, selectors.EVENT_READ, None)
        self._thread = threading.Thread(target=self._serve, name="vo2rig-control", daemon=True)
        self._thread.start()

    @property
    def has_subscribers(self) -> bool:
        return self.subscribers > 0

    def publish(self, line: bytes) -> None:
        """Called from the loop thread: queue one sample line for the subscribers."""
        self._published.append(line)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for c in list(self._clients.values()):
            self._drop(c)
        self._listener.close()
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    # -- the I/O thread ------------------------------------------------------------------------

    def _serve(self) -> None:
        while not self._stop.is_set():
            for key, mask in self._sel.select(timeout=_POLL_S):
                if key.data is None:
                    self._accept()
                    continue
                client: _Client = key.data
                if mask & selectors.EVENT_READ:
                    self._read(client)
                if mask & selectors.EVENT_WRITE and client.sock.fileno() in self._clients:
                    self._flush(client)
            self._fan_out()

    def _accept(self) -> None:
        try:
            sock, _ = self._listener.accept()
        except BlockingIOError:
            return
        sock.setblocking(False)
        client = _Client(sock, peer_uid(sock))
        self._clients[sock.fileno()] = client
        self._sel.register(sock, selectors.EVENT_READ, client)

    def _read(self, c: _Client) -> None:
        try:
            data = c.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop(c)
            return
        c.inbuf += data
        while b"\n" in c.inbuf:
            line, _, rest = bytes(c.inbuf).partition(b"\n")
            c.inbuf = bytearray(rest)
            self._answer(c, line)
        if len(c.inbuf) > protocol.MAX_REQUEST_BYTES:
            self.rejected += 1
            c.inbuf.clear()
            self._send(c, protocol.error(
                "too_large", f"request over {protocol.MAX_REQUEST_BYTES} bytes"))

    def _answer(self, c: _Client, line: bytes) -> None:
        self.requests += 1
        try:
            req = protocol.parse_request(line)
        except protocol.ProtocolError as exc:
            self.rejected += 1
            self._send(c, protocol.error(exc.code, exc.message))
            return
        if req["cmd"] == "subscribe":
            if not c.subscribed:
                c.subscribed = True
                self.subscribers += 1
            self._send(c, protocol.ok(subscribed=True))
            return
        try:
            reply = self.handler(req, c.uid)
        except Exception as exc:  # a handler bug must not take the control socket down
            self.log("handler_error", cmd=req.get("cmd"), error=repr(exc))
            reply = protocol.error("internal", f"{type(exc).__name__}: {exc}")
        self._send(c, reply)

    def _send(self, c: _Client, data: bytes) -> None:
        c.outbuf += data
        self._flush(c)

    def _flush(self, c: _Client) -> None:
        if c.sock.fileno() not in self._clients:
            return
        try:
            sent = c.sock.send(c.outbuf) if c.outbuf else 0
        except (BlockingIOError, InterruptedError):
            sent = 0
        except OSError:
            self._drop(c)
            return
        del c.outbuf[:sent]
        events = selectors.EVENT_READ | (selectors.EVENT_WRITE if c.outbuf else 0)
        self._sel.modify(c.sock, events, c)

    def _fan_out(self) -> None:
        if not self._published:
            return
        lines = []
        while self._published:
            lines.append(self._published.popleft())
        payload = b"".join(lines)
        for c in list(self._clients.values()):
            if not c.subscribed:
                continue
            if len(c.outbuf) > _MAX_BACKLOG_BYTES:
                self.log("subscriber_dropped", uid=c.uid, reason="not reading its stream")
                self._drop(c)
                continue
            self._send(c, payload)

    def _drop(self, c: _Client) -> None:
        fd = c.sock.fileno()
        if self._clients.pop(fd, None) is not None and c.subscribed:
            self.subscribers -= 1
        with contextlib.suppress(KeyError, ValueError):
            self._sel.unregister(c.sock)
        c.sock.close()
