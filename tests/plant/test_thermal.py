"""The Peltier stage against the analytic first-order-plus-dead-time response."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from vo2rig.plant.config import ThermalConfig
from vo2rig.plant.thermal import PeltierThermal


def _run(cfg: ThermalConfig, current: float, seconds: float) -> list[float]:
    th = PeltierThermal(cfg)
    th.set_current(current)
    out = [th.temperature_C]
    for _ in range(int(round(seconds / th.step_s))):
        th.step()
        out.append(th.temperature_C)
    return out


@pytest.mark.slow
def test_step_response_matches_analytic_solution() -> None:
    cfg = ThermalConfig()
    temps = _run(cfg, -0.6, 150.0)
    th = PeltierThermal(cfg)
    target = th.static_temperature(-0.6)
    h = th.step_s
    for k, temp in enumerate(temps):
        t = k * h
        if t <= cfg.dead_time_s:
            expected = cfg.ambient_C
        else:
            expected = target + (cfg.ambient_C - target) * math.exp(-(t - cfg.dead_time_s) / 25.0)
        assert temp == pytest.approx(expected, abs=1e-9)


def test_dead_time_is_exact_to_the_internal_step() -> None:
    cfg = ThermalConfig(dead_time_s=0.375, internal_step_s=0.015625)
    temps = _run(cfg, -0.5, 1.0)
    n_delay = 24  # 0.375 s / 15.625 ms
    assert all(t == cfg.ambient_C for t in temps[: n_delay + 1])
    assert temps[n_delay + 1] > cfg.ambient_C


def test_dead_time_not_a_multiple_of_the_step_is_rejected() -> None:
    with pytest.raises(ValueError, match="whole number of internal steps"):
        PeltierThermal(ThermalConfig(dead_time_s=0.37))


@pytest.mark.parametrize(("current", "paper_C"), [(-0.2, 39.7), (-0.4, 49.2), (-0.6, 59.1),
                                                  (-0.8, 70.1)])
def test_static_map_reproduces_table_1(current: float, paper_C: float) -> None:
    assert PeltierThermal(ThermalConfig()).static_temperature(current) == pytest.approx(
        paper_C, abs=1.5
    )


def test_zero_current_sits_at_ambient_and_positive_cools() -> None:
    th = PeltierThermal(ThermalConfig())
    assert th.static_temperature(0.0) == 25.0
    assert th.static_temperature(0.25) < 25.0


def test_direction_dependent_time_constant() -> None:
    cfg = replace(ThermalConfig(), delta_heating=-1.0, delta_cooling=1.0)
    th = PeltierThermal(cfg)
    assert th.tau_heating_s == pytest.approx(20.0)
    assert th.tau_cooling_s == pytest.approx(30.0)


def test_current_is_limited_by_the_source_compliance() -> None:
    th = PeltierThermal(ThermalConfig(current_limit_A=1.0))
    assert th.set_current(-3.0) == -1.0
    assert th.set_current(2.0) == 1.0
