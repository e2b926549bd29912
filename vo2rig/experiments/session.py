"""Runs and their records: what a bench starts, and how each run's record ends.

`Session.prepare` turns (experiment, controller, overrides) into an `ActiveRun`
bound to a run record: the experiment's kind builds the program
(`definitions.KINDS`), the controller registry the law. When the cycle ends
the run, `_finish` finalises the record: samples synced, the kind's metrics,
meta.json with the outcome. `vo2rig.experiments.bench.Bench` owns one.
"""

from __future__ import annotations

import datetime as dt
import functools
import hashlib
import importlib.metadata
import json
import platform
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vo2rig.config.rig import LoadedConfig
from vo2rig.config.schema import ConfigError, did_you_mean, to_plain
from vo2rig.experiments import definitions as defs
from vo2rig.experiments.controllers import (
    Binding,
    Extras,
    UnknownController,
    actuation_params,
    bind_controller,
)
from vo2rig.experiments.programs import HoldProgram
from vo2rig.experiments.reach import record_saturation
from vo2rig.loop.cycle import ActiveRun
from vo2rig.loop.drift import DriftWatch
from vo2rig.loop.safety import Fault
from vo2rig.recording import (
    COLUMNS,
    FLAG_BITS,
    RECORD_FORMAT,
    RunWriter,
    catalog,
    column_units,
    create_run,
    load_run,
)
from vo2rig.recording.writer import REFERENCE_UNITS
from vo2rig.sensing.model_file import SensingModels
from vo2rig.version import __version__

_FINALISE_RETRY_S = 1.0  # a refused final meta.json is tried again this often


def config_hash(loaded: LoadedConfig) -> str:
    canonical = json.dumps(to_plain(loaded.rig), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def _versions() -> dict[str, str]:
    # from the installed distributions' metadata: importing python-control (and with it
    # matplotlib) only to read its version costs seconds of start-up
    return {"vo2rig": __version__, "python": platform.python_version(),
            "numpy": _dist_version("numpy"), "scipy": _dist_version("scipy"),
            "control": _dist_version("control")}


def _dist_version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")


def resolve_runs_dir(loaded: LoadedConfig, explicit: str | None) -> Path:
    configured = loaded.rig.recording.runs_dir
    return catalog.resolve_runs_dir(explicit, loaded.resolve(configured) if configured else None)


@dataclass
class PreparedRun:
    experiment: defs.Experiment
    binding: Binding
    run: ActiveRun
    writer: RunWriter
    meta: dict[str, Any]
    on_end: list[Callable[[PreparedRun], None]] = field(default_factory=list)
    metrics: dict[str, Any] | None = None
    # why the record is not complete on disk (full disk, I/O error); None when it is
    record_error: str | None = None

    @property
    def run_dir(self) -> Path:
        return self.writer.run_dir

    @property
    def done(self) -> bool:
        return self.run.outcome is not None


class Session:
    """The runs started on one bench: each prepared, bound to its record, finalised."""

    def __init__(self, loaded: LoadedConfig, runs_dir: Path, models: SensingModels | None, *,
                 log: Callable[..., None], sim_seed: int | None = None,
                 delta: float | None = None, background_finalise: bool = False,
                 model_refused: ConfigError | None = None, clock: str = "wall",
                 drift: DriftWatch | None = None) -> None:
        self.loaded = loaded
        # "wall" (the daemon), "virtual" (simulations) or "scaled xN" (a simulated rig's
        # daemon on a fast clock, `--clock-speed`): meta.json says
        self.clock = clock
        self.rig = loaded.rig
        self.runs_dir = runs_dir
        self.models = models  # None: no self-sensing (deflection programs are refused)
        self.model_refused = model_refused  # why a model file present was not used
        self.drift = drift  # the drift monitor: its state goes into meta.json at a run's end
        self.log = log
        self.sim_seed = sim_seed
        self.delta = delta
        self.experiments_dir = defs.experiments_dir(loaded.path)
        self.current: PreparedRun | None = None
        # The daemon finalises records off the loop thread (fsync, metrics: tens of ms on a
        # long run would make a tick late); simulations finalise in line, deterministically.
        self.background_finalise = background_finalise
        self._finalisers: list[threading.Thread] = []
        self._closing = threading.Event()
        # run_id -> final meta the disk has not taken yet (full disk): overlaid on `runs`
        self.pending: dict[str, dict[str, Any]] = {}

    def join_finalisers(self, timeout_s: float = 30.0) -> None:
        for t in self._finalisers:
            t.join(timeout_s)
        self._finalisers = [t for t in self._finalisers if t.is_alive()]

    def close(self, timeout_s: float = 30.0) -> None:
        """Finish the records: a finaliser retrying a refused meta.json tries once more."""
        self._closing.set()
        self.join_finalisers(timeout_s)

    # -- runs --------------------------------------------------------------------------------

    def prepare(self, name: str, controller: str | None = None,
                overrides: dict[str, Any] | None = None, seed: int | None = None) -> PreparedRun:
        """Validate and build a run; raises ConfigError or UnknownController, starts nothing."""
        limits = defs.rig_limits(self.rig, self.models)
        exp = defs.load_experiment(self.experiments_dir, name, overrides, limits)
        ctrl = controller or exp.default_controller
        if ctrl not in exp.controllers:
            raise UnknownController(
                f"experiment {name!r} runs with {', '.join(exp.controllers)}, not {ctrl!r}"
                f"{did_you_mean(ctrl, exp.controllers)}")
        program = defs.KINDS[exp.kind].program(exp.params, self.rig.loop.period_s, seed)
        if isinstance(program, HoldProgram):  # the setpoints `set` may ask for on this rig
            program.limit_to(*defs.hold_span(program.mode, limits))
        if program.mode == "deflection" and self.models is None:
            if self.model_refused is not None:
                r = self.model_refused
                raise ConfigError(r.source, r.path, r.detail)
            raise ConfigError(str(self.loaded.resolve(self.rig.sensing.model_file)), "",
                              "no self-sensing model (looked in this file only: a rig's model is "
                              "never taken from elsewhere): run `vo2rig calibrate` first")
        binding = bind_controller(
            ctrl, program.mode, self.rig, self.loaded.controller_dirs(),
            self.models.feedforward_arrays() if self.models is not None else None,
            extras=Extras(program=program, actuation=actuation_params(self.models)))
        stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%S")
        meta = {
            "record_format": RECORD_FORMAT,
            "run_id": None,  # the unique directory name, set when the record is created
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
            "driver": self.rig.driver.name,
            "period_s": self.rig.loop.period_s,
            "owner": catalog.owner(),
            "started": _now(),
            "ended": None,
            "outcome": None,
            "fault": None,
            "columns": list(COLUMNS),
            "units": column_units(program.mode),
            "flags": {str(bit): name for bit, name in FLAG_BITS.items()},
            # t_s counts from the run's first row; the clock it was read from; the wall time
            # of that first row (set when the record ends; the first row's wall_time_s too)
            "clock": self.clock,
            "t0_unix_s": None,
            "t0_utc": None,
            # the drift monitor's state at the run's end (vo2rig.loop.drift; None: no monitor)
            "sensing_drift": None,
        }
        # raises RecordWriteError, leaving nothing behind, when the disk refuses the record
        writer = create_run(self.runs_dir, f"{stamp}-{name}-{ctrl}", meta,
                            self.rig.recording.fsync_interval_s)
        run = ActiveRun(program=program, law=binding.law, record=writer.record,
                        name=f"{name}/{ctrl}",
                        temperature_input=getattr(binding.law, "set_temperature", None))
        if isinstance(program, HoldProgram):
            run.observe, run.event = program.observe, writer.event
        prepared = PreparedRun(exp, binding, run, writer, meta)
        run.finish = functools.partial(self._finish, prepared)
        return prepared

    def _sensing_meta(self) -> dict[str, Any] | None:
        if self.models is None:
            return None
        path = self.loaded.resolve(self.rig.sensing.model_file)
        setting = self.rig.sensing.model
        # "model": the model that ran; "model_setting": `sensing.model` (`calibrated`: the
        # calibration's choice, named by "model")
        return {"model_file": str(path),
                "model": self.models.selected_model if setting == "calibrated" else setting,
                "model_setting": setting,
                "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
                "rig_id": self.models.rig_id, "created": self.models.created,
                "recording": self.models.recording}

    def _finish(self, prepared: PreparedRun, outcome: str, fault: Fault | None) -> None:
        """Called by the cycle in the loop thread when the run ends."""
        if self.drift is not None:  # read on the loop thread, which updates it
            prepared.meta["sensing_drift"] = self.drift.summary(prepared.run.t_start_s)
        if not self.background_finalise:
            self._finalise(prepared, outcome, fault)
            return
        prepared.writer.closed = True  # no row after the end, even before the thread runs
        t = threading.Thread(target=self._finalise, args=(prepared, outcome, fault),
                             name=f"vo2rig-finalise-{prepared.meta['run_id']}")
        self._finalisers = [f for f in self._finalisers if f.is_alive()] + [t]
        t.start()

    def _finalise(self, prepared: PreparedRun, outcome: str, fault: Fault | None) -> None:
        """Close the run's record: samples synced, metrics computed, meta.json final.

        Never raises: a record the disk refuses is logged (`record_io`) and, off the loop
        thread, its final meta.json is retried until the disk takes it or the session closes."""
        writer = prepared.writer
        run_id = prepared.meta["run_id"]
        try:
            writer.close()
        except OSError as exc:
            self._record_io(prepared, f"samples.csv: {exc}")
        try:
            data = load_run(writer.run_dir)
            n = len(data)
            score = defs.KINDS[prepared.experiment.kind].score
            prepared.metrics = (score(data, prepared.run, prepared.experiment.params)
                                if n and score is not None else {})
            if "rmse_um" in prepared.metrics:  # deflection tracking: the actuator's share
                params = prepared.experiment.params
                step = ((params.hold_s, params.setpoints_um, params.settle_s)
                        if prepared.experiment.kind == "step" else None)
                prepared.metrics.update(record_saturation(data, prepared.run.program, self.rig,
                                                          step))
            prepared.metrics["ticks"] = n
            writer.write_metrics(prepared.metrics)
        except OSError as exc:
            self._record_io(prepared, f"metrics.json: {exc}")
        except Exception as exc:  # metrics must never keep the record from being finalised
            self.log("metrics_error", run=run_id, error=repr(exc))
        t0 = writer.t0_unix_s
        if t0 is not None:
            prepared.meta.update(t0_unix_s=round(t0, 3), t0_utc=dt.datetime.fromtimestamp(
                t0, dt.UTC).isoformat(timespec="milliseconds"))
        prepared.meta.update(ended=_now(), outcome=outcome,
                             fault=fault.as_dict() if fault else None)
        self._write_final_meta(prepared)
        for cb in prepared.on_end:
            cb(prepared)
        self.current = None if self.current is prepared else self.current

    def _record_io(self, prepared: PreparedRun, error: str) -> None:
        prepared.record_error = prepared.record_error or error
        self.log("record_io", run=prepared.meta["run_id"], error=error)

    def _write_final_meta(self, prepared: PreparedRun) -> None:
        """meta.json with the outcome; retried each second (daemon) while the disk refuses."""
        run_id = prepared.meta["run_id"]
        while True:
            try:
                prepared.writer.write_final_meta(prepared.meta)
            except OSError as exc:
                error = f"meta.json: {exc}"
                if run_id not in self.pending:
                    self._record_io(prepared, error)
                    self.pending[run_id] = prepared.meta  # `runs` shows the outcome meanwhile
                if self.background_finalise and not self._closing.is_set():
                    self._closing.wait(_FINALISE_RETRY_S)
                    continue
                if self.background_finalise:
                    self.log("record_io", run=run_id, error=f"{error}; outcome "
                             f"{prepared.meta['outcome']!r} not on disk at exit")
                prepared.writer.release()
                break
            if self.pending.pop(run_id, None) is not None:
                self.log("record_finalised", run=run_id, outcome=prepared.meta["outcome"])
            break
