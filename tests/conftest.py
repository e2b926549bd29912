from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

from _hypothesis_budget import FAST_MAX_EXAMPLES

REPO = Path(__file__).resolve().parents[1]

# CI runs the property tests on a fixed sequence of examples (reproducible verdicts); local
# runs keep exploring new ones, and whatever they find is added as an explicit case.
# No per-example deadline: on a loaded machine an example taking 200 ms says nothing about
# the code (speed is measured under bench/).
settings.register_profile("local", deadline=None)
settings.register_profile("ci", derandomize=True, print_blob=True, deadline=None)
# `make test-fast`: fewer examples where a test does not set its own number
settings.register_profile("fast", max_examples=FAST_MAX_EXAMPLES, deadline=None)
if os.environ.get("CI"):
    settings.load_profile("ci")
elif os.environ.get("VO2RIG_HYPOTHESIS_PROFILE") == "fast":
    settings.load_profile("fast")
else:
    settings.load_profile("local")


@pytest.fixture
def repo() -> Path:
    return REPO


# Session fixtures that compute for seconds (H-infinity synthesis, calibration recordings and
# fits): a test that takes one is `slow`, left out of `make test-fast` like the tests marked so.
SLOW_FIXTURES = frozenset({
    "synth_dir", "designs", "synth_film", "synth_major", "synth_minor", "synth_result",
    "film_major", "film_minor", "film_minor_inner", "film_result",
})


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
