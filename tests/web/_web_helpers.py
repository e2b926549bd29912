"""A `vo2rig web` subprocess against a daemon subprocess on the simulated rig, and the system
Chromium for Playwright (Debian's `chromium`; Playwright downloads no browser of its own).

Without Chromium or Playwright the browser tests are skipped as NOT RUN, except under CI=true,
where they fail: `make test` installs both (`make web-deps`, the test extra)."""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "daemon"))

from _daemon_helpers import REPO, Daemon, cli, env, make_config, running_daemon
from _daemon_server import Scripted, serving

__all__ = ["Daemon", "Scripted", "cli", "make_config", "running_daemon", "serving"]

OUT = REPO / "out" / "web"


def chromium_or_skip() -> str:
    """The system Chromium's path, with Playwright importable; else NOT RUN (CI: fail)."""
    why = None
    path = os.environ.get("VO2RIG_CHROMIUM") or shutil.which("chromium") \
        or shutil.which("chromium-browser")
    if path is None:
        why = "no chromium on PATH (install: sudo apt-get install chromium, or `make web-deps`)"
    else:
        try:
            import playwright.sync_api  # noqa: F401
        except ImportError:
            why = "Playwright is not installed (pip install -e '.[test]')"
    if why is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"browser tests cannot run under CI: {why}")
        pytest.skip(f"NOT RUN: {why}")
    assert path is not None
    return path


@dataclass
class Web:
    proc: subprocess.Popen[str]
    url: str  # http://127.0.0.1:PORT
    token: str
    stderr: Path


@contextlib.contextmanager
def running_web(tmp: Path, sock: Path, runs: Path, config: Path,
                *extra: str) -> Iterator[Web]:
    err = tmp / "web.stderr"
    out = tmp / "web.stdout"
    proc = subprocess.Popen(
        [sys.executable, "-m", "vo2rig", "web", "--config", str(config), "--socket", str(sock),
         "--runs-dir", str(runs), "--listen", "127.0.0.1:0", *extra],
        stdout=open(out, "w"), stderr=open(err, "w"), text=True, env=env())  # noqa: SIM115
    try:
        deadline = time.monotonic() + 30.0
        token = None
        port = 0
        while token is None:
            if proc.poll() is not None:
                raise AssertionError(f"vo2rig web exited {proc.returncode}: {err.read_text()}")
            m = re.search(r"http://127\.0\.0\.1:([0-9]+)/\?token=([0-9a-f]+)", out.read_text())
            if m:
                port, token = int(m.group(1)), m.group(2)
            elif time.monotonic() > deadline:
                raise AssertionError("vo2rig web printed no URL")
            else:
                time.sleep(0.05)
        while True:  # the URL is printed once the socket is bound, before uvicorn serves
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 1):
                break
            if proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"vo2rig web did not listen: {err.read_text()}")
            time.sleep(0.05)
        yield Web(proc, f"http://127.0.0.1:{port}", token, err)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
