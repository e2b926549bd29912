"""The test environment is exactly the lock: what CI proved is what `make venv` installs."""

from __future__ import annotations

import subprocess
import sys

import pytest

from _lockfile import LOCK, UV_LOCK, differences, pins, venv_pins

pytestmark = pytest.mark.subprocess


def test_the_venv_holds_exactly_the_locked_versions() -> None:
    freeze = subprocess.run([sys.executable, "-m", "pip", "freeze", "--all",
                             "--exclude-editable"], capture_output=True, text=True, check=True,
                            timeout=120).stdout
    assert differences(pins(freeze), venv_pins()) == []


def test_every_locked_package_has_hashes_and_the_lock_names_its_command() -> None:
    text = LOCK.read_text()
    assert "make lock" in text.splitlines()[1]
    locked = pins(text)
    assert {"numpy", "scipy", "control", "slycot", "mypy", "ruff", "pytest", "setuptools",
            "pytest-xdist"} <= set(locked)
    blocks = [b for b in text.split("\n") if b and not b.startswith((" ", "#"))]
    assert len(blocks) == len(locked)
    for name in locked:
        i = next(i for i, line in enumerate(text.splitlines())
                 if line.lower().replace("_", "-").startswith(f"{name}=="))
        assert "--hash=sha256:" in text.splitlines()[i + 1], name


def test_the_installer_is_one_hashed_release_apart_from_the_lock() -> None:
    text = UV_LOCK.read_text()
    assert "make lock" in text.splitlines()[1]
    assert list(pins(text)) == ["uv"]
    assert "--hash=sha256:" in text.splitlines()[3]
    # one version of a package in the venv: uv is not also resolved into the lock
    assert "uv" not in pins(LOCK.read_text())


def test_differences_name_what_is_off() -> None:
    assert differences({"a": "1", "pip": "9"}, {"a": "1"}) == []
    assert differences({"a": "2"}, {"a": "1"}) == ["a: locked 1, installed 2"]
    assert differences({}, {"a": "1"}) == ["a: locked 1, installed nothing"]
    assert differences({"a": "1", "b": "3"}, {"a": "1"}) == ["b==3 installed, not in the lock"]
    assert pins("Foo_Bar==1.0 \\\n    --hash=sha256:x\n# c==1\n") == {"foo-bar": "1.0"}
