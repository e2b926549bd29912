"""Progress of long work (calibration cycles, the reproduction's runs), reported by phase.

The work calls `phase(name, total, unit)` when a phase begins, `advance(done, note)` as it
goes (done in the phase's unit: seconds of the program, or runs; a `note` names a step worth
a line of its own, such as the run just finished) and `end()`; the command line
turns that into a progress bar with elapsed and remaining time on a terminal, or one line
per phase in logs and `--json` (`vo2rig.cli.progress`). `NO_PROGRESS` reports nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

_TICKS_PER_UPDATE = 64  # a cycle listener reports every this many ticks


class Progress(Protocol):
    def phase(self, name: str, total: float, unit: str) -> None: ...

    def advance(self, done: float, note: str = "") -> None: ...

    def end(self) -> None: ...


class NoProgress:
    def phase(self, name: str, total: float, unit: str) -> None:
        pass

    def advance(self, done: float, note: str = "") -> None:
        pass

    def end(self) -> None:
        pass


NO_PROGRESS: Progress = NoProgress()


def run_listener(progress: Progress, t_start: Callable[[], float | None]) -> Callable[[Any], None]:
    """A cycle listener that advances `progress` by the run's time (`rec.t_s` minus the run's
    start, `t_start()`, None before the run began), every few ticks."""
    count = 0

    def listen(rec: Any) -> None:
        nonlocal count
        count += 1
        if count % _TICKS_PER_UPDATE:
            return
        t0 = t_start()
        if t0 is not None:
            progress.advance(max(0.0, rec.t_s - t0))

    return listen
