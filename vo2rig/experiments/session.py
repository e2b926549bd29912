"""A bench: one rig config made runnable, and the runs started on it.

`Bench` opens the configured driver on an injected clock and builds the cycle
and its runner; `prepare` turns (experiment, controller, overrides) into an
`ActiveRun` bound to a run record. The daemon and `vo2rig simulate` use the
same two calls; only the clock and who calls `runner.run` differ.
"""

from __future__ import annotations

import datetime as dt
import functools
import hashlib
import json
import os
import platform
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vo2rig import __version__
from vo2rig.clock import Clock
from vo2rig.config.rig import LoadedConfig
from vo2rig.config.schema import ConfigError, to_plain
from vo2rig.drivers.base import Driver
from vo2rig.drivers.factory import make_driver
from vo2rig.experiments import definitions as defs
from vo2rig.experiments.controllers import Binding, UnknownController, bind_controller
from vo2rig.experiments.metrics import run_metrics
from vo2rig.experiments.programs import (
    MultisineProgram,
    PiecewiseProgram,
    StepProgram,
    current_steps_knots,
    sweep_knots,
)
from vo2rig.experiments.sysid import fit_steps
from vo2rig.loop.cycle import ActiveRun, ControlCycle, Estimator
from vo2rig.loop.runner import LoopRunner
from vo2rig.loop.safety import Fault, OutputLimiter, Safety
from vo2rig.loop.scheduler import Scheduler
from vo2rig.recording import COLUMNS, RunWriter, load_run
from vo2rig.sensing.estimator import Estimator as SelfSensingEstimator
from vo2rig.sensing.model_file import SensingModels, load_models

REFERENCE_UNITS = {"deflection": "um", "temperature": "C", "current": "A"}


class NoEstimator:
    """Stands in while no self-sensing model exists (calibration, system identification)."""

    valid = True
    fault: str | None = None

    def reset(self) -> None:
        pass

    def update(self, resistance_ohm: float) -> float:
        return float("nan")


def config_hash(loaded: LoadedConfig) -> str:
    canonical = json.dumps(to_plain(loaded.rig), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def _versions() -> dict[str, str]:
    import control
    import numpy
    import scipy

    return {"vo2rig": __version__, "python": platform.python_version(),
            "numpy": numpy.__version__, "scipy": scipy.__version__,
            "control": control.__version__}


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")


def resolve_runs_dir(loaded: LoadedConfig, explicit: str | None) -> Path:
    if explicit:
        return Path(explicit)
    if loaded.rig.recording.runs_dir:
        return loaded.resolve(loaded.rig.recording.runs_dir)
    state = os.environ.get("STATE_DIRECTORY")
    if state:
        return Path(state.split(":")[0]) / "runs"
    return Path("runs")


@dataclass
class PreparedRun:
    experiment: defs.Experiment
    binding: Binding
    run: ActiveRun
    writer: RunWriter
    meta: dict[str, Any]
    step_info: tuple[float, Any, float] | None = None  # (hold_s, setpoints, settle_s)
    on_end: list[Callable[[PreparedRun], None]] = field(default_factory=list)
    metrics: dict[str, Any] | None = None

    @property
    def run_dir(self) -> Path:
        return self.writer.run_dir

    @property
    def done(self) -> bool:
        return self.run.outcome is not None


class Bench:
    def __init__(self, loaded: LoadedConfig, clock: Clock, *, driver: Driver | None = None,
                 runs_dir: str | None = None, log: Callable[..., None] | None = None,
                 sim_seed: int | None = None, delta: float | None = None,
                 self_sensing: bool = True, background_finalise: bool = False) -> None:
        self.loaded = loaded
        self.rig = loaded.rig
        self.clock = clock
        self.log = log or (lambda event, **kw: None)
        self.runs_dir = resolve_runs_dir(loaded, runs_dir)
        # Without self-sensing (calibration) the loop runs on the PSD and RTD alone.
        self.models = self._load_models() if self_sensing else None
        self.estimator: Estimator = (
            SelfSensingEstimator(self.models, self.rig.sensing) if self.models else NoEstimator()
        )
        self.driver = driver or make_driver(self.rig, clock, seed=sim_seed, delta=delta)
        self.sim_seed = sim_seed
        self.delta = delta
        rig = self.rig
        self.cycle = ControlCycle(self.driver, rig.channels, self.estimator,
                                  Safety(rig.safety, self_sensing=self.models is not None),
                                  OutputLimiter(rig.safety, rig.loop.period_s), log=self.log)
        self.scheduler = Scheduler(clock, rig.loop.period_s, rig.loop.scheduler)
        self.runner = LoopRunner(self.cycle, self.scheduler, log=self.log)
        self.experiments_dir = defs.experiments_dir(loaded.path)
        self.current: PreparedRun | None = None
        # The daemon finalises records off the loop thread (fsync, metrics: tens of ms on a
        # long run would make a tick late); simulations finalise in line, deterministically.
        self.background_finalise = background_finalise
        self._finalisers: list[threading.Thread] = []

    def _load_models(self) -> SensingModels | None:
        path = self.loaded.resolve(self.rig.sensing.model_file)
        if not path.exists():
            return None
        return load_models(path)

    def open(self) -> None:
        self.driver.open()

    def close(self) -> None:
        self.driver.safe()
        self.driver.close()
        self.join_finalisers()

    def join_finalisers(self, timeout_s: float = 30.0) -> None:
        for t in self._finalisers:
            t.join(timeout_s)
        self._finalisers = [t for t in self._finalisers if t.is_alive()]

    # -- runs --------------------------------------------------------------------------------

    def prepare(self, name: str, controller: str | None = None,
                overrides: dict[str, Any] | None = None, seed: int | None = None) -> PreparedRun:
        """Validate and build a run; raises ConfigError or UnknownController, starts nothing."""
        exp = defs.load_experiment(self.experiments_dir, name, overrides,
                                   defs.rig_limits(self.rig, self.models))
        ctrl = controller or exp.default_controller
        if ctrl not in exp.controllers:
            raise UnknownController(
                f"experiment {name!r} runs with {', '.join(exp.controllers)}, not {ctrl!r}")
        program, step_info = self._program(exp, seed)
        binding = bind_controller(ctrl, self, program.mode)
        if program.mode == "deflection" and self.models is None:
            raise ConfigError(str(self.loaded.resolve(self.rig.sensing.model_file)), "",
                              "no self-sensing model: run `vo2rig calibrate` first")
        stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%S")
        run_dir = self.runs_dir / f"{stamp}-{name}-{ctrl}"
        n = 1
        while run_dir.exists():
            n += 1
            run_dir = self.runs_dir / f"{stamp}-{name}-{ctrl}-{n}"
        writer = RunWriter(run_dir, self.rig.recording.fsync_interval_s)
        meta = {
            "run_id": run_dir.name,
            "experiment": {"name": name, "kind": exp.kind, "params": exp.plain_params(),
                           "source": exp.source},
            "controller": binding.describe,
            "reference_unit": REFERENCE_UNITS[program.mode],
            "mode": program.mode,
            "seed": {"program": seed, "sim": self.sim_seed},
            "delta": self.delta,
            "config": {"path": str(self.loaded.path), "sha256": config_hash(self.loaded),
                       "resolved": to_plain(self.rig)},
            "self_sensing": self._sensing_meta(),
            "versions": _versions(),
            "driver": type(self.rig.driver).TYPE_TAG,
            "period_s": self.rig.loop.period_s,
            "started": _now(),
            "ended": None,
            "outcome": None,
            "fault": None,
            "columns": list(COLUMNS),
        }
        writer.write_meta(meta)
        run = ActiveRun(program=program, law=binding.law, record=writer.record,
                        name=f"{name}/{ctrl}")
        prepared = PreparedRun(exp, binding, run, writer, meta, step_info)
        run.finish = functools.partial(self._finish, prepared)
        return prepared

    def _program(self, exp: defs.Experiment, seed: int | None) -> tuple[Any, Any]:
        p = exp.params
        period = self.rig.loop.period_s
        if exp.kind == "step":
            program = StepProgram(p.setpoints_um, p.hold_s, p.initial_um, p.initial_s)
            return program, (p.hold_s, p.setpoints_um, p.settle_s)
        if exp.kind == "multisine":
            return MultisineProgram(p.frequencies_Hz, p.peak_amplitude_um, p.offset_um,
                                    p.duration_s, period, p.noise_max_A,
                                    p.noise_seed if seed is None else seed,
                                    initial_s=p.initial_s), None
        if exp.kind == "sweep":
            return PiecewiseProgram(sweep_knots(p.start_C, p.turning_points_C, p.rate_C_per_s,
                                                p.hold_s, p.settle_s), mode="temperature"), None
        return PiecewiseProgram(current_steps_knots(p.currents_A, p.hold_s, p.rest_s),
                                mode="current"), None

    def _sensing_meta(self) -> dict[str, Any] | None:
        if self.models is None:
            return None
        path = self.loaded.resolve(self.rig.sensing.model_file)
        return {"model_file": str(path), "model": self.rig.sensing.model,
                "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
                "rig_id": self.models.rig_id, "created": self.models.created,
                "recording": self.models.recording}

    def _finish(self, prepared: PreparedRun, outcome: str, fault: Fault | None) -> None:
        """Called by the cycle in the loop thread when the run ends."""
        if not self.background_finalise:
            self._finalise(prepared, outcome, fault)
            return
        prepared.writer.closed = True  # no row after the end, even before the thread runs
        t = threading.Thread(target=self._finalise, args=(prepared, outcome, fault),
                             name=f"vo2rig-finalise-{prepared.meta['run_id']}")
        self._finalisers = [f for f in self._finalisers if f.is_alive()] + [t]
        t.start()

    def _finalise(self, prepared: PreparedRun, outcome: str, fault: Fault | None) -> None:
        """Close the run's record: samples synced, metrics computed, meta.json final."""
        writer = prepared.writer
        writer.close()
        try:
            data = load_run(writer.run_dir)
            n = len(data)
            program = prepared.run.program
            if n and program.mode == "deflection":
                # metrics over the scored part: from the program's scored_from_s to its end
                t = data["t_s"] - prepared.run.t_start_s
                t0 = getattr(program, "scored_from_s", 0.0)
                keep = (t >= t0 - 1e-9) & (t < program.duration_s)
                prepared.metrics = run_metrics(
                    t[keep] - t0, data["reference"][keep], data["deflection_actual_um"][keep],
                    data["deflection_self_um"][keep], data["controller_A"][keep],
                    prepared.step_info)
                prepared.metrics["scored_from_s"] = t0
            elif n and program.mode == "current":
                # the commanded steps (the reference), not the slew-limited applied current
                fits = fit_steps(data["t_s"], data["reference"], data["temperature_C"])
                prepared.metrics = {"steps": [f.as_dict() for f in fits]}
            else:
                prepared.metrics = {}
            prepared.metrics["ticks"] = n
            writer.write_metrics(prepared.metrics)
        except Exception as exc:  # metrics must never keep the record from being finalised
            self.log("metrics_error", run=prepared.meta["run_id"], error=repr(exc))
        prepared.meta.update(ended=_now(), outcome=outcome,
                             fault=fault.as_dict() if fault else None)
        writer.write_meta(prepared.meta)
        for cb in prepared.on_end:
            cb(prepared)
        self.current = None if self.current is prepared else self.current
