"""The control socket server: one I/O thread multiplexing every client with a selector.

Nothing a client sends or fails to read can take `stop` away from the others:

- Every bound is checked before anything is parsed (`protocol.check_bounds`): a line over
  `protocol.MAX_REQUEST_BYTES` is answered `too_large` and skipped up to its newline (a client
  that keeps one line going past `_MAX_DISCARD_BYTES` is dropped).
- Errors stay in their connection: an exception while serving one client drops that client,
  logged, and the server goes on.
- Output is bounded: a client whose unread replies (or samples) would pass `_MAX_OUTPUT_BYTES`
  is disconnected.
- Clients are bounded: `MAX_CLIENTS` ordinary connections, then `RESERVE_CLIENTS` reserve slots
  that serve only `stop` and `abort` (one request, within `RESERVE_GRACE_S`); a reserve slot
  that has sent nothing yet is given to the newest connection, so a `stop` from a new client
  gets through however many idle connections are held open. Beyond that a connection gets one
  `too_many_clients` line and is closed.
- Fairness: per pass of the selector each client gets at most `REQUESTS_PER_PASS` requests and
  one read of at most `READ_CHUNK` bytes, and each client's requests and bytes are
  rate-limited by token buckets; a client over its budget is simply not read (the kernel's
  socket buffer then makes it wait), so a pipelining or newline-flooding client costs the
  control thread, and the loop thread sharing the interpreter, a bounded share.

These rules (slots, reserve, buckets, order) are `admission`'s, a module without sockets or
clocks; this one does the I/O: accepting, framing, the worker thread, the fan-out.
- Slow work (`Offload`: listing runs, preparing a start) runs on a worker thread; requests the
  loop answers (`Waiting`: stop, abort, reset) are polled, so the selector thread never blocks.
  The reply comes back through the selector in request order (one request in flight per client).
- `accept()` failing (EMFILE when file descriptors run out) is logged and retried; one spare
  descriptor is kept to accept and refuse a connection politely meanwhile.
- If the thread dies anyway, `on_crash` is told (the server process then exits non-zero, and
  the daemon treats that like a crash of the loop thread: ramp to zero, stop feeding the
  systemd watchdog, exit non-zero).

The daemon runs this server in a process of its own (`control_process`): nothing a client
sends takes the loop's interpreter lock. Samples arrive through `publish(line)`, a deque
append.
"""

from __future__ import annotations

import collections
import contextlib
import errno
import os
import queue
import re
import selectors
import socket
import stat
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vo2rig.daemon import protocol
from vo2rig.daemon.admission import (
    MAX_CLIENTS,
    REQUESTS_PER_PASS,
    RESERVE_CLIENTS,
    RESERVE_ONLY,
    Admission,
    Budget,
    Refuse,
    reserve_allows,
    reserve_expired,
    serve_order,
)
from vo2rig.errors import Vo2rigError

__all__ = ["MAX_CLIENTS", "RESERVE_CLIENTS", "ControlServer", "Handler", "Offload", "Reply",
           "SocketPathError", "Waiting", "bind_socket", "peer_uid"]

_MAX_OUTPUT_BYTES = 128 * 1024  # unread reply/sample bytes before a client is disconnected
_MAX_DISCARD_BYTES = 16 * 1024  # an oversized line is skipped this far, then dropped
_MAX_JOBS = 16  # offloaded requests queued or running at once
_ACCEPT_PER_PASS = 32
_BACKLOG = 128
_POLL_S = 0.05  # selector timeout when idle: how often published samples are fanned out
_WAIT_POLL_S = 0.005  # selector timeout while a request waits on the loop
_SWEEP_S = 0.02  # token refill, reserve expiry, listener resume
_ACCEPT_PAUSE_S = 0.1  # after accept() failed for want of descriptors
_LOG_EVERY_S = 1.0  # a repeated warning is logged at most this often (with a count)
_MAX_FAILED_PASSES = 50  # consecutive passes failing outside any connection: give up

_BLANK = re.compile(rb"[ \t\r\n]+")


@dataclass
class Offload:
    """A reply computed by `job` on the server's worker thread."""

    job: Callable[[], bytes]


@dataclass
class Waiting:
    """A reply ready once `done` is set (or after `timeout_s`): `reply(done_in_time)`."""

    done: threading.Event
    reply: Callable[[bool], bytes]
    timeout_s: float


Reply = bytes | Offload | Waiting
Handler = Callable[[dict, int], Reply]


class SocketPathError(Vo2rigError):
    """The socket path cannot be used; nothing was removed."""

    code = "socket_path"

    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class _Client:
    __slots__ = ("sock", "fd", "uid", "inbuf", "outbuf", "subscribed", "reserve", "since",
                 "discarding", "discarded", "eof", "closing", "pending", "deadline",
                 "budget", "events", "received")

    def __init__(self, sock: socket.socket, uid: int, reserve: bool, now: float) -> None:
        self.sock = sock
        self.fd = sock.fileno()
        self.uid = uid
        self.inbuf = bytearray()
        self.outbuf = bytearray()
        self.subscribed = False
        self.reserve = reserve
        self.since = now
        self.discarding = False  # skipping the rest of an oversized line
        self.discarded = 0
        self.eof = False  # the peer shut down its side: answer what is buffered, then close
        self.closing = False  # close once the output is flushed
        self.pending: Offload | Waiting | None = None
        self.deadline = 0.0
        self.budget = Budget()
        self.events = 0  # the selector mask registered (0: not registered)
        self.received = 0

    def has_line(self) -> bool:
        return b"\n" in self.inbuf

    @property
    def in_progress(self) -> bool:
        return self.pending is not None

    @property
    def busy(self) -> bool:
        return self.pending is not None or self.closing


def peer_uid(sock: socket.socket) -> int:
    try:
        creds = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
        return struct.unpack("3i", creds)[1]
    except OSError:
        return -1


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISREG, "a regular file"), (stat.S_ISDIR, "a directory"),
                       (stat.S_ISLNK, "a symbolic link"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device")):
        if test(mode):
            return name
    return "not a socket"


def bind_socket(path: Path) -> socket.socket:
    """Listen on `path`. Only a socket no live daemon answers on is removed first; anything else
    there (a file, a directory, a symlink, a live daemon's socket) raises SocketPathError."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SocketPathError(f"{path.parent}: cannot create the socket's directory: "
                              f"{exc.strerror}", 2) from None
    try:
        st: os.stat_result | None = os.lstat(path)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise SocketPathError(f"{path}: {exc.strerror}", 2) from None
    if st is not None:
        if not stat.S_ISSOCK(st.st_mode):
            raise SocketPathError(
                f"{path} exists and is {_kind(st.st_mode)}, not a socket; left untouched "
                "(remove it or choose another --socket / daemon.socket_path)", 2)
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
        probe.settimeout(1.0)
        try:
            probe.connect(str(path))
        except ConnectionRefusedError:
            with contextlib.suppress(FileNotFoundError):
                again = os.lstat(path)
                if (again.st_ino, again.st_dev) == (st.st_ino, st.st_dev):
                    path.unlink()  # a stale socket from a daemon that died
        except OSError as exc:
            reason = ("a live daemon whose backlog is full" if isinstance(exc, BlockingIOError)
                      else exc.strerror or type(exc).__name__)
            raise SocketPathError(f"{path}: cannot tell whether a daemon answers there "
                                  f"({reason}); left untouched", 1) from None
        else:
            raise SocketPathError(f"{path}: another vo2rig daemon is already listening", 1)
        finally:
            probe.close()
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
    old = os.umask(0o117)  # the socket file is created 0660: owner and the service group
    try:
        sock.bind(str(path))
    except OSError as exc:
        sock.close()
        raise SocketPathError(f"{path}: cannot listen: {exc.strerror}", 1) from None
    finally:
        os.umask(old)
    os.chmod(path, 0o660)
    sock.listen(_BACKLOG)
    sock.setblocking(False)
    return sock


_LISTENER = "listener"
_WAKER = "waker"


class ControlServer:
    def __init__(self, path: Path, handler: Handler, log: Callable[..., None],
                 on_crash: Callable[[BaseException], None] | None = None,
                 listener: socket.socket | None = None) -> None:
        """`listener`: the socket already bound at `path` (by `bind_socket`), else bound here."""
        self.path = path
        self.handler = handler
        self.log = log
        self.on_crash = on_crash
        self._listener = listener if listener is not None else bind_socket(path)
        self._inode = os.stat(path).st_ino
        self._sel = selectors.DefaultSelector()
        self._clients: dict[int, _Client] = {}
        self._ready: dict[int, _Client] = {}  # clients with a complete line to answer
        self._waiting: dict[int, _Client] = {}  # clients whose reply waits on the loop
        self._published: collections.deque[bytes] = collections.deque(maxlen=64)
        self._results: collections.deque[tuple[_Client, bytes]] = collections.deque()
        self._jobs: queue.Queue[tuple[_Client, Offload] | None] = queue.Queue()
        self._jobs_in_flight = 0
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._spare_fd: int | None = self._open_spare()
        self._listening = False
        self._listen_resume = 0.0
        self._last_sweep = 0.0
        self._admission = Admission()
        self._logged: dict[str, tuple[float, int]] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._worker: threading.Thread | None = None
        self.error: BaseException | None = None
        self.requests = 0
        self.rejected = 0
        self.refused = 0
        self.dropped = 0
        self.subscribers = 0  # read by the loop thread: publish only when someone listens

    # -- the other threads' side ---------------------------------------------------------------

    def start(self) -> None:
        self._sel.register(self._wake_r, selectors.EVENT_READ, _WAKER)
        self._listen(True)
        self._worker = threading.Thread(target=self._work, name="vo2rig-control-worker",
                                        daemon=True)
        self._worker.start()
        self._thread = threading.Thread(target=self._serve, name="vo2rig-control", daemon=True)
        self._thread.start()

    @property
    def alive(self) -> bool:
        """False once the control thread has ended other than by `close()`."""
        return self._thread is None or self._thread.is_alive() or self._stop.is_set()

    @property
    def has_subscribers(self) -> bool:
        return self.subscribers > 0

    @property
    def client_count(self) -> int:
        return len(self._clients)

    def publish(self, line: bytes) -> None:
        """Called from the loop thread: queue one sample line for the subscribers."""
        self._published.append(line)

    def close(self) -> None:
        self._stop.set()
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._worker is not None:
            self._jobs.put(None)
            self._worker.join(timeout=2.0)
        for c in list(self._clients.values()):
            self._drop(c)
        self._listener.close()
        for s in (self._wake_r, self._wake_w):
            s.close()
        if self._spare_fd is not None:
            os.close(self._spare_fd)
            self._spare_fd = None
        with contextlib.suppress(OSError):  # only our own socket file: never another daemon's
            if os.lstat(self.path).st_ino == self._inode:
                self.path.unlink()

    # -- the I/O thread ------------------------------------------------------------------------

    def _serve(self) -> None:
        failed = 0
        try:
            while not self._stop.is_set():
                try:
                    self._pass()
                    failed = 0
                except Exception as exc:  # outside any one connection (a client's are caught)
                    failed += 1
                    self._warn("control_pass_failed", error=f"{type(exc).__name__}: {exc}")
                    if failed >= _MAX_FAILED_PASSES:
                        raise
                    time.sleep(0.01)
        except BaseException as exc:
            self.error = exc
            self.log("control_thread_died", error=f"{type(exc).__name__}: {exc}")
            if self.on_crash is not None:
                self.on_crash(exc)

    def _pass(self) -> None:
        if self._ready:
            timeout = 0.0
        elif self._waiting:
            timeout = _WAIT_POLL_S
        else:
            timeout = _POLL_S
        events = self._sel.select(timeout)
        now = time.monotonic()
        accept = False
        for key, mask in events:
            if key.data is _LISTENER:
                accept = True  # after the reads: a request that arrived is read before
            elif key.data is _WAKER:  # any new connection can take its slot
                with contextlib.suppress(BlockingIOError):
                    self._wake_r.recv(4096)
            else:
                self._guard(key.data, self._on_events, key.data, mask)
        if accept:
            self._accept(now)
        while self._results:
            c, reply = self._results.popleft()
            self._jobs_in_flight -= 1
            if self._clients.get(c.fd) is c:
                self._guard(c, self._resolve, c, reply)
        for c in list(self._waiting.values()):
            self._guard(c, self._check_waiting, c, now)
        # round robin; the reserve (a new client's stop) first
        for c in serve_order(self._ready.values()):
            if self._clients.get(c.fd) is c:
                self._guard(c, self._process, c)
        if now - self._last_sweep >= _SWEEP_S:
            self._sweep(now)
        self._fan_out()

    def _guard(self, c: _Client, fn: Callable[..., object], *args: Any) -> None:
        """Run one client's step; any error drops that client only."""
        try:
            fn(*args)
        except Exception as exc:
            self._warn("client_error", uid=c.uid, error=f"{type(exc).__name__}: {exc}")
            self._drop(c)

    def _warn(self, event: str, **fields: Any) -> None:
        """Log `event` at most once per _LOG_EVERY_S, with how many were suppressed."""
        now = time.monotonic()
        last, suppressed = self._logged.get(event, (-1e9, 0))
        if now - last < _LOG_EVERY_S:
            self._logged[event] = (last, suppressed + 1)
            return
        self._logged[event] = (now, 0)
        self.log(event, suppressed=suppressed, **fields)

    # -- connections ---------------------------------------------------------------------------

    def _listen(self, on: bool) -> None:
        if on and not self._listening:
            self._sel.register(self._listener, selectors.EVENT_READ, _LISTENER)
        elif not on and self._listening:
            self._sel.unregister(self._listener)
        self._listening = on

    @staticmethod
    def _open_spare() -> int | None:
        try:
            return os.open(os.devnull, os.O_RDONLY | os.O_CLOEXEC)
        except OSError:
            return None

    def _accept(self, now: float) -> None:
        self._admission.begin_pass()
        for _ in range(_ACCEPT_PER_PASS):
            if not self._admission.may_accept():
                return  # the reserve turns over at most half per pass: a stop that came in
                # during the last pass is read before it could be evicted
            try:
                sock, _ = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self._warn("accept_failed", error=f"{errno.errorcode.get(exc.errno or 0, '?')}: "
                           f"{exc.strerror}", clients=len(self._clients))
                if exc.errno in (errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM):
                    self._refuse_with_spare()
                    self._listen(False)  # level-triggered: do not spin on the listener
                    self._listen_resume = now + _ACCEPT_PAUSE_S
                return
            self._admit(sock, now)

    def _refuse_with_spare(self) -> None:
        """Out of descriptors: free the spare one to accept a waiting client and tell it why."""
        if self._spare_fd is None:
            self._spare_fd = self._open_spare()
            return
        os.close(self._spare_fd)
        self._spare_fd = None
        try:
            sock, _ = self._listener.accept()
        except OSError:
            pass
        else:
            self._refuse(sock, "the daemon is out of file descriptors; try again shortly")
        self._spare_fd = self._open_spare()

    def _refuse(self, sock: socket.socket, message: str) -> None:
        self.refused += 1
        with contextlib.suppress(OSError):
            sock.setblocking(False)
            sock.send(protocol.error("too_many_clients", message))
        sock.close()

    def _admit(self, sock: socket.socket, now: float) -> None:
        decision = self._admission.admit(list(self._clients.values()))
        if isinstance(decision, Refuse):
            self._warn("client_refused", reason="client limit", clients=len(self._clients))
            self._refuse(sock, decision.message)
            return
        if decision.evict is not None:
            victim = decision.evict
            self._warn("client_evicted", uid=victim.uid, reason="reserve slot taken over")
            self._refuse_client(victim)
        sock.setblocking(False)
        c = _Client(sock, peer_uid(sock), decision.reserve, now)
        self._clients[c.fd] = c
        self._interest(c)

    def _refuse_client(self, c: _Client) -> None:
        with contextlib.suppress(OSError):
            c.sock.send(protocol.error("too_many_clients", RESERVE_ONLY))
        self._drop(c)

    def _interest(self, c: _Client) -> None:
        want = 0
        if not (c.eof or c.closing) and c.budget.may_read() and len(c.inbuf) <= \
                protocol.MAX_REQUEST_BYTES:
            want |= selectors.EVENT_READ
        if c.outbuf:
            want |= selectors.EVENT_WRITE
        if want == c.events:
            return
        if c.events == 0:
            self._sel.register(c.sock, want, c)
        elif want == 0:
            self._sel.unregister(c.sock)
        else:
            self._sel.modify(c.sock, want, c)
        c.events = want

    def _drop(self, c: _Client) -> None:
        if self._clients.get(c.fd) is c:
            del self._clients[c.fd]
            self.dropped += 1
            if c.subscribed:
                self.subscribers -= 1
        self._ready.pop(c.fd, None)
        self._waiting.pop(c.fd, None)
        if c.events:
            with contextlib.suppress(KeyError, ValueError, OSError):
                self._sel.unregister(c.sock)
            c.events = 0
        c.sock.close()

    def _set_ready(self, c: _Client) -> None:
        """Queue `c` for `_process` (at the back: round robin) if it has something to answer."""
        self._ready.pop(c.fd, None)
        if c.pending is None and not c.closing and c.budget.may_request() and (
                c.has_line() or len(c.inbuf) > protocol.MAX_REQUEST_BYTES):
            self._ready[c.fd] = c

    def _finished(self, c: _Client) -> bool:
        """Close a client that is done (shut down or refused) once its replies are out."""
        if c.outbuf or c.pending is not None:
            return False
        if c.closing or (c.eof and not c.has_line()):
            self._drop(c)
            return True
        return False

    # -- reading and answering -------------------------------------------------------------------

    def _on_events(self, c: _Client, mask: int) -> None:
        if mask & selectors.EVENT_READ:
            self._read(c)
        if mask & selectors.EVENT_WRITE and self._clients.get(c.fd) is c:
            self._flush(c)

    def _read(self, c: _Client) -> None:
        size = c.budget.read_size()
        if size <= 0:
            self._interest(c)
            return
        try:
            data = c.sock.recv(size)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._drop(c)
            return
        if not data:
            c.eof = True
            if not self._finished(c):
                self._set_ready(c)
                self._interest(c)
            return
        c.budget.spend_bytes(len(data))
        c.received += len(data)
        if c.discarding:
            nl = data.find(b"\n")
            if nl < 0:
                c.discarded += len(data)
                if c.discarded > _MAX_DISCARD_BYTES:
                    self._warn("client_dropped", uid=c.uid, reason="endless oversized request")
                    self._drop(c)
                else:
                    self._interest(c)
                return
            c.discarding = False
            data = data[nl + 1:]
        c.inbuf += data
        self._set_ready(c)
        self._interest(c)

    def _process(self, c: _Client) -> None:
        answered = 0
        while answered < REQUESTS_PER_PASS and c.pending is None and not c.closing:
            blank = _BLANK.match(c.inbuf)
            if blank:
                del c.inbuf[:blank.end()]
            nl = c.inbuf.find(b"\n")
            if nl < 0:
                if len(c.inbuf) > protocol.MAX_REQUEST_BYTES:
                    self.rejected += 1
                    c.inbuf.clear()
                    c.discarding, c.discarded = True, 0
                    c.closing = c.reserve  # a reserve slot gets one reply
                    self._send(c, protocol.error(
                        "too_large", f"request over {protocol.MAX_REQUEST_BYTES} bytes"))
                break
            if not c.budget.may_request():
                break
            line = bytes(c.inbuf[:nl])
            del c.inbuf[:nl + 1]
            c.budget.spend_request()
            answered += 1
            self._answer(c, line)
            if self._clients.get(c.fd) is not c:
                return
        if not self._finished(c):
            self._set_ready(c)
            self._interest(c)

    def _answer(self, c: _Client, line: bytes) -> None:
        self.requests += 1
        try:
            req = protocol.parse_request(line)
        except protocol.ProtocolError as exc:
            self.rejected += 1
            self._send(c, protocol.error(exc.code, exc.message))
            return
        cmd = req["cmd"]
        if c.reserve:
            c.closing = True  # one request, then the slot is free again
            if not reserve_allows(cmd):
                self._send(c, protocol.error("too_many_clients", RESERVE_ONLY))
                return
        if cmd == "subscribe":
            if not c.subscribed:
                c.subscribed = True
                self.subscribers += 1
            self._send(c, protocol.ok(subscribed=True))
            return
        try:
            reply = self.handler(req, c.uid)
        except Exception as exc:  # a handler bug must not take the control socket down
            self.log("handler_error", cmd=cmd, error=repr(exc))
            reply = protocol.error("internal", f"{type(exc).__name__}: {exc}")
        if isinstance(reply, Offload):
            if self._jobs_in_flight >= _MAX_JOBS:
                self._send(c, protocol.error("busy", "too many requests in progress; retry"))
                return
            self._jobs_in_flight += 1
            c.pending = reply
            self._jobs.put((c, reply))
        elif isinstance(reply, Waiting):
            c.pending = reply
            c.deadline = time.monotonic() + reply.timeout_s
            self._waiting[c.fd] = c
        else:
            self._send(c, reply)

    def _check_waiting(self, c: _Client, now: float) -> None:
        w = c.pending
        assert isinstance(w, Waiting)
        done = w.done.is_set()
        if done or now >= c.deadline:
            del self._waiting[c.fd]
            self._resolve(c, w.reply(done))

    def _resolve(self, c: _Client, reply: bytes) -> None:
        c.pending = None
        if self._send(c, reply):
            self._set_ready(c)
            self._finished(c)

    def _send(self, c: _Client, data: bytes) -> bool:
        if len(c.outbuf) + len(data) > _MAX_OUTPUT_BYTES:
            self._warn("client_dropped", uid=c.uid,
                       reason="not reading its " + ("stream" if c.subscribed else "replies"))
            self._drop(c)
            return False
        c.outbuf += data
        self._flush(c)
        return self._clients.get(c.fd) is c

    def _flush(self, c: _Client) -> None:
        if c.outbuf:
            try:
                sent = c.sock.send(c.outbuf)
            except (BlockingIOError, InterruptedError):
                sent = 0
            except OSError:
                self._drop(c)
                return
            del c.outbuf[:sent]
        if not self._finished(c):
            self._interest(c)

    # -- periodic --------------------------------------------------------------------------------

    def _sweep(self, now: float) -> None:
        dt = now - self._last_sweep if self._last_sweep else _SWEEP_S
        self._last_sweep = now
        if not self._listening and now >= self._listen_resume:
            if self._spare_fd is None:
                self._spare_fd = self._open_spare()
            self._listen(True)
        for c in list(self._clients.values()):
            if reserve_expired(c, now):
                self._drop(c)  # a reserve slot is for one prompt request
                continue
            if c.budget.refill(dt):
                self._set_ready(c)
            if c.events == 0 or not c.events & selectors.EVENT_READ:
                self._interest(c)

    def _fan_out(self) -> None:
        if not self._published:
            return
        lines = []
        while self._published:
            lines.append(self._published.popleft())
        payload = b"".join(lines)
        for c in list(self._clients.values()):
            if c.subscribed:
                self._guard(c, self._send, c, payload)

    # -- the worker thread -----------------------------------------------------------------------

    def _work(self) -> None:
        while True:
            item = self._jobs.get()
            if item is None:
                return
            c, offload = item
            try:
                reply = offload.job()
            except BaseException as exc:  # the reply says what went wrong; the worker goes on
                self.log("handler_error", error=repr(exc))
                reply = protocol.error("internal", f"{type(exc).__name__}: {exc}")
            self._results.append((c, reply))
            self._wake()

    def _wake(self) -> None:
        with contextlib.suppress(OSError):
            self._wake_w.send(b"\0")
