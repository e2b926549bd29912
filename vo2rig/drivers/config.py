"""The simulated driver's section of the rig config: `driver: {type: sim, ...}`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from vo2rig.config.schema import SEED_MAX, STAGE_MAX_C, STAGE_MIN_C, num


@dataclass(frozen=True)
class FaultConfig:
    """A scheduled fault for drills and tests (see vo2rig.drivers.faults)."""

    kind: Literal["drop", "delay", "nan", "open", "short", "stuck", "error", "disconnect", "hot",
                  "watchdog"]
    at_read: int = num(0, ge=0, le=10**9)
    reads: int = num(1, ge=1, le=10**9)
    delay_s: float = num(0.0, ge=0, le=60)
    value: float = num(0.0, ge=-1e9, le=1e9)  # the raw channel value (ohm for `hot`)


@dataclass(frozen=True)
class SimDriverConfig:
    TYPE_TAG = "sim"
    seed: int | None = num(None, ge=0, le=SEED_MAX)  # None: plant.seed
    # None: the plant's initial temperature
    start_C: float | None = num(None, ge=STAGE_MIN_C, le=STAGE_MAX_C)
    faults: tuple[FaultConfig, ...] = num((), max_items=100)
