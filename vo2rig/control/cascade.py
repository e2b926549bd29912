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

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from vo2rig.control.base import NO_LIMITS, LawOutput, Limits
from vo2rig.control.config import PeltierMapConfig
from vo2rig.control.feedforward import PeltierMap
from vo2rig.control.hysteresis import HysteresisModel, HysteresisParams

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
    """The law of the module doc; `set_program` and `set_temperature` feed it the extras."""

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
        import numpy as np

        i = np.linspace(-peltier.max_current_A, peltier.max_current_A, 4801)
        t = self._map.temperature(i)
        order = np.argsort(t)
        self._ti = [float(v) for v in t[order]]
        self._ii = [float(v) for v in i[order]]
        self._i0 = float(i[0])
        self._ih = float(i[1] - i[0])
        self._tt = [float(v) for v in t]
        self._a = math.exp(-gains.sample_time_s / gains.tau_s)
        self._lam = gains.lam
        self._kb = gains.bias_gain
        self._d = gains.dead_ticks
        self._n = gains.preview_ticks
        self._out = LawOutput(limits, gains.sample_time_s)
        self._program: Callable[[float], float] | None = None
        self._temperature = math.nan
        self._k = 0
        self._c = 0.0
        self._b = 0.0
        self._pred: list[float] = []  # P(k) .. P(k + d + 1): index j is time k + j
        self._tref: list[float] = []  # T_ref(k) .. T_ref(k + N)
        self._jumps: list[bool] = []  # per T_ref entry: the program jumped into it
        self._limited = 0.0  # +1: the last command was held back from heating, -1: cooling
        self._t_limited = 0.0  # +1: the temperature reference is at its top, -1: its bottom
        self._branch = 0.0  # +1 heating, -1 cooling, 0 not known yet (program ahead)
        self._r_lead = math.nan  # the previewed reference of the last lead
        self._jumped = False  # the last lead's reference jumped

    # -- extras the loop feeds -------------------------------------------------------------
    def set_program(self, reference: Callable[[float], float] | None) -> None:
        """The run's reference as a function of time since the start (preview)."""
        self._program = reference

    def set_temperature(self, temperature_C: float) -> None:
        """The RTD temperature of this tick (called before `step`)."""
        self._temperature = float(temperature_C)

    # -- static map --------------------------------------------------------------------------
    def stage_temperature(self, current_A: float) -> float:
        f = (current_A - self._i0) / self._ih
        last = len(self._tt) - 1
        if f <= 0.0:
            return self._tt[0]
        i = int(f)
        if i >= last:
            return self._tt[last]
        return self._tt[i] + (f - i) * (self._tt[i + 1] - self._tt[i])

    def stage_current(self, temperature_C: float) -> float:
        """S^-1: the steady current for a stage temperature (the map's range clamps)."""
        ts = self._ti
        if temperature_C <= ts[0]:
            return self._ii[0]
        if temperature_C >= ts[-1]:
            return self._ii[-1]
        j = bisect.bisect_right(ts, temperature_C)
        w = (temperature_C - ts[j - 1]) / (ts[j] - ts[j - 1])
        return self._ii[j - 1] + w * (self._ii[j] - self._ii[j - 1])

    # -- lifecycle ---------------------------------------------------------------------------
    def reset(self, u0_A: float = 0.0) -> None:
        self._out.reset(u0_A)

    def _start(self, reference: float, u0: float) -> None:
        t = self._temperature
        if not math.isfinite(t):
            t = self.peltier_cfg.ambient_C
        self._k = 0
        self._c = 0.0
        self._b = 0.0
        self._limited = 0.0
        self._t_limited = 0.0
        self._branch = 0.0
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
        t_now = self._clamp_t(self.model.inverse(reference))
        self.model.update(t_now)
        self._tref = [t_now]
        self._jumps = [False]
        for j in range(1, self._n + 1):
            self._tref.append(self._lead(reference, self._k + j))
            self._jumps.append(self._jumped)

    def _clamp_t(self, t: float) -> float:
        g = self.gains
        return g.temperature_min_C if t < g.temperature_min_C else (
            g.temperature_max_C if t > g.temperature_max_C else t)

    def _lead(self, present: float, tick: int) -> float:
        prog = self._program
        r = prog(tick * self.gains.sample_time_s) if prog is not None else present
        if not math.isfinite(r):
            r = present
        g = self.gains
        # the branch: the direction the previewed reference last moved in
        move = r - self._r_lead
        self._jumped = abs(move) > JUMP_UM
        if move > BRANCH_MOVE_UM:
            self._branch = 1.0
        elif move < -BRANCH_MOVE_UM:
            self._branch = -1.0
        self._r_lead = r
        m = self.model
        want = r + self._c
        gap = want - m.output()
        if abs(gap) <= g.inverse_tolerance_um:
            t = m.input_C  # close enough: no reversal for what is within the tolerance
        elif gap * self._branch < 0.0 and abs(gap) <= g.hold_band_um:
            t = m.input_C  # against the branch, within the hold band: keep the branch
        else:
            t = m.inverse(want)
        if t >= g.temperature_max_C or (t >= m.t_max and gap > 0.0):
            self._t_limited = 1.0
        elif t <= g.temperature_min_C or (t <= m.t_min and gap < 0.0):
            self._t_limited = -1.0
        else:
            self._t_limited = 0.0
        t = self._clamp_t(t)
        m.update(t)
        return t

    # -- tick --------------------------------------------------------------------------------
    def step(self, error_um: float, measurement_um: float) -> float:
        e = float(error_um)
        r = e + float(measurement_um)
        out = self._out
        if out.pending is not None:
            u0 = out.start()
            self._start(r, u0)
            return out.limit(u0)
        self._k += 1
        g = self.gains
        # outer: integral action on the deflection error, up to the actuator's limits. The
        # temperature lag (the stage not yet at T_ref(k): the current limit, its slew, the
        # inner loop's approach) is taken out through the model driven by the measured
        # temperature (back-calculation): what is left is the model's error, which c
        # removes. No step pushes further into a limit that held the command back (the
        # current, the temperature reference's range), nor against the branch within the
        # hold band
        t_meas = self._temperature
        if math.isfinite(t_meas):
            fm = self._film
            fm.update(t_meas)
            lag = fm.trial(self._tref[1]) - fm.output()  # T_ref(k), asked N ticks ago
            # the share of the error the lag explains (never more than the error itself:
            # a lag larger than the error says the film is ahead of the model, which the
            # hold will show once the stage has arrived)
            ei = (e - lag if 0.0 < lag < e or e < lag < 0.0 else
                  (0.0 if (lag >= e > 0.0 or lag <= e < 0.0) else e))
            if not (self._limited * ei > 0.0 or self._t_limited * ei > 0.0
                    or (e * self._branch < 0.0 and -g.hold_band_um <= e <= g.hold_band_um)):
                c = self._c + g.outer_ki * ei
                lim = g.correction_max_um
                self._c = -lim if c < -lim else (lim if c > lim else c)
        self._tref.pop(0)
        self._tref.append(self._lead(r, self._k + self._n))
        self._jumps.pop(0)
        self._jumps.append(self._jumped)
        # inner: bias, then the current that brings the prediction towards the reference
        pred = self._pred
        if len(pred) == self._d + 1:  # `applied` was not called: the command went out
            self.applied(out.commanded)
        pred.pop(0)  # now pred[j] is P(k + j), j = 0 .. d
        if math.isfinite(t_meas):
            self._b += self._kb * (t_meas - pred[0] - self._b)
        p_d = pred[self._d]
        # the approach's preview makes up its lag on ramps; across a jump of the program (a
        # step) it reaches half as far (m // 2 ticks): a film held on its branch would
        # otherwise leave its hold a whole m ticks before the step
        j = self._d + 1 + g.preview_extra
        for i in range(self._d + 2 + g.preview_extra // 2, j + 1):
            if self._jumps[i]:
                j = i - 1
                break
        target = self._tref[j]
        t_d = p_d + self._b  # the stage's temperature d ticks ahead, as predicted
        z = t_d + self._lam * (target - t_d)
        a = self._a
        u = self.stage_current((z - self._b - a * p_d) / (1.0 - a))
        ul = out.limit(u)
        self._limited = 0.0 if ul == u else (1.0 if ul > u else -1.0)
        return ul

    def applied(self, current_A: float) -> None:
        ua = float(current_A)
        corr = self._out.applied(ua)
        if corr != 0.0:  # the loop limited it further (slew, safety)
            self._limited = 1.0 if corr > 0 else -1.0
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
