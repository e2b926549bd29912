"""The service tier: vo2rig installed by the README's install section in a booted container.

Needs root, debootstrap and systemd-nspawn (`make service-deps` installs the packages when
root). Without them the tier is skipped and a NOT RUN banner ends the test output; with CI=true
the missing tier is an error instead, so CI cannot pass without it.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from _service_fixture import (
    ARTIFACTS,
    DAQ,
    LAB_USER,
    OTHER_USER,
    REPO,
    Board,
    Service,
    checkout_files,
)
from _service_install import install_script
from _service_root import CACHE, booted, ensure_root, missing_tools

_not_run: list[str] = []
_ran: list[str] = []  # what the booted tier did, for the closing summary
HOST_CA = "/etc/ssl/certs/ca-certificates.crt"


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "service: boots systemd in a container (root, "
                            "debootstrap, systemd-nspawn); part of `make test`")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    here = Path(__file__).parent
    for item in items:
        if here in Path(str(item.fspath)).parents:
            item.add_marker(pytest.mark.service)


def pytest_terminal_summary(terminalreporter: Any) -> None:
    for line in _ran:
        terminalreporter.write_line(line, bold=True)
    if _not_run:
        bar = "!" * 78
        terminalreporter.write_line(bar, red=True, bold=True)
        terminalreporter.write_line(f"SERVICE TIER NOT RUN: {_not_run[0]}", red=True, bold=True)
        terminalreporter.write_line("run `make test` as root (it installs debootstrap and "
                                    "systemd-container) to boot the unit under systemd",
                                    red=True, bold=True)
        terminalreporter.write_line(bar, red=True, bold=True)


def _unavailable() -> str | None:
    if os.geteuid() != 0:
        return "not root (systemd-nspawn and debootstrap need root)"
    missing = missing_tools()
    if missing:
        return f"missing {', '.join(missing)} (packages debootstrap, systemd-container)"
    return None


@pytest.fixture(scope="session")
def service() -> Iterator[Service]:
    reason = _unavailable()
    if reason:
        _not_run.append(reason)
        if os.environ.get("CI") == "true":
            pytest.fail(f"service tier cannot run under CI: {reason}", pytrace=False)
        pytest.skip(f"service tier NOT RUN: {reason}")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (CACHE / "pip").mkdir(parents=True, exist_ok=True)
    (CACHE / "work").mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    pristine = ensure_root(ARTIFACTS / "debootstrap.log")
    work = Path(tempfile.mkdtemp(prefix="session-", dir=CACHE / "work"))
    board = Board(work)
    binds = [(str(CACHE / "pip"), "/root/.cache/pip"), (board.pty, DAQ)]
    try:
        with booted(work / "c", pristine, binds) as c:
            # the machine's own set-up, as on any bench PC: its name resolves, and pip trusts
            # the certificate authorities this network needs (the host's bundle)
            c.run('echo "127.0.1.1 $(hostname)" >> /etc/hosts', check=True)
            if Path(HOST_CA).is_file():
                c.write(HOST_CA, Path(HOST_CA).read_text())
                c.write("/etc/pip.conf", f"[global]\ncert = {HOST_CA}\n")
            c.run(f"useradd -m -s /bin/bash {LAB_USER} && useradd -m -s /bin/bash {OTHER_USER}"
                  f" && echo '{LAB_USER} ALL=(ALL) NOPASSWD: ALL' > /etc/sudoers.d/{LAB_USER}",
                  check=True)
            # the checkout, as the lab engineer has it: in their home directory
            dest = c.root / "home" / LAB_USER / "vo2rig"
            for f in checkout_files():
                (dest / f).parent.mkdir(parents=True, exist_ok=True)
                (dest / f).write_bytes((REPO / f).read_bytes())
                (dest / f).chmod((REPO / f).stat().st_mode & 0o777)
            c.write(f"/home/{LAB_USER}/install.sh", install_script())
            c.run(f"chown -R {LAB_USER}: /home/{LAB_USER}", check=True)
            t1 = time.monotonic()
            r = c.run("cd ~/vo2rig && bash ~/install.sh", user=LAB_USER, timeout=900)
            install_s = time.monotonic() - t1
            log = r.stdout + r.stderr
            (ARTIFACTS / "install.log").write_text(log)
            if r.returncode != 0:
                journal = c.run("journalctl -u vo2rig --no-pager -n 60").stdout
                pytest.fail(f"the README's install section failed (exit {r.returncode}):\n"
                            f"{log[-4000:]}\n--- journal ---\n{journal}", pytrace=False)
            _ran.append(f"service tier ran: systemd booted as PID 1 in a container "
                        f"(root ready + boot {t1 - t0:.1f} s), the README's install section "
                        f"in {install_s:.1f} s; logs in {ARTIFACTS}")
            svc = Service(c, board, log, install_s)
            yield svc
            (ARTIFACTS / "journal.txt").write_text(
                c.run("journalctl --no-pager -b").stdout)
    finally:
        board.close()
        shutil.rmtree(work, ignore_errors=True)
