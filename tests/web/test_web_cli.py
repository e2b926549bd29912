"""`vo2rig web`'s command line: a bad or taken address is one line and an exit code."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from _web_helpers import cli

pytestmark = pytest.mark.subprocess


@pytest.mark.parametrize("listen", ["nope", "127.0.0.1:99999", ":8765", "127.0.0.1:x"])
def test_a_malformed_listen_address_is_a_usage_error(listen: str, tmp_path: Path) -> None:
    r = cli("web", "--listen", listen, "--socket", str(tmp_path / "s"))
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"vo2rig: --listen {listen!r}: expected HOST:PORT, e.g. 127.0.0.1:8765"]


def test_a_taken_port_is_one_line_before_any_url(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        r = cli("web", "--listen", f"127.0.0.1:{port}", "--socket", str(tmp_path / "s"))
    assert r.returncode == 1
    assert r.stderr.strip().splitlines() == [
        f"vo2rig: --listen 127.0.0.1:{port}: cannot listen: Address already in use"]
    assert "token=" not in r.stdout
