"""Opening the files of a run record without following symlinks: the one place every
reader of a record (`load_run`, the catalogue, `vo2rig report`, `open_run`, the web) goes.

A file in a run directory is read only when it is a regular file there: a symlink (even one
pointing at another file of the same record), a FIFO, a device or a directory under a
record file's name is refused with one `ConfigError` naming the file, and nothing behind a
link is opened. The final path component is opened with O_NOFOLLOW, so a link swapped in
after a check is refused too.
"""

from __future__ import annotations

import errno
import json
import os
import stat
from pathlib import Path
from typing import IO, Any

from vo2rig.config.schema import ConfigError

LINK_REFUSED = "a symlink: the files of a run record are not followed through links"
_FLAGS = os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC


def open_record_file(path: str | os.PathLike[str]) -> IO[bytes] | None:
    """The record file at `path` opened for binary reading; None when it does not exist.

    Raises ConfigError naming the file when it is a symlink, not a regular file, or cannot
    be opened."""
    source = str(path)
    try:
        fd = os.open(path, _FLAGS)
    except FileNotFoundError:
        return None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ConfigError(source, "", LINK_REFUSED) from None
        raise ConfigError(source, "", f"cannot read: {exc.strerror or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise ConfigError(source, "", "not a regular file")
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return open(fd, "rb", closefd=True)


def read_record_bytes(path: str | os.PathLike[str]) -> bytes | None:
    """The bytes of a record file; None when it does not exist; ConfigError as above."""
    f = open_record_file(path)
    if f is None:
        return None
    try:
        with f:
            return f.read()
    except OSError as exc:
        raise ConfigError(str(path), "", f"cannot read: {exc.strerror or exc}") from None


def read_record_text(path: str | os.PathLike[str]) -> str | None:
    """The UTF-8 text of a record file; None when it does not exist; ConfigError when it is
    refused (see above) or is not UTF-8 text."""
    data = read_record_bytes(path)
    if data is None:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(str(path), "", f"corrupt: not UTF-8 text (byte {exc.start})") from None


def read_record_json(path: str | os.PathLike[str]) -> Any:
    """The JSON document of a record file; None when it does not exist; ConfigError when it
    is refused or is not JSON."""
    text = read_record_text(path)
    if text is None:
        return None
    try:
        return json.loads(text)
    except ValueError as exc:
        raise ConfigError(str(path), "", f"corrupt: not JSON ({exc})") from None


def is_record_file(path: Path) -> bool:
    """True when `path` is a regular file itself (not a symlink to one)."""
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False
