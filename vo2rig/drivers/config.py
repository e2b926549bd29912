"""The `driver:` section for the simulated rig, and the fault kinds it can inject.

`FaultKind` is the one list of injectable faults: the config's `faults:`
entries are validated against it, and `vo2rig.drivers.faults` acts on it.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

from vo2rig.config.schema import num


class FaultKind(enum.StrEnum):
    """What `vo2rig.drivers.faults.FaultInjectingDriver` can do to a read (see there)."""

    DROP = "drop"  # the read times out (DriverError)
    DELAY = "delay"  # the read blocks for `delay_s` first (on the wrapper's clock)
    NAN = "nan"  # the film voltage is NaN
    OPEN = "open"  # the film reads as an open circuit (divider at its excitation)
    SHORT = "short"  # the film reads as a short (0 V)
    STUCK = "stuck"  # every channel repeats the last good sample bit for bit
    ERROR = "error"  # the read raises DriverError("injected driver error")
    DISCONNECT = "disconnect"  # every read and write from then on raises DriverError
    HOT = "hot"  # the RTD reads as `value` ohms (e.g. an over-temperature)
    WATCHDOG = "watchdog"  # the board's watchdog flag is set in the sample


# The schema checks `kind` against the enumeration's values (one message naming them all).
if TYPE_CHECKING:
    FaultKindName = str
else:
    FaultKindName = Literal[tuple(k.value for k in FaultKind)]


@dataclass(frozen=True)
class FaultConfig:
    """A scheduled fault for drills and tests: `kind` from read `at_read` for `reads` reads."""

    kind: FaultKindName  # stored as the FaultKind
    at_read: int = num(0, ge=0)  # 0-based index of the first affected read
    reads: int = num(1, ge=1)
    delay_s: float = num(0.0, ge=0)
    value: float = 0.0

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "kind", FaultKind(self.kind))
        except ValueError:
            raise ValueError(f"unknown fault kind {self.kind!r}; expected one of "
                             f"{', '.join(FaultKind)}") from None

    def active(self, n: int) -> bool:
        return self.at_read <= n < self.at_read + self.reads


@dataclass(frozen=True)
class SimDriverConfig:
    TYPE_TAG = "sim"
    seed: int | None = None  # None: plant.seed
    start_C: float | None = num(None, ge=-20, le=120)  # None: the plant's initial temperature
    faults: tuple[FaultConfig, ...] = field(default_factory=tuple)
