from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

REPO = Path(__file__).resolve().parents[1]

# CI runs the property tests on a fixed sequence of examples (reproducible verdicts); local
# runs keep exploring new ones, and whatever they find is added as an explicit case.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture
def repo() -> Path:
    return REPO
