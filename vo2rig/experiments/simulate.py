"""Running one experiment on the simulated rig on the virtual clock (`vo2rig simulate`)."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Any

from vo2rig.clock import VirtualClock
from vo2rig.config.rig import LoadedConfig
from vo2rig.config.schema import ConfigError
from vo2rig.experiments.bench import Bench
from vo2rig.experiments.reach import predict_reach
from vo2rig.experiments.session import PreparedRun
from vo2rig.loop.cycle import Request

CORE_KEYS = ("rmse_um", "max_error_um", "steady_state_error_um", "overshoot_um",
             "effort_sd_ma", "self_sensing_rmse_um")
# present on deflection runs (`vo2rig.experiments.metrics.saturation_split`)
SATURATION_KEYS = ("saturated_share", "rmse_saturated_um", "rmse_unsaturated_um",
                   "saturated_error_share", "steady_state_error_unsaturated_max_um",
                   "steady_state_steps_unsaturated")


@dataclass(frozen=True)
class SimulationResult:
    prepared: PreparedRun
    ticks: int
    seed: int | None
    delta: float | None
    # the current the program needs on this rig, predicted before the run
    # (`vo2rig.experiments.reach`), and the warnings it gave
    reach: dict[str, Any] | None = None
    warnings: tuple[str, ...] = ()

    def summary(self) -> dict[str, Any]:
        p = self.prepared
        m = p.metrics or {}
        return {
            "experiment": p.experiment.name,
            "controller": p.binding.name,
            "seed": self.seed,
            "delta": self.delta,
            "ticks": self.ticks,
            "duration_s": p.run.program.duration_s,
            "outcome": p.run.outcome,
            "fault": p.run.fault.as_dict() if p.run.fault else None,
            "run_dir": str(p.run_dir),
            "record_error": p.record_error,
            "metrics": {k: m.get(k) for k in (*CORE_KEYS, *SATURATION_KEYS)
                        if k in CORE_KEYS or k in m},
            # a temperature-mode run is scored in C
            **({"metrics_C": {k: m[k] for k in ("rmse_C", "max_error_C")}}
               if "rmse_C" in m else {}),
            **({"sysid": m["steps"]} if "steps" in m else {}),
            "warnings": list(self.warnings),
            "reach": self.reach,
        }


def simulate(loaded: LoadedConfig, experiment: str, controller: str | None = None, *,
             seed: int | None = None, delta: float | None = None,
             overrides: dict[str, Any] | None = None, runs_dir: str | None = None,
             log: Any = None) -> SimulationResult:
    if not loaded.rig.driver.simulated:
        raise ConfigError(str(loaded.path), "driver.type",
                          f"simulate runs on a simulated driver (on the virtual clock): "
                          f"{loaded.rig.driver.name!r} is hardware; use 'sim' or a driver "
                          f"that declares simulated = True")
    bench = Bench(loaded, VirtualClock(), runs_dir=runs_dir, sim_seed=seed, delta=delta,
                  log=log)
    prepared = bench.prepare(experiment, controller, overrides, seed)
    reach, warnings = predict_reach(loaded.rig, bench.models, prepared.experiment, delta)
    prepared.meta["reach"] = reach  # the record's meta.json carries the prediction
    bench.open()
    try:
        bench.cycle.submit(Request("start", prepared.run))
        bench.runner.run(until=lambda c: prepared.done)
    finally:
        bench.close()
        if not prepared.done:  # the loop raised: the cycle ended the run as faulted already
            with contextlib.suppress(OSError):
                prepared.writer.close()
    return SimulationResult(prepared, prepared.writer.rows, seed, delta, reach, warnings)

