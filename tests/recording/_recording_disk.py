"""Disk-full doubles for run-record tests: a real small tmpfs (root) and a fault-injecting
writer (anyone).

`FaultyDisk` replaces the `os` and `open` the record writer uses. While `full` is set,
calls that need new space (write, fallocate, creating a file) fail with `errno`
(ENOSPC by default), as a full filesystem refuses them; writing into space already
allocated (pwrite, ftruncate, fsync, rename) still works, as on a real full disk, unless
`everything` is set (an EIO disk). The flag can live in a file (`flag`), so a daemon
subprocess can be driven from the test.
"""

from __future__ import annotations

import builtins
import contextlib
import errno as errno_mod
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vo2rig.recording import writer

_NEEDS_SPACE = ("write", "posix_fallocate")
_IN_PLACE = ("pwrite", "ftruncate", "fsync", "replace", "rename")


class FaultyDisk:
    def __init__(self, flag: Path | None = None, err: int = errno_mod.ENOSPC,
                 everything: bool = False, only: tuple[str, ...] | None = None) -> None:
        self.flag = flag
        self.only = only  # fail just these calls (e.g. ("fsync",))
        self._full = False
        self.err = err
        self.everything = everything
        self.refused = 0

    @property
    def full(self) -> bool:
        return self._full or (self.flag is not None and self.flag.exists())

    @full.setter
    def full(self, value: bool) -> None:
        self._full = value

    def _refuse(self, what: str) -> None:
        self.refused += 1
        raise OSError(self.err, os.strerror(self.err), what)

    def __getattr__(self, name: str) -> Any:
        real = getattr(os, name)
        failing = (name in self.only if self.only is not None else
                   name in _NEEDS_SPACE or (name in _IN_PLACE and self.everything))
        if failing:
            def call(*args: Any, **kwargs: Any) -> Any:
                if self.full:
                    self._refuse(name)
                return real(*args, **kwargs)
            return call
        return real

    def builtin_open(self, file: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        if self.full and self.only is None and any(c in mode for c in "wax+"):
            self._refuse(f"open {file}")
        return builtins.open(file, mode, *args, **kwargs)

    def install(self) -> None:
        writer.os = self  # type: ignore[assignment]
        writer.open = self.builtin_open  # type: ignore[attr-defined]


def uninstall() -> None:
    writer.os = os
    with contextlib.suppress(AttributeError):
        del writer.open  # type: ignore[attr-defined]


@contextlib.contextmanager
def small_tmpfs(path: Path, size: str = "2m") -> Iterator[Path]:
    """Mount a tmpfs of `size` at `path` (root only), unmounted afterwards."""
    path.mkdir(parents=True, exist_ok=True)
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                   check=True, capture_output=True)
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False, capture_output=True)


def fill(fs: Path) -> Path:
    """Fill the filesystem of `fs` with one file until it refuses more."""
    filler = fs / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    chunk = b"\0" * 65536
    try:
        while True:
            try:
                if os.write(fd, chunk) < len(chunk):
                    continue  # the last partial chunk: the next write is refused
            except OSError as exc:
                if exc.errno != errno_mod.ENOSPC:
                    raise
                break
    finally:
        os.close(fd)
    return filler


def free_bytes(fs: Path) -> int:
    st = os.statvfs(fs)
    return st.f_bavail * st.f_frsize


IS_ROOT = os.geteuid() == 0
REPO = Path(__file__).resolve().parents[2]
LAUNCHER = Path(__file__).resolve().parent / "_recording_faulty_vo2rig.py"


@dataclass
class Disk:
    """A runs directory whose filesystem a test can fill and free."""

    kind: str  # "tmpfs" (a real 2 MB filesystem) or "injected" (FaultyDisk)
    runs: Path
    fill: Callable[[], None]
    free: Callable[[], None]
    command: list[str]  # the `vo2rig` command line that writes through this disk
    env: dict[str, str]  # what that command needs in its environment


@contextlib.contextmanager
def full_disk(kind: str, tmp: Path, err: str = "ENOSPC",
              everything: bool = False) -> Iterator[Disk]:
    env = {"PYTHONPATH": str(REPO)}
    if kind == "tmpfs":
        with small_tmpfs(tmp / "fs") as fs:
            fillers: list[Path] = []

            def free() -> None:
                for f in fillers:
                    f.unlink(missing_ok=True)

            yield Disk(kind, fs / "runs", lambda: fillers.append(fill(fs)), free,
                       [sys.executable, "-m", "vo2rig"], env)
        return
    flag = tmp / "disk-full"
    faulty = FaultyDisk(flag, err=getattr(errno_mod, err), everything=everything)
    faulty.install()  # for this process; a subprocess runs `command`
    try:
        yield Disk(kind, tmp / "runs", flag.touch, lambda: flag.unlink(missing_ok=True),
                   [sys.executable, str(LAUNCHER)],
                   {**env, "VO2RIG_TEST_DISK_FULL": str(flag), "VO2RIG_TEST_DISK_ERRNO": err,
                    "VO2RIG_TEST_DISK_EVERYTHING": "1" if everything else "0"})
    finally:
        uninstall()
