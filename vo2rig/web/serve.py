"""Starting the web process: the settings from the command line, the URL with its token, uvicorn."""

from __future__ import annotations

import ipaddress
import socket
import sys
from pathlib import Path
from typing import Any

import uvicorn

from vo2rig.errors import Vo2rigError
from vo2rig.web.app import Settings, create_app
from vo2rig.web.connections import KEEPALIVE_IDLE_S, protocol_class
from vo2rig.web.link import DaemonLink
from vo2rig.web.security import Guard, allowed_hosts, new_token

DEFAULT_LISTEN = "127.0.0.1:8765"


class ListenError(Vo2rigError, ValueError):
    """--listen is malformed (usage) or its address cannot be bound (`bind=True`)."""

    code = "listen"

    def __init__(self, message: str, bind: bool = False) -> None:
        super().__init__(message)
        self.bind = bind


def parse_listen(text: str) -> tuple[str, int]:
    """`HOST:PORT` (IPv6 as `[::1]:PORT`; port 0: any free one) -> (host, port)."""
    host, sep, port_text = text.rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise ListenError(f"--listen {text[:80]!r}: expected HOST:PORT, e.g. {DEFAULT_LISTEN}")
    host = host.removeprefix("[").removesuffix("]")
    return host, int(port_text)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def bind(host: str, port: int) -> socket.socket:
    """The listening socket, bound before anything is printed: a taken port is one message."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except OSError as exc:
        raise ListenError(f"--listen {host}:{port}: cannot resolve {host!r}: {exc}",
                          bind=True) from None
    family, _, _, _, addr = infos[0]
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(addr)
        sock.listen(128)
    except OSError as exc:
        sock.close()
        raise ListenError(f"--listen {url_host(host)}:{port}: cannot listen: "
                          f"{exc.strerror or exc}", bind=True) from None
    sock.set_inheritable(True)
    return sock


def server_config(app: Any, **bounds: float) -> Any:
    """uvicorn's settings for the app: its HTTP/1.1 protocol with the connection bounds of
    `vo2rig.web.connections` (`bounds`: `stall_timeout_s`, `header_timeout_s`)."""
    return uvicorn.Config(app, log_level="warning", timeout_graceful_shutdown=2,
                          access_log=False, http=protocol_class(**bounds),
                          timeout_keep_alive=KEEPALIVE_IDLE_S)


def serve(socket_path: Path, listen: str, runs_dir: Path | None,
          experiments_dir: Path | tuple[Path, ...] | None,
          config_error: str | None, read_only_open: bool, rig: Any = None,
          controller_dirs: tuple[Path, ...] = (), curve: tuple[Any, Any] | None = None,
          reach: Any = None) -> int:
    host, port = parse_listen(listen)
    sock = bind(host, port)
    port = int(sock.getsockname()[1])
    token = new_token()
    guard = Guard(token, allowed_hosts(url_host(host), port), read_only_open)
    link = DaemonLink(socket_path)
    app = create_app(Settings(socket_path, guard, runs_dir, experiments_dir, config_error, rig,
                              controller_dirs, curve, reach), link)
    if not is_loopback(host):
        print(f"vo2rig web: WARNING: listening on {host}, not loopback: anyone who can reach "
              "it can watch (with --read-only-open) and, with the token, control the rig",
              file=sys.stderr)
    print(f"vo2rig web: daemon socket {socket_path}", flush=True)
    shown = socket.gethostname() if host in ("0.0.0.0", "::") else url_host(host)
    print(f"vo2rig web: open http://{shown}:{port}/?token={token}", flush=True)
    link.start()
    try:
        server = uvicorn.Server(server_config(app))
        server.run(sockets=[sock])
        return 0 if server.started else 1
    finally:
        link.close()
        sock.close()
