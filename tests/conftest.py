from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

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




# Longest first (under pytest-xdist --dist loadgroup a group goes to one worker as a whole):
# the two containers' groups are scheduled before everything else, so neither starts last.
FIRST_GROUPS = ("fresh-machine", "service")


@pytest.hookimpl(tryfirst=True)  # before `-m` deselects by the marks
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


class _LongestFirst:
    @pytest.hookimpl(trylast=True)  # after the folders' conftests have put their groups
    def pytest_collection_modifyitems(self, items: list[pytest.Item]) -> None:
        def rank(item: pytest.Item) -> int:
            mark = item.get_closest_marker("xdist_group")
            group = mark.args[0] if mark and mark.args else None
            return FIRST_GROUPS.index(group) if group in FIRST_GROUPS else len(FIRST_GROUPS)
        items.sort(key=rank)


def pytest_configure(config: pytest.Config) -> None:
    config.pluginmanager.register(_LongestFirst(), "vo2rig-longest-first")


# The closing table of the test run: each tier's tests, their summed time and the wall span from
# the first start to the last end (under pytest-xdist the tiers overlap), so the change that
# grows CI is visible. A test's tier is its first mark in this order, else "fast".
TIERS = ("service", "hil", "subprocess", "wallclock", "slow")


def pytest_terminal_summary(terminalreporter: Any) -> None:
    spans: dict[str, list[float]] = {}
    for reports in terminalreporter.stats.values():
        for rep in reports:
            start, stop = getattr(rep, "start", None), getattr(rep, "stop", None)
            if start is None or stop is None or not hasattr(rep, "keywords"):
                continue
            tier = next((t for t in TIERS if t in rep.keywords), "fast")
            s = spans.setdefault(tier, [math.inf, -math.inf, 0.0, 0.0])
            s[0], s[1] = min(s[0], start), max(s[1], stop)
            s[2] += stop - start
            s[3] += rep.when == "call"
    if not spans:
        return
    terminalreporter.write_line("tier         tests   summed s   wall span s")
    for tier in ("fast", *reversed(TIERS)):
        if tier in spans:
            a, b, total, n = spans[tier]
            terminalreporter.write_line(f"{tier:12s} {n:5.0f} {total:10.1f} {b - a:13.1f}")


# The package's built-in rig directory is what the wheel ships: no test may change it (a test
# that designs or calibrates on the built-in rig would). Checked over the whole run.
DEFAULTS = REPO / "vo2rig" / "defaults"
_defaults_before: dict[str, bytes] = {}


def _defaults_files() -> dict[str, bytes]:
    return {str(p.relative_to(DEFAULTS)): p.read_bytes() for p in sorted(DEFAULTS.rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts}


def pytest_sessionstart(session: pytest.Session) -> None:
    if not hasattr(session.config, "workerinput"):
        _defaults_before.update(_defaults_files())


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if hasattr(session.config, "workerinput") or not _defaults_before:
        return
    after = _defaults_files()
    changed = sorted(k for k in {*after, *_defaults_before}
                     if after.get(k) != _defaults_before.get(k))
    if changed:
        session.config.get_terminal_writer().line(
            f"the tests changed the package's defaults (vo2rig/defaults): {', '.join(changed)}",
            red=True, bold=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
