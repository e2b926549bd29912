"""A lab's own drivers as single Python files outside the project, and rig configs naming them.

`write_plugin(dir)` writes `lab_plant.py` (the text below) into `dir`; `rig_config(...)`
writes a copy of config/rig.yaml whose driver is `type: python` + `factory:` and whose
model file is the test's own (relative paths into the repository stay valid).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parents[2]

PLUGIN_TEXT = '''\
"""A lab's simulated rig: vo2rig's physics (the config's plant: section) behind a driver of
the lab's own, with options of its own. One file, no packaging."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from vo2rig.config.schema import num
from vo2rig.drivers.base import DriverError, Health, RawSample

CONSTRUCTED: list[dict[str, Any]] = []  # the keyword arguments of every construction


@dataclass(frozen=True)
class LabPlantOptions:
    start_C: float = num(22.0, ge=5.0, le=60.0)  # where the stage starts
    seed: int = num(7, ge=0, le=1000)


class LabPlant:
    simulated: ClassVar[bool] = True
    Options: ClassVar[type] = LabPlantOptions

    def __init__(self, *, options: LabPlantOptions, channels: Any, clock: Any,
                 seed: int | None, delta: float | None, plant: Any) -> None:
        from dataclasses import replace

        from vo2rig.plant.rig import SimRig

        CONSTRUCTED.append({"options": options, "channels": channels, "clock": clock,
                            "seed": seed, "delta": delta, "plant": plant})
        if delta is not None:
            plant = replace(plant, thermal=replace(plant.thermal, delta_heating=delta,
                                                   delta_cooling=delta))
        self.options = options
        self.clock = clock
        self.rig = SimRig(plant, channels, options.seed if seed is None else seed)
        self.sample = RawSample()
        self.is_open = False
        self.reads = 0

    def open(self) -> None:
        if not self.is_open:
            self.rig.reset(self.clock.now(), self.options.start_C)
            self.is_open = True

    def read(self) -> RawSample:
        if not self.is_open:
            raise DriverError("lab plant is not open")
        self.rig.advance_to(self.clock.now())
        self.reads += 1
        return self.rig.sample(self.sample)

    def write(self, current_A: float) -> None:
        if not self.is_open:
            raise DriverError("lab plant is not open")
        self.rig.advance_to(self.clock.now())
        self.rig.set_current(current_A)

    def safe(self) -> None:
        self.rig.set_current(0.0)

    def close(self) -> None:
        self.rig.set_current(0.0)
        self.is_open = False

    def health(self) -> Health:
        return Health(ok=self.is_open, detail="lab plant", counters={"reads": self.reads})


@dataclass(frozen=True)
class BoxOptions:
    address: str = "TCPIP::10.0.0.2::INSTR"


class LabBox:
    """A hardware driver (simulated = False): the wall clock only."""

    simulated: ClassVar[bool] = False
    Options: ClassVar[type] = BoxOptions

    def __init__(self, *, options: BoxOptions, channels: Any, clock: Any) -> None:
        CONSTRUCTED.append({"options": options, "channels": channels, "clock": clock})

    def open(self) -> None:
        raise DriverError(f"no instrument at {self.__class__.__name__}")

    def read(self) -> RawSample:
        raise DriverError("not open")

    def write(self, current_A: float) -> None:
        raise DriverError("not open")

    def safe(self) -> None:
        pass

    def close(self) -> None:
        pass

    def health(self) -> Health:
        return Health(ok=False, detail="closed")


class NoFlag(LabBox):
    simulated = None  # type: ignore[assignment]


@dataclass
class Mutable:
    x_s: float = 1.0


class MutableOptions(LabBox):
    Options = Mutable


class Explodes(LabBox):
    def __init__(self, **kw: Any) -> None:
        raise OSError("VISA library not found")


class NotADriver:
    simulated = True
    Options = BoxOptions
'''


def write_plugin(directory: Path, name: str = "lab_plant") -> Path:
    path = directory / f"{name}.py"
    path.write_text(PLUGIN_TEXT)
    return path


def rig_config(directory: Path, driver: dict[str, Any], **sections: Any) -> Path:
    """config/rig.yaml with `driver` replaced, its own model file, the repo's controllers."""
    data = yaml.safe_load((REPO / "config" / "rig.yaml").read_text())
    data["driver"] = driver
    data["sensing"]["model_file"] = str(directory / "models" / "self_sensing.yaml")
    data["control"]["controllers_dir"] = str(REPO / "config" / "controllers")
    data.update(sections)
    cfg_dir = directory / "etc"
    cfg_dir.mkdir(exist_ok=True)
    if not (cfg_dir / "experiments").exists():
        (cfg_dir / "experiments").symlink_to(REPO / "config" / "experiments")
    path = cfg_dir / "rig.yaml"
    path.write_text(yaml.safe_dump(data))
    return path
