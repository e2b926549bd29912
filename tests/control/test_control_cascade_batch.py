"""`cascade` for N rigs (`CascadeLaw.stack`) against N laws of one rig, tick by tick.

Pure functions, no simulated rig: each rig is a first-order stage with dead time and its
own film (a hysteresis model of its own), closed around its law; the N-rig law's outputs
go to the same stages, so as long as it gives each rig's numbers the two runs stay the
same to the last bit.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from vo2rig.config.rig import load_config
from vo2rig.control.base import Limits
from vo2rig.control.cascade import CascadeLaw
from vo2rig.control.cascade_design import gains_for
from vo2rig.control.config import ControlConfig, PeltierMapConfig
from vo2rig.control.hysteresis import HysteresisModel, HysteresisParams
from vo2rig.experiments.controllers import actuation_params
from vo2rig.sensing.model_file import load_models

ROOT = Path(__file__).resolve().parents[2]
TICKS = 160
DT = 0.125


def _shipped() -> HysteresisParams:
    loaded = load_config(ROOT / "config" / "rig.yaml")
    act = actuation_params(load_models(loaded.resolve(loaded.rig.sensing.model_file)))
    assert act is not None
    return act  # type: ignore[no-any-return]


def _variants(base: HysteresisParams, n: int) -> list[HysteresisParams]:
    """n models of their own: the density scaled, the grid and the table shifted."""
    out = []
    for i in range(n):
        scale = 1.0 + 0.08 * (i - n / 2) / n
        shift = 0.7 * math.sin(i)
        out.append(dataclasses.replace(
            base, grid_start_C=base.grid_start_C + shift,
            table_start_C=base.table_start_C + shift,
            masses_um=tuple(scale * v for v in base.masses_um)))
    return out


def _program(i: int) -> np.ndarray:
    """Rig i's reference per tick (steps for some, sines for others)."""
    k = np.arange(TICKS + 40)
    if i % 3 == 0:  # steps: the jumps, the holds, the branch kept against overshoot
        return np.where(k < 40, 20.0, np.where(k < 100, 40.0 - 2 * (i % 2), 30.0))
    return 30.0 + (8.0 + i % 4) * np.sin(2 * math.pi * (0.06 + 0.015 * i) * k * DT)


def _laws(n: int) -> list[CascadeLaw]:
    g0 = gains_for(ControlConfig(), DT, 0.05)
    laws = []
    for i, params in enumerate(_variants(_shipped(), n)):
        g = dataclasses.replace(g0, outer_ki=0.02 + 0.01 * i,
                                hold_band_um=0.05 * (i % 3),
                                inverse_tolerance_um=0.02 * (i % 2),
                                temperature_max_C=80.0 + i)
        slew = None if i % 2 else 4.0
        laws.append(CascadeLaw("cascade", g, params, PeltierMapConfig(),
                               Limits(-1.2, 0.6 + 0.05 * i, slew)))
    return laws


def _stage(n: int) -> tuple[np.ndarray, list[HysteresisModel]]:
    films = [HysteresisModel(p) for p in _variants(_shipped(), n)]
    for f in films:
        f.reset(62.0)  # a warm stage, within the transition
    return np.full(n, 62.0), films


def test_n_cascade_laws_at_once_give_each_law_s_numbers() -> None:
    """Six rigs, their own designs (outer gain, hold band, inverse tolerance, temperature
    range, current limits with and without a slew limit) and hysteresis models, steps and
    sines, a stage that lags and a loop that clips further (reported through `applied`),
    NaN temperatures on some ticks: the same command on every tick, to the last bit, and
    the same correction and temperature reference."""
    n = 6
    singles = _laws(n)
    many = CascadeLaw.stack(_laws(n))
    refs = [_program(i) for i in range(n)]
    table = np.array(refs)
    for i, law in enumerate(singles):
        law.set_program(lambda t, r=refs[i]: float(r[int(round(t / DT))]))
    many.set_program(lambda t: table[:, int(round(t / DT))])
    runs = []
    for laws in (singles, many):
        temps, films = _stage(n)
        delay = [np.zeros(n) for _ in range(3)]
        u0 = np.array([-0.1 * i for i in range(n)])
        if isinstance(laws, list):
            for law, u in zip(laws, u0, strict=True):
                law.reset(float(u))
        else:
            laws.reset(u0)
        out = np.zeros((TICKS, n))
        corr = np.zeros((TICKS, n))
        tref = np.zeros((TICKS, n))
        for k in range(TICKS):
            y = np.array([f.output() for f in films])
            e = table[:, k] - y
            measured = temps.copy()
            if k % 37 == 5:
                measured[k % n] = math.nan  # an RTD glitch on one rig
            if isinstance(laws, list):
                u = np.empty(n)
                for i, law in enumerate(laws):
                    law.set_temperature(float(measured[i]))
                    u[i] = law.step(float(e[i]), float(y[i]))
                applied = np.clip(u, -1.0, 0.55)  # the loop's own limit, tighter
                for i, law in enumerate(laws):
                    law.applied(float(applied[i]))
                corr[k] = [law.correction_um for law in laws]
                tref[k] = [law.temperature_reference_C for law in laws]
            else:
                laws.set_temperature(measured)
                u = laws.step(e, y)
                applied = np.clip(u, -1.0, 0.55)
                laws.applied(applied)
                corr[k] = laws.correction_um
                tref[k] = laws.temperature_reference_C
            out[k] = u
            delay.append(applied)
            drive = delay.pop(0)
            # a stage of its own per rig: lag, gain, offset (not the law's nominal model)
            temps = temps + (1.0 - np.exp(-DT / (20.0 + np.arange(n)))) * (
                25.0 - (45.0 + np.arange(n)) * drive - temps)
            for f, t in zip(films, temps, strict=True):
                f.update(float(t))
        runs.append((out, corr, tref))
    (o1, c1, t1), (on, cn, tn) = runs
    assert np.array_equal(o1, on)
    assert np.array_equal(c1, cn)
    assert np.array_equal(t1, tn)
    # the run went through what it is meant to test: limited commands, corrections,
    # temperatures across the hysteresis gap
    assert np.any(o1 != np.clip(o1, -1.0, 0.55)) and np.ptp(c1) > 0.1
    assert np.ptp(t1) > 5.0
