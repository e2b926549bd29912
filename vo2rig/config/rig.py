"""The rig config: one YAML file, turned into frozen, validated objects at load.

Lookup order: `--config`, else `$VO2RIG_CONFIG`, else `./config/rig.yaml`, else
`/etc/vo2rig/rig.yaml`. Relative paths inside the file (model and controller
files, the runs directory) are resolved against the file's own directory.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from vo2rig.config.files import read_yaml
from vo2rig.config.schema import ConfigError, build
from vo2rig.control.config import ControlConfig, TemperatureControlConfig
from vo2rig.daemon.config import DaemonConfig
from vo2rig.drivers.config import DriverSection
from vo2rig.loop.config import LoopConfig, SafetyConfig
from vo2rig.plant.config import PlantConfig
from vo2rig.recording.config import RecordingConfig
from vo2rig.sensing.config import ChannelsConfig, SensingConfig

DEFAULT_LOCATIONS = (Path("config/rig.yaml"), Path("/etc/vo2rig/rig.yaml"))


@dataclass(frozen=True)
class RigConfig:
    rig_id: str = "sim-rig"
    loop: LoopConfig = field(default_factory=LoopConfig)
    driver: DriverSection = field(default_factory=DriverSection)
    channels: ChannelsConfig = field(default_factory=ChannelsConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    recording: RecordingConfig = field(default_factory=RecordingConfig)
    daemon: DaemonConfig = field(default_factory=DaemonConfig)
    temperature_control: TemperatureControlConfig = field(
        default_factory=TemperatureControlConfig)

    def __post_init__(self) -> None:
        period = self.loop.period_s
        step = self.plant.thermal.internal_step_s
        if step > period / 8 + 1e-12:
            raise ValueError(
                f"plant.thermal.internal_step_s: expected at most loop.period_s / 8 = "
                f"{period / 8:g}, got {step:g}"
            )
        if step < period / 1024 - 1e-12:
            raise ValueError(
                f"plant.thermal.internal_step_s: expected at least loop.period_s / 1024 = "
                f"{period / 1024:g}, got {step:g}"
            )
        thermal = self.plant.thermal
        steps = thermal.dead_time_s / step
        if abs(steps - round(steps)) > 1e-9:
            # the simulated transport delay is a delay line of whole internal steps
            raise ValueError(f"plant.thermal.dead_time_s: expected a whole number of internal "
                             f"steps of {step:g} s (the delay line's), got "
                             f"{thermal.dead_time_s:g}")
        # A driver's own cross-checks (its timing against the loop period, a simulated rig's
        # start against the safety band) raise ValueError("driver.options.key: ...").
        check_rig = getattr(self.driver.options, "check_rig", None)
        if callable(check_rig):
            check_rig(self)
        _check_sections(self)


def _check_sections(rig: RigConfig) -> None:
    """Cross-checks between sections: each names the key to change and what bounds it."""
    period = rig.loop.period_s
    if abs(rig.control.sample_time_s - period) > 1e-12:
        raise ValueError(f"control.sample_time_s: expected equal to loop.period_s = {period:g} "
                         f"(the controllers are built for the loop's period), got "
                         f"{rig.control.sample_time_s:g}")
    limit = rig.safety.current_limit_A
    driver_limit = getattr(rig.driver.options, "current_limit_A", None)
    if isinstance(driver_limit, int | float):  # what a hardware driver says it can source
        source_key, source_limit = "driver.options.current_limit_A", float(driver_limit)
    else:
        source_key, source_limit = ("plant.thermal.current_limit_A",
                                    rig.plant.thermal.current_limit_A)
    if limit > source_limit + 1e-12:
        raise ValueError(f"safety.current_limit_A: expected at most {source_key} = "
                         f"{source_limit:g} (what the driver can source), got {limit:g}")
    lim = rig.control.limits
    if lim.min_A < -limit - 1e-12:
        raise ValueError(f"control.limits.min_A: expected at least -safety.current_limit_A = "
                         f"{-limit:g}, got {lim.min_A:g}")
    if lim.max_A > limit + 1e-12:
        raise ValueError(f"control.limits.max_A: expected at most safety.current_limit_A = "
                         f"{limit:g}, got {lim.max_A:g}")
    if rig.safety.actuator_check == "on" and not rig.driver.measures_current:
        raise ValueError(f"safety.actuator_check: driver {rig.driver.name!r} (with these "
                         f"options) cannot measure the Peltier current, so the loop cannot see "
                         f"whether the current it commands flows: give the driver a current "
                         f"input if it has one, or set safety.actuator_check: off to run "
                         f"without the check")


@dataclass(frozen=True)
class LoadedConfig:
    """A validated rig config with where it came from (for records and relative paths)."""

    rig: RigConfig
    path: Path
    text: str

    def resolve(self, relative: str) -> Path:
        p = Path(relative)
        return p if p.is_absolute() else (self.path.parent / p)


def find_config(explicit: str | os.PathLike[str] | None = None) -> Path:
    if explicit:
        return Path(explicit)
    env = os.environ.get("VO2RIG_CONFIG")
    if env:
        return Path(env)
    for candidate in DEFAULT_LOCATIONS:
        if candidate.exists():
            return candidate
    raise ConfigError(
        "vo2rig", "", "no config found: pass --config, set VO2RIG_CONFIG, or create "
        "./config/rig.yaml or /etc/vo2rig/rig.yaml"
    )


def load_config(explicit: str | os.PathLike[str] | None = None) -> LoadedConfig:
    path = find_config(explicit)
    data, text = read_yaml(path)
    return LoadedConfig(rig=build(RigConfig, data, str(path)), path=path, text=text)
