"""The self-sensing calibration: record the cycle under temperature control, fit, save.

Two recordings, both through the configured driver and the same loop as every
experiment, with the temperature PID on the RTD (the paper's DAQ mode 1): the
major loop (`sweep`) that both models are fitted on, and minor loops
(`sweep-minor`) used only to validate them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vo2rig.clock import VirtualClock, WallClock
from vo2rig.config.rig import LoadedConfig
from vo2rig.config.schema import ConfigError
from vo2rig.experiments.bench import Bench
from vo2rig.experiments.program_check import ProgramCheck, ProgramNotFollowed, check_program
from vo2rig.loop.cycle import Request
from vo2rig.recording import RunData, load_run
from vo2rig.sensing.branches import Recording
from vo2rig.sensing.calibration import CalibrationResult, fit_all
from vo2rig.sensing.model_file import save_models


@dataclass(frozen=True)
class Calibration:
    result: CalibrationResult
    model_path: Path
    major_run: Path
    minor_run: Path | None
    checks: tuple[ProgramCheck, ...] = ()


def record_cycle(bench: Bench, experiment: str, overrides: dict[str, Any] | None) -> Path:
    prepared = bench.prepare(experiment, "temperature-pid", overrides)
    bench.cycle.submit(Request("start", prepared.run))
    bench.runner.run(until=lambda c: prepared.done)
    if prepared.run.outcome != "completed":
        fault = prepared.run.fault
        raise ConfigError(str(prepared.run_dir), "", f"calibration cycle {experiment} ended "
                          f"{prepared.run.outcome}" + (f": {fault.message}" if fault else ""))
    return prepared.run_dir


def _recording(data: RunData) -> Recording:
    run_dir = data.path
    return Recording(data["t_s"], data["temperature_C"], data["resistance_ohm"],
                     data["deflection_actual_um"], source=run_dir.name)


def calibrate(loaded: LoadedConfig, *, out: str | None = None, runs_dir: str | None = None,
              overrides: dict[str, Any] | None = None, minor_loops: bool = True,
              log: Any = None) -> Calibration:
    simulated = loaded.rig.driver.simulated  # a simulated driver runs on the virtual clock
    clock = VirtualClock() if simulated else WallClock()
    bench = Bench(loaded, clock, runs_dir=runs_dir, log=log, self_sensing=False)
    bench.open()
    try:
        major = record_cycle(bench, "sweep", overrides)
        minor = record_cycle(bench, "sweep-minor", overrides) if minor_loops else None
    finally:
        bench.close()
    return fit_runs(loaded, major, minor, out=out)


def _sweep_record(run_dir: Path, what: str) -> RunData:
    """A completed temperature-sweep record (a calibration cycle), or a ConfigError why not."""
    data = load_run(run_dir)
    meta = data.meta
    kind = (meta.get("experiment") or {}).get("kind")
    if kind not in SWEEP_KINDS or meta.get("mode") != "temperature":
        raise ConfigError(str(run_dir), "meta.json", f"expected the record of a temperature "
                          f"sweep (the calibration's {what}: `sweep`, `sweep-minor` or "
                          f"`calibrate`), got kind {kind!r}")
    if meta.get("outcome") != "completed":
        raise ConfigError(str(run_dir), "meta.json", f"expected a completed run, got outcome "
                          f"{meta.get('outcome')!r}")
    return data


SWEEP_KINDS = ("sweep", "calibrate")


def fit_runs(loaded: LoadedConfig, major: Path, minor: Path | None = None, *,
             out: str | None = None) -> Calibration:
    """Fit both models on recorded cycles (`calibrate`, or `calibrate --from-run DIR`).

    Raises ProgramNotFollowed, writing nothing, when a recording did not follow its program."""
    major_data = _sweep_record(major, "major loop")
    minor_data = _sweep_record(minor, "minor loops") if minor is not None else None
    checks = [check_program(major_data)]
    if minor_data is not None:
        checks.append(check_program(minor_data))
    if any(c.problems for c in checks):
        raise ProgramNotFollowed(checks)
    result = fit_all(_recording(major_data),
                     _recording(minor_data) if minor_data is not None else None,
                     config=loaded.rig.sensing, rig_id=loaded.rig.rig_id,
                     recording_id=major.name)
    model_path = Path(out) if out else loaded.resolve(loaded.rig.sensing.model_file)
    model_path.parent.mkdir(parents=True, exist_ok=True)
    save_models(model_path, result.models)
    return Calibration(result, model_path, major, minor, tuple(checks))
