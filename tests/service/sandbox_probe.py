"""Run inside the service's sandbox (systemd-run with the unit's properties): what it can reach.

Arguments: directories (can a file be created there?), `open:DEVICE` (can it be opened
read-write?), `list:DIRECTORY` (what is in it). Prints one JSON object with the answers (ok or
the errno name), and which address families a socket can be opened in.
"""

from __future__ import annotations

import errno
import json
import os
import socket
import sys


def _can_write(directory: str) -> str:
    path = os.path.join(directory, f".probe-{os.getpid()}")
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as exc:
        return errno.errorcode.get(exc.errno or 0, str(exc.errno))
    os.close(fd)
    os.unlink(path)
    return "ok"


def _can_socket(family: int, kind: int) -> str:
    try:
        socket.socket(family, kind).close()
    except OSError as exc:
        return errno.errorcode.get(exc.errno or 0, str(exc.errno))
    return "ok"


def _can_open(dev: str) -> str:
    try:
        fd = os.open(dev, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError as exc:
        return errno.errorcode.get(exc.errno or 0, str(exc.errno))
    os.close(fd)
    return "ok"


def _list(directory: str) -> list[str] | str:
    try:
        return sorted(os.listdir(directory))
    except OSError as exc:
        return errno.errorcode.get(exc.errno or 0, str(exc.errno))


def main(argv: list[str]) -> int:
    dirs, devs, listed = [], [], []
    for a in argv:
        if a.startswith("list:"):
            listed.append(a[5:])
        elif a.startswith("open:"):
            devs.append(a[5:])
        else:
            dirs.append(a)
    families = {"AF_UNIX": (socket.AF_UNIX, socket.SOCK_STREAM),
                "AF_INET": (socket.AF_INET, socket.SOCK_STREAM),
                "AF_INET6": (socket.AF_INET6, socket.SOCK_DGRAM),
                "AF_NETLINK": (socket.AF_NETLINK, socket.SOCK_RAW),
                "AF_PACKET": (socket.AF_PACKET, socket.SOCK_DGRAM)}
    print(json.dumps({
        "uid": os.getuid(),
        "write": {d: _can_write(d) for d in dirs},
        "socket": {name: _can_socket(*fk) for name, fk in families.items()},
        "open": {d: _can_open(d) for d in devs},
        "home": _list("/home"),
        "list": {d: _list(d) for d in listed},
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
