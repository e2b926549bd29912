"""`cascade`: hysteresis-compensating deflection control with the Pt100 in an inner loop.

Per tick k (period dt, plant dead time d ticks, preview N = d + 1 + m ticks):

outer (deflection, um)
    e = r - y_self
    e_i = e - L,  L = H_T[T_ref(k)] - H_T[now]   back-calculation of the temperature lag:
                                H_T is the hysteresis model driven by the measured
                                temperature, L the deflection it says the stage still owes
                                (taken only while it explains part of the error, never more)
    c += ki e_i                 unless that pushes further into a limit that holds the
                                command back (conditional integration, the anti-windup at
                                the actuator's limits): the current (the law's clamp and
                                slew limit, or the loop's limiter and safety limit, which
                                `applied` reports) or the temperature reference's range;
                                nor for an error against the program's branch within the
                                hold band (below); |c| bounded (the film's range)
    r' = r(k + N) + c           the reference N ticks ahead (programs are known ahead;
                                without a program, the present reference)
inverse hysteresis (memory)
    T_ref(k + N) = H^-1(r'): the fitted Preisach model of deflection vs temperature,
    inverted from its present memory and then driven with that temperature, so its
    memory follows the temperature the stage is asked for. At a reversal of r' the
    temperature reference crosses the hysteresis gap at once. Within the inverse
    tolerance of the model's present output the temperature is kept: just after a
    reversal the model's branch is flat, so a correction of a few hundredths of a um
    that reverses would otherwise swing the temperature across the gap and back.
    Program-ahead branch: the branch is the direction in which the previewed reference
    r(k + N) last moved (heating for a rise, cooling for a fall); at a hold it stays the
    one the hold was approached on. A correction against the branch smaller than the
    hold band is not followed (the temperature is kept and the outer integrator does not
    wind against it): a small overshoot at a hold would otherwise send the temperature
    across the gap and back, the limit cycle inside the gap. Along the branch there is no
    band, so a hold approached from below is reached whatever the model's error.
inner (temperature, C): model following with a predictor
    P(k + d + 1) = a P(k + d) + (1 - a) S(u(k))       nominal stage: lag a = exp(-dt/tau),
                                                        static map S (Table I), dead time d
    b += (1 - exp(-dt/tau_b)) (T_meas(k) - P(k) - b)   the model's bias (integral action)
    z = Q + lam (T_ref(k + d + 1 + m) - Q),  Q = P(k + d) + b    a first-order approach of
                                                        the predicted temperature (lam from
                                                        tau_cl); m ticks of preview make up
                                                        its lag on ramps; across a jump of
                                                        the program (a step) only m // 2
                                                        ticks, so a film held on its branch
                                                        does not leave the hold a whole m
                                                        ticks before the step
    u = S^-1((z - b - a P(k + d)) / (1 - a))           then clamped; P is driven with the
                                                        current actually applied
So the two degrees of freedom are the preview feedforward (reference -> current, through
the inverse hysteresis and the inverted lag and dead time) and the feedback: the bias b
(temperature) and c (deflection). The prediction P is driven by the applied current, so
a clamp or the loop's slew limit never winds anything up; `reset(u0)` starts the
prediction from the measured temperature with u0 held (bumpless: the first output is u0).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vo2rig.control.base import NO_LIMITS, LawOutput, Limits, uniform
from vo2rig.control.config import PeltierMapConfig
from vo2rig.control.feedforward import PeltierMap
from vo2rig.control.hysteresis import HysteresisModel, HysteresisParams
from vo2rig.numeric import all_, any_, as_num, bisect_right, clip, isfinite, not_, table_at, where

# the previewed reference moving by more than this in a tick sets the branch (a program's
# own rounding and a hold's noise-free constant do not)
BRANCH_MOVE_UM = 1e-6
# a program's reference moving by more than this in a tick is a jump (a step), not a ramp
# (the multisine moves by at most 1 um a tick)
JUMP_UM = 2.0


@dataclass(frozen=True)
class CascadeGains:
    """The numbers of one cascade design (what `vo2rig design` saves)."""

    sample_time_s: float
    tau_s: float  # nominal stage time constant
    dead_ticks: int  # plant dead time in ticks
    closed_loop_s: float  # tau_cl: the inner loop's approach time constant (0: deadbeat)
    preview_extra: int  # m: ticks of preview beyond the dead time and the step
    bias_time_s: float  # tau_b: time constant of the temperature bias (integral action)
    outer_ki: float  # per tick, um of correction per um of error
    temperature_min_C: float  # the temperature reference stays within these
    temperature_max_C: float
    correction_max_um: float = 10.0  # |c| at most this
    inverse_tolerance_um: float = 0.0  # the inverse holds its temperature within this
    hold_band_um: float = 0.0  # against the program's branch, the inverse holds within this

    @property
    def preview_ticks(self) -> int:
        return self.dead_ticks + 1 + self.preview_extra

    @property
    def lam(self) -> float:
        if self.closed_loop_s <= 0:
            return 1.0
        return 1.0 - math.exp(-self.sample_time_s / self.closed_loop_s)

    @property
    def bias_gain(self) -> float:
        return 1.0 - math.exp(-self.sample_time_s / self.bias_time_s)


class CascadeLaw:
    """The law of the module doc; `set_program` and `set_temperature` feed it the extras.

    One rig (Python floats) or, from `stack(laws)`, N rigs with their own designs (gains,
    hysteresis models, limits; one structure: dead time, preview, static map): the same
    `step` and `applied`, over arrays with one entry per rig."""

    needs_temperature = True

    def __init__(self, name: str, gains: CascadeGains, hysteresis: HysteresisParams,
                 peltier: PeltierMapConfig, limits: Limits = NO_LIMITS) -> None:
        self.name = name
        self.gains = gains
        self.limits = limits
        self.hysteresis = hysteresis
        self.model = HysteresisModel(hysteresis)  # driven by the temperature reference
        self._film = HysteresisModel(hysteresis)  # driven by the measured temperature
        self.peltier_cfg = peltier
        self._map = PeltierMap(peltier)
        # the static map and its inverse as dense tables (Python floats, one interpolation)
        i = np.linspace(-peltier.max_current_A, peltier.max_current_A, 4801)
        t = self._map.temperature(i)
        order = np.argsort(t)
        self._ti: Any = [float(v) for v in t[order]]
        self._ii: Any = [float(v) for v in i[order]]
        self._i0 = float(i[0])
        self._ih = float(i[1] - i[0])
        self._tt: Any = [float(v) for v in t]
        # (floats for one law; arrays, one entry per rig, for the stacked law)
        self._a: Any = math.exp(-gains.sample_time_s / gains.tau_s)
        self._lam: Any = gains.lam
        self._kb: Any = gains.bias_gain
        self._ki: Any = gains.outer_ki
        self._cmax: Any = gains.correction_max_um
        self._tol: Any = gains.inverse_tolerance_um
        self._band: Any = gains.hold_band_um
        self._tmin: Any = gains.temperature_min_C
        self._tmax: Any = gains.temperature_max_C
        self._ambient: Any = peltier.ambient_C
        self._d = gains.dead_ticks
        self._m = gains.preview_extra
        self._n = gains.preview_ticks
        self._dt = gains.sample_time_s
        self._rigs: int | None = None  # one rig; for N, their number
        self._out = LawOutput(limits, gains.sample_time_s)
        self._program: Callable[[float], Any] | None = None
        self._temperature: Any = math.nan
        self._k = 0
        self._c: Any = 0.0
        self._b: Any = 0.0
        self._pred: list[Any] = []  # P(k) .. P(k + d + 1): index j is time k + j
        self._tref: list[Any] = []  # T_ref(k) .. T_ref(k + N)
        self._jumps: list[Any] = []  # per T_ref entry: the program jumped into it
        self._limited: Any = 0.0  # +1: the last command was held back from heating, -1: cooling
        self._t_limited: Any = 0.0  # +1: the temperature reference is at its top, -1: its bottom
        self._branch: Any = 0.0  # +1 heating, -1 cooling, 0 not known yet (program ahead)
        self._r_lead: Any = math.nan  # the previewed reference of the last lead
        self._jumped: Any = False  # the last lead's reference jumped
        self._y_model: Any = math.nan  # `model`'s output (since its last update)

    @classmethod
    def stack(cls, laws: Sequence[CascadeLaw]) -> CascadeLaw:
        """N cascade laws of one structure (dead time, preview, loop period, static map) as
        one over arrays: each rig its own gains, hysteresis model and limits. The program
        (`set_program`) then gives the previewed reference of every rig at once (an array)."""
        for attr in ("_d", "_m", "_dt", "peltier_cfg"):
            uniform(laws, attr)
        first = laws[0]
        new = object.__new__(cls)
        new.__dict__.update(first.__dict__)
        n = len(laws)
        new._rigs = n
        for attr in ("_a", "_lam", "_kb", "_ki", "_cmax", "_tol", "_band", "_tmin", "_tmax"):
            setattr(new, attr, np.array([getattr(law, attr) for law in laws], dtype=float))
        new._ambient = np.full(n, first._ambient)
        new._ti = np.array(first._ti)
        new._ii = np.array(first._ii)
        new._tt = np.array(first._tt)
        new.model = HysteresisModel.stack([law.model for law in laws])
        new._film = HysteresisModel.stack([law._film for law in laws])
        new._out = LawOutput.stack([law._out for law in laws])
        new._program = None
        new._temperature = np.full(n, math.nan)
        new._c, new._b = np.zeros(n), np.zeros(n)
        new._limited, new._t_limited, new._branch = np.zeros(n), np.zeros(n), np.zeros(n)
        new._r_lead = np.full(n, math.nan)
        new._jumped = np.zeros(n, dtype=bool)
        new._pred, new._tref, new._jumps = [], [], []
        return new

    @property
    def preview_ticks(self) -> int:
        """How far ahead of the present tick the law reads the program."""
        return self._n

    def _zero(self) -> Any:
        return 0.0 if self._rigs is None else np.zeros(self._rigs)

    # -- extras the loop feeds -------------------------------------------------------------
    def set_program(self, reference: Callable[[float], Any] | None) -> None:
        """The run's reference as a function of time since the start (preview)."""
        self._program = reference

    def set_temperature(self, temperature_C: Any) -> None:
        """The RTD temperature of this tick (called before `step`)."""
        self._temperature = as_num(temperature_C)

    # -- static map --------------------------------------------------------------------------
    def stage_temperature(self, current_A: Any) -> Any:
        return table_at(self._tt, None, (current_A - self._i0) / self._ih, len(self._tt) - 1)

    def stage_current(self, temperature_C: Any) -> Any:
        """S^-1: the steady current for a stage temperature (the map's range clamps)."""
        ts, cs = self._ti, self._ii
        t = temperature_C
        low = t <= ts[0]
        if low is True:
            return cs[0]
        high = t >= ts[-1]
        if high is True:
            return cs[-1]
        j = bisect_right(ts, t)
        if low is not False:  # N rigs: the ends are taken below
            j = np.clip(j, 1, len(ts) - 1)
        w = (t - ts[j - 1]) / (ts[j] - ts[j - 1])
        u = cs[j - 1] + w * (cs[j] - cs[j - 1])
        return where(low, cs[0], where(high, cs[-1], u))

    # -- lifecycle ---------------------------------------------------------------------------
    def reset(self, u0_A: Any = 0.0) -> None:
        self._out.reset(u0_A)

    def _start(self, reference: Any, u0: Any) -> None:
        t = self._temperature
        t = where(isfinite(t), t, self._ambient)
        self._k = 0
        self._c = self._zero()
        self._b = self._zero()
        self._limited = self._zero()
        self._t_limited = self._zero()
        self._branch = self._zero()
        self._r_lead = reference
        # in flight: u0 held for the last d ticks
        s0 = self.stage_temperature(u0)
        pred = [t]
        for _ in range(self._d + 1):
            pred.append(s0 + (pred[-1] - s0) * self._a)
        self._pred = pred
        self.model.reset(t)
        self._film.reset(t)
        # the temperature reference so far: the present one, then the previewed
        t_now = clip(self.model.inverse(reference), self._tmin, self._tmax)
        self._y_model = self.model.update(t_now)  # the model's output, kept for `_lead`
        self._tref = [t_now]
        self._jumps = [False]
        for j in range(1, self._n + 1):
            self._tref.append(self._lead(reference, self._k + j))
            self._jumps.append(self._jumped)

    def _lead(self, present: Any, tick: int) -> Any:
        prog = self._program
        r = prog(tick * self._dt) if prog is not None else present
        r = where(isfinite(r), r, present)
        # the branch: the direction the previewed reference last moved in
        move = r - self._r_lead
        self._jumped = abs(move) > JUMP_UM
        self._branch = where(move > BRANCH_MOVE_UM, 1.0,
                             where(move < -BRANCH_MOVE_UM, -1.0, self._branch))
        self._r_lead = r
        m = self.model
        want = r + self._c
        gap = want - self._y_model  # m.output()
        # close enough: no reversal for what is within the tolerance; against the branch,
        # within the hold band: keep the branch
        keep = (abs(gap) <= self._tol) | ((gap * self._branch < 0.0) & (abs(gap) <= self._band))
        t = m.input_C if all_(keep) else where(keep, m.input_C,
                                                 m.inverse(want, search=not_(keep),
                                                           output=self._y_model))
        t_hi, t_lo = self._tmax, self._tmin
        self._t_limited = where((t >= t_hi) | ((t >= m.t_max) & (gap > 0.0)), 1.0,
                                where((t <= t_lo) | ((t <= m.t_min) & (gap < 0.0)), -1.0, 0.0))
        t = clip(t, t_lo, t_hi)
        self._y_model = m.update(t)
        return t

    # -- tick --------------------------------------------------------------------------------
    def step(self, error_um: Any, measurement_um: Any) -> Any:
        e = as_num(error_um)
        r = e + as_num(measurement_um)
        out = self._out
        if out.pending is not None:
            u0 = out.start()
            self._start(r, u0)
            return out.limit(u0)
        self._k += 1
        # outer: integral action on the deflection error, up to the actuator's limits. The
        # temperature lag (the stage not yet at T_ref(k): the current limit, its slew, the
        # inner loop's approach) is taken out through the model driven by the measured
        # temperature (back-calculation): what is left is the model's error, which c
        # removes. No step pushes further into a limit that held the command back (the
        # current, the temperature reference's range), nor against the branch within the
        # hold band
        t_meas = self._temperature
        measured = isfinite(t_meas)
        if any_(measured):
            fm = self._film
            y_film = fm.update(t_meas)  # (its output)
            lag = fm.trial(self._tref[1]) - y_film  # T_ref(k), asked N ticks ago
            # the share of the error the lag explains (never more than the error itself:
            # a lag larger than the error says the film is ahead of the model, which the
            # hold will show once the stage has arrived)
            ei = where(((lag > 0.0) & (lag < e)) | ((e < lag) & (lag < 0.0)), e - lag,
                       where(((lag >= e) & (e > 0.0)) | ((lag <= e) & (e < 0.0)), 0.0, e))
            band = self._band
            held = ((self._limited * ei > 0.0) | (self._t_limited * ei > 0.0)
                    | ((e * self._branch < 0.0) & (-band <= e) & (e <= band)))
            lim = self._cmax
            self._c = where(measured & not_(held), clip(self._c + self._ki * ei, -lim, lim),
                            self._c)
        self._tref.pop(0)
        self._tref.append(self._lead(r, self._k + self._n))
        self._jumps.pop(0)
        self._jumps.append(self._jumped)
        # inner: bias, then the current that brings the prediction towards the reference
        pred = self._pred
        if len(pred) == self._d + 1:  # `applied` was not called: the command went out
            self.applied(out.commanded)
        pred.pop(0)  # now pred[j] is P(k + j), j = 0 .. d
        if any_(measured):
            self._b = where(measured, self._b + self._kb * (t_meas - pred[0] - self._b),
                            self._b)
        p_d = pred[self._d]
        # the approach's preview makes up its lag on ramps; across a jump of the program (a
        # step) it reaches half as far (m // 2 ticks): a film held on its branch would
        # otherwise leave its hold a whole m ticks before the step
        last = self._d + 1 + self._m
        target = self._tref[last]
        found: Any = False
        for i in range(self._d + 2 + self._m // 2, last + 1):
            if self._jumps[i] is False:  # (one rig, no jump here)
                continue
            jump = self._jumps[i] & not_(found)
            if any_(jump):
                target = where(jump, self._tref[i - 1], target)
                found = found | jump
                if all_(found):
                    break
        t_d = p_d + self._b  # the stage's temperature d ticks ahead, as predicted
        z = t_d + self._lam * (target - t_d)
        a = self._a
        u = self.stage_current((z - self._b - a * p_d) / (1.0 - a))
        ul = out.limit(u)
        self._limited = where(ul == u, 0.0, where(ul > u, 1.0, -1.0))
        return ul

    def applied(self, current_A: Any) -> None:
        ua = as_num(current_A)
        corr = self._out.applied(ua)
        # the loop limited it further (slew, safety)
        self._limited = where(corr != 0.0, where(corr > 0, 1.0, -1.0), self._limited)
        if self._pred and len(self._pred) == self._d + 1:
            s = self.stage_temperature(ua)
            p_d = self._pred[-1]
            self._pred.append(s + (p_d - s) * self._a)

    # -- introspection -----------------------------------------------------------------------
    @property
    def temperature_reference_C(self) -> float:
        return self._tref[0] if self._tref else math.nan

    @property
    def correction_um(self) -> float:
        return self._c

    def describe(self) -> dict[str, Any]:
        g = self.gains
        return {
            "law": "cascade",
            "name": self.name,
            "sample_time_s": g.sample_time_s,
            "tau_s": g.tau_s,
            "dead_ticks": g.dead_ticks,
            "closed_loop_s": g.closed_loop_s,
            "preview_ticks": g.preview_ticks,
            "bias_time_s": g.bias_time_s,
            "outer_ki": g.outer_ki,
            "temperature_range_C": [g.temperature_min_C, g.temperature_max_C],
            "correction_max_um": g.correction_max_um,
            "inverse_tolerance_um": g.inverse_tolerance_um,
            "hold_band_um": g.hold_band_um,
            "hysteresis_cells": self.hysteresis.cells,
            "hysteresis_grid_C": [self.hysteresis.grid_start_C, self.hysteresis.grid_end_C],
            "limits": self.limits.describe(),
        }
