"""Metrics of a run, on the actual (PSD) deflection as in the paper.

e(t) = reference - actual deflection over the ticks the program ran:
- rmse_um = sqrt(mean(e^2))
- max_error_um = max |e|
- steady_state_error_um (steps only) = mean over setpoints of |mean(e) over the last
  `settle_s` of each step|
- overshoot_um (steps only) = the largest excursion of the actual deflection beyond a
  setpoint, in the direction of the step into it (the first setpoint counts from the
  initial hold's reference), over the steps; 0 when none overshoots
- effort_sd_ma = 1000 * std(controller output), the controller's own effort (without the
  injected noise), as the paper's "control effort SD"
- self_sensing_rmse_um = sqrt(mean((self-sensed - actual)^2))
- spectrum: one-sided FFT amplitude of e (Fig. 12), |FFT(e)| * 2 / N
- saturated_share = the share of the scored ticks whose commanded current (`current_cmd_A`)
  lies within `control.saturation.margin_A` of a current limit; rmse_saturated_um and
  rmse_unsaturated_um = the RMSE over those ticks and over the others (None where there are
  none); saturated_error_share = their share of the summed squared error: the part of the
  error the actuator, not the law, accounts for (`saturation_split`)
- steady_state_error_unsaturated_max_um (steps only) = the largest |mean(e)| over the last
  `settle_s` of a step among the steps whose commanded current stayed below
  UNSATURATED_SHARE of its limit over that window: a steady error the actuator had room to
  remove, which only the law (or the self-sensing) can account for; None when every step's
  window came that close to a limit (`steady_state_unsaturated`)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def tracking_error(reference: np.ndarray, actual: np.ndarray) -> np.ndarray:
    return reference - actual


def rmse(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(e)))) if len(e) else float("nan")


def max_abs(e: np.ndarray) -> float:
    return float(np.max(np.abs(e))) if len(e) else float("nan")


def steady_state_error(t_s: np.ndarray, e: np.ndarray, hold_s: float, n_steps: int,
                       settle_s: float) -> float:
    errs = []
    for i in range(n_steps):
        end = (i + 1) * hold_s
        mask = (t_s >= end - settle_s) & (t_s < end)
        if mask.any():
            errs.append(abs(float(np.mean(e[mask]))))
    return float(np.mean(errs)) if errs else float("nan")


def overshoot(t_s: np.ndarray, actual: np.ndarray, reference: np.ndarray, hold_s: float,
              setpoints: Sequence[float], before: float | None) -> float:
    worst = 0.0
    prev = before
    for i, sp in enumerate(setpoints):
        mask = (t_s >= i * hold_s) & (t_s < (i + 1) * hold_s)
        if prev is not None and sp != prev and mask.any():
            direction = 1.0 if sp > prev else -1.0
            worst = max(worst, float(np.max(direction * (actual[mask] - sp))))
        prev = sp
    return worst


def effort_sd_ma(controller_A: np.ndarray) -> float:
    return float(np.std(controller_A) * 1e3) if len(controller_A) else float("nan")


def spectrum(e: np.ndarray, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    n = len(e)
    amp = np.abs(np.fft.rfft(e)) * 2.0 / max(n, 1)
    freq = np.fft.rfftfreq(n, period_s)
    return freq, amp


def run_metrics(t_s: np.ndarray, reference: np.ndarray, actual: np.ndarray,
                self_sensed: np.ndarray, controller_A: np.ndarray,
                step: tuple[float, Sequence[float], float] | None = None,
                before: float | None = None,
                ) -> dict[str, float | None]:
    """All scalar metrics; `step` = (hold_s, setpoints, settle_s) for step experiments,
    `before` the reference held before the first setpoint (for the overshoot)."""
    e = tracking_error(reference, actual)
    out: dict[str, float | None] = {
        "rmse_um": rmse(e),
        "max_error_um": max_abs(e),
        "steady_state_error_um": None,
        "effort_sd_ma": effort_sd_ma(controller_A),
        "self_sensing_rmse_um": rmse(self_sensed - actual),
    }
    if step is not None:
        hold, setpoints, settle = step
        out["steady_state_error_um"] = steady_state_error(t_s, e, hold, len(setpoints), settle)
        out["overshoot_um"] = overshoot(t_s, actual, reference, hold, setpoints, before)
    return out


# A step's settle window counts as unsaturated while |commanded current| stays below this share
# of the limit on its side (the goal: no steady error above 1 um with the current below 95 %).
UNSATURATED_SHARE = 0.95


def near_limit(current_A: np.ndarray, lo_A: float, hi_A: float,
               share: float = UNSATURATED_SHARE) -> np.ndarray:
    """Per tick, whether the current reached `share` of a limit (of `lo_A` when negative or
    zero: with a zero lower limit any current at or below zero is at it)."""
    u = np.asarray(current_A, dtype=float)
    return (u >= share * hi_A) | (u <= share * lo_A)


def steady_state_unsaturated(t_s: np.ndarray, e: np.ndarray, current_A: np.ndarray,
                             hold_s: float, n_steps: int, settle_s: float, lo_A: float,
                             hi_A: float) -> dict[str, float | None]:
    """The largest steady-state error among the steps whose settle window kept the current
    below UNSATURATED_SHARE of its limits, and how many steps did."""
    near = near_limit(current_A, lo_A, hi_A)
    worst: float | None = None
    count = 0
    for i in range(n_steps):
        end = (i + 1) * hold_s
        mask = (t_s >= end - settle_s) & (t_s < end) & np.isfinite(e)
        if mask.any() and not near[mask].any():
            count += 1
            err = abs(float(np.mean(e[mask])))
            worst = err if worst is None else max(worst, err)
    return {"steady_state_error_unsaturated_max_um": worst,
            "steady_state_steps_unsaturated": float(count)}


def saturated_ticks(current_A: np.ndarray, lo_A: float, hi_A: float,
                    margin_A: float) -> np.ndarray:
    """Per tick, whether the current lies within `margin_A` of the limits [lo_A, hi_A]."""
    u = np.asarray(current_A, dtype=float)
    return (u <= lo_A + margin_A) | (u >= hi_A - margin_A)


def saturation_split(e: np.ndarray, current_A: np.ndarray, lo_A: float, hi_A: float,
                     margin_A: float) -> dict[str, float | None]:
    """The saturated share of the ticks and the error while saturated apart from the rest."""
    e = np.asarray(e, dtype=float)
    sat = saturated_ticks(current_A, lo_A, hi_A, margin_A)
    ok = np.isfinite(e)
    e, sat = e[ok], sat[ok]
    n = len(e)
    total = float(np.sum(e * e))
    return {
        "saturated_share": float(np.mean(sat)) if n else None,
        "rmse_saturated_um": rmse(e[sat]) if sat.any() else None,
        "rmse_unsaturated_um": rmse(e[~sat]) if (~sat).any() else None,
        "saturated_error_share": float(np.sum(e[sat] ** 2) / total) if total > 0 else None,
    }


class SaturationAccumulator:
    """`saturation_split` accumulated tick by tick for N points at once (the batch engine)."""

    def __init__(self, n: int, lo_A: float, hi_A: float, margin_A: float) -> None:
        self.lo, self.hi, self.margin = lo_A, hi_A, margin_A
        self.count = np.zeros(n)
        self.n_sat = np.zeros(n)
        self.e2_sat = np.zeros(n)
        self.e2_rest = np.zeros(n)

    def add(self, scored: np.ndarray, e: np.ndarray, current_A: np.ndarray) -> None:
        ok = scored & np.isfinite(e)
        sat = ok & saturated_ticks(current_A, self.lo, self.hi, self.margin)
        e2 = np.where(ok, e * e, 0.0)
        self.count += ok
        self.n_sat += sat
        self.e2_sat += np.where(sat, e2, 0.0)
        self.e2_rest += np.where(ok & ~sat, e2, 0.0)

    def result(self) -> list[dict[str, float | None]]:
        out = []
        for p in range(len(self.count)):
            n, ns = self.count[p], self.n_sat[p]
            total = self.e2_sat[p] + self.e2_rest[p]
            out.append({
                "saturated_share": float(ns / n) if n else None,
                "rmse_saturated_um": float(np.sqrt(self.e2_sat[p] / ns)) if ns else None,
                "rmse_unsaturated_um": (float(np.sqrt(self.e2_rest[p] / (n - ns)))
                                        if n > ns else None),
                "saturated_error_share": float(self.e2_sat[p] / total) if total > 0 else None,
            })
        return out
