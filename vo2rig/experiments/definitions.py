"""Experiment definitions: `config/experiments/NAME.yaml`, validated like the rig config.

A definition names its kind, the controllers it can run with and its
parameters. Command-line overrides (`--set setpoints_um=[20,40,55]`) are
parsed as YAML values and validated by the same rules, so a bad override gets
the same kind of message as a bad file.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from vo2rig.config.files import read_yaml
from vo2rig.config.schema import ConfigError, build, num

DEFLECTION_CONTROLLERS = ("pid", "hinf-paper", "hinf", "hinf-integral")


@dataclass(frozen=True)
class StepParams:
    setpoints_um: tuple[float, ...] = (20.0, 40.0, 55.0)
    hold_s: float = num(15.0, gt=0)
    settle_s: float = num(5.0, gt=0)  # the steady-state error is the mean over the last settle_s
    # From idle (ambient, zero current) the film needs ~25 s at full current just to reach the
    # transition, longer than a 15 s step; so the run first holds `initial_um` for
    # `initial_s` (recorded, not scored), and the steps start from that operating point.
    initial_um: float = num(10.0)
    initial_s: float = num(120.0, ge=0)

    def __post_init__(self) -> None:
        if not self.setpoints_um:
            raise ValueError("setpoints_um: expected at least one setpoint")
        if self.settle_s > self.hold_s:
            raise ValueError("settle_s: expected at most hold_s")


@dataclass(frozen=True)
class MultisineParams:
    frequencies_Hz: tuple[float, ...] = (0.001, 0.005, 0.01)
    peak_amplitude_um: float = num(20.0, gt=0)
    offset_um: float = num(35.0)
    duration_s: float = num(1000.0, gt=0)
    noise_max_A: float = num(0.0, ge=0, le=0.2)  # white actuation noise added to the effort
    noise_seed: int = num(0, ge=0)
    # Unscored hold at the reference's starting value (the offset) before the sines start,
    # so the figures measure tracking, not the climb from ambient.
    initial_s: float = num(120.0, ge=0)

    def __post_init__(self) -> None:
        if not self.frequencies_Hz or min(self.frequencies_Hz) <= 0:
            raise ValueError("frequencies_Hz: expected positive frequencies")


@dataclass(frozen=True)
class SweepParams:
    """Temperature ramps from start through each turning point and back to start."""

    start_C: float = num(20.0, ge=0, le=100)
    turning_points_C: tuple[float, ...] = (85.0,)  # (85,) is the major loop
    rate_C_per_s: float = num(0.05, gt=0, le=5)
    hold_s: float = num(60.0, ge=0)
    settle_s: float = num(120.0, ge=0)

    def __post_init__(self) -> None:
        if not self.turning_points_C or not all(0 <= t <= 100 for t in self.turning_points_C):
            raise ValueError("turning_points_C: expected temperatures in [0, 100] C")


@dataclass(frozen=True)
class SysidParams:
    currents_A: tuple[float, ...] = (-0.2, -0.4, -0.6, -0.8)
    hold_s: float = num(200.0, gt=0)
    rest_s: float = num(200.0, gt=0)


PARAMS = {"step": StepParams, "multisine": MultisineParams, "sweep": SweepParams,
          "sysid": SysidParams}


@dataclass(frozen=True)
class ExperimentFile:
    kind: Literal["step", "multisine", "sweep", "sysid"]
    description: str = ""
    controllers: tuple[str, ...] = DEFLECTION_CONTROLLERS
    default_controller: str = "hinf"
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Experiment:
    name: str
    kind: str
    description: str
    controllers: tuple[str, ...]
    default_controller: str
    params: Any  # one of the *Params classes
    source: str

    def plain_params(self) -> dict[str, Any]:
        return {f.name: getattr(self.params, f.name) for f in dataclasses.fields(self.params)}


def experiments_dir(rig_config_path: Path) -> Path:
    return rig_config_path.parent / "experiments"


def available(directory: Path) -> list[str]:
    return sorted(p.stem for p in directory.glob("*.yaml"))


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """`K=V` strings -> {K: YAML value of V}; a malformed item is a ConfigError."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError("--set", item, "expected KEY=VALUE")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError:
            raise ConfigError("--set", key, f"cannot parse value {value!r}") from None
    return out


def load_experiment(directory: Path, name: str, overrides: dict[str, Any] | None = None,
                    ) -> Experiment:
    path = directory / f"{name}.yaml"
    if not path.exists():
        names = ", ".join(available(directory)) or "none"
        raise ConfigError(str(path), "", f"unknown experiment {name!r} (available: {names})")
    data, _ = read_yaml(path)
    source = str(path)
    spec = build(ExperimentFile, data if data is not None else {}, source)
    params = dict(spec.params)
    if overrides:
        params.update(overrides)
        source = f"{path} (with --set)"
    return Experiment(
        name=name,
        kind=spec.kind,
        description=spec.description,
        controllers=spec.controllers,
        default_controller=spec.default_controller,
        params=build(PARAMS[spec.kind], params, source, "params"),
        source=str(path),
    )
