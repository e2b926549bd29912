"""Experiment definitions: `config/experiments/NAME.yaml`, validated like the rig config.

A definition names its kind, the controllers it can run with and its
parameters. The kinds are a registry (`KINDS`): each kind's parameter schema,
the program it runs and how its record is scored, side by side in this file.

Command-line overrides (`--set setpoints_um=[20,40,55]`) are parsed as YAML
values and validated by the same rules, so a bad override gets the same kind
of message as a bad file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import yaml

from vo2rig.config.files import read_yaml
from vo2rig.config.schema import ConfigError, build, num
from vo2rig.control.config import CONTROLLER_NAMES

if TYPE_CHECKING:
    from vo2rig.loop.cycle import ActiveRun, Program
    from vo2rig.recording import RunData

DEFLECTION_CONTROLLERS = CONTROLLER_NAMES  # what a deflection experiment runs with by default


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


# -- experiment kinds ------------------------------------------------------------------------
# A kind is its parameters (above), the program it runs and how its record is scored. A new
# kind is one *Params class and one `KINDS` entry here (plus `ExperimentFile.kind`), and a
# program class in `programs` if none of those fits. Programs and metrics are imported when
# a run is built or scored, so reading a definition stays cheap for the command-line clients.


@dataclass(frozen=True)
class Kind:
    """One kind of experiment: its parameter schema, its program and its scoring."""

    params: type
    program: Callable[[Any, float, int | None], Program]  # (params, period_s, seed)
    # (record, run, params) -> metrics; None: the kind is recorded, not scored
    score: Callable[[RunData, ActiveRun, Any], dict[str, Any]] | None = None


def _step_program(p: StepParams, period_s: float, seed: int | None) -> Program:
    from vo2rig.experiments.programs import StepProgram

    return StepProgram(p.setpoints_um, p.hold_s, p.initial_um, p.initial_s)


def _multisine_program(p: MultisineParams, period_s: float, seed: int | None) -> Program:
    from vo2rig.experiments.programs import MultisineProgram

    return MultisineProgram(p.frequencies_Hz, p.peak_amplitude_um, p.offset_um, p.duration_s,
                            period_s, p.noise_max_A, p.noise_seed if seed is None else seed,
                            initial_s=p.initial_s)


def _sweep_program(p: SweepParams, period_s: float, seed: int | None) -> Program:
    from vo2rig.experiments.programs import PiecewiseProgram, sweep_knots

    return PiecewiseProgram(sweep_knots(p.start_C, p.turning_points_C, p.rate_C_per_s,
                                        p.hold_s, p.settle_s), mode="temperature")


def _sysid_program(p: SysidParams, period_s: float, seed: int | None) -> Program:
    from vo2rig.experiments.programs import PiecewiseProgram, current_steps_knots

    return PiecewiseProgram(current_steps_knots(p.currents_A, p.hold_s, p.rest_s),
                            mode="current")


def _tracking_metrics(data: RunData, run: ActiveRun,
                      step_info: tuple[float, Any, float] | None) -> dict[str, Any]:
    """Deflection tracking over the scored part: from the program's scored_from_s to its end."""
    from vo2rig.experiments.metrics import run_metrics

    program = run.program
    t = data["t_s"] - run.t_start_s
    t0 = getattr(program, "scored_from_s", 0.0)
    keep = (t >= t0 - 1e-9) & (t < program.duration_s)
    metrics = run_metrics(
        t[keep] - t0, data["reference"][keep], data["deflection_actual_um"][keep],
        data["deflection_self_um"][keep], data["controller_A"][keep], step_info)
    metrics["scored_from_s"] = t0
    return metrics


def _score_step(data: RunData, run: ActiveRun, p: StepParams) -> dict[str, Any]:
    return _tracking_metrics(data, run, (p.hold_s, p.setpoints_um, p.settle_s))


def _score_multisine(data: RunData, run: ActiveRun, p: MultisineParams) -> dict[str, Any]:
    return _tracking_metrics(data, run, None)


def _score_sysid(data: RunData, run: ActiveRun, p: SysidParams) -> dict[str, Any]:
    from vo2rig.experiments.sysid import fit_steps

    # the commanded steps (the reference), not the slew-limited applied current
    fits = fit_steps(data["t_s"], data["reference"], data["temperature_C"])
    return {"steps": [f.as_dict() for f in fits]}


KINDS: dict[str, Kind] = {
    "step": Kind(StepParams, _step_program, _score_step),
    "multisine": Kind(MultisineParams, _multisine_program, _score_multisine),
    "sweep": Kind(SweepParams, _sweep_program),  # a calibration recording: no metrics
    "sysid": Kind(SysidParams, _sysid_program, _score_sysid),
}
PARAMS = {name: kind.params for name, kind in KINDS.items()}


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


class UnknownExperiment(ConfigError):
    """No definition of that name; `kind` names the error for replies and exit codes."""

    kind = "unknown_experiment"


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
        raise UnknownExperiment(str(path), "",
                                f"unknown experiment {name!r} (available: {names})")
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
