"""The batch rig against the scalar rig: same plants, seeds and currents -> same numbers."""

from __future__ import annotations

import functools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.config.rig import load_config
from vo2rig.plant.batch import BatchRig, _BatchPreisach, check_modelled
from vo2rig.plant.config import OffsetsConfig, PlantConfig, PreisachComponent
from vo2rig.plant.film import _table
from vo2rig.plant.preisach import PreisachOperator
from vo2rig.plant.rig import SimRig
from vo2rig.sensing.raw import RawSample

from _hypothesis_budget import examples

RIG = load_config(Path(__file__).resolve().parents[2] / "config" / "rig.yaml").rig
PERIOD = RIG.loop.period_s
TOL_UM = 1e-9


def _plants() -> list[PlantConfig]:
    """The nominal rig and three that differ in every kind of parameter."""
    p0 = RIG.plant
    th, fi, no = p0.thermal, p0.film, p0.noise
    p1 = replace(p0, seed=7, thermal=replace(
        th, tau_s=19.0, delta_heating=0.7, delta_cooling=-0.4, heating_gain_C_per_A=44.0,
        ambient_C=22.0, dead_time_s=0.25 + 0.015625),  # dead time 2 ticks + 1 internal step
        offsets=OffsetsConfig(film_V=1e-4, psd_um=0.7, rtd_C=-0.4))  # static sensor errors
    p2 = replace(p0, seed=11, thermal=replace(th, tau_s=33.0, dead_time_s=0.5,
                                              current_limit_A=0.9, cooling_gain_C_per_A=15.0),
                 film=replace(fi, structural=(PreisachComponent(center_C=61.0,
                                                                half_width_C=4.0),),
                              precursor_dip_um=3.0, insulating_ohm_at_20C=180e3),
                 noise=replace(no, psd_um=0.3, film_V=2e-4, rtd_ohm=0.02))
    p3 = replace(p0, seed=3, thermal=replace(th, dead_time_s=0.0, initial_C=40.0,
                                             reversed_wiring=True),
                 noise=replace(no, psd_um=0.0, film_V=0.0, rtd_ohm=0.0))
    return [p0, p1, p2, p3]


def _currents(n_ticks: int, n_rigs: int, seed: int = 5) -> np.ndarray:
    """Held random currents and a slow sine: major and minor loops through the transition."""
    rng = np.random.default_rng(seed)
    u = np.empty((n_rigs, n_ticks))
    t = np.arange(n_ticks) * PERIOD
    for i in range(n_rigs):
        holds = np.repeat(rng.uniform(-1.2, 0.4, n_ticks // 40 + 1), 40)[:n_ticks]
        holds[: n_ticks // 8] = -1.1  # up through the transition first
        u[i] = np.where(t < t[-1] / 2, holds, -0.6 + 0.5 * np.sin(2 * np.pi * t / 60.0 + i))
    return u


def _scalar(plant: PlantConfig, currents: np.ndarray) -> dict[str, np.ndarray]:
    rig = SimRig(plant, RIG.channels)
    rig.reset(0.0)
    out: dict[str, list[float]] = {k: [] for k in
                                   ("film_V", "psd_V", "rtd_ohm", "temperature_C",
                                    "deflection_um", "resistance_ohm", "flags")}
    s = RawSample()
    for k, u in enumerate(currents):
        rig.advance_to(k * PERIOD)
        rig.sample(s)
        for key in ("film_V", "psd_V", "rtd_ohm", "flags"):
            out[key].append(getattr(s, key))
        out["temperature_C"].append(rig.temperature_C)
        out["deflection_um"].append(rig.film.deflection_um)
        out["resistance_ohm"].append(rig.film.resistance_ohm)
        rig.set_current(float(u))
    return {k: np.asarray(v) for k, v in out.items()}


def _batch(plants: list[PlantConfig], currents: np.ndarray) -> dict[str, np.ndarray]:
    rigs = BatchRig(plants, RIG.channels, PERIOD)
    n_ticks = currents.shape[1]
    out = {k: np.empty((len(plants), n_ticks)) for k in
           ("film_V", "psd_V", "rtd_ohm", "temperature_C", "deflection_um", "resistance_ohm",
            "flags")}
    for k in range(n_ticks):
        if k:
            rigs.advance()
        s = rigs.sample()
        for key in ("film_V", "psd_V", "rtd_ohm", "flags"):
            out[key][:, k] = getattr(s, key)
        out["temperature_C"][:, k] = rigs.temperature_C
        out["deflection_um"][:, k] = rigs.deflection_um
        out["resistance_ohm"][:, k] = rigs.resistance_ohm
        rigs.set_current(currents[:, k])
    return out


def _compare(plants: list[PlantConfig], n_ticks: int, through_transition: bool) -> None:
    currents = _currents(n_ticks, len(plants))
    batch = _batch(plants, currents)
    sens = RIG.channels.psd.sensitivity_V_per_um
    for i, plant in enumerate(plants):
        ref = _scalar(plant, currents[i])
        assert np.max(np.abs(batch["deflection_um"][i] - ref["deflection_um"])) <= TOL_UM
        assert np.max(np.abs(batch["temperature_C"][i] - ref["temperature_C"])) <= 1e-9
        assert np.allclose(batch["resistance_ohm"][i], ref["resistance_ohm"], rtol=1e-11,
                           atol=0)
        # the sensed channels: the same noise draws, the same ADC codes
        assert np.max(np.abs(batch["psd_V"][i] - ref["psd_V"])) / sens <= TOL_UM
        assert np.max(np.abs(batch["film_V"][i] - ref["film_V"])) <= 1e-12
        assert np.max(np.abs(batch["rtd_ohm"][i] - ref["rtd_ohm"])) <= 1e-9
        assert np.array_equal(batch["flags"][i], ref["flags"])
        # the run went through the transition, both ways (a rig wired backwards cools instead)
        if through_transition and not plant.thermal.reversed_wiring:
            assert ref["deflection_um"].max() > 50.0 and ref["deflection_um"][-200:].min() < 40.0


def test_batch_rig_matches_the_scalar_rig_per_plant() -> None:
    plants = _plants()
    _compare([plants[0], plants[1]], 40, through_transition=False)


@pytest.mark.slow
def test_batch_rig_matches_the_scalar_rig_over_a_long_run() -> None:
    _compare(_plants(), 6000, through_transition=True)


@pytest.mark.slow
def test_noise_blocks_reproduce_the_scalar_stream_across_refills() -> None:
    """More ticks than one noise block: the refill continues each rig's own stream."""
    plant = RIG.plant
    rigs = BatchRig([plant, replace(plant, seed=99)], RIG.channels, PERIOD, seeds=[None, 5])
    scalar = [SimRig(plant, RIG.channels), SimRig(replace(plant, seed=99), RIG.channels, 5)]
    for r in scalar:
        r.reset(0.0)
    s = RawSample()
    for k in range(1100):  # > 2 blocks of 512 ticks
        if k:
            rigs.advance()
        b = rigs.sample()
        for i, r in enumerate(scalar):
            r.advance_to(k * PERIOD)
            r.sample(s)
            assert b.rtd_ohm[i] == pytest.approx(s.rtd_ohm, abs=1e-12)


def test_unmodelled_plant_fields_are_refused() -> None:
    from dataclasses import dataclass, field

    @dataclass(frozen=True)
    class Grown(PlantConfig):
        heater_lag_s: float = field(default=1.0)

    check_modelled(RIG.plant)
    with pytest.raises(NotImplementedError, match="heater_lag_s"):
        check_modelled(Grown())


def test_periods_that_are_not_whole_internal_steps_are_refused() -> None:
    bad = replace(RIG.plant, thermal=replace(RIG.plant.thermal, internal_step_s=0.01))
    with pytest.raises(ValueError, match="whole numbers"):
        BatchRig([bad], RIG.channels, PERIOD)


@functools.cache
def _operators() -> _BatchPreisach:
    """Three structural operators of the nominal film (packing the table once: reset per use)."""
    fi = RIG.plant.film
    table = _table(fi.structural, fi.grid_min_C, fi.grid_max_C, fi.grid_step_C)
    return _BatchPreisach([table] * 3, [np.zeros(3), np.full(3, fi.precursor_lead_C)])


_TEMPS = st.floats(min_value=-10.0, max_value=140.0, allow_nan=False)


@settings(max_examples=examples(60), deadline=None)
@given(st.lists(st.lists(_TEMPS, min_size=3, max_size=3), min_size=1, max_size=60))
def test_vectorised_preisach_equals_the_scalar_operator(inputs: list[list[float]]) -> None:
    """Any input history (minor loops, wiping-out, the grid's ends): the same outputs."""
    fi = RIG.plant.film
    table = _table(fi.structural, fi.grid_min_C, fi.grid_max_C, fi.grid_step_C)
    batch = _operators()
    start = np.array([20.0, 50.0, 70.0])
    scalar = [PreisachOperator(table) for _ in range(3)]
    batch.reset(start)
    for op, u0 in zip(scalar, start, strict=True):
        op.reset(float(u0))
    for step in inputs:
        batch.update(np.array(step))
        for i, op in enumerate(scalar):
            op.update(step[i])
            assert batch.out[0][i] == pytest.approx(op.output(), abs=1e-12)
            assert batch.out[1][i] == pytest.approx(op.output(fi.precursor_lead_C), abs=1e-12)
            assert batch.len[i] == len(op.stack)
