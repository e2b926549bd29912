"""If the control thread dies anyway, the daemon acts as for a loop crash: the watchdog pings stop,
the run ramps to zero and is closed `stopped`, the process exits 1 (systemd restarts it)."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from vo2rig.config.rig import load_config
from vo2rig.daemon.service import Daemon
from vo2rig.recording import load_run

from _daemon_helpers import make_config

# tier: see "Tests and checks" in the README
pytestmark = [pytest.mark.subprocess, pytest.mark.wallclock]


class Boom(BaseException):
    """Not an Exception: gets past every per-connection guard, as a real bug of the server might."""


def _ask(path: Path, obj: dict[str, Any], timeout: float = 5.0) -> dict[str, Any]:
    with socket.socket(socket.AF_UNIX) as s:
        s.settimeout(timeout)
        s.connect(str(path))
        s.sendall((json.dumps(obj) + "\n").encode())
        return json.loads(s.makefile("rb").readline())


def test_control_thread_death_stops_the_run_and_the_watchdog_and_exits_1(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    notify = tmp_path / "notify.sock"
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    listener.bind(str(notify))
    listener.settimeout(0.1)
    monkeypatch.setenv("NOTIFY_SOCKET", str(notify))
    monkeypatch.setenv("WATCHDOG_USEC", "200000")
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    events: list[tuple[str, dict[str, Any]]] = []
    daemon = Daemon(load_config(str(make_config(tmp_path))), tmp_path / "control.sock",
                    str(tmp_path / "runs"), lambda event, **kw: events.append((event, kw)))
    messages: list[tuple[float, str]] = []
    died_at: list[float] = []
    done = threading.Event()

    def listen() -> None:
        while not done.is_set():
            with contextlib.suppress(TimeoutError):
                messages.append((time.monotonic(), listener.recv(4096).decode()))

    failures: list[BaseException] = []

    def drive() -> None:
        try:
            inject()
        except BaseException as exc:
            failures.append(exc)
            daemon.shutdown.set()

    def inject() -> None:
        path = tmp_path / "control.sock"
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            try:
                if _ask(path, {"cmd": "status"})["ok"]:
                    break
            except OSError:
                time.sleep(0.05)
        # the first start in a process imports the control stack: slow on a loaded machine
        reply = _ask(path, {"cmd": "start", "experiment": "multisine", "controller": "pid"},
                     timeout=60.0)
        assert reply["ok"], reply
        time.sleep(2.0)

        def broken(timeout: float | None = None) -> list:
            raise Boom("selector state corrupted")

        assert daemon.server is not None
        died_at.append(time.monotonic())
        daemon.server._sel.select = broken  # type: ignore[method-assign]

    threads = [threading.Thread(target=listen), threading.Thread(target=drive)]
    for t in threads:
        t.start()
    try:
        code = daemon.run()
    finally:
        done.set()
        for t in threads:
            t.join(timeout=30.0)
        listener.close()
    assert not failures, failures
    assert code == 1
    names = [e for e, _ in events]
    assert "control_thread_died" in names and "control_lost" in names
    assert names.index("control_lost") < names.index("exit")
    pings = [t for t, m in messages if m == "WATCHDOG=1"]
    assert [t for t in pings if t < died_at[0]], "no pings before"
    assert [t for t in pings if t > died_at[0] + 0.3] == []  # pings stopped at once
    run_dir = next((tmp_path / "runs").iterdir())
    run = load_run(run_dir)
    assert run.meta["outcome"] == "stopped"
    assert run["current_A"][-1] == 0.0
    assert daemon.bench.driver.rig.thermal.current_A == 0.0  # type: ignore[attr-defined]
