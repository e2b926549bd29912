"""Fixtures of the bridge tests: the emulator on a pty in a thread, backed by a fake rig.

Helpers live in _bridge_helpers.py and _bridge_fakes.py (this directory is on
sys.path in pytest's default import mode, like the rest of the suite).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from _bridge_helpers import VECTORS, Bench, RawClient


@pytest.fixture(scope="session")
def vectors() -> dict[str, Any]:
    return json.loads(VECTORS.read_text())


@pytest.fixture
def bench(tmp_path: Path) -> Iterator[Bench]:
    b = Bench(tmp_path)
    try:
        yield b
    finally:
        b.close()


@pytest.fixture
def client(bench: Bench) -> Iterator[RawClient]:
    c = RawClient(str(bench.link))
    try:
        yield c
    finally:
        c.close()


_HERE = Path(__file__).resolve().parent


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """A test here that takes the emulated board (`bench`, `client`) talks to it over a pty
    on the wall clock: it is a hardware-in-the-loop test, whatever its own marks say."""
    for item in items:
        if _HERE in item.path.parents and {"bench", "client"} & set(
                getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.hil)
            item.add_marker(pytest.mark.wallclock)
