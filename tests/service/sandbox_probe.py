"""Run inside the service's sandbox (systemd-run with the unit's properties): what it can reach.

Prints one JSON object: for each path whether a file could be created there, for each address
family whether a socket could be opened, and for each device whether it could be opened.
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


def main(argv: list[str]) -> int:
    dirs, devs = [], []
    for a in argv:
        (devs if a.startswith("/dev/") else dirs).append(a)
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
        "home": sorted(os.listdir("/home")) if os.path.isdir("/home") else None,
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
