"""Drivers chosen by config: `driver: {type: sim | serial}`."""

from __future__ import annotations

import time
from dataclasses import replace

from vo2rig.clock import Clock, VirtualClock
from vo2rig.drivers.base import Driver
from vo2rig.drivers.config import SimDriverConfig
from vo2rig.drivers.faults import FaultInjectingDriver, Injection
from vo2rig.drivers.sim import SimDriver


def make_driver(rig, clock: Clock, seed: int | None = None,  # noqa: ANN001 - RigConfig
                delta: float | None = None) -> Driver:
    """The configured driver. `seed` and `delta` apply to the simulated rig only."""
    cfg = rig.driver
    if isinstance(cfg, SimDriverConfig):
        plant = rig.plant
        if delta is not None:
            thermal = replace(plant.thermal, delta_heating=delta, delta_cooling=delta)
            plant = replace(plant, thermal=thermal)
        if seed is not None:
            cfg = replace(cfg, seed=seed)
        driver: Driver = SimDriver(cfg, plant, rig.channels, clock)
        if cfg.faults:
            injections = [Injection(f.kind, f.at_read, f.reads, f.delay_s, f.value)
                          for f in cfg.faults]
            sleep = clock.advance if isinstance(clock, VirtualClock) else time.sleep
            driver = FaultInjectingDriver(driver, injections, sleep=sleep,
                                          excitation_V=rig.channels.divider.excitation_V)
        return driver
    from vo2rig.bridge.config import SerialDriverConfig
    from vo2rig.bridge.serial_driver import SerialDriver

    if isinstance(cfg, SerialDriverConfig):
        return SerialDriver(cfg)  # the board keeps its own time; the loop's clock paces reads
    raise TypeError(f"no driver for {type(cfg).__name__}")
