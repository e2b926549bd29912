"""The `waveform` experiment's reference: a CSV file of (time, value) or an expression of t.

The CSV: one `time_s,value` pair per line, times in seconds from the waveform's start
(increasing, the first at 0 or later), values in the mode's unit (um or C); an optional
header line, `#` comments and blank lines are skipped. Between two rows the reference is
interpolated linearly at the tick; before the first row it is the first value, after the last
the last. Files are bounded (1 MiB, `MAX_ROWS` rows); an error names the file, line and
column. The expression is `vo2rig.experiments.expression`.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from vo2rig.config.schema import ConfigError

MAX_BYTES = 1024 * 1024
MAX_ROWS = 100_000


def read_waveform_csv(path: Path, shown: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(times, values) of a waveform CSV; a ConfigError names `shown` (the file as the user
    gave it), the line and the column of the first problem."""
    try:
        if not path.is_file():
            raise ConfigError(shown, "", "no such waveform file (expected a CSV file in the "
                              "experiments directory)")
        if path.stat().st_size > MAX_BYTES:
            raise ConfigError(shown, "", f"larger than {MAX_BYTES // 1024} KiB")
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError(shown, "", "not UTF-8 text") from None
    except OSError as exc:
        raise ConfigError(shown, "", f"cannot read: {exc.strerror or exc}") from None
    times: list[float] = []
    values: list[float] = []
    seen_data = False
    for n, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        cells = [c.strip() for c in body.split(",")]
        if not seen_data and not _is_number(cells[0]):
            seen_data = True  # a header line
            continue
        seen_data = True
        if len(cells) != 2:
            raise ConfigError(shown, f"line {n}", f"expected 2 columns (time_s, value), got "
                              f"{len(cells)}")
        row = []
        for col, cell in enumerate(cells, start=1):
            if not _is_number(cell):
                raise ConfigError(shown, f"line {n}, column {col}",
                                  f"expected a number, got {cell[:40]!r}")
            row.append(float(cell))
        t, v = row
        if t < 0:
            raise ConfigError(shown, f"line {n}, column 1", f"expected a time >= 0 s, got {t:g}")
        if times and t <= times[-1]:
            raise ConfigError(shown, f"line {n}, column 1", f"expected times increasing, got "
                              f"{t:g} after {times[-1]:g}")
        times.append(t)
        values.append(v)
        if len(times) > MAX_ROWS:
            raise ConfigError(shown, f"line {n}", f"more than {MAX_ROWS} rows")
    if len(times) < 1:
        raise ConfigError(shown, "", "no (time_s, value) rows")
    return tuple(times), tuple(values)


def _is_number(text: str) -> bool:
    if len(text) > 64:
        return False
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


@dataclass
class WaveformProgram:
    """A reference from samples (interpolated) or a function of t, after an unscored hold of
    its first value for `initial_s`."""

    duration: float  # the waveform's own length, after the hold
    mode: str = "deflection"
    times: Sequence[float] = ()
    values: Sequence[float] = ()
    function: Callable[[float], float] | None = None
    initial_s: float = 0.0
    _t: list[float] = field(init=False, repr=False)
    _v: list[float] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._t, self._v = list(self.times), list(self.values)

    @property
    def duration_s(self) -> float:
        return self.initial_s + self.duration

    @property
    def scored_from_s(self) -> float:
        return self.initial_s

    def value(self, t: float) -> float:
        """The waveform at `t` seconds from its own start."""
        if self.function is not None:
            return self.function(max(0.0, t))
        ts, vs = self._t, self._v
        if t <= ts[0]:
            return vs[0]
        i = bisect.bisect_right(ts, t)
        if i >= len(ts):
            return vs[-1]
        w = (t - ts[i - 1]) / (ts[i] - ts[i - 1])
        return vs[i - 1] + w * (vs[i] - vs[i - 1])

    def reference(self, t_s: float) -> float:
        return self.value(t_s - self.initial_s)

    def disturbance(self, t_s: float) -> float:
        return 0.0
