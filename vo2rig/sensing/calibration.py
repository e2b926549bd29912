"""Self-sensing calibration: from a heating-cooling recording to both models.

`fit_all` is what `vo2rig calibrate` calls. From the recording of a quasi-static
cycle (20 -> 85 -> 20 C) it

1. splits the heating and cooling branches and averages each on a common
   grid of x = log10 R (`vo2rig.sensing.branches`);
2. fits the paper's model (Sec. III, Fig. 3): a 9th-degree polynomial d = p(x)
   to the average of the two branches, with numpy's domain-scaled fit, and
   records how the same fit does with x = R instead (over two decades it is
   far worse: the transition is squeezed into the lowest few percent of R);
3. fits the hysteresis-aware model (`vo2rig.sensing.hysteresis`);
4. runs every model, exactly as the online estimator does (clamped, stateful),
   over the recording and over an optional minor-loop recording that was not
   used for fitting, and reports the errors side by side;
5. chooses the model for this rig on that minor-loop recording (`select_model`):
   the candidates are the polynomial, the Preisach model with assumed (level-set)
   weights and, with reversal curves, the Preisach model with weights fitted on the
   major loop and the reversal curves. The minor loops are the validation split
   because they are the one recording that no candidate was fitted on (the reversal
   curves are the fitted Preisach model's training data, so they would favour it),
   and their nested reversals inside the gap are what the loop lives on.

How errors are measured: the estimate minus the PSD deflection, sample by
sample, then a centred moving average of `error_smoothing_s` (default 1 s),
so that the PSD's white noise (~0.1 um) does not pass for model error; the
raw maxima are reported too. "Heating"/"cooling" are the samples where the
temperature program rises/falls; the mid range is where the (smoothed)
measured deflection lies in `mid_range_um`; `within_2um_fraction` is the
share of the calibrated log10 R range whose bins hold no error above 2 um.
The Fig. 3b analogue is, per branch and resistance bin, the error of largest
magnitude.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.polynomial import Polynomial

from vo2rig.sensing.branches import (
    BinnedBranch,
    CalibrationError,
    Recording,
    bin_branch,
    direction_segments,
    grid_edges,
    moving_average,
    split_branches,
    window_samples,
)
from vo2rig.sensing.config import SensingConfig
from vo2rig.sensing.estimator import make_evaluator
from vo2rig.sensing.hysteresis import (
    PlaneSettings,
    PreisachParams,
    fit_preisach,
    fit_preisach_plane,
    fit_temperature_correction,
    run_evaluator,
)
from vo2rig.sensing.model_file import (
    FORMAT,
    FORMAT_VERSION,
    INPUT,
    CandidateScore,
    Feedforward,
    FitStatistics,
    ModelSelection,
    PolynomialModel,
    PreisachModel,
    SensingModels,
    TemperatureCorrection,
)
from vo2rig.sensing.models import PolynomialEvaluator, PreisachEvaluator

__all__ = [
    "CalibrationError",
    "CalibrationResult",
    "ErrorFigures",
    "Recording",
    "evaluate_model",
    "fit_all",
    "fit_polynomial",
    "plot",
    "select_model",
]

HYSTERESIS_KIND = "preisach"


@dataclass(frozen=True)
class ErrorFigures:
    """Errors of one model along one recording (um)."""

    max_um: float
    max_heating_um: float
    max_cooling_um: float
    mid_range_max_um: float  # NaN if the recording never enters the mid range
    within_2um_fraction: float
    rms_um: float
    max_raw_um: float
    estimate_um: np.ndarray  # the model's output, sample by sample
    error_um: np.ndarray  # smoothed estimate - measured
    heating: np.ndarray  # bool per sample: the temperature program rises
    curve_heating_um: np.ndarray  # per grid bin, signed error of largest magnitude (NaN: empty)
    curve_cooling_um: np.ndarray

    def statistics(self, **extra: float | None) -> FitStatistics:
        mid = self.mid_range_max_um
        return FitStatistics(
            max_error_um=self.max_um,
            max_error_heating_um=self.max_heating_um,
            max_error_cooling_um=self.max_cooling_um,
            mid_range_max_error_um=mid if math.isfinite(mid) else self.max_um,
            within_2um_fraction=self.within_2um_fraction,
            rms_error_um=self.rms_um,
            **extra,
        )


def _heating_mask(temperature_C: np.ndarray, smooth: int) -> np.ndarray:
    mask = np.zeros(len(temperature_C), dtype=bool)
    for start, stop, direction in direction_segments(temperature_C, smooth):
        mask[start:stop] = direction > 0
    return mask


def _max_abs(v: np.ndarray) -> float:
    return float(np.max(np.abs(v))) if len(v) else math.nan


def _binned_extreme(x: np.ndarray, e: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Per bin, the value of e with the largest magnitude (NaN for empty bins)."""
    nb = len(edges) - 1
    out = np.full(nb, np.nan)
    inside = (x >= edges[0]) & (x <= edges[-1])
    idx = np.clip(np.searchsorted(edges, x[inside], side="right") - 1, 0, nb - 1)
    ev = e[inside]
    order = np.lexsort((np.abs(ev), idx))  # by bin, then |e| ascending: last per bin wins
    out[idx[order]] = ev[order]
    return out


def run_model(evaluator: PolynomialEvaluator | PreisachEvaluator, x: np.ndarray) -> np.ndarray:
    """The evaluator's output along x, from a reset, exactly as the estimator runs it.

    The Preisach evaluator runs vectorised (`run_evaluator`, equal to it sample by sample)."""
    if isinstance(evaluator, PreisachEvaluator):
        evaluator.reset()
        return run_evaluator(evaluator, x)
    evaluator.reset()
    update = evaluator.update
    return np.fromiter((update(v) for v in x.tolist()), dtype=float, count=len(x))


def evaluate_model(
    evaluator: PolynomialEvaluator | PreisachEvaluator,
    rec: Recording,
    edges: np.ndarray,
    config: SensingConfig,
    correction: PreisachEvaluator | None = None,
) -> ErrorFigures:
    """The errors of `evaluator` (plus a temperature-history `correction`, on the recording's
    temperature, as the estimator adds it) along `rec`."""
    n = window_samples(rec, config.error_smoothing_s) if config.error_smoothing_s > 0 else 1
    x = rec.log10_r
    est = run_model(evaluator, x)
    if correction is not None:
        est = np.clip(est + run_model(correction, rec.temperature_C), evaluator.d_lo,
                      evaluator.d_hi)
    raw = est - rec.deflection_um
    err = moving_average(raw, n)
    heating = _heating_mask(rec.temperature_C, max(n, 15))
    d_s = moving_average(rec.deflection_um, n)
    lo, hi = config.mid_range_um
    mid = (d_s >= lo) & (d_s <= hi)
    x_s = moving_average(x, n)
    both = _binned_extreme(x_s, err, edges)
    filled = np.isfinite(both)
    within = float(np.mean(np.abs(both[filled]) <= 2.0)) if filled.any() else 0.0
    return ErrorFigures(
        max_um=_max_abs(err),
        max_heating_um=_max_abs(err[heating]) if heating.any() else 0.0,
        max_cooling_um=_max_abs(err[~heating]) if (~heating).any() else 0.0,
        mid_range_max_um=_max_abs(err[mid]),
        within_2um_fraction=within,
        rms_um=float(np.sqrt(np.mean(err**2))),
        max_raw_um=_max_abs(raw),
        estimate_um=est,
        error_um=err,
        heating=heating,
        curve_heating_um=_binned_extreme(x_s[heating], err[heating], edges),
        curve_cooling_um=_binned_extreme(x_s[~heating], err[~heating], edges),
    )


def fit_polynomial(x: np.ndarray, y: np.ndarray, degree: int,
                   domain: tuple[float, float] | None = None) -> Polynomial:
    """numpy's least-squares fit in the scaled basis (window [-1, 1]): well conditioned."""
    return Polynomial.fit(x, y, degree, domain=list(domain) if domain else None)


def _monotone_feedforward(temperature_C: np.ndarray, deflection_um: np.ndarray
                          ) -> Feedforward:
    """The branch-average curve made strictly increasing in both columns.

    The small dip before the rise makes deflection non-monotone in
    temperature; the running maximum keeps the rising envelope, which is what
    a deflection -> temperature lookup can use.
    """
    order = np.argsort(temperature_C, kind="stable")
    t = temperature_C[order]
    d = np.maximum.accumulate(deflection_um[order])
    keep = np.concatenate(([True], np.diff(d) > 1e-9)) & np.concatenate(([True], np.diff(t) > 0))
    t, d = t[keep], d[keep]
    # drop any remaining ties in temperature introduced by the filtering
    strict = np.concatenate(([True], (np.diff(t) > 0) & (np.diff(d) > 0)))
    return Feedforward(tuple(float(v) for v in d[strict]), tuple(float(v) for v in t[strict]))


@dataclass(frozen=True)
class CalibrationResult:
    models: SensingModels
    config: SensingConfig
    recording: Recording
    minor_loop: Recording | None
    dropped_samples: int
    edges: np.ndarray  # common log10 R grid
    centres: np.ndarray
    heating: BinnedBranch
    cooling: BinnedBranch
    average_um: np.ndarray
    polynomial: Polynomial
    input_comparison: dict[str, float]  # max error vs the binned branches, per input variable
    polynomial_major: ErrorFigures
    hysteresis_major: ErrorFigures
    polynomial_minor: ErrorFigures | None
    hysteresis_minor: ErrorFigures | None
    reversal_curves: Recording | None = None
    # "reversal-curves": the file's Preisach weights were fitted on the major loop and the
    # FORCs; "level-set": assumed from the major loop (no reversal-curve recording).
    identification: str = "level-set"
    # model -> figure -> value: major loop, reversal curves (fit set), minor loops
    # (validation set), RMS and max (um), for the polynomial, the level-set Preisach and,
    # with reversal curves, the fitted Preisach (the one in the file).
    errors_by_model: dict[str, dict[str, float | None]] | None = None
    # the Preisach candidate the file's `hysteresis` section holds (its figures are the
    # hysteresis_model_* ones): the better of the assumed and the fitted on validation
    preisach_kept: str = "preisach_assumed"
    # every Preisach candidate's parameters, kept or not (name -> parameters)
    preisach_params: dict[str, PreisachParams] | None = None

    def selection_summary(self) -> dict[str, Any] | None:
        """Which model won on validation and by how much (`calibrate --json`'s
        `self_sensing_selection`); None without a validation recording."""
        sel = self.models.selection
        if sel is None:
            return None
        scores = {c.name: c for c in sel.candidates}
        win, poly = scores[sel.winner], scores["polynomial"]
        others = [c for c in sel.candidates if c.name != sel.winner]
        runner = min(others, key=lambda c: c.validation_rms_error_um) if others else None

        def r(v: float | None, digits: int = 4) -> float | None:
            return None if v is None or not math.isfinite(v) else round(float(v), digits)

        return {
            "winner": sel.winner, "model": sel.model, "validation": sel.validation,
            "rule": "lowest validation RMS, at most the polynomial's; RMS within tie_um of "
                    "the lowest is a tie, won by the smaller validation max",
            "tie_um": r(sel.tie_um),
            "candidates": {c.name: {"validation_rms_error_um": r(c.validation_rms_error_um),
                                    "validation_max_error_um": r(c.validation_max_error_um)}
                           for c in sel.candidates},
            "rms_ratio_to_polynomial": (r(win.validation_rms_error_um
                                          / poly.validation_rms_error_um, 3)
                                        if poly.validation_rms_error_um > 0 else None),
            "max_ratio_to_polynomial": (r(win.validation_max_error_um
                                          / poly.validation_max_error_um, 3)
                                        if poly.validation_max_error_um > 0 else None),
            "runner_up": runner.name if runner else None,
            "rms_margin_to_runner_up_um": (r(runner.validation_rms_error_um
                                             - win.validation_rms_error_um)
                                           if runner else None),
        }

    def summary(self) -> dict[str, Any]:
        """One flat JSON-ready dict: the figures `vo2rig calibrate --json` prints."""

        def num(v: float | None, digits: int = 4) -> float | None:
            return None if v is None or not math.isfinite(v) else round(float(v), digits)

        p, h = self.polynomial_major, self.hysteresis_major
        pm, hm = self.polynomial_minor, self.hysteresis_minor
        out: dict[str, Any] = {
            "degree": self.models.polynomial.degree,
            "input": INPUT,
            "max_error_um": num(p.max_um),
            "max_error_heating_um": num(p.max_heating_um),
            "max_error_cooling_um": num(p.max_cooling_um),
            "mid_range_max_error_um": num(p.mid_range_max_um),
            "within_2um_fraction": num(p.within_2um_fraction),
            "rms_error_um": num(p.rms_um),
            "max_error_raw_um": num(p.max_raw_um),
            "input_comparison_max_error_um": {
                k: num(v) for k, v in self.input_comparison.items()
            },
            "hysteresis_model": HYSTERESIS_KIND,
            "hysteresis_model_relays": len(self.models.hysteresis.relay_low),
            "hysteresis_model_max_error_um": num(h.max_um),
            "hysteresis_model_max_error_heating_um": num(h.max_heating_um),
            "hysteresis_model_max_error_cooling_um": num(h.max_cooling_um),
            "hysteresis_model_mid_range_max_error_um": num(h.mid_range_max_um),
            "hysteresis_model_within_2um_fraction": num(h.within_2um_fraction),
            "hysteresis_model_rms_error_um": num(h.rms_um),
            "hysteresis_model_max_error_raw_um": num(h.max_raw_um),
            "hysteresis_model_minor_loop_max_error_um": num(hm.max_um) if hm else None,
            "polynomial_minor_loop_max_error_um": num(pm.max_um) if pm else None,
            "hysteresis_model_minor_loop_max_error_raw_um": num(hm.max_raw_um) if hm else None,
            "polynomial_minor_loop_max_error_raw_um": num(pm.max_raw_um) if pm else None,
            "improvement_major_loop": num(p.max_um / h.max_um, 2) if h.max_um > 0 else None,
            "improvement_minor_loop": (
                num(pm.max_um / hm.max_um, 2) if pm and hm and hm.max_um > 0 else None
            ),
            "valid_resistance_ohm": [num(v, 1) for v in self.models.valid_resistance_ohm],
            "deflection_range_um": [num(v, 3) for v in self.models.deflection_range_um],
            "error_smoothing_s": self.config.error_smoothing_s,
            "samples": len(self.recording),
            "dropped_samples": self.dropped_samples,
            "minor_loop_samples": len(self.minor_loop) if self.minor_loop is not None else None,
            "recording": self.models.recording,
            "rig_id": self.models.rig_id,
            "hysteresis_model_identification": self.identification,
            "hysteresis_model_temperature_correction": (
                self.models.hysteresis.temperature_correction is not None),
            "reversal_curves_samples": (len(self.reversal_curves)
                                        if self.reversal_curves is not None else None),
            "polynomial_minor_loop_rms_error_um": num(pm.rms_um) if pm else None,
            "hysteresis_model_minor_loop_rms_error_um": num(hm.rms_um) if hm else None,
            "self_sensing_errors": {
                model: {k: num(v) for k, v in figs.items()}
                for model, figs in (self.errors_by_model or {}).items()
            },
            "self_sensing_selection": self.selection_summary(),
        }
        # the model the rig will use (`sensing.model: calibrated`) on the validation set
        sel = self.models.selection
        won = (next(c for c in sel.candidates if c.name == sel.winner)
               if sel is not None else None)
        out["selected_model"] = sel.winner if sel is not None else None
        out["selected_minor_loop_rms_error_um"] = (num(won.validation_rms_error_um)
                                                   if won else None)
        out["selected_minor_loop_max_error_um"] = (num(won.validation_max_error_um)
                                                   if won else None)
        return out


ERROR_SETS = ("major_loop", "reversal_curves", "minor_loop")


def _error_table(figures: dict[str, ErrorFigures | None]) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    for label in ERROR_SETS:
        f = figures.get(label)
        out[f"{label}_rms_error_um"] = f.rms_um if f else None
        out[f"{label}_max_error_um"] = f.max_um if f else None
    return out


# Which file section holds each candidate model.
CANDIDATE_MODEL: dict[str, Literal["polynomial", "preisach"]] = {
    "polynomial": "polynomial", "preisach_assumed": "preisach", "preisach_fitted": "preisach",
    "preisach_fitted_t": "preisach"}
# Validation RMS errors closer than this to the lowest are a tie (broken by the max error):
# the larger of TIE_UM and TIE_FRACTION of the lowest. The validation RMS of one fitted model
# moves by at most 0.002 um between 8 noise seeds of the minor-loop recording (the tests'
# synthetic film); the band is five times that, so no difference the noise could make decides.
TIE_UM = 0.01
TIE_FRACTION = 0.05


def select_model(scores: dict[str, tuple[float, float]], *, baseline: str = "polynomial",
                 tie_um: float = TIE_UM, tie_fraction: float = TIE_FRACTION
                 ) -> tuple[str, float]:
    """(winner, tie band) among candidates scored on validation: name -> (RMS, max), um.

    The rule: only candidates whose validation RMS is at most the baseline's (the
    polynomial's) take part, so the winner is never worse than the polynomial on validation;
    of those, the ones within the tie band of the lowest RMS (the larger of `tie_um` and
    `tie_fraction` of it) are a tie, and the smallest max error wins it (then the lowest RMS,
    then the order given). A candidate with a non-finite score never wins."""
    if baseline not in scores:
        raise ValueError(f"the baseline {baseline!r} is not among the candidates")
    base_rms = scores[baseline][0]
    finite = {k: v for k, v in scores.items() if math.isfinite(v[0]) and math.isfinite(v[1])}
    if baseline not in finite:
        return baseline, 0.0
    eligible = {k: v for k, v in finite.items() if v[0] <= base_rms}
    best = min(v[0] for v in eligible.values())
    tie = max(tie_um, tie_fraction * best)
    order = list(scores)
    tied = [k for k, v in eligible.items() if v[0] <= best + tie]
    winner = min(tied, key=lambda k: (eligible[k][1], eligible[k][0], order.index(k)))
    return winner, tie


def _selection(errors: dict[str, dict[str, float | None]], names: list[str]
               ) -> tuple[ModelSelection | None, str]:
    """The file's selection (None without a validation recording) and the Preisach
    candidate the file keeps: the best Preisach one by the same rule (the fitted one when
    nothing was validated, as before the selection)."""
    key_rms, key_max = "minor_loop_rms_error_um", "minor_loop_max_error_um"
    scores: dict[str, tuple[float, float]] = {}
    for name in names:
        rms, mx = errors[name].get(key_rms), errors[name].get(key_max)
        if rms is None or mx is None:
            return None, names[-1]
        scores[name] = (rms, mx)
    winner, tie = select_model(scores)
    preisach = {k: v for k, v in scores.items() if CANDIDATE_MODEL[k] == "preisach"}
    # among the Preisach candidates alone (the worst of them as the baseline: all take part)
    kept = winner if CANDIDATE_MODEL[winner] == "preisach" else select_model(
        preisach, baseline=max(preisach, key=lambda k: preisach[k][0]))[0]
    return ModelSelection(
        winner=winner, model=CANDIDATE_MODEL[winner], validation="minor-loops", tie_um=tie,
        candidates=tuple(CandidateScore(k, CANDIDATE_MODEL[k], v[0], v[1])
                         for k, v in scores.items()),
    ), kept


# The steps of `fit_all`, in order, reported to its `step` callback as each one begins; the
# last two only with reversal curves.
FIT_STEPS = ("fitting the polynomial and the level-set Preisach model",
             "evaluating both models on the recordings",
             "fitting the Preisach plane on the reversal curves",
             "evaluating the fitted Preisach model and its temperature correction")


def fit_steps(reversal_curves: bool) -> tuple[str, ...]:
    """The steps `fit_all` reports, with or without reversal curves."""
    return FIT_STEPS if reversal_curves else FIT_STEPS[:2]


def fit_all(
    recording: Any,
    minor_loop_recording: Any | None = None,
    *,
    reversal_curves: Any | None = None,
    plane: PlaneSettings | None = None,
    config: SensingConfig | None = None,
    rig_id: str = "unknown",
    recording_id: str | None = None,
    created: str | None = None,
    step: Callable[[str], None] | None = None,
) -> CalibrationResult:
    """Fit both models on a heating-cooling recording and compare them (module doc).

    `step(name)` is called as each of `fit_steps(...)` begins (for progress: the fits and
    the evaluations take seconds each on an hour-long cycle, the plane fit tens).

    `recording` / `minor_loop_recording`: a `Recording`, a mapping or any
    object with arrays `t_s`, `temperature_C`, `resistance_ohm`,
    `deflection_um`. Rows with NaNs or R <= 0 are dropped and counted.
    Raises `CalibrationError` if the recording is not a usable cycle.
    """
    cfg = config or SensingConfig()
    begin = step or (lambda name: None)
    begin(FIT_STEPS[0])
    rec, dropped = Recording.from_any(recording).valid()
    heat, cool = split_branches(rec.temperature_C)
    n_s = window_samples(rec, cfg.error_smoothing_s) if cfg.error_smoothing_s > 0 else 1
    x = rec.log10_r
    # The calibrated range: where both branches have data, from each branch smoothed on its
    # own (so that noise spikes do not widen it and the top of the cycle is not shared).
    xs_h = moving_average(x[heat], n_s)
    xs_c = moving_average(x[cool], n_s)
    x_lo = max(float(xs_h.min()), float(xs_c.min()))
    x_hi = min(float(xs_h.max()), float(xs_c.max()))
    edges = grid_edges(x_lo, x_hi, cfg.fit_bins)
    centres = 0.5 * (edges[1:] + edges[:-1])
    hb = bin_branch(x[heat], rec.deflection_um[heat], rec.temperature_C[heat], edges)
    cb = bin_branch(x[cool], rec.deflection_um[cool], rec.temperature_C[cool], edges)
    avg = 0.5 * (hb.deflection_um + cb.deflection_um)

    poly = fit_polynomial(centres, avg, cfg.fit_degree, (x_lo, x_hi))
    poly_r = fit_polynomial(10.0**centres, avg, cfg.fit_degree)

    def grid_error(values: np.ndarray) -> float:
        return float(max(np.max(np.abs(values - hb.deflection_um)),
                         np.max(np.abs(values - cb.deflection_um))))

    comparison = {"log10_R": grid_error(poly(centres)), "R": grid_error(poly_r(10.0**centres))}

    # The calibrated deflection range: what the (smoothed) PSD saw, and the branch curves.
    d_s = moving_average(rec.deflection_um, n_s)
    d_range = (float(min(d_s.min(), hb.deflection_um.min(), cb.deflection_um.min())),
               float(max(d_s.max(), hb.deflection_um.max(), cb.deflection_um.max())))
    pre = fit_preisach(centres, hb.deflection_um, cb.deflection_um, x, rec.deflection_um,
                       smooth_samples=n_s, min_width=cfg.deadband_decades)
    r_range = (float(10.0**x_lo), float(10.0**x_hi))

    def models_with(poly_stats: FitStatistics, hyst_stats: FitStatistics,
                    identification: str = "level-set", pre: PreisachParams = pre,
                    selection: ModelSelection | None = None,
                    correction: PreisachParams | None = None) -> SensingModels:
        return SensingModels(
            format=FORMAT,
            format_version=FORMAT_VERSION,
            rig_id=rig_id,
            created=created or datetime.now(UTC).isoformat(timespec="seconds"),
            recording=recording_id or rec.source or "unknown",
            valid_resistance_ohm=r_range,
            deflection_range_um=d_range,
            polynomial=PolynomialModel(
                kind="polynomial", input=INPUT, degree=cfg.fit_degree,
                domain=(x_lo, x_hi), coefficients=tuple(float(c) for c in poly.coef),
                statistics=poly_stats,
            ),
            hysteresis=PreisachModel(
                kind="preisach", input=INPUT, grid_start=pre.grid_start,
                grid_step=pre.grid_step, table_um=tuple(float(v) for v in pre.table_um),
                relay_low=tuple(float(v) for v in pre.relay_low),
                relay_high=tuple(float(v) for v in pre.relay_high),
                relay_weight_um=tuple(float(v) for v in pre.relay_weight_um),
                statistics=hyst_stats, identification=identification,  # type: ignore[arg-type]
                temperature_correction=None if correction is None else TemperatureCorrection(
                    grid_start_C=correction.grid_start, grid_step_C=correction.grid_step,
                    table_um=tuple(float(v) for v in correction.table_um),
                    relay_low_C=tuple(float(v) for v in correction.relay_low),
                    relay_high_C=tuple(float(v) for v in correction.relay_high),
                    relay_weight_um=tuple(float(v) for v in correction.relay_weight_um)),
            ),
            feedforward=_monotone_feedforward(
                0.5 * (hb.temperature_C + cb.temperature_C), avg
            ),
            selection=selection,
        )

    # Evaluate through the very evaluators the estimator builds from the model file.
    begin(FIT_STEPS[1])
    placeholder = FitStatistics(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    draft = models_with(placeholder, placeholder)
    poly_ev = make_evaluator(draft, "polynomial")
    level_ev = make_evaluator(draft, "preisach", cfg.deadband_decades)
    minor = forc = None
    if minor_loop_recording is not None:
        minor, _ = Recording.from_any(minor_loop_recording).valid()
    if reversal_curves is not None:
        forc, _ = Recording.from_any(reversal_curves).valid()
    sets = {"major_loop": rec, "reversal_curves": forc, "minor_loop": minor}

    def figures(ev: PolynomialEvaluator | PreisachEvaluator) -> dict[str, ErrorFigures | None]:
        return {k: (evaluate_model(ev, r, edges, cfg) if r is not None else None)
                for k, r in sets.items()}

    figs_by = {"polynomial": figures(poly_ev), "preisach_assumed": figures(level_ev)}
    params = {"preisach_assumed": pre}
    identification_of = {"preisach_assumed": "level-set"}
    correction: PreisachParams | None = None
    if forc is not None:
        # Fit set: the major loop and the reversal curves. The minor loops are not passed.
        begin(FIT_STEPS[2])
        fitted = fit_preisach_plane([(x, rec.deflection_um), (forc.log10_r, forc.deflection_um)],
                                    x_lo, x_hi, plane)
        begin(FIT_STEPS[3])
        draft = models_with(placeholder, placeholder, pre=fitted)
        fitted_ev = make_evaluator(draft, "preisach", cfg.deadband_decades)
        figs_by["preisach_fitted"] = figures(fitted_ev)
        params["preisach_fitted"] = fitted
        identification_of["preisach_fitted"] = "reversal-curves"
        # The same model corrected from the temperature history, fitted on its residual on
        # the same training split (the minor loops are not passed).
        assert isinstance(fitted_ev, PreisachEvaluator)
        correction = fit_temperature_correction(
            [(r.temperature_C, r.deflection_um - run_model(fitted_ev, r.log10_r))
             for r in (rec, forc)])
        corr_ev = correction.evaluator((-math.inf, math.inf))
        figs_by["preisach_fitted_t"] = {
            k: (evaluate_model(fitted_ev, r, edges, cfg, corr_ev) if r is not None else None)
            for k, r in sets.items()}
        params["preisach_fitted_t"] = fitted
        identification_of["preisach_fitted_t"] = "reversal-curves"
    errors = {name: _error_table(f) for name, f in figs_by.items()}
    # The choice, on the minor loops alone (module doc, step 5).
    selection, kept = _selection(errors, list(figs_by))
    poly_figs, hyst_figs = figs_by["polynomial"], figs_by[kept]
    p_major, h_major = poly_figs["major_loop"], hyst_figs["major_loop"]
    p_minor, h_minor = poly_figs["minor_loop"], hyst_figs["minor_loop"]
    assert p_major is not None and h_major is not None

    def extra(figs: dict[str, ErrorFigures | None]) -> dict[str, float | None]:
        mn, fc = figs["minor_loop"], figs["reversal_curves"]
        return {"minor_loop_max_error_um": mn.max_um if mn else None,
                "minor_loop_rms_error_um": mn.rms_um if mn else None,
                "reversal_curves_max_error_um": fc.max_um if fc else None,
                "reversal_curves_rms_error_um": fc.rms_um if fc else None}

    models = models_with(
        p_major.statistics(**extra(poly_figs), linear_r_input_max_error_um=comparison["R"]),
        h_major.statistics(**extra(hyst_figs)),
        identification_of[kept], params[kept], selection,
        correction if kept == "preisach_fitted_t" else None,
    )
    return CalibrationResult(
        models=models, config=cfg, recording=rec, minor_loop=minor, dropped_samples=dropped,
        edges=edges, centres=centres, heating=hb, cooling=cb, average_um=avg,
        polynomial=poly, input_comparison=comparison, polynomial_major=p_major,
        hysteresis_major=h_major, polynomial_minor=p_minor, hysteresis_minor=h_minor,
        reversal_curves=forc, identification=identification_of[kept], errors_by_model=errors,
        preisach_kept=kept, preisach_params=params,
    )


def plot(result: CalibrationResult, path: str | Path) -> Path:
    """Write the Fig. 3 analogue as a PNG: deflection vs R, and error vs R (and minor loops)."""
    # here: matplotlib (the plot extra) costs 1.2 s, only the plot needs it
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rec = result.recording
    r = rec.resistance_ohm
    r_grid = 10.0**result.centres
    has_minor = result.minor_loop is not None
    fig, axes = plt.subplots(2, 2 if has_minor else 1, figsize=(12 if has_minor else 7, 8),
                             squeeze=False)
    ax = axes[0][0]
    heat = result.polynomial_major.heating
    ax.plot(r[heat], rec.deflection_um[heat], ".", ms=1, color="tab:red", alpha=0.3,
            label="heating (PSD)")
    ax.plot(r[~heat], rec.deflection_um[~heat], ".", ms=1, color="tab:blue", alpha=0.3,
            label="cooling (PSD)")
    ax.plot(r_grid, result.polynomial(result.centres), "k-", lw=1.5,
            label=f"polynomial, degree {result.models.polynomial.degree}, in log10 R")
    ax.plot(r, result.hysteresis_major.estimate_um, "-", lw=0.8, color="tab:green",
            label="Preisach model (along the recording)")
    ax.set_xscale("log")
    ax.set_xlabel("film resistance (Ω)")
    ax.set_ylabel("deflection (µm)")
    ax.set_title("(a) deflection vs resistance, major loop")
    ax.legend(fontsize=8)

    ax = axes[1][0]
    pm, hm = result.polynomial_major, result.hysteresis_major
    ax.plot(r_grid, pm.curve_heating_um, "-", color="tab:red", label="polynomial vs heating")
    ax.plot(r_grid, pm.curve_cooling_um, "-", color="tab:blue", label="polynomial vs cooling")
    ax.plot(r_grid, hm.curve_heating_um, "--", color="tab:red", label="Preisach vs heating")
    ax.plot(r_grid, hm.curve_cooling_um, "--", color="tab:blue", label="Preisach vs cooling")
    for level in (-2.0, 2.0):
        ax.axhline(level, color="0.6", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("film resistance (Ω)")
    ax.set_ylabel("model error (µm)")
    ax.set_title(f"(b) error vs resistance: max {pm.max_um:.2f} um polynomial, "
                 f"{hm.max_um:.2f} um Preisach", fontsize=10)
    ax.legend(fontsize=8)

    if has_minor:
        mrec = result.minor_loop
        assert mrec is not None and result.polynomial_minor and result.hysteresis_minor
        pn, hn = result.polynomial_minor, result.hysteresis_minor
        ax = axes[0][1]
        # Against the branch average, so the few-um loops the models must follow are visible.
        n = window_samples(mrec, result.config.error_smoothing_s)
        x = mrec.log10_r
        avg = np.interp(x, result.centres, result.average_um)
        ax.plot(mrec.resistance_ohm, moving_average(mrec.deflection_um, n) - avg, "-",
                color="0.5", lw=1.5, label="PSD deflection (1 s mean)")
        ax.plot(mrec.resistance_ohm, pn.estimate_um - avg, "-", lw=0.8, color="k",
                label="polynomial")
        ax.plot(mrec.resistance_ohm, moving_average(hn.estimate_um, n) - avg, "-", lw=0.8,
                color="tab:green", label="Preisach model")
        ax.set_xscale("log")
        ax.set_xlabel("film resistance (Ω)")
        ax.set_ylabel("deflection - branch average (µm)")
        ax.set_title("(c) minor loops (not used for fitting)")
        ax.legend(fontsize=8)
        ax = axes[1][1]
        ax.plot(mrec.t_s, pn.error_um, "-", color="k", lw=0.8,
                label=f"polynomial, max {pn.max_um:.2f} um")
        ax.plot(mrec.t_s, hn.error_um, "-", color="tab:green", lw=0.8,
                label=f"Preisach, max {hn.max_um:.2f} um")
        ax2 = ax.twinx()
        ax2.plot(mrec.t_s, mrec.temperature_C, "-", color="tab:orange", lw=0.6, alpha=0.6)
        ax2.set_ylabel("temperature (°C)", color="tab:orange")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("model error (µm)")
        ax.set_title("(d) minor-loop error over time")
        ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
