"""Fault commands for an emulator's serve loop (the board on a pty, the LAN instruments).

`CommandChannel` carries text command lines to the thread that runs a selector
loop: from file descriptors (stdin, a control FIFO) and from other threads
(`command()`, which waits for the answer), through a wake-up pipe. Each line
goes to the emulator's `apply(line) -> answer` on the loop's thread; a line
read from a descriptor has its answer emitted as one JSON-able mapping.
"""

from __future__ import annotations

import contextlib
import os
import selectors
import threading
from collections import deque
from collections.abc import Callable


class CommandChannel:
    def __init__(self, sel: selectors.BaseSelector, apply: Callable[[str], str],
                 emit: Callable[[dict[str, object]], None]) -> None:
        self._sel = sel
        self._apply = apply
        self._emit = emit
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._queue: deque[tuple[str, threading.Event | None, list[str]]] = deque()
        self._fds: dict[int, bytearray] = {}
        self._closed = False
        sel.register(self._wake_r, selectors.EVENT_READ, self)

    def add_fd(self, fd: int) -> None:
        """Read command lines from `fd` (stdin, a FIFO) until it ends."""
        os.set_blocking(fd, False)
        self._fds[fd] = bytearray()
        self._sel.register(fd, selectors.EVENT_READ, self)

    def wake(self) -> None:
        """Make the loop's select return (after a stop request, a queued command)."""
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")

    def command(self, line: str, wait: bool = True) -> str:
        """Queue `line` for the loop; its answer (waits up to 5 s), or "queued"."""
        done = threading.Event() if wait else None
        answer: list[str] = []
        self._queue.append((line, done, answer))
        self.wake()
        if done is not None and not done.wait(timeout=5.0):
            return "error: emulator not responding"
        return answer[0] if answer else "queued"

    def handle(self, key: selectors.SelectorKey) -> bool:
        """Serve a selector event if it is this channel's; True if it was."""
        if key.data is not self:
            return False
        if key.fd == self._wake_r:
            with contextlib.suppress(BlockingIOError):
                os.read(self._wake_r, 4096)
        else:
            self._read(int(key.fd))
        return True

    def run_pending(self) -> None:
        """Apply the lines other threads queued (on the loop's thread)."""
        while self._queue:
            line, done, answer = self._queue.popleft()
            answer.append(self._apply(line))
            if done is not None:
                done.set()

    def _read(self, fd: int) -> None:
        try:
            data = os.read(fd, 4096)
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if not data:  # EOF: stop reading this source, keep serving
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(fd)
            self._fds.pop(fd, None)
            return
        buf = self._fds[fd]
        buf += data
        while b"\n" in buf:
            raw, _, rest = bytes(buf).partition(b"\n")
            buf[:] = rest
            text = raw.decode("utf-8", "replace")
            answer = self._apply(text)
            if answer:
                self._emit({"command": text.strip(), "ok": not answer.startswith("error"),
                            "detail": answer})

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(fd)
            with contextlib.suppress(OSError):
                os.close(fd)
