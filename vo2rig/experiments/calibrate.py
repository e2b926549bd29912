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
from vo2rig.drivers.config import SimDriverConfig
from vo2rig.experiments.bench import Bench
from vo2rig.experiments.progress import NO_PROGRESS, Progress, run_listener
from vo2rig.loop.cycle import Request
from vo2rig.recording import load_run
from vo2rig.sensing.branches import Recording
from vo2rig.sensing.calibration import CalibrationResult, fit_all
from vo2rig.sensing.model_file import save_models


@dataclass(frozen=True)
class Calibration:
    result: CalibrationResult
    model_path: Path
    major_run: Path
    minor_run: Path | None


def record_cycle(bench: Bench, experiment: str, overrides: dict[str, Any] | None,
                 progress: Progress = NO_PROGRESS) -> Path:
    prepared = bench.prepare(experiment, "temperature-pid", overrides)
    run = prepared.run
    progress.phase(f"{experiment} (recording)", run.program.duration_s, "s")
    listener = run_listener(progress, lambda: run.t_start_s if bench.cycle.run is run else None)
    bench.cycle.listeners.append(listener)
    bench.cycle.submit(Request("start", run))
    try:
        bench.runner.run(until=lambda c: prepared.done)
    finally:
        bench.cycle.listeners.remove(listener)
    progress.advance(run.program.duration_s)
    progress.end()
    if prepared.run.outcome != "completed":
        fault = prepared.run.fault
        raise ConfigError(str(prepared.run_dir), "", f"calibration cycle {experiment} ended "
                          f"{prepared.run.outcome}" + (f": {fault.message}" if fault else ""))
    return prepared.run_dir


def _recording(run_dir: Path) -> Recording:
    data = load_run(run_dir)
    return Recording(data["t_s"], data["temperature_C"], data["resistance_ohm"],
                     data["deflection_actual_um"], source=run_dir.name)


def calibrate(loaded: LoadedConfig, *, out: str | None = None, runs_dir: str | None = None,
              overrides: dict[str, Any] | None = None, minor_loops: bool = True,
              log: Any = None, progress: Progress = NO_PROGRESS) -> Calibration:
    simulated = isinstance(loaded.rig.driver, SimDriverConfig)
    clock = VirtualClock() if simulated else WallClock()
    bench = Bench(loaded, clock, runs_dir=runs_dir, log=log, self_sensing=False)
    bench.open()
    try:
        major = record_cycle(bench, "sweep", overrides, progress)
        minor = record_cycle(bench, "sweep-minor", overrides, progress) if minor_loops else None
    finally:
        bench.close()
    progress.phase("fit", 1, "fit")
    result = fit_all(_recording(major), _recording(minor) if minor else None,
                     config=loaded.rig.sensing, rig_id=loaded.rig.rig_id,
                     recording_id=major.name)
    model_path = Path(out) if out else loaded.resolve(loaded.rig.sensing.model_file)
    model_path.parent.mkdir(parents=True, exist_ok=True)
    save_models(model_path, result.models)
    progress.advance(1)
    progress.end()
    return Calibration(result, model_path, major, minor)
