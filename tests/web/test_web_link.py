"""The web process's link to the daemon, against an in-process control server: however many
HTTP requests come in, it holds at most two connections, and `stop` from another client still
gets through at once; the daemon going away and coming back is followed."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pytest
from starlette.testclient import TestClient

from vo2rig.daemon import protocol
from vo2rig.web.app import Settings, create_app
from vo2rig.web.link import DaemonLink
from vo2rig.web.security import Guard, allowed_hosts

from _web_helpers import serving

pytestmark = pytest.mark.wallclock
BASE = "http://127.0.0.1:8765"
HEADERS = {"Authorization": "token tk", "Origin": BASE}


def _until(pred: Any, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def _app(path: Path, link: DaemonLink) -> TestClient:
    settings = Settings(path, Guard("tk", allowed_hosts("127.0.0.1", 8765)), path.parent)
    return TestClient(create_app(settings, link), base_url=BASE, raise_server_exceptions=False)


def test_many_browsers_cost_the_daemon_two_connections_and_stop_gets_through(
        tmp_path: Path) -> None:
    with serving(tmp_path) as srv:
        link = DaemonLink(srv.path, status_every_s=0.05)
        got: list[dict[str, Any]] = []
        link.add_listener(got.append)
        link.start()
        try:
            assert _until(lambda: link.status is not None and srv.server.subscribers == 1)
            client = _app(srv.path, link)
            most = [0]
            stop_s: list[float] = []
            done = threading.Event()

            def watch() -> None:
                while not done.is_set():
                    most[0] = max(most[0], srv.server.client_count)
                    time.sleep(0.005)

            def browser() -> None:
                for i in range(15):
                    if i % 3:
                        assert client.get("/api/status", headers=HEADERS).status_code == 200
                    else:
                        r = client.post("/api/stop", headers=HEADERS)
                        assert r.status_code == 200, r.text

            watcher = threading.Thread(target=watch)
            watcher.start()
            browsers = [threading.Thread(target=browser) for _ in range(8)]
            for t in browsers:
                t.start()
            time.sleep(0.2)
            for _ in range(3):  # another client's stop, while the browsers are at it
                dt, reply = srv.timed({"cmd": "stop"})
                assert reply["ok"]
                stop_s.append(dt)
            for t in browsers:
                t.join(timeout=60)
            done.set()
            watcher.join()
            # the link's two, plus the test's own stop connection at most
            assert most[0] <= 3, f"{most[0]} connections at once"
            assert max(stop_s) < 1.0, f"stop took {max(stop_s):.2f} s"
            assert srv.handler.calls.count("stop") == 8 * 5 + 3
            srv.server.publish(protocol.encode({"t_s": 1.0, "state": "idle"}))
            assert _until(lambda: {"t_s": 1.0, "state": "idle"} in got)
        finally:
            link.close()


def test_daemon_down_is_reported_and_followed_when_it_comes_back(tmp_path: Path) -> None:
    path = tmp_path / "control.sock"
    link = DaemonLink(path, status_every_s=0.05)
    link.start()
    try:
        assert _until(lambda: link.down is not None and "no daemon" in link.down)
        client = _app(path, link)
        body = client.get("/api/status", headers=HEADERS).json()
        assert body["daemon"] == "down" and "no daemon" in body["down_reason"]
        r = client.post("/api/stop", headers=HEADERS)
        assert r.status_code == 503 and r.json()["error"]["code"] == "daemon_down"
        with serving(tmp_path):
            assert _until(lambda: link.status is not None and link.down is None)
            assert client.post("/api/stop", headers=HEADERS).status_code == 200
        assert _until(lambda: link.status is None)  # gone again
    finally:
        link.close()
