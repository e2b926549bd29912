"""The loop's sections of the rig config: `loop:` (period, scheduler) and `safety:`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from vo2rig.config.schema import (
    DAY_S,
    DEFLECTION_MAX_UM,
    DEFLECTION_MIN_UM,
    PERIOD_MAX_S,
    PERIOD_MIN_S,
    SOURCE_MAX_A,
    STAGE_MAX_C,
    STAGE_MIN_C,
    num,
)


@dataclass(frozen=True)
class SchedulerConfig:
    # "clock": sleep to absolute deadlines; "driver": the driver's blocking read sets the pace
    pacing: Literal["clock", "driver"] = "clock"
    max_consecutive_overruns: int = num(5, ge=1, le=1000)
    stats_interval_s: float = num(10.0, ge=0.1, le=DAY_S)  # period of the loop-statistics log event
    realtime_priority: int = num(0, ge=0, le=99)  # SCHED_FIFO priority; 0 = normal scheduling
    lock_memory: bool = False
    freeze_gc: bool = True  # gc.freeze() after start-up: no full collections on the tick path
    # Hold a kernel PM QoS request (/dev/cpu_dma_latency) for this wake-up latency while the
    # loop runs: idle CPUs then stay in shallow states (0: they poll) and wake-ups are not
    # delayed by a deep idle exit. null: leave power management alone. Needs write access.
    cpu_latency_us: int | None = num(None, ge=0, le=1_000_000)


@dataclass(frozen=True)
class SafetyConfig:
    temperature_max_C: float = num(90.0, ge=STAGE_MIN_C, le=STAGE_MAX_C)
    temperature_min_C: float = num(5.0, ge=STAGE_MIN_C, le=STAGE_MAX_C)
    deflection_min_um: float = num(-10.0, ge=DEFLECTION_MIN_UM, le=DEFLECTION_MAX_UM)
    deflection_max_um: float = num(80.0, ge=DEFLECTION_MIN_UM, le=DEFLECTION_MAX_UM)
    # within the driver's own limit (the sim's compliance, the board's clamp): see RigConfig
    current_limit_A: float = num(1.2, gt=0, le=SOURCE_MAX_A)
    slew_limit_A_per_s: float = num(2.0, gt=0, le=100)
    film_open_ohm: float = num(2.0e6, gt=0, le=1e9)  # above: the film or its wiring is open
    film_short_ohm: float = num(100.0, ge=0, le=1e6)  # below: shorted
    psd_saturation_V: float = num(9.9, gt=0, le=10.24)  # the PSD amplifier's +-10 V
    stuck_s: float = num(5.0, ge=0.1, le=3600)  # a raw channel bit-identical this long is dead
    # ... when all channels are, or once the plant must have moved it: the current moved this
    # much, or the RTD temperature this much (see vo2rig.loop.safety.Stuck)
    stuck_current_A: float = num(0.1, gt=0, le=SOURCE_MAX_A)
    stuck_temperature_C: float = num(2.0, gt=0, le=50)
    # The measured Peltier current against the command, every tick (vo2rig.loop.safety.
    # ActuatorCheck): `off` only for a driver that cannot measure it (a warning at start).
    actuator_check: Literal["on", "off"] = field(default="on", metadata={"doc": (
        "compare the measured Peltier current with the command every tick; off: the driver "
        "cannot measure it (then required), with a warning at start")})
    actuator_tolerance_A: float = num(0.05, gt=0, le=SOURCE_MAX_A, doc=(
        "the measured current may differ from the command (the last two ticks') this much"))
    actuator_time_s: float = num(0.5, ge=0, le=60, doc=(
        "... for this long before actuator_mismatch trips; a measurement that is no number "
        "(NaN, INF, an overload code) trips at once"))

    def __post_init__(self) -> None:
        if self.temperature_min_C >= self.temperature_max_C:
            raise ValueError("temperature_min_C: expected below temperature_max_C")
        if self.deflection_min_um >= self.deflection_max_um:
            raise ValueError("deflection_min_um: expected below deflection_max_um")
        if self.film_short_ohm >= self.film_open_ohm:
            raise ValueError("film_short_ohm: expected below film_open_ohm")


@dataclass(frozen=True)
class LoopConfig:
    period_s: float = num(0.125, ge=PERIOD_MIN_S, le=PERIOD_MAX_S)
    scheduler: SchedulerConfig = field(default_factory=SchedulerConfig)
