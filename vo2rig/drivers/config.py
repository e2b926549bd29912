"""The simulated driver's section of the rig config: `driver: {type: sim, ...}`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from vo2rig.config.schema import num


@dataclass(frozen=True)
class FaultConfig:
    """A scheduled fault for drills and tests (see vo2rig.drivers.faults)."""

    kind: Literal["drop", "delay", "nan", "open", "short", "stuck", "error", "disconnect", "hot",
                  "watchdog"]
    at_read: int = num(0, ge=0)
    reads: int = num(1, ge=1)
    delay_s: float = num(0.0, ge=0)
    value: float = 0.0


@dataclass(frozen=True)
class SimDriverConfig:
    TYPE_TAG = "sim"
    seed: int | None = None  # None: plant.seed
    start_C: float | None = num(None, ge=-20, le=120)  # None: the plant's initial temperature
    faults: tuple[FaultConfig, ...] = field(default_factory=tuple)
