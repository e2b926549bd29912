"""The rig config: one YAML file, turned into frozen, validated objects at load.

Lookup order: `--config`, else `$VO2RIG_CONFIG`, else `./config/rig.yaml`, else
`/etc/vo2rig/rig.yaml`. Relative paths inside the file (model and controller
files, the runs directory) are resolved against the file's own directory.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from vo2rig.bridge.config import SerialDriverConfig
from vo2rig.config.files import read_yaml
from vo2rig.config.schema import ConfigError, build, num
from vo2rig.control.config import ControlConfig, TemperatureControlConfig
from vo2rig.drivers.config import SimDriverConfig
from vo2rig.loop.safety import SafetyConfig
from vo2rig.loop.scheduler import SchedulerConfig
from vo2rig.plant.config import PlantConfig
from vo2rig.sensing.channels import ChannelsConfig
from vo2rig.sensing.config import SensingConfig

DEFAULT_LOCATIONS = (Path("config/rig.yaml"), Path("/etc/vo2rig/rig.yaml"))


@dataclass(frozen=True)
class LoopConfig:
    period_s: float = num(0.125, gt=0, le=10)
    scheduler: SchedulerConfig = field(default_factory=SchedulerConfig)


@dataclass(frozen=True)
class RecordingConfig:
    # None: --runs-dir, else $STATE_DIRECTORY/runs (systemd), else ./runs
    runs_dir: str | None = None
    fsync_interval_s: float = num(1.0, gt=0, le=1.0)


@dataclass(frozen=True)
class DaemonConfig:
    # None: --socket, else $RUNTIME_DIRECTORY/control.sock (systemd), else ./run/control.sock
    socket_path: str | None = None


DriverConfig = SimDriverConfig | SerialDriverConfig  # chosen by `driver.type`


@dataclass(frozen=True)
class RigConfig:
    rig_id: str = "sim-rig"
    loop: LoopConfig = field(default_factory=LoopConfig)
    driver: DriverConfig = field(default_factory=SimDriverConfig)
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
        if isinstance(self.driver, SerialDriverConfig):
            _check_serial_timing(self.driver, period)


def _check_serial_timing(drv: SerialDriverConfig, period: float) -> None:
    """The board's watchdog, the replies and the ride-through must fit the loop period."""
    if drv.watchdog_s < 2 * period:
        # one current command per tick feeds the watchdog: one late tick must not trip it
        raise ValueError(f"driver.watchdog_s: expected at least 2 * loop.period_s = "
                         f"{2 * period:g}, got {drv.watchdog_s:g}")
    if 2 * drv.reply_timeout_s >= period:
        raise ValueError(f"driver.reply_timeout_s: expected less than loop.period_s / 2 = "
                         f"{period / 2:g} (two exchanges per tick), got {drv.reply_timeout_s:g}")
    if drv.max_missed_ticks * period > drv.watchdog_s + 1e-9:
        # riding through longer than the board's watchdog would steer on a board already off
        raise ValueError(f"driver.max_missed_ticks: expected at most driver.watchdog_s / "
                         f"loop.period_s = {int(drv.watchdog_s / period + 1e-9)}, got "
                         f"{drv.max_missed_ticks}")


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
    if data is None:
        data = {}
    return LoadedConfig(rig=build(RigConfig, data, str(path)), path=path, text=text)
