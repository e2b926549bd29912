"""What a worker computes: a draw's calibration, and one point on it.

Both are plain functions of picklable task objects, so the same code runs in a local
worker process and on a Dask worker, and the result depends on the task alone (never on
the worker, the order or the number of workers):

- `calibrate_draw`: the draw's rig calibrated as a user would on that rig: the `sweep`,
  `sweep-minor` and `sweep-forc` (reversal curves) programs under the temperature PID (with
  the campaign's `calibration` overrides), then the fits of `vo2rig calibrate` (the
  self-sensing Preisach weights on the major loop and the reversal curves, the minor loops
  only validating; and the deflection-temperature hysteresis model `cascade` inverts).
  Returns the model file's text and the figures (`CALIBRATION_FIGURES`).
- `design_draw`: `cascade` designed from that calibration (its deflection-temperature
  hysteresis model, fitted on the major loop and the reversal curves), as `vo2rig design
  --controller cascade` would on that rig. Returns the controller file's text.
- `run_point`: the draw's rig with that model (and for `cascade` that design), one
  experiment with one controller through `simulate` (the daemon's loop on the virtual
  clock), scored by the experiment's metrics.

Each task works in its own temporary directory (model file, run records) under the task's
`work_dir` (the campaign's `OUT/tmp`, so a killed campaign leaves nothing in /tmp; the
system's temporary directory where that does not exist, e.g. on a remote Dask worker),
removed after unless the campaign keeps records. Paths of that directory never reach a
result: messages name it `$TMP`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import re
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_limits

from vo2rig.config.files import parse_yaml_text
from vo2rig.config.rig import LoadedConfig
from vo2rig.config.schema import ConfigError
from vo2rig.drivers.base import DriverError
from vo2rig.plant.family import Family, load_family
from vo2rig.sensing.model_file import models_from_data

METRICS = ("rmse_um", "max_error_um", "steady_state_error_um", "effort_sd_ma",
           "self_sensing_rmse_um")
# how much of the scored time the current sat at a limit, and the error there and elsewhere
# (`vo2rig.experiments.metrics.saturation_split`): which errors a better law could remove.
# Reported beside METRICS, not scored: a None (no saturated tick) is no missing value.
SATURATION_METRICS = ("saturated_share", "rmse_saturated_um", "rmse_unsaturated_um",
                      # steps: the largest steady error where the current had room
                      # (`metrics.steady_state_unsaturated`)
                      "steady_state_error_unsaturated_max_um")
PARAM_PREFIX = "p_"  # results.csv: the draw's parameters are columns p_<name>
CALIBRATION_FIGURES = ("peak_C",  # the major loop's peak: 85 C, or lower on a weak stage
                       "max_error_um", "hysteresis_model_max_error_um",
                       "hysteresis_model_rms_error_um",
                       # both models on the minor loops (`sweep-minor`), never fitted on
                       "polynomial_minor_loop_rms_error_um",
                       "polynomial_minor_loop_max_error_um",
                       "hysteresis_model_minor_loop_rms_error_um",
                       "hysteresis_model_minor_loop_max_error_um",
                       # the model chosen on validation (`sensing.model: calibrated`)
                       "selected_minor_loop_rms_error_um",
                       "selected_minor_loop_max_error_um")
# the chosen model's name: a text figure (`calibrate --json`'s self_sensing_selection.winner)
CALIBRATION_LABELS = ("selected_model",)

# controllers designed per draw from its calibration (a design task before their points);
# there is no batch form of them: with `engine: batch` their points run scalar
PER_DRAW_DESIGN = ("cascade",)
DESIGN_FIGURES = ("outer_ki", "robust_stability_bound", "closed_loop_max_pole_abs_worst")
TMP_PREFIX = "vo2rig-"  # every task's temporary directory: OUT/tmp/vo2rig-<task>-*

_RUN_ID = re.compile(r"\b\d{8}T\d{6}-[A-Za-z0-9_-]+?(-\d+)?: ")
_FAMILIES: dict[tuple[str, str], Family] = {}  # per worker process: (path, sha) -> family


def _family(path: str, sha256: str) -> Family:
    key = (path, sha256)
    fam = _FAMILIES.get(key)
    if fam is None:
        fam = load_family(path)
        if fam.sha256 != sha256:
            raise RuntimeError(f"{path} changed while the campaign runs")
        _FAMILIES[key] = fam
    return fam


@dataclass(frozen=True)
class CalibrationTask:
    family_path: str
    family_sha256: str
    seed: int
    index: int
    rate_C_per_s: float
    hold_s: float
    settle_s: float
    calibration_seed: int
    reversal_curves: bool = True
    work_dir: str | None = None  # parent of the task's temporary directory
    adapt_peak: bool = True


@dataclass(frozen=True)
class DesignTask:
    family_path: str
    family_sha256: str
    seed: int
    index: int
    model_text: str  # the draw's calibration
    work_dir: str | None = None


@dataclass(frozen=True)
class PointTask:
    family_path: str
    family_sha256: str
    seed: int
    index: int
    point_id: str
    experiment: str
    controller: str
    noise_seed: int
    overrides: tuple[tuple[str, Any], ...]
    model_text: str
    records_dir: str | None  # keep the run record there; None: discard it
    controller_text: str | None = None  # a per-draw design (`cascade`): its file's text
    work_dir: str | None = None


def _draw_config(task: CalibrationTask | DesignTask | PointTask) -> LoadedConfig:
    fam = _family(task.family_path, task.family_sha256)
    return fam.loaded(fam.draw(task.seed, task.index))


def _task_dir(work_dir: str | None, kind: str) -> Path:
    parent = work_dir if work_dir and os.path.isdir(work_dir) else None
    return Path(tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{kind}-", dir=parent))


def _clean_message(text: str, tmp: Path) -> str:
    """A message without the task's temporary paths and run ids (the wall-clock start)."""
    return _RUN_ID.sub("", text.replace(str(tmp), "$TMP"))


def _finite(v: Any) -> float | None:
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else None


# Every task runs with one BLAS thread, wherever it runs (local worker processes, a Dask
# worker, in-process). The fits' QR and least squares then sum in one order, so a draw's
# calibration does not depend on how many cores the machine has; and with one worker per
# core, BLAS threads of their own only oversubscribe the cores (on this project's 2-core VM
# the self-sensing fit took 15-21 s CPU with two threads per worker against 5 s with one).
BLAS_THREADS = 1


def _timed(fn: Callable[[Any], dict[str, Any]]) -> Callable[[Any], dict[str, Any]]:
    """The task's result with its CPU time, `cpu_s` (timing only: never in the table),
    computed with BLAS_THREADS BLAS threads."""

    @functools.wraps(fn)
    def timed(task: Any) -> dict[str, Any]:
        with threadpool_limits(limits=BLAS_THREADS, user_api="blas"):
            cpu = time.process_time()
            out = fn(task)
            out["cpu_s"] = time.process_time() - cpu
        return out

    return timed


# What a campaign's model files name as their recording: the major loop's run id without
# its wall-clock stamp (the run records are temporary), so a calibration depends on the
# draw alone, whichever engine computed it.
RECORDING_ID = "sweep-temperature-pid"


def _calibration_config(task: CalibrationTask) -> LoadedConfig:
    """The draw's rig with the calibration's noise seed."""
    loaded = _draw_config(task)
    rig = loaded.rig
    rig = dataclasses.replace(rig, plant=dataclasses.replace(rig.plant,
                                                             seed=task.calibration_seed))
    return dataclasses.replace(loaded, rig=rig)


def _cycle_overrides(task: CalibrationTask) -> dict[str, Any]:
    return {"rate_C_per_s": task.rate_C_per_s, "hold_s": task.hold_s,
            "settle_s": task.settle_s}


def _calibrated(task: CalibrationTask, cal: Any, model_text: str) -> dict[str, Any]:
    s = {**cal.result.summary(), "peak_C": cal.checks[0].peak_requested_C}
    return {"index": task.index, "ok": True, "error": None, "model_text": model_text,
            "figures": {**{k: _finite(s.get(k)) for k in CALIBRATION_FIGURES},
                        **{k: s.get(k) for k in CALIBRATION_LABELS}}}


@_timed
def calibrate_draw(task: CalibrationTask) -> dict[str, Any]:
    """{"index", "ok", "model_text" | "error", "figures", "cpu_s"} for the task's draw."""
    return _calibrate_one(task)


def _calibrate_one(task: CalibrationTask, failed: Any = None) -> dict[str, Any]:
    """`calibrate_draw`; `failed`: the ProgramNotFollowed of the standard major loop when
    the batch calibration already ran it on this draw (the scalar path goes on from there)."""
    # Imported per task, not at the top: this module imports in 0.25 s, with every task's
    # modules in 4.5 s (control.design alone 2.2 s), and a worker runs few kinds of task.
    from vo2rig.experiments.calibrate import calibrate, calibrate_adapting_peak
    from vo2rig.sensing.branches import CalibrationError

    loaded = _calibration_config(task)
    tmp = _task_dir(task.work_dir, "calibration")
    try:
        kwargs: dict[str, Any] = dict(
            out=str(tmp / "model.yaml"), runs_dir=str(tmp / "runs"),
            overrides=_cycle_overrides(task), minor_loops=True,
            reversal_curves=task.reversal_curves, recording_id=RECORDING_ID)
        if task.adapt_peak:
            cal = calibrate_adapting_peak(loaded, failed=failed, **kwargs)
        elif failed is not None:
            raise failed
        else:
            cal = calibrate(loaded, **kwargs)
        return _calibrated(task, cal, (tmp / "model.yaml").read_text())
    except (ConfigError, CalibrationError, DriverError) as exc:
        # run ids carry the wall-clock start: dropped, so the table depends on the draw alone
        error = _clean_message(str(exc), tmp)
        return {"index": task.index, "ok": False, "error": error, "model_text": None,
                "figures": dict.fromkeys((*CALIBRATION_FIGURES, *CALIBRATION_LABELS))}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@dataclass(frozen=True)
class CalibrationBatchTask:
    """Several draws' calibrations at once (`engine: batch`): one scalar task per draw, all
    with the same family, seeds and calibration settings."""

    tasks: tuple[CalibrationTask, ...]


def _batch_key(task: CalibrationTask) -> CalibrationTask:
    return dataclasses.replace(task, index=0)


@_timed
def calibrate_draws(task: CalibrationBatchTask) -> dict[str, Any]:
    """{"results": `calibrate_draw`'s result for each draw, in order, "scalar_indices": the
    draws calibrated by the scalar path, "cycles_cpu_s": the shared cycles' CPU, "cpu_s"}.

    The draws' cycles run together on the batch rig (`calibrate_batch`), each draw's fits
    on its own; a draw the batch form leaves without a calibration is calibrated by the
    scalar path (`calibrate_draw`): from its failed standard major loop on (the lowered
    peaks) when that was why, else from the start (a safety fault, a failed fit), so every
    result is the scalar one. A draw's `cpu_s` is its share of the shared cycles plus its
    own fits (and its scalar calibration, if any)."""
    # per task (import cost: see _calibrate_one)
    from vo2rig.experiments.batch_calibrate import calibrate_batch
    from vo2rig.experiments.program_check import ProgramNotFollowed

    tasks = task.tasks
    if not tasks:
        return {"results": []}
    first = _batch_key(tasks[0])
    if any(_batch_key(t) != first for t in tasks):
        raise ValueError("a calibration batch needs one family, seed and calibration setting")
    loadeds = [_calibration_config(t) for t in tasks]
    tmp = _task_dir(tasks[0].work_dir, "calibrations")
    try:
        cpu = time.process_time()
        outs = [str(tmp / f"{t.index}.yaml") for t in tasks]
        batch = calibrate_batch(loadeds[0], [c.rig.plant for c in loadeds], outs,
                                overrides=_cycle_overrides(tasks[0]), minor_loops=True,
                                reversal_curves=tasks[0].reversal_curves,
                                recording_id=RECORDING_ID)
        shared = time.process_time() - cpu - sum(b.fit_cpu_s for b in batch)
        results = []
        for t, b, out in zip(tasks, batch, outs, strict=True):
            share = shared / len(tasks) + b.fit_cpu_s
            if b.calibration is not None:
                res = _calibrated(t, b.calibration, Path(out).read_text())
                res["cpu_s"] = share
            else:
                # the standard major loop's failure goes on to the lowered peaks; a fault
                # or a failed fit: the scalar path from the start
                start = time.process_time()
                failed = (ProgramNotFollowed(list(b.checks))
                          if b.reason == "program" and len(b.checks) == 1 else None)
                res = _calibrate_one(t, failed)
                res["cpu_s"] = share + time.process_time() - start
            results.append(res)
        # the draws calibrated by the scalar path (timing and tests: never in the table)
        scalar = [t.index for t, b in zip(tasks, batch, strict=True) if b.calibration is None]
        return {"results": results, "scalar_indices": scalar, "cycles_cpu_s": shared}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@_timed
def design_draw(task: DesignTask) -> dict[str, Any]:
    """{"index", "ok", "controller_text" | "error", "figures", "cpu_s"}: `cascade` on the
    draw, from its calibration's hysteresis model (`vo2rig design --controller cascade`)."""
    # per task (import cost: see _calibrate_one)
    import numpy as np

    from vo2rig.control.design import design_cascade_file
    from vo2rig.experiments.controllers import actuation_params

    loaded = _draw_config(task)
    tmp = _task_dir(task.work_dir, "design")
    try:
        where = f"calibration of draw {task.index}"
        models = models_from_data(parse_yaml_text(task.model_text, where), where)
        res = design_cascade_file(loaded.rig.control, actuation_params(models),
                                  controllers_dir=tmp)
        figures = {"outer_ki": _finite(res.report["gains"]["outer_ki"]),
                   **{k: _finite(res.report.get(k)) for k in DESIGN_FIGURES[1:]}}
        return {"index": task.index, "ok": True, "error": None,
                "controller_text": Path(res.saved_to or tmp / "cascade.yaml").read_text(),
                "robustly_stable": bool(res.report.get("robustly_stable")),
                "figures": figures}
    except (ConfigError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        return {"index": task.index, "ok": False, "controller_text": None,
                "error": _clean_message(f"{type(exc).__name__}: {exc}"
                                        if not isinstance(exc, ConfigError) else str(exc), tmp),
                "robustly_stable": False, "figures": dict.fromkeys(DESIGN_FIGURES)}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@_timed
def run_point(task: PointTask) -> dict[str, Any]:
    """One row's outcome and metrics (no parameters: the runner adds the draw's), and cpu_s."""
    # per task (import cost: see _calibrate_one)
    from vo2rig.experiments.controllers import UnknownController
    from vo2rig.experiments.simulate import simulate

    loaded = _draw_config(task)
    tmp = _task_dir(task.work_dir, "point")
    row: dict[str, Any] = {"point": task.point_id, "outcome": None, "fault_code": None,
                           "message": None, "ticks": 0,
                           **dict.fromkeys((*METRICS, *SATURATION_METRICS))}
    try:
        model = tmp / "model.yaml"
        model.write_text(task.model_text)
        sensing = dataclasses.replace(loaded.rig.sensing, model_file=str(model))
        rig = dataclasses.replace(loaded.rig, sensing=sensing)
        if task.controller_text is not None:
            (tmp / "controllers").mkdir()
            (tmp / "controllers" / f"{task.controller}.yaml").write_text(task.controller_text)
            rig = dataclasses.replace(rig, control=dataclasses.replace(
                rig.control, controllers_dir=str(tmp / "controllers")))
        loaded = dataclasses.replace(loaded, rig=rig)
        runs = task.records_dir or str(tmp / "runs")
        try:
            res = simulate(loaded, task.experiment, task.controller, seed=task.noise_seed,
                           overrides=dict(task.overrides), runs_dir=runs)
        except (ConfigError, UnknownController) as exc:
            # e.g. a reference outside this draw's calibrated range: the rig refuses the run
            row.update(outcome="refused", message=_clean_message(str(exc), tmp))
            return row
        s = res.summary()
        fault = s["fault"]
        row.update(outcome=s["outcome"], ticks=s["ticks"],
                   fault_code=fault["code"] if fault else None,
                   message=_clean_message(fault["message"] if fault else
                                          (s["record_error"] or ""), tmp) or None,
                   **{k: _finite(s["metrics"].get(k)) for k in (*METRICS,
                                                                *SATURATION_METRICS)})
        return row
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@dataclass(frozen=True)
class BatchTask:
    """One experiment x controller x noise seed on several calibrated draws (`engine: batch`)."""

    family_path: str
    family_sha256: str
    seed: int
    indices: tuple[int, ...]
    point_ids: tuple[str, ...]
    experiment: str
    controller: str
    noise_seed: int
    overrides: tuple[tuple[str, Any], ...]
    model_texts: tuple[str, ...]


@functools.lru_cache(maxsize=256)
def _models(text: str, where: str) -> Any:
    """A calibration's models, parsed once per worker: a batch worker runs the same draws
    through every experiment x controller in turn (the models are frozen)."""
    return models_from_data(parse_yaml_text(text, where), where)


@_timed
def run_batch_points(task: BatchTask) -> dict[str, Any]:
    """{"rows": one row per point, as `run_point`'s} from `vo2rig.experiments.batch`."""
    # per task (import cost: see _calibrate_one)
    from vo2rig.experiments.batch import prepare_batch, run_batch

    fam = _family(task.family_path, task.family_sha256)
    plants = [fam.apply(fam.draw(task.seed, i)).plant for i in task.indices]
    models = [_models(text, f"calibration of draw {i}")
              for i, text in zip(task.indices, task.model_texts, strict=True)]
    n = len(plants)
    points = prepare_batch(fam.base, task.experiment, task.controller, plants,
                           seeds=[task.noise_seed] * n, models=models,
                           program_seeds=[task.noise_seed] * n, overrides=dict(task.overrides))
    res = run_batch(fam.base.rig, points)
    rows = []
    for k, pid in enumerate(task.point_ids):
        code, t = res.fault_code[k], res.fault_t_s[k]
        rows.append({"point": pid, "outcome": res.outcome[k], "fault_code": code,
                     "message": f"{code} at t = {t:.3f} s" if code else None,
                     "ticks": int(res.ticks[k]),
                     **{m: _finite(res.metrics[k].get(m))
                        for m in (*METRICS, *SATURATION_METRICS)}})
    return {"rows": rows}
