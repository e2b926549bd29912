"""The `sim` driver: the simulated rig behind the Driver interface, on an injected clock.

Each read or write first advances the physics to the clock's present, so the
same driver runs as fast as the CPU allows on a virtual clock and in real
time on the wall clock.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import ClassVar

from vo2rig.clock import Clock
from vo2rig.drivers.base import DriverError, Health, RawSample
from vo2rig.drivers.config import SimDriverConfig
from vo2rig.plant.config import PlantConfig
from vo2rig.sensing.config import ChannelsConfig


class SimDriver:
    """Registered as `sim`. Besides the contract's keyword arguments it takes `plant`
    (the rig's `plant:` section; the registry passes it to drivers that accept it)."""

    simulated: ClassVar[bool] = True
    measures_current: ClassVar[bool] = True  # the simulated source's own current
    Options: ClassVar[type] = SimDriverConfig

    def __init__(
        self,
        options: SimDriverConfig | None = None,
        plant: PlantConfig | None = None,
        channels: ChannelsConfig | None = None,
        clock: Clock | None = None,
        *,
        seed: int | None = None,
        delta: float | None = None,
    ) -> None:
        if clock is None:
            raise TypeError("SimDriver needs a clock (the rig advances to clock.now())")
        from vo2rig.plant.rig import SimRig  # the physics (numpy) only when a rig is built

        cfg = options or SimDriverConfig()
        plant = plant or PlantConfig()
        if delta is not None:  # the plant family's draw: both time constants shift alike
            thermal = replace(plant.thermal, delta_heating=delta, delta_cooling=delta)
            plant = replace(plant, thermal=thermal)
        if seed is not None:
            cfg = replace(cfg, seed=seed)
        self.cfg = cfg
        self.clock = clock
        self.rig = SimRig(plant, channels or ChannelsConfig(), cfg.seed)
        self._sample = RawSample()
        self._open = False
        self.reads = 0
        self.writes = 0

    def open(self) -> None:
        """Start the rig at rest; opening an open driver (a fault reset) changes nothing."""
        if self._open:
            return
        self.rig.reset(self.clock.now(), self.cfg.start_C)
        self._open = True

    def _advance(self) -> None:
        if not self._open:
            raise DriverError("sim driver is not open")
        self.rig.advance_to(self.clock.now())

    def read(self) -> RawSample:
        self._advance()
        self.reads += 1
        return self.rig.sample(self._sample)

    def write(self, current_A: float) -> None:
        if not math.isfinite(current_A):
            raise DriverError(f"sim driver: refusing to command a current of {current_A!r} A")
        self._advance()
        self.writes += 1
        self.rig.set_current(current_A)

    def safe(self) -> None:
        self.rig.set_current(0.0)

    def close(self) -> None:
        self.rig.set_current(0.0)
        self._open = False

    def health(self) -> Health:
        return Health(
            ok=self._open,
            detail="simulated rig" if self._open else "closed",
            counters={"reads": self.reads, "writes": self.writes},
        )
