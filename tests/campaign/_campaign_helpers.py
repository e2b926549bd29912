"""Helpers of the campaign tests: shortened campaign files, the CLI, an in-process pool.

The tests' campaigns calibrate their draws on shortened cycles (`CYCLES`): the same
programs, checks and fits as a campaign's 0.2 C/s, 20 s, 30 s, on about 40 % of the
samples. At 0.5 C/s lab-spread's design draws 0 and 2 follow the standard 85 C cycles and
the weak draw 1 (its stage cannot hold 85 C at the current limit) follows them at its
lowered peak; faster, the stages fall off their references for longer than the program
check allows.
"""

from __future__ import annotations

import concurrent.futures as cf
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vo2rig.campaign.runner import RunStats, _Pool

REPO = Path(__file__).resolve().parents[2]
FAMILY = REPO / "config" / "families" / "lab-spread.yaml"
SMOKE = REPO / "config" / "campaigns" / "robustness-smoke.yaml"
CYCLES = {"rate_C_per_s": 0.5, "hold_s": 5.0, "settle_s": 10.0}
CYCLES_YAML = "rate_C_per_s: 0.5, hold_s: 5.0, settle_s: 10.0"


def smoke_text(*extra: str) -> str:
    """The shipped smoke campaign (its draws, controllers, experiments and overrides), its
    family by absolute path, calibrated on the shortened cycles without the reversal curves
    (the campaign tests with them: `test_campaign_cascade.py`, `test_campaign_spec.py`,
    `tests/experiments/test_batch_calibrate.py`); `extra`: more top-level lines."""
    text = SMOKE.read_text().replace("../families/", f"{FAMILY.parent}/")
    assert "\ncalibration:" not in text and "\nengine:" not in text, "the smoke file changed"
    lines = [f"calibration: {{{CYCLES_YAML}, reversal_curves: false}}", *extra]
    return text + "".join(f"{line}\n" for line in lines)


def run_cli(spec: Path, out: Path, *extra: str,
            check: bool = True) -> subprocess.CompletedProcess[str]:
    """`vo2rig campaign SPEC --json --out OUT EXTRA...`."""
    return subprocess.run([sys.executable, "-m", "vo2rig", "campaign", str(spec), "--json",
                           "--out", str(out), *extra], capture_output=True, text=True,
                          timeout=900, cwd=REPO, check=check)


@dataclass(frozen=True)
class SmokeRun:
    spec: Path  # the campaign file (named robustness-smoke.yaml, as the shipped one)
    out: Path
    doc: dict[str, Any]  # what --json printed


@dataclass(frozen=True)
class BatchRun:
    spec: Path
    out: Path
    killed_calls: list[tuple[str, Any, Any]]  # the tasks run before the stop
    calls: list[tuple[str, Any, Any]]  # those of the run again
    before_points: dict[str, dict[str, Any]]  # points.jsonl when it stopped
    before_calibrations: dict[str, bytes]  # calibrations/*.json when it stopped
    stats: RunStats  # of the run again


class Killed(RuntimeError):
    """The in-process campaign was stopped (`InlinePool.kill`)."""


class InlinePool(_Pool):
    """The runner's tasks run in this process, one when the runner waits for one (the first
    submitted of those it waits for), so a test sees every task and result (`calls`: the
    function's name, the task, the result).

    `kill(fn, task)`: when only tasks it is true of are left, `wait_any` raises Killed
    instead of running them: the campaign stopped before their results came back, having
    saved what had come back before."""

    def __init__(self, slots: int = 2,
                 kill: Callable[[Callable[[Any], Any], Any], bool] | None = None) -> None:
        self.slots = slots
        self.kill = kill
        self.calls: list[tuple[str, Any, Any]] = []
        self._pending: list[tuple[cf.Future[Any], Callable[[Any], Any], Any]] = []

    def submit(self, fn: Callable[[Any], Any], arg: Any) -> cf.Future[Any]:
        fut: cf.Future[Any] = cf.Future()
        self._pending.append((fut, fn, arg))
        return fut

    def wait_any(self, futures: set[Any]) -> set[Any]:
        waited = [p for p in self._pending if p[0] in futures]
        runnable = [p for p in waited if self.kill is None or not self.kill(p[1], p[2])]
        if not runnable:
            raise Killed(f"stopped with {len(waited)} task(s) in flight")
        job = runnable[0]
        self._pending.remove(job)
        fut, fn, arg = job
        result = fn(arg)
        self.calls.append((fn.__name__, arg, result))
        fut.set_result(result)
        return {fut}

    def close(self) -> None:
        self._pending.clear()
