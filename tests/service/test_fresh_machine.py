"""The fresh-machine tier: the README's two commands in a freshly booted Debian root.

A newcomer's machine has Python, make and the package registries, and nothing of vo2rig's.
This tier boots the service tier's cached pristine root (an overlay on it: every run starts
from the same fresh root), copies the checkout in (in CI a clean clone of the commit under
test), and runs there, as root as on the project's machines: `make demo` (the first of the
README's commands, verbatim), then `make lint` and `make test-fast` (the set-up and the first
tiers of the second; its other tiers need the cross compiler, Chromium and a container of
their own, which the host tiers run). Everything they install comes from the lock and the
package registries; the caches of the registry's files are the host's (not of an
environment: every run makes its venv anew, hashes checked): pip's is kept for the tier,
uv's is the host's own, so the container downloads nothing the host's `make venv` already
has.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from _lockfile import differences, pins, venv_pins
from _service_fixture import ARTIFACTS, REPO, copy_checkout
from _service_root import CACHE, Container, booted, ensure_root

HOST_CA = "/etc/ssl/certs/ca-certificates.crt"
README = REPO / "README.md"
HOME = "/root/vo2rig"


def readme_commands() -> list[str]:
    """The commands of the README's first code block, as a newcomer reads them."""
    m = re.search(r"^```sh\n(.*?)^```", README.read_text(), re.S | re.M)
    assert m, "README.md has no ```sh block"
    return [line.split("#", 1)[0].strip() for line in m.group(1).splitlines()
            if line.split("#", 1)[0].strip()]


def uv_cache() -> Path:
    """The host's own uv cache (the one `make venv` just filled: the container's venv links
    nothing from it, it copies the same hash-checked wheels), else one kept for the tier."""
    uv = Path(sys.executable).parent / "uv"
    if uv.is_file():
        r = subprocess.run([str(uv), "cache", "dir"], capture_output=True, text=True,
                           timeout=30)
        if r.returncode == 0 and r.stdout.strip():
            return Path(r.stdout.strip())
    return CACHE / "uv"


@pytest.fixture(scope="module")
def fresh(service_available: None) -> Iterator[Container]:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    caches = [(CACHE / "pip", "/root/.cache/pip"), (uv_cache(), "/root/.cache/uv")]
    for host, _ in caches:
        host.mkdir(parents=True, exist_ok=True)
    (CACHE / "work").mkdir(parents=True, exist_ok=True)
    pristine = ensure_root(ARTIFACTS / "debootstrap.log")
    work = Path(tempfile.mkdtemp(prefix="fresh-", dir=CACHE / "work"))
    try:
        with booted(work / "c", pristine, [(str(h), inside) for h, inside in caches]) as c:
            if Path(HOST_CA).is_file():  # the network's certificate authorities, as the host
                c.write(HOST_CA, Path(HOST_CA).read_text())
                c.write("/etc/pip.conf", f"[global]\ncert = {HOST_CA}\n")
            copy_checkout(c.root / HOME.lstrip("/"))
            yield c
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _step(c: Container, command: str, timeout: float, log: list[str]) -> float:
    t0 = time.monotonic()
    r = c.run(f"cd {HOME} && {command}", timeout=timeout)
    took = time.monotonic() - t0
    out = r.stdout + r.stderr
    log.append(f"$ {command}   ({took:.1f} s, exit {r.returncode})\n{out}")
    (ARTIFACTS / "fresh-machine.log").write_text("\n".join(log))
    assert r.returncode == 0, f"`{command}` on the fresh machine exited {r.returncode}:\n" \
                              f"{out[-4000:]}"
    return took


# the whole set-up of a new machine (the lock's ~150 packages into a venv, the demo's 30 runs
# and 9 figures, lint, the fast tier) in one test: the suite's 300 s per test is too short for
# it on a loaded 2-core machine; the CI's own 600 s bound still holds the whole run
@pytest.mark.timeout(600)
def test_the_readme_commands_set_up_and_pass_on_a_fresh_machine(
        fresh: Container, fresh_report: Any) -> None:
    commands = readme_commands()
    assert commands[:2] == ["make demo", "make test"], commands
    # a fresh machine: no venv, no interpreter but Debian's, nothing of vo2rig's installed
    assert fresh.run(f"test ! -e {HOME}/.venv && ! command -v vo2rig").returncode == 0
    log: list[str] = []
    times = {cmd: _step(fresh, cmd, timeout, log) for cmd, timeout in
             (("make demo", 900), ("make lint", 300), ("make test-fast", 300))}
    # what `make demo` promises: the table beside the paper's and the figures
    table = fresh.run(f"cat {HOME}/out/reproduce/table.md").stdout
    assert "| paper PID |" in table and "| sim cascade |" in table, table[:500]
    for fig in ("step", "multisine", "multisine-noise"):
        assert (fresh.root / HOME.lstrip("/") / "out" / "reproduce" / f"{fig}.png").is_file()
    # the venv holds the lock's versions (and the installer's), checked inside as on any
    # machine
    freeze = fresh.run(f"{HOME}/.venv/bin/python -m pip freeze --all --exclude-editable").stdout
    assert differences(pins(freeze), venv_pins()) == []
    fresh_report.append("fresh-machine tier ran in a booted Debian root: "
                        + ", ".join(f"{k} {v:.0f} s" for k, v in times.items()))
