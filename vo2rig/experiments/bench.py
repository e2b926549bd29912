"""The composition root: one rig config made runnable.

`Bench` is the application's assembly. It opens the configured driver
(`driver: {type: sim | serial}`) on an injected clock, builds the self-sensing
estimator, the safety layer, the cycle, the scheduler and the runner, and a
`Session` that turns (experiment, controller, overrides) into runs bound to
their records. The daemon, `vo2rig simulate` and `vo2rig calibrate` each
build one; only the clock and who calls `runner.run` differ.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from vo2rig.clock import Clock, VirtualClock
from vo2rig.config.rig import LoadedConfig, RigConfig
from vo2rig.drivers.base import Driver
from vo2rig.drivers.config import SimDriverConfig
from vo2rig.drivers.faults import FaultInjectingDriver
from vo2rig.drivers.sim import SimDriver
from vo2rig.experiments.session import PreparedRun, Session, resolve_runs_dir
from vo2rig.loop.cycle import ControlCycle, Estimator
from vo2rig.loop.runner import LoopRunner
from vo2rig.loop.safety import OutputLimiter, Safety
from vo2rig.loop.scheduler import Scheduler
from vo2rig.sensing.estimator import Estimator as SelfSensingEstimator
from vo2rig.sensing.model_file import SensingModels, load_models


class NoEstimator:
    """Stands in while no self-sensing model exists (calibration, system identification)."""

    valid = True
    fault: str | None = None

    def reset(self) -> None:
        pass

    def update(self, resistance_ohm: float) -> float:
        return float("nan")


def make_driver(rig: RigConfig, clock: Clock, seed: int | None = None,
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
            sleep = clock.advance if isinstance(clock, VirtualClock) else time.sleep
            driver = FaultInjectingDriver(driver, cfg.faults, sleep=sleep,
                                          excitation_V=rig.channels.divider.excitation_V)
        return driver
    from vo2rig.bridge.config import SerialDriverConfig
    from vo2rig.bridge.serial_driver import SerialDriver

    if isinstance(cfg, SerialDriverConfig):
        return SerialDriver(cfg)  # the board keeps its own time; the loop's clock paces reads
    raise TypeError(f"no driver for {type(cfg).__name__}")


def load_sensing_models(loaded: LoadedConfig) -> SensingModels | None:
    """The rig's self-sensing models, or None while no calibration has written them."""
    path = loaded.resolve(loaded.rig.sensing.model_file)
    if not path.exists():
        return None
    return load_models(path)


class Bench:
    def __init__(self, loaded: LoadedConfig, clock: Clock, *, driver: Driver | None = None,
                 runs_dir: str | None = None, log: Callable[..., None] | None = None,
                 sim_seed: int | None = None, delta: float | None = None,
                 self_sensing: bool = True, background_finalise: bool = False) -> None:
        self.loaded = loaded
        self.rig = rig = loaded.rig
        self.clock = clock
        self.log = log or (lambda event, **kw: None)
        # Without self-sensing (calibration) the loop runs on the PSD and RTD alone.
        self.models = load_sensing_models(loaded) if self_sensing else None
        self.estimator: Estimator = (
            SelfSensingEstimator(self.models, rig.sensing) if self.models else NoEstimator()
        )
        self.driver = driver or make_driver(rig, clock, seed=sim_seed, delta=delta)
        self.cycle = ControlCycle(self.driver, rig.channels, self.estimator,
                                  Safety(rig.safety, self_sensing=self.models is not None),
                                  OutputLimiter(rig.safety, rig.loop.period_s), log=self.log)
        self.scheduler = Scheduler(clock, rig.loop.period_s, rig.loop.scheduler)
        self.runner = LoopRunner(self.cycle, self.scheduler, log=self.log)
        self.session = Session(loaded, resolve_runs_dir(loaded, runs_dir), self.models,
                               log=self.log, sim_seed=sim_seed, delta=delta,
                               background_finalise=background_finalise,
                               clock="virtual" if isinstance(clock, VirtualClock) else "wall")

    @property
    def runs_dir(self) -> Path:
        return self.session.runs_dir

    @property
    def current(self) -> PreparedRun | None:
        """The run the daemon started last, until its record is finalised."""
        return self.session.current

    @current.setter
    def current(self, prepared: PreparedRun | None) -> None:
        self.session.current = prepared

    def prepare(self, name: str, controller: str | None = None,
                overrides: dict[str, Any] | None = None, seed: int | None = None) -> PreparedRun:
        """Validate and build a run; raises ConfigError or UnknownController, starts nothing."""
        return self.session.prepare(name, controller, overrides, seed)

    def open(self) -> None:
        self.driver.open()

    def close(self) -> None:
        self.driver.safe()
        self.driver.close()
        self.session.close()  # joins the finalisers
