"""Experiment definitions: `config/experiments/NAME.yaml`, validated like the rig config.

A definition names its kind, the controllers it can run with and its
parameters. The kinds are a registry (`KINDS`): each kind's parameter schema,
the program it runs and how its record is scored, side by side in this file.

Command-line overrides (`--set setpoints_um=[20,40,55]`) are parsed as YAML
values and validated by the same rules, so a bad override gets the same kind
of message as a bad file.

An experiment name is a name, `[A-Za-z0-9_-]+` (at most 64 characters), looked
up in the experiments directory only: anything else (`../x`, `/etc/passwd`,
`step.yaml`) is refused before any file is touched, with a message that says
nothing of other files. Parameters have absolute ranges (a run lasts at most a
day) and are then checked against the rig (`RigLimits`): deflection references
within the calibrated self-sensing range (or the cantilever's physical
0-70 um without a model), temperatures within the safety limits, currents
within `safety.current_limit_A`, frequencies below the loop's Nyquist frequency.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NoReturn

from vo2rig.config.builtin import find_in, search_path, tried
from vo2rig.config.files import parse_yaml_value, read_yaml
from vo2rig.config.schema import (
    DAY_S,
    DEFLECTION_MAX_UM,
    DEFLECTION_MIN_UM,
    FILM_DEFLECTION_UM,
    SEED_MAX,
    SOURCE_MAX_A,
    STAGE_MAX_C,
    STAGE_MIN_C,
    ConfigError,
    build,
    did_you_mean,
    num,
)
from vo2rig.control.config import CONTROLLER_NAMES
from vo2rig.experiments.expression import compile_expression
from vo2rig.experiments.waveform import WaveformProgram, read_waveform_csv

if TYPE_CHECKING:
    from vo2rig.loop.cycle import ActiveRun, Program
    from vo2rig.recording import RunData

DEFLECTION_CONTROLLERS = CONTROLLER_NAMES  # what a deflection experiment runs with by default
NAME_RE = re.compile(r"[A-Za-z0-9_-]{1,64}")
MAX_OVERRIDES = 32  # `--set` items (or `set` keys of a start request) per run
MAX_ITEMS = 1000  # entries of any list parameter


@dataclass(frozen=True)
class StepParams:
    setpoints_um: tuple[float, ...] = num((20.0, 40.0, 55.0), ge=DEFLECTION_MIN_UM,
                                          le=DEFLECTION_MAX_UM, max_items=MAX_ITEMS)
    hold_s: float = num(15.0, gt=0, le=DAY_S)
    # the steady-state error is the mean over the last settle_s
    settle_s: float = num(5.0, gt=0, le=DAY_S)
    # From idle (ambient, zero current) the film needs ~25 s at full current just to reach the
    # transition, longer than a 15 s step; so the run first holds `initial_um` for
    # `initial_s` (recorded, not scored), and the steps start from that operating point.
    initial_um: float = num(10.0, ge=DEFLECTION_MIN_UM, le=DEFLECTION_MAX_UM)
    initial_s: float = num(120.0, ge=0, le=DAY_S)

    def __post_init__(self) -> None:
        if not self.setpoints_um:
            raise ValueError("setpoints_um: expected at least one setpoint")
        if self.settle_s > self.hold_s:
            raise ValueError("settle_s: expected at most hold_s")
        _within_a_day("hold_s", self.initial_s + len(self.setpoints_um) * self.hold_s)

    def references(self) -> list[tuple[str, float]]:
        """(key, value) of every deflection reference of the run (checked against the rig)."""
        return [*((f"setpoints_um[{i}]", v) for i, v in enumerate(self.setpoints_um)),
                ("initial_um", self.initial_um)]


@dataclass(frozen=True)
class MultisineParams:
    # at least one period of the slowest fits a day: 1e-5 Hz
    frequencies_Hz: tuple[float, ...] = num((0.001, 0.005, 0.01), ge=1e-5, le=100,
                                            max_items=100)
    peak_amplitude_um: float = num(20.0, gt=0, le=DEFLECTION_MAX_UM - DEFLECTION_MIN_UM)
    offset_um: float = num(35.0, ge=DEFLECTION_MIN_UM, le=DEFLECTION_MAX_UM)
    duration_s: float = num(1000.0, gt=0, le=DAY_S)
    noise_max_A: float = num(0.0, ge=0, le=0.2)  # white actuation noise added to the effort
    noise_seed: int = num(0, ge=0, le=SEED_MAX)
    # Unscored hold at the reference's starting value (the offset) before the sines start,
    # so the figures measure tracking, not the climb from ambient.
    initial_s: float = num(120.0, ge=0, le=DAY_S)

    def __post_init__(self) -> None:
        if not self.frequencies_Hz or min(self.frequencies_Hz) <= 0:
            raise ValueError("frequencies_Hz: expected positive frequencies")
        _within_a_day("duration_s", self.initial_s + self.duration_s)

    def references(self) -> list[tuple[str, float]]:
        return [("offset_um", self.offset_um)]


@dataclass(frozen=True)
class SweepParams:
    """Temperature ramps from start through each turning point and back to start."""

    start_C: float = num(20.0, ge=0, le=100)
    # (85,) is the major loop
    turning_points_C: tuple[float, ...] = num((85.0,), ge=0, le=100, min_items=1,
                                              max_items=MAX_ITEMS)
    rate_C_per_s: float = num(0.05, ge=1e-3, le=5)
    hold_s: float = num(60.0, ge=0, le=DAY_S)
    settle_s: float = num(120.0, ge=0, le=DAY_S)

    def __post_init__(self) -> None:
        if not self.turning_points_C or not all(0 <= t <= 100 for t in self.turning_points_C):
            raise ValueError("turning_points_C: expected temperatures in [0, 100] C")
        path = (self.start_C, *self.turning_points_C, self.start_C)
        ramps = sum(abs(b - a) for a, b in zip(path, path[1:], strict=False))
        _within_a_day("rate_C_per_s", self.settle_s + ramps / self.rate_C_per_s
                      + (len(self.turning_points_C) + 1) * self.hold_s)

    def temperatures(self) -> list[tuple[str, float]]:
        return [("start_C", self.start_C),
                *((f"turning_points_C[{i}]", v) for i, v in enumerate(self.turning_points_C))]


@dataclass(frozen=True)
class SysidParams:
    currents_A: tuple[float, ...] = num((-0.2, -0.4, -0.6, -0.8), ge=-SOURCE_MAX_A,
                                        le=SOURCE_MAX_A, min_items=1, max_items=MAX_ITEMS)
    hold_s: float = num(200.0, gt=0, le=DAY_S)
    rest_s: float = num(200.0, gt=0, le=DAY_S)

    def __post_init__(self) -> None:
        _within_a_day("hold_s", len(self.currents_A) * (self.hold_s + self.rest_s))


@dataclass(frozen=True)
class HoldParams:
    """A setpoint the client moves while the run goes (`vo2rig set`), until it is stopped."""

    mode: Literal["deflection", "temperature"] = "deflection"
    initial_um: float = num(10.0, ge=DEFLECTION_MIN_UM, le=DEFLECTION_MAX_UM, doc=(
        "the setpoint held from the start, in deflection mode (um)"))
    initial_C: float = num(30.0, ge=0, le=100, doc=(
        "the setpoint held from the start, in temperature mode (C)"))
    slew_um_per_s: float = num(2.0, gt=0, le=1000, doc=(
        "the most the deflection reference moves per second toward a new setpoint"))
    slew_C_per_s: float = num(0.5, gt=0, le=100, doc=(
        "the most the temperature reference moves per second toward a new setpoint"))
    max_duration_s: float = num(3600.0, gt=0, le=DAY_S, doc=(
        "the run ends (outcome completed) after this long unless stopped first"))
    settle_tolerance_um: float = num(0.2, gt=0, le=10, doc=(
        "settled: the self-sensed deflection within this of the setpoint (a `set` may give "
        "its own)"))
    settle_tolerance_C: float = num(0.2, gt=0, le=10, doc=(
        "settled, in temperature mode: the RTD temperature within this of the setpoint"))
    settle_dwell_s: float = num(2.0, ge=0, le=600, doc=(
        "settled: within the tolerance this long, the reference at the setpoint"))

    @property
    def initial(self) -> float:
        return self.initial_um if self.mode == "deflection" else self.initial_C


_CSV_PART = r"[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}"  # a name that does not begin with a dot
WAVEFORM_CSV_RE = re.compile(rf"{_CSV_PART}(/{_CSV_PART}){{0,3}}\.csv")


@dataclass(frozen=True)
class WaveformParams:
    """Your own reference: a CSV file of (time_s, value) or an expression of t, in um or C."""

    mode: Literal["deflection", "temperature"] = "deflection"
    # a function of t (seconds from the waveform's start): vo2rig/experiments/expression.py
    expression: str = ""
    # a CSV file in the experiments directory (or below it): vo2rig/experiments/waveform.py
    csv: str = ""
    # the waveform's length; 0: the CSV's last time (an expression needs one)
    duration_s: float = num(0.0, ge=0, le=DAY_S)
    # hold the waveform's first value this long first (recorded, not scored)
    initial_s: float = num(0.0, ge=0, le=DAY_S)
    # the CSV's rows, read when the experiment is loaded (not a parameter)
    times: tuple[float, ...] = field(default=(), init=False, compare=False, repr=False)
    values: tuple[float, ...] = field(default=(), init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        if bool(self.expression) == bool(self.csv):
            raise ValueError("expression: expected exactly one of expression and csv")
        if self.expression:
            try:
                compile_expression(self.expression)
            except ValueError as exc:
                raise ValueError(f"expression: {exc}") from None
            if self.duration_s <= 0:
                raise ValueError("duration_s: expected a length > 0 s for an expression")
        if self.csv and not WAVEFORM_CSV_RE.fullmatch(self.csv):
            raise ValueError("csv: expected a relative path of names ending in .csv, inside "
                             "the experiments directory (no '..', at most 4 levels)")
        _within_a_day("duration_s", self.initial_s + self.duration_s)

    @property
    def length_s(self) -> float:
        """The waveform's length: duration_s, else the CSV's last time."""
        return self.duration_s or (self.times[-1] if self.times else 0.0)

    def load(self, directory: Path, source: str) -> None:
        """Read the CSV (relative to the experiments directory) into `times` and `values`."""
        if not self.csv:
            return

        root = directory.resolve()
        path = (directory / self.csv).resolve()
        if root not in path.parents:
            raise ConfigError(source, "params.csv", "expected a file inside the experiments "
                              "directory")
        times, values = read_waveform_csv(path, str(directory / self.csv))
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)
        if self.length_s <= 0:
            raise ConfigError(source, "params.duration_s", "the CSV ends at t = 0: give a "
                              "duration_s > 0")
        _within_a_day_config(source, self.initial_s + self.length_s)


def _within_a_day_config(source: str, total_s: float) -> None:
    try:
        _within_a_day("duration_s", total_s)
    except ValueError as exc:
        raise ConfigError(source, "params.duration_s", str(exc).partition(": ")[2]) from None


def _within_a_day(key: str, total_s: float) -> None:
    if total_s > DAY_S:
        raise ValueError(f"{key}: expected a run of at most a day ({DAY_S:g} s) in all, got "
                         f"{total_s:.6g} s")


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
    # here: numpy (0.1 s), not needed to list or check experiments
    from vo2rig.experiments.programs import StepProgram

    return StepProgram(p.setpoints_um, p.hold_s, p.initial_um, p.initial_s)


def _multisine_program(p: MultisineParams, period_s: float, seed: int | None) -> Program:
    # here: numpy (0.1 s), not needed to list or check experiments
    from vo2rig.experiments.programs import MultisineProgram

    return MultisineProgram(p.frequencies_Hz, p.peak_amplitude_um, p.offset_um, p.duration_s,
                            period_s, p.noise_max_A, p.noise_seed if seed is None else seed,
                            initial_s=p.initial_s)


def _sweep_program(p: SweepParams, period_s: float, seed: int | None) -> Program:
    # here: numpy (0.1 s), not needed to list or check experiments
    from vo2rig.experiments.programs import PiecewiseProgram, sweep_knots

    return PiecewiseProgram(sweep_knots(p.start_C, p.turning_points_C, p.rate_C_per_s,
                                        p.hold_s, p.settle_s), mode="temperature")


def _sysid_program(p: SysidParams, period_s: float, seed: int | None) -> Program:
    # here: numpy (0.1 s), not needed to list or check experiments
    from vo2rig.experiments.programs import PiecewiseProgram, current_steps_knots

    return PiecewiseProgram(current_steps_knots(p.currents_A, p.hold_s, p.rest_s),
                            mode="current")


def _waveform_program(p: WaveformParams, period_s: float, seed: int | None) -> Program:

    fn = compile_expression(p.expression) if p.expression else None
    return WaveformProgram(p.length_s, p.mode, p.times, p.values, fn, p.initial_s)


def _hold_program(p: HoldParams, period_s: float, seed: int | None) -> Program:
    # here: numpy (0.1 s), not needed to list or check experiments
    from vo2rig.experiments.programs import HoldProgram

    deflection = p.mode == "deflection"
    return HoldProgram(p.mode, p.initial, p.slew_um_per_s if deflection else p.slew_C_per_s,
                       p.max_duration_s,
                       p.settle_tolerance_um if deflection else p.settle_tolerance_C,
                       p.settle_dwell_s)


def hold_span(mode: str, limits: RigLimits) -> tuple[float, float, str]:
    """The setpoints a hold run in `mode` accepts on a rig: (low, high, what they are)."""
    if mode == "deflection":
        lo, hi = limits.deflection_um
        return lo, hi, limits.deflection_what
    lo, hi = limits.temperature_C
    return lo, hi, "safety.temperature_min_C .. temperature_max_C ="


def _tracking_metrics(data: RunData, run: ActiveRun,
                      step_info: tuple[float, Any, float] | None,
                      before: float | None = None) -> dict[str, Any]:
    """Deflection tracking over the scored part: from the program's scored_from_s to its end."""
    # here: numpy, only to score a run
    from vo2rig.experiments.metrics import run_metrics

    program = run.program
    t = data["t_s"]  # from 0 at the run's first row (record format 2)
    t0 = getattr(program, "scored_from_s", 0.0)
    keep = (t >= t0 - 1e-9) & (t < program.duration_s)
    metrics = run_metrics(
        t[keep] - t0, data["reference"][keep], data["deflection_actual_um"][keep],
        data["deflection_self_um"][keep], data["controller_A"][keep], step_info, before)
    metrics["scored_from_s"] = t0
    return metrics


def _score_step(data: RunData, run: ActiveRun, p: StepParams) -> dict[str, Any]:
    return _tracking_metrics(data, run, (p.hold_s, p.setpoints_um, p.settle_s),
                             p.initial_um if p.initial_s > 0 else None)


def _score_multisine(data: RunData, run: ActiveRun, p: MultisineParams) -> dict[str, Any]:
    return _tracking_metrics(data, run, None)


def _score_calibrate(data: RunData, run: ActiveRun, p: SweepParams) -> dict[str, Any]:
    # here: numpy, only to score a run
    from vo2rig.experiments.program_check import check_program

    # whether the temperature program was followed; `vo2rig calibrate --from-run` fits on it
    return {"program": check_program(data).as_dict()}
def _score_waveform(data: RunData, run: ActiveRun, p: WaveformParams) -> dict[str, Any]:
    if p.mode == "deflection":
        return _tracking_metrics(data, run, None)
    # here: numpy (0.1 s), only to score a run
    import numpy as np

    t = data["t_s"]
    t0 = p.initial_s
    keep = (t >= t0 - 1e-9) & (t < run.program.duration_s)
    e = data["reference"][keep] - data["temperature_C"][keep]
    if not len(e):
        return {"scored_from_s": t0}
    return {"rmse_C": float(np.sqrt(np.mean(e ** 2))), "max_error_C": float(np.max(np.abs(e))),
            "effort_sd_ma": float(1000 * np.std(data["controller_A"][keep])),
            "scored_from_s": t0}


def _score_hold(data: RunData, run: ActiveRun, p: HoldParams) -> dict[str, Any]:
    """The tracking of the whole run (the slewed reference against the PSD deflection, or
    the RTD temperature), and how many setpoints were set (the record's events)."""
    # here: numpy (0.1 s), only to score a run
    import numpy as np

    setpoints = len(getattr(data, "events", ()))
    if p.mode == "deflection":
        # the rows while running (a stop's ramp to zero has no reference)
        keep = np.isfinite(data["reference"])
        rows = {c: data[c][keep] for c in ("t_s", "reference", "deflection_actual_um",
                                           "deflection_self_um", "controller_A")}
        if not keep.any():
            return {"setpoints": setpoints}
        return {**_tracking_metrics(rows, run, None), "setpoints": setpoints}  # type: ignore[arg-type]
    e = data["reference"] - data["temperature_C"]
    e = e[np.isfinite(e)]
    if not len(e):
        return {"setpoints": setpoints}
    return {"rmse_C": float(np.sqrt(np.mean(e ** 2))), "max_error_C": float(np.max(np.abs(e))),
            "setpoints": setpoints}


def _score_sysid(data: RunData, run: ActiveRun, p: SysidParams) -> dict[str, Any]:
    # here: numpy, only to score a run
    from vo2rig.experiments.sysid import fit_steps

    # the commanded steps (the reference), not the slew-limited applied current
    fits = fit_steps(data["t_s"], data["reference"], data["temperature_C"])
    return {"steps": [f.as_dict() for f in fits]}


KINDS: dict[str, Kind] = {
    "step": Kind(StepParams, _step_program, _score_step),
    "multisine": Kind(MultisineParams, _multisine_program, _score_multisine),
    "sweep": Kind(SweepParams, _sweep_program),  # a calibration recording: no metrics
    # the calibration's major loop as the daemon runs it (`vo2rig calibrate --daemon`)
    "calibrate": Kind(SweepParams, _sweep_program, _score_calibrate),
    "sysid": Kind(SysidParams, _sysid_program, _score_sysid),
    "waveform": Kind(WaveformParams, _waveform_program, _score_waveform),
    # a setpoint moved live (`vo2rig set`): recorded with its setpoint events
    "hold": Kind(HoldParams, _hold_program, _score_hold),
}
PARAMS = {name: kind.params for name, kind in KINDS.items()}


@dataclass(frozen=True)
class ExperimentFile:
    kind: Literal["step", "multisine", "sweep", "calibrate", "sysid", "waveform", "hold"]
    description: str = ""
    controllers: tuple[str, ...] = DEFLECTION_CONTROLLERS
    default_controller: str = "hinf"
    params: dict[str, Any] = field(default_factory=dict)
    # The controller the measured results favour for this experiment, and where they are
    # (shown beside the controller list by `vo2rig web`); "" when the file names none.
    recommended_controller: str = field(default="", metadata={"doc": (
        "the controller the measured results favour for this experiment (one of controllers)")})
    recommended_source: str = field(default="", metadata={"doc": (
        "which measured results say so, e.g. a table of the documentation")})

    def __post_init__(self) -> None:
        if self.recommended_controller and \
                self.recommended_controller not in self.controllers:
            raise ValueError(f"recommended_controller: expected one of controllers "
                             f"({', '.join(self.controllers)}), got "
                             f"{self.recommended_controller!r}")
        if self.recommended_controller and not self.recommended_source:
            raise ValueError("recommended_source: expected the results that recommend "
                             "recommended_controller")


@dataclass(frozen=True)
class Experiment:
    name: str
    kind: str
    description: str
    controllers: tuple[str, ...]
    default_controller: str
    params: Any  # one of the *Params classes
    source: str
    recommended_controller: str = ""
    recommended_source: str = ""

    def plain_params(self) -> dict[str, Any]:
        return {f.name: getattr(self.params, f.name) for f in dataclasses.fields(self.params)
                if f.init}


class UnknownExperiment(ConfigError):
    """No definition of that name; `code` names the error for replies and exit codes."""

    code = "unknown_experiment"


# Where experiments are looked for: the rig's `experiments/` beside its config, then the
# package's (a rig's own file of the same name wins). Functions below take either one
# directory or such a search path.
Dirs = Path | tuple[Path, ...]


def experiments_dir(rig_config_path: Path) -> tuple[Path, ...]:
    return search_path(rig_config_path.parent / "experiments", "experiments")


def _dirs(directory: Dirs) -> tuple[Path, ...]:
    return (directory,) if isinstance(directory, Path) else directory


def available(directory: Dirs) -> list[str]:
    """The experiments a name can select: `NAME.yaml` files whose NAME is a valid name."""
    return sorted(listing(directory))


def listing(directory: Dirs) -> dict[str, Path]:
    """Each selectable experiment's file: the first directory that has it wins."""
    out: dict[str, Path] = {}
    for d in _dirs(directory):
        try:
            files = sorted(d.glob("*.yaml"))
        except OSError:
            continue
        for p in files:
            if valid_name(p.stem) and p.is_file():
                out.setdefault(p.stem, p)
    return out


def find_experiment(directory: Dirs, name: str) -> Path:
    """The file of experiment `name`, or UnknownExperiment naming each place tried."""
    name = check_name(name)
    dirs = _dirs(directory)
    path = find_in(dirs, f"{name}.yaml")
    if path is None:
        known = available(dirs)
        raise UnknownExperiment("", "", f"unknown experiment {name!r} (available: "
                                f"{', '.join(known) or 'none'}; {tried(dirs)})"
                                f"{did_you_mean(name, known)}")
    return path


def valid_name(name: object) -> bool:
    return isinstance(name, str) and NAME_RE.fullmatch(name) is not None


def check_name(name: object) -> str:
    """`name` if it is an experiment name, else a ConfigError that does not echo a path."""
    if valid_name(name):
        return str(name)
    raise ConfigError("experiment", "", "invalid name: expected letters, digits, '_' or '-' "
                      "(at most 64), the name of a file in the experiments directory")


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """`K=V` strings -> {K: YAML value of V}; a malformed item is a ConfigError."""
    out: dict[str, Any] = {}
    items = items or []
    if len(items) > MAX_OVERRIDES:
        raise ConfigError("--set", "", f"expected at most {MAX_OVERRIDES} overrides, got "
                          f"{len(items)}")
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError("--set", item[:64], "expected KEY=VALUE")
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,63}", key):
            raise ConfigError("--set", key[:64], "expected a parameter name (letters, digits, _)")
        out[key] = parse_yaml_value(value, "--set", key)
    return out


@dataclass(frozen=True)
class RigLimits:
    """What a rig allows an experiment's references and currents to ask for."""

    deflection_um: tuple[float, float] = FILM_DEFLECTION_UM
    deflection_what: str = "the cantilever's physical range"
    temperature_C: tuple[float, float] = (STAGE_MIN_C, STAGE_MAX_C)
    current_A: float = SOURCE_MAX_A
    nyquist_Hz: float = 4.0


def rig_limits(rig: Any, models: Any = None) -> RigLimits:
    """The limits of a RigConfig; `models` (SensingModels) narrows deflections to its range."""
    if models is not None:
        lo, hi = models.deflection_range_um
        deflection = (float(lo), float(hi))
        what = "the calibrated self-sensing range"
    else:
        deflection, what = FILM_DEFLECTION_UM, "the cantilever's physical range (no model)"
    safety = rig.safety
    return RigLimits(deflection, what, (safety.temperature_min_C, safety.temperature_max_C),
                     safety.current_limit_A, 0.5 / rig.loop.period_s)


def check_against_rig(kind: str, params: Any, limits: RigLimits, source: str) -> None:
    """Raise a ConfigError naming the parameter that asks for more than the rig allows."""
    def fail(key: str, message: str) -> NoReturn:
        raise ConfigError(source, f"params.{key}", message)

    if kind in ("step", "multisine"):
        lo, hi = limits.deflection_um
        span = f"{limits.deflection_what} {lo:.4g} .. {hi:.4g} um"
        for key, v in params.references():
            if not lo - 1e-9 <= v <= hi + 1e-9:
                fail(key, f"expected within {span}, got {v:g}")
    if kind == "multisine":
        lo, hi = limits.deflection_um
        low, high = params.offset_um - params.peak_amplitude_um, \
            params.offset_um + params.peak_amplitude_um
        if low < lo - 1e-9 or high > hi + 1e-9:
            fail("peak_amplitude_um", f"expected offset_um +- peak_amplitude_um within "
                 f"{limits.deflection_what} {lo:.4g} .. {hi:.4g} um, got "
                 f"{params.offset_um:g} +- {params.peak_amplitude_um:g}")
        for i, f in enumerate(params.frequencies_Hz):
            if f >= limits.nyquist_Hz:
                fail(f"frequencies_Hz[{i}]", f"expected below the loop's Nyquist frequency "
                     f"{limits.nyquist_Hz:g} Hz, got {f:g}")
        if params.noise_max_A > limits.current_A:
            fail("noise_max_A", f"expected at most safety.current_limit_A = "
                 f"{limits.current_A:g}, got {params.noise_max_A:g}")
    if kind in ("sweep", "calibrate"):
        lo, hi = limits.temperature_C
        for key, v in params.temperatures():
            if not lo <= v <= hi:
                fail(key, f"expected within safety.temperature_min_C .. temperature_max_C = "
                     f"{lo:g} .. {hi:g} C, got {v:g}")
    if kind == "waveform":
        _check_waveform(params, limits, fail)
    if kind == "hold":
        lo, hi, what = hold_span(params.mode, limits)
        unit = "um" if params.mode == "deflection" else "C"
        key = f"initial_{unit}"
        if not lo - 1e-9 <= params.initial <= hi + 1e-9:
            fail(key, f"expected within {what} {lo:.4g} .. {hi:.4g} {unit}, got "
                 f"{params.initial:g}")
    if kind == "sysid":
        for i, v in enumerate(params.currents_A):
            if abs(v) > limits.current_A + 1e-12:
                fail(f"currents_A[{i}]", f"expected within +-safety.current_limit_A = "
                     f"+-{limits.current_A:g} A, got {v:g}")


def _check_waveform(p: WaveformParams, limits: RigLimits,
                    fail: Callable[[str, str], NoReturn]) -> None:
    """Every tick's reference within the rig's range: the CSV's rows (interpolation stays
    between them), or the expression evaluated at every tick of the run."""
    if p.mode == "deflection":
        (lo, hi), what, unit = limits.deflection_um, limits.deflection_what, "um"
    else:
        (lo, hi), unit = limits.temperature_C, "C"
        what = "safety.temperature_min_C .. temperature_max_C ="
    span = f"{what} {lo:.4g} .. {hi:.4g} {unit}"
    if p.csv:
        for i, (t, v) in enumerate(zip(p.times, p.values, strict=True)):
            if not lo - 1e-9 <= v <= hi + 1e-9:
                fail("csv", f"{p.csv}: row {i + 1} (t = {t:g} s): expected a value within "
                     f"{span}, got {v:g}")
        return

    fn = compile_expression(p.expression)
    period = 0.5 / limits.nyquist_Hz
    for k in range(int(p.length_s / period) + 1):
        t = k * period
        try:
            v = fn(t)
        except (ArithmeticError, ValueError) as exc:
            fail("expression", f"at t = {t:g} s: cannot be evaluated: {exc}")
        if not (math.isfinite(v) and lo - 1e-9 <= v <= hi + 1e-9):
            fail("expression", f"at t = {t:g} s: expected a value within {span}, got {v:g}")


def load_experiment(directory: Dirs, name: str, overrides: dict[str, Any] | None = None,
                    limits: RigLimits | None = None) -> Experiment:
    """The experiment `name` of `directory`, its parameters checked (against `limits` if given).

    `name` must be a valid name and `overrides` a mapping of parameter names: they may come
    from a socket client.
    """
    name = check_name(name)
    if overrides is not None and not isinstance(overrides, dict):
        raise ConfigError("set", "", "expected a mapping of parameter names to values")
    if overrides and len(overrides) > MAX_OVERRIDES:
        raise ConfigError("set", "", f"expected at most {MAX_OVERRIDES} overrides, got "
                          f"{len(overrides)}")
    path = find_experiment(directory, name)
    data, _ = read_yaml(path)
    source = str(path)
    spec = build(ExperimentFile, data, source)
    params = dict(spec.params)
    if overrides:
        for key in overrides:
            if not isinstance(key, str):
                raise ConfigError(f"{path} (with --set)", "params", "parameter names are strings")
        params.update(overrides)
        source = f"{path} (with --set)"
    built: Any = build(PARAMS[spec.kind], params, source, "params")
    if isinstance(built, WaveformParams):
        built.load(path.parent, source)  # its CSV lies beside the experiment file
    if limits is not None:
        check_against_rig(spec.kind, built, limits, source)
    return Experiment(
        name=name,
        kind=spec.kind,
        description=spec.description,
        controllers=spec.controllers,
        default_controller=spec.default_controller,
        params=built,
        source=str(path),
        recommended_controller=spec.recommended_controller,
        recommended_source=spec.recommended_source,
    )
