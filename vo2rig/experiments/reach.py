"""Whether this rig can follow an experiment's program: the prediction before a run.

`RigReach.from_config` takes what the rig knows of itself: the stage model
(`control.model.tau_s` and its uncertainty, `control.feedforward.peltier`'s static map),
the current limits (`control.limits`, within `safety.current_limit_A`) and the
calibration's model file (the deflection-temperature model: its scanning curves, and its
major-loop branches for the conservative bound; without one, the branch-average curve, which
has no gap). `predict` runs an experiment's program through `vo2rig.control.reach` and
says which share of its scored time the current it needs would sit at a limit, and where
(which step, which seconds); `warnings` words it when that share exceeds
`control.saturation.warn_share`. A warning, never a refusal: the run is the user's to make.

The hold kind (its setpoints come live) and current programs (they are the current) are
not predicted; a deflection program without a calibration is not either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from vo2rig.control.hysteresis import HysteresisParams
from vo2rig.control.reach import (
    BAND_UM,
    Branches,
    Stage,
    branches_from_curve,
    branches_from_hysteresis,
    needed_current,
    needed_temperature,
    needed_temperature_memory,
    reference_direction,
    saturation_spans,
)
from vo2rig.experiments.definitions import KINDS
from vo2rig.experiments.metrics import saturation_split, steady_state_unsaturated
from vo2rig.experiments.programs import MultisineProgram, PiecewiseProgram, StepProgram
from vo2rig.sensing.model_file import SensingModels

NOT_PREDICTED = ("hold", "sysid")
SHOWN_SPANS = 3  # a warning names the longest few spans, then how many more


@dataclass(frozen=True)
class Span:
    """A stretch of the scored time where the needed current sits at a limit."""

    t0_s: float  # run time (from the start of the run, as the record's t_s)
    t1_s: float
    side: str  # "heating" or "cooling": which limit
    where: str  # the program's words for it: "step 2 (20 -> 40 um), 0.0-5.4 s into it"

    @property
    def length_s(self) -> float:
        return self.t1_s - self.t0_s

    def as_dict(self) -> dict[str, Any]:
        return {"t0_s": round(self.t0_s, 3), "t1_s": round(self.t1_s, 3), "side": self.side,
                "where": self.where}


@dataclass(frozen=True)
class ProgramReach:
    """The prediction for one program on one rig."""

    experiment: str
    mode: str
    scored_s: float
    saturated_share: float  # of the scored ticks
    # the same with every reversal crossing the whole gap between the major branches
    saturated_share_full_gap: float
    unreachable_share: float  # scored ticks whose deflection no temperature gives
    peak_needed_A: float  # the largest |current| needed (at most the limit)
    limits_A: tuple[float, float]
    spans: tuple[Span, ...]
    branches: str  # where the deflection-temperature branches came from
    gap_C: float

    def as_dict(self) -> dict[str, Any]:
        return {"experiment": self.experiment, "mode": self.mode,
                "scored_s": round(self.scored_s, 3),
                "saturated_share": round(self.saturated_share, 4),
                "saturated_share_full_gap": round(self.saturated_share_full_gap, 4),
                "unreachable_share": round(self.unreachable_share, 4),
                "peak_needed_A": round(self.peak_needed_A, 4),
                "limits_A": list(self.limits_A), "spans": [s.as_dict() for s in self.spans],
                "branches": self.branches, "gap_C": round(self.gap_C, 2)}


def stage_from_config(rig: Any, delta: float | None = None) -> Stage:
    """The stage of a rig config (`RigConfig` or the live view's `ViewConfig`): the design
    model's time constant (at `delta`, default nominal), the feedforward's static map, the
    tighter of `control.limits` and `safety.current_limit_A`."""
    c = rig.control
    tau = c.model.tau_s * (1.0 + c.model.tau_uncertainty * (delta or 0.0))
    return Stage(c.feedforward.peltier, tau, tau, *current_limits(rig), rig.loop.period_s)


def branches_from_models(models: SensingModels | None, rig: Any) -> Branches | None:
    """The calibration's branches: its deflection-temperature model's major loop, else the
    branch-average curve (the model file's, else `control.feedforward.curve`), else None."""
    if models is not None and models.actuation is not None:
        try:
            return branches_from_hysteresis(HysteresisParams(**models.actuation.params()))
        except ValueError:
            pass  # a model whose loop spans nothing: fall back to the curve
    curve = models.feedforward_arrays() if models is not None else None
    if curve is None and rig.control.feedforward.curve is not None:
        fc = rig.control.feedforward.curve
        curve = (np.asarray(fc.deflection_um, float), np.asarray(fc.temperature_C, float))
    if curve is None:
        return None
    return branches_from_curve(curve[0], curve[1])


def sample_program(program: Any, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, reference) at every tick of the program, as the loop would ask it: the step,
    multisine and ramp programs on arrays, any other tick by tick."""
    n = int(math.floor(program.duration_s / period_s + 1e-9))
    t = np.arange(n) * period_s
    if isinstance(program, StepProgram):
        rel = t - program.initial_s
        i = np.clip((rel // program.hold_s).astype(int), 0, len(program.setpoints_um) - 1)
        ref = np.where(rel < 0, program.initial_um,
                       np.asarray(program.setpoints_um, dtype=float)[i])
    elif isinstance(program, MultisineProgram):
        rel = t - program.initial_s
        ref = np.full(n, float(program.offset_um))
        for a, w in zip(program.amplitudes_um, program._omegas, strict=True):
            ref += np.where(rel > 0, a * np.sin(w * rel), 0.0)
    elif isinstance(program, PiecewiseProgram) and np.all(np.diff(program._t) > 0):
        ref = np.interp(t, program._t, program._v)  # linear between knots, ends held
    else:
        ref = np.fromiter((program.reference(float(x)) for x in t.tolist()), float, n)
    return t, ref


def _where(program: Any, t0: float, t1: float) -> str:
    if isinstance(program, StepProgram):
        rel = t0 - program.initial_s
        if rel < 0:
            return f"the initial hold at {program.initial_um:g} um"
        i = min(int(rel // program.hold_s), len(program.setpoints_um) - 1)
        start = program.initial_s + i * program.hold_s
        before = program.setpoints_um[i - 1] if i else program.initial_um
        return (f"step {i + 1} ({before:g} -> {program.setpoints_um[i]:g} um), "
                f"{t0 - start:.1f}-{t1 - start:.1f} s into it")
    start = float(getattr(program, "scored_from_s", 0.0))
    if start > 0:
        return f"{t0 - start:.1f}-{t1 - start:.1f} s after the initial hold"
    return f"{t0:.1f}-{t1:.1f} s into the run"


def predict_program(program: Any, stage: Stage, branches: Branches | None, name: str = "",
                    band_um: float = BAND_UM, hysteresis: HysteresisParams | None = None
                    ) -> ProgramReach | None:
    """The prediction for a built program (None: a current program, or a deflection
    program without branches).

    With `hysteresis` (the calibration's deflection-temperature model) the temperature
    follows the model's scanning curves (`needed_temperature_memory`); the full-gap share
    (`needed_temperature` on the branches) is reported beside it as the conservative bound.
    Without it, the branches give both."""
    mode = program.mode
    if mode not in ("deflection", "temperature") or (mode == "deflection" and branches is None):
        return None
    t, ref = sample_program(program, stage.period_s)
    t0 = float(getattr(program, "scored_from_s", 0.0))
    scored = t >= t0 - 1e-9
    n = int(scored.sum())
    full_gap: float | None = None
    if mode == "deflection":
        assert branches is not None
        lo, hi = branches.range_um
        direction = reference_direction(np.clip(ref, lo, hi), band_um)
        t_gap, reachable = needed_temperature(ref, branches, band_um, direction)
        if hysteresis is not None:
            t_need = needed_temperature_memory(np.clip(ref, lo, hi), hysteresis, band_um,
                                               direction=direction)
            gap_sat = needed_current(t_gap, stage).saturated & scored
            full_gap = float(gap_sat.sum() / n) if n else 0.0
        else:
            t_need = t_gap
    else:
        t_need, reachable = ref, np.ones(len(ref), dtype=bool)
    need = needed_current(t_need, stage)
    sat = need.saturated & scored
    share = float(sat.sum() / n) if n else 0.0
    spans = []
    for a, b in saturation_spans(t, sat, stage.period_s):
        inside = (t >= a) & (t < b) & sat
        heating = bool(np.mean(need.current_A[inside] < 0) >= 0.5) if inside.any() else True
        spans.append(Span(a, b, "heating" if heating else "cooling", _where(program, a, b)))
    deflection = mode == "deflection" and branches is not None
    return ProgramReach(
        experiment=name, mode=mode, scored_s=n * stage.period_s,
        saturated_share=share,
        saturated_share_full_gap=share if full_gap is None else full_gap,
        unreachable_share=float((~reachable & scored).sum() / n) if n else 0.0,
        peak_needed_A=float(np.max(np.abs(need.current_A[scored]))) if n else 0.0,
        limits_A=(stage.min_A, stage.max_A), spans=tuple(spans),
        branches=(branches.source + (", its scanning curves" if hysteresis is not None
                                     else "")) if deflection and branches else "",
        gap_C=branches.gap_C() if deflection and branches else 0.0)


def warning_text(p: ProgramReach, warn_share: float) -> str | None:
    """The warning for a prediction over `warn_share` (None: none)."""
    if not p.saturated_share > warn_share:
        return None
    lo, hi = p.limits_A
    longest = sorted(p.spans, key=lambda s: -s.length_s)[:SHOWN_SPANS]
    where = "; ".join(f"{s.where} ({s.side}, at {lo if s.side == 'heating' else hi:g} A)"
                      for s in sorted(longest, key=lambda s: s.t0_s))
    more = len(p.spans) - len(longest)
    if more > 0:
        where += f"; and {more} shorter span{'s' if more > 1 else ''}"
    text = (f"{p.experiment or 'the program'}: the Peltier current it needs sits at a limit "
            f"for {100 * p.saturated_share:.0f} % of the scored time (more than "
            f"control.saturation.warn_share = {100 * warn_share:g} %): {where}. No law follows "
            f"the reference there on this rig; the errors accrued there are the actuator's")
    if p.saturated_share_full_gap > p.saturated_share:
        text += (f" (with every reversal across the whole hysteresis gap "
                 f"{100 * p.saturated_share_full_gap:.0f} %)")
    if p.unreachable_share > 0:
        text += (f"; {100 * p.unreachable_share:.0f} % of the scored time asks for a "
                 f"deflection outside the calibrated range")
    return text + "."


@dataclass(frozen=True)
class RigReach:
    """What one rig can follow: its stage, its branches and the warning share."""

    stage: Stage
    branches: Branches | None
    warn_share: float
    delta: float | None = None
    hysteresis: HysteresisParams | None = None  # the calibration's, for its scanning curves

    @classmethod
    def from_config(cls, rig: Any, models: SensingModels | None,
                    delta: float | None = None) -> RigReach:
        act = models.actuation if models is not None else None
        return cls(stage_from_config(rig, delta), branches_from_models(models, rig),
                   rig.control.saturation.warn_share, delta,
                   HysteresisParams(**act.params()) if act is not None else None)

    def predict(self, experiment: Any) -> ProgramReach | None:
        """The prediction for an `Experiment` (None where the kind is not predicted)."""
        if experiment.kind in NOT_PREDICTED:
            return None
        program = KINDS[experiment.kind].program(experiment.params, self.stage.period_s, None)
        return predict_program(program, self.stage, self.branches, experiment.name,
                               hysteresis=self.hysteresis)

    def warnings(self, experiment: Any) -> list[str]:
        """The warnings for an experiment: [] when it is within reach (or not predicted)."""
        p = self.predict(experiment)
        w = warning_text(p, self.warn_share) if p is not None else None
        return [w] if w else []


def current_limits(rig: Any) -> tuple[float, float]:
    """The deflection laws' current limits: `control.limits` within `safety.current_limit_A`."""
    limit = rig.safety.current_limit_A
    return max(rig.control.limits.min_A, -limit), min(rig.control.limits.max_A, limit)


def record_saturation(data: Any, program: Any, rig: Any,
                      step: tuple[float, Any, float] | None = None
                      ) -> dict[str, float | None]:
    """`metrics.saturation_split` over a record's scored ticks (those `run_metrics` scores:
    from the program's scored_from_s to its end, with a reference); with `step` = (hold_s,
    setpoints, settle_s) also `metrics.steady_state_unsaturated`."""
    t = np.asarray(data["t_s"], dtype=float)
    ref = np.asarray(data["reference"], dtype=float)
    t0 = float(getattr(program, "scored_from_s", 0.0))
    keep = (t >= t0 - 1e-9) & (t < program.duration_s) & np.isfinite(ref)
    e = ref[keep] - np.asarray(data["deflection_actual_um"], dtype=float)[keep]
    lo, hi = current_limits(rig)
    current = np.asarray(data["current_cmd_A"], dtype=float)[keep]
    out = saturation_split(e, current, lo, hi, rig.control.saturation.margin_A)
    if step is not None:
        hold, setpoints, settle = step
        out.update(steady_state_unsaturated(t[keep] - t0, e, current, hold, len(setpoints),
                                            settle, lo, hi))
    return out


def predict_reach(rig: Any, models: Any, experiment: Any, delta: float | None = None
                  ) -> tuple[dict[str, Any] | None, tuple[str, ...]]:
    """The prediction and its warnings for a run about to start; never raises (a prediction
    that fails says so as its warning: the run is not held up by it)."""
    try:
        r = RigReach.from_config(rig, models, delta)
        p = r.predict(experiment)
    except Exception as exc:  # the prediction is advice: it must not stop a run
        return None, (f"{experiment.name}: the current it needs was not predicted: {exc}",)
    if p is None:
        return None, ()
    w = warning_text(p, r.warn_share)
    return p.as_dict(), (w,) if w else ()
