"""Progress of long commands on the terminal or as lines (see vo2rig.experiments.progress).

Progress always goes to stderr, the result to stdout, and the result is printed only once
the last phase has ended. Three forms, by who reads stderr:

- a person at a terminal (stderr a TTY, no `--json`): a tqdm bar per phase with elapsed and
  remaining time, redrawn in place;
- a log or a pipe (stderr not a TTY, no `--json`; `make demo 2>&1 | tee`): plain lines
  `vo2rig: <phase>: ...`, one when a phase starts, one per noted step and one when it ends,
  written with stdout flushed first, so in a stream shared with stdout each line lands
  where it happened and never inside the result (a table is printed after them, whole);
- a program (`--json`): one JSON line per phase start and end and per noted step
  (`{"event": "progress", "phase": ..., "done": ..., "total": ..., "elapsed_s": ...,
  "remaining_s": ...}`), so stdout keeps the one JSON result and stderr stays parseable.

Plain lines rather than JSON in a log: a person reads the log, and JSON lines between the
tables of a text result are what made `make demo 2>&1 | tee` unreadable.
"""

from __future__ import annotations

import json
import sys
import time
from typing import IO, Any


def _eta(done: float, total: float, elapsed: float) -> float | None:
    if done <= 0 or total <= 0:
        return None
    return max(0.0, elapsed * (total - done) / done)


class BarProgress:
    """A tqdm bar per phase (on stderr)."""

    def __init__(self, stream: IO[str] | None = None) -> None:
        self.stream = stream or sys.stderr
        self._bar: Any = None

    def phase(self, name: str, total: float, unit: str) -> None:
        # here: tqdm costs 0.08 s, only a drawn bar needs it
        from tqdm import tqdm

        self.end()
        fmt = ("{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} " + unit +
               " [{elapsed} elapsed, {remaining} left]{postfix}")
        self._bar = tqdm(total=total, desc=name, file=self.stream, bar_format=fmt,
                         dynamic_ncols=True, mininterval=0.2, leave=True)

    def advance(self, done: float, note: str = "") -> None:
        bar = self._bar
        if bar is None:
            return
        if note:
            bar.set_postfix_str(note, refresh=False)
        bar.update(min(done, bar.total) - bar.n)

    def end(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


class _Lines:
    """A phase's name, total and unit, and when it started, for progress told in lines."""

    def __init__(self, stream: IO[str] | None = None, clock: Any = time.monotonic) -> None:
        self.stream = stream or sys.stderr
        self.clock = clock
        self._name: str | None = None
        self._total = 0.0
        self._unit = ""
        self._done = 0.0
        self._started = 0.0


class LineProgress(_Lines):
    """One JSON line per phase start and end and per noted step."""

    def _line(self, state: str, note: str = "") -> None:
        elapsed = self.clock() - self._started
        remaining = 0.0 if state == "done" else _eta(self._done, self._total, elapsed)
        line = {"event": "progress", "phase": self._name, "state": state,
                "done": round(self._done, 3), "total": round(self._total, 3),
                "unit": self._unit, "elapsed_s": round(elapsed, 2),
                "remaining_s": None if remaining is None else round(remaining, 2)}
        if note:
            line["note"] = note
        print(json.dumps(line), file=self.stream, flush=True)

    def phase(self, name: str, total: float, unit: str) -> None:
        self.end()
        self._name, self._total, self._unit = name, float(total), unit
        self._done, self._started = 0.0, self.clock()
        self._line("started")

    def advance(self, done: float, note: str = "") -> None:
        if self._name is None:
            return
        self._done = min(float(done), self._total)
        if note:
            self._line("step", note)

    def end(self) -> None:
        if self._name is not None:
            self._done = self._total
            self._line("done")
            self._name = None


class TextProgress(_Lines):
    """Plain lines for a log: `vo2rig: <phase>: ...` when a phase starts, per noted step and
    when it ends; stdout is flushed before each, so a shared stream keeps their order."""

    def _line(self, text: str) -> None:
        sys.stdout.flush()
        print(f"vo2rig: {self._name}: {text}", file=self.stream, flush=True)

    def phase(self, name: str, total: float, unit: str) -> None:
        self.end()
        # a word in the plural (`run` -> `runs`), a symbol as it is (`s`)
        plural = f"{unit}s" if len(unit) > 2 and not unit.endswith("s") and total != 1 else unit
        self._name, self._total, self._unit = name, float(total), plural
        self._started = self.clock()
        self._line(f"started, {self._total:g} {plural}")

    def advance(self, done: float, note: str = "") -> None:
        if self._name is None or not note:
            return
        elapsed = self.clock() - self._started
        self._line(f"{min(float(done), self._total):g}/{self._total:g} {self._unit}, "
                   f"{duration(elapsed)}: {note}")

    def end(self) -> None:
        if self._name is not None:
            self._line(f"done, {self._total:g} {self._unit} in "
                       f"{duration(self.clock() - self._started)}")
            self._name = None


def for_command(json_output: bool, stream: IO[str] | None = None
                ) -> BarProgress | LineProgress | TextProgress:
    """A bar on a terminal, JSON lines with --json, plain lines otherwise (module doc)."""
    stream = stream or sys.stderr
    if json_output:
        return LineProgress(stream)
    if stream.isatty():
        return BarProgress(stream)
    return TextProgress(stream)


def bar(fraction: float, width: int = 24) -> str:
    """A text bar for one-shot output (`status`): [#########---------------]."""
    fraction = min(1.0, max(0.0, fraction))
    n = int(round(fraction * width))
    return "[" + "#" * n + "-" * (width - n) + "]"


def duration(seconds: float | None) -> str:
    """1:02:03, 2:03 or 3.2 s."""
    if seconds is None:
        return "-"
    if seconds < 60:
        return f"{seconds:.1f} s"
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"
