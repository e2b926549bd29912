"""A reply-rewriting TCP proxy in front of one emulated instrument, for tests.

The driver talks to the proxy's port as to the instrument; the proxy passes every command
on unchanged and every reply back, until it is told to rewrite them: from a chosen time on
(`rewrite(mode, after_s=...)`) a reading's values become NaN, INF, SCPI's not-a-number
9.91E37 or its overload 9.9E37, a whole reply garbage, or nothing comes back at all
(silence). Which role it stands in front of is the test's choice: the role's resource names
the proxy's port. A reading is a reply whose first `;`-separated part is numbers (the
driver's `:FETC?;...;*ESR?`); other replies (*IDN?, :OUTP?, the error queue) pass unchanged
except in `garbage` and `silence`.
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from dataclasses import dataclass, field

MODES = ("pass", "nan", "inf", "9.91e37", "9.9e37", "garbage", "silence")
_VALUE = {"nan": "NAN", "inf": "+INF", "9.91e37": "+9.91000000E+37", "9.9e37": "+9.90000000E+37"}


def _is_reading(line: bytes) -> bool:
    head = line.split(b";", 1)[0]
    if b";" not in line or not head:
        return False
    try:
        [float(v) for v in head.split(b",")]
    except ValueError:
        return False
    return True


@dataclass
class ReplyProxy:
    """Listens on 127.0.0.1:`port` (a free one) and forwards to 127.0.0.1:`target_port`."""

    target_port: int
    port: int = 0
    mode: str = "pass"
    start_at: float = 0.0  # monotonic time the mode takes effect
    rewritten: int = 0  # replies rewritten (or swallowed) so far
    first_rewritten_at: float | None = None  # when the first one left (or was swallowed)
    _listener: socket.socket | None = None
    _socks: list[socket.socket] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def resource(self) -> str:
        return f"TCPIP::127.0.0.1::{self.port}::SOCKET"

    def start(self) -> ReplyProxy:
        lst = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        lst.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        lst.bind(("127.0.0.1", self.port))
        lst.listen(4)
        lst.settimeout(0.1)
        self.port = lst.getsockname()[1]
        self._listener = lst
        threading.Thread(target=self._accept, name="reply-proxy", daemon=True).start()
        return self

    def rewrite(self, mode: str, after_s: float = 0.0) -> None:
        """Rewrite the replies as `mode` from `after_s` seconds from now on."""
        if mode not in MODES:
            raise ValueError(f"mode {mode!r}: expected one of {MODES}")
        with self._lock:
            self.mode, self.start_at = mode, time.monotonic() + after_s
            self.rewritten, self.first_rewritten_at = 0, None

    def close(self) -> None:
        self._stop.set()
        for s in [*self._socks, self._listener]:
            if s is not None:
                with contextlib.suppress(OSError):
                    s.close()

    def __enter__(self) -> ReplyProxy:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the pumps ------------------------------------------------------------------------

    def _accept(self) -> None:
        assert self._listener is not None
        while not self._stop.is_set():
            try:
                client, _ = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            upstream = socket.create_connection(("127.0.0.1", self.target_port), timeout=5)
            for s in (client, upstream):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                s.settimeout(None)
            self._socks += [client, upstream]
            threading.Thread(target=self._commands, args=(client, upstream), daemon=True).start()
            threading.Thread(target=self._replies, args=(upstream, client), daemon=True).start()

    def _commands(self, src: socket.socket, dst: socket.socket) -> None:
        with contextlib.suppress(OSError):
            while data := src.recv(65536):
                dst.sendall(data)
        with contextlib.suppress(OSError):
            dst.shutdown(socket.SHUT_WR)

    def _replies(self, src: socket.socket, dst: socket.socket) -> None:
        buf = b""
        with contextlib.suppress(OSError):
            while data := src.recv(65536):
                buf += data
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    out = self._rewritten(line)
                    if out is not None:
                        dst.sendall(out + b"\n")
        with contextlib.suppress(OSError):
            dst.close()

    def _rewritten(self, line: bytes) -> bytes | None:
        with self._lock:
            mode = self.mode if time.monotonic() >= self.start_at else "pass"
            if mode == "pass" or (mode in _VALUE and not _is_reading(line)):
                return line
            self.rewritten += 1
            if self.first_rewritten_at is None:
                self.first_rewritten_at = time.monotonic()
        if mode == "silence":
            return None
        if mode == "garbage":
            return b"#$%&@!?~^QZXJ#$%&@!?~"
        head, rest = line.split(b";", 1)
        value = _VALUE[mode].encode()
        return b",".join(value for _ in head.split(b",")) + b";" + rest
