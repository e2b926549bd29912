"""Operating-point feedforward: Peltier map, composed table, the wrapped law."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.config.schema import ConfigError
from vo2rig.control.config import BranchCurveConfig, ControlConfig, PeltierMapConfig
from vo2rig.control.factory import make_law
from vo2rig.control.feedforward import Feedforward, PeltierMap

from _hypothesis_budget import examples

Sim = Callable[..., dict[str, np.ndarray]]  # the `sim` fixture
# An illustrative branch-average curve: 0 um at 55 C to 70 um at 70 C.
CURVE_Y = np.array([0.0, 5.0, 20.0, 35.0, 50.0, 65.0, 70.0])
CURVE_T = np.array([55.0, 58.0, 61.0, 63.5, 66.0, 69.0, 70.0])


def test_peltier_map_reproduces_table_one() -> None:
    pm = PeltierMap(PeltierMapConfig())
    for current, temp in ((-0.2, 39.7), (-0.4, 49.2), (-0.6, 59.1), (-0.8, 70.1)):
        assert float(pm.temperature(current)) == pytest.approx(temp, abs=0.6)
    assert float(pm.temperature(0.0)) == 25.0
    assert float(pm.temperature(0.5)) == pytest.approx(25.0 - 20.0 * 0.5)


@settings(max_examples=examples(80), deadline=None)
@given(st.floats(-1.5, 1.2))
def test_peltier_inverse_roundtrip(current: float) -> None:
    pm = PeltierMap(PeltierMapConfig())
    assert float(pm.current(pm.temperature(current))) == pytest.approx(current, abs=1e-4)


@settings(max_examples=examples(80), deadline=None)
@given(st.floats(-10.0, 80.0))
def test_feedforward_table_matches_composition(r: float) -> None:
    ff = Feedforward(CURVE_Y, CURVE_T, PeltierMapConfig(), grid_points=2049)
    pm = PeltierMap(PeltierMapConfig())
    exact = float(pm.current(np.interp(np.clip(r, 0, 70), CURVE_Y, CURVE_T)))
    assert ff(r) == pytest.approx(exact, abs=2e-4)
    assert isinstance(ff(r), float)


def test_feedforward_is_monotone_heating() -> None:
    ff = Feedforward(CURVE_Y, CURVE_T, PeltierMapConfig())
    vals = [ff(r) for r in np.linspace(-5, 75, 200)]
    assert np.all(np.diff(vals) <= 1e-12) and vals[-1] < vals[0] < 0
    assert ff(35.0) == pytest.approx(-0.7, abs=0.05)  # ~Table I's -0.7 A for 35 um


def test_bad_curves_rejected() -> None:
    with pytest.raises(ValueError):
        Feedforward([0, 10, 5], [50, 60, 70], PeltierMapConfig())
    with pytest.raises(ValueError):
        Feedforward([0, 10, 20], [50, 70, 60], PeltierMapConfig())


def _ff_cfg(enabled: bool = True) -> ControlConfig:
    cfg = ControlConfig()
    ff = dataclasses.replace(
        cfg.feedforward, enabled=enabled,
        curve=BranchCurveConfig(tuple(CURVE_Y), tuple(CURVE_T)),
    )
    return dataclasses.replace(cfg, feedforward=ff)


def test_feedforward_law_adds_u_ff_and_limits_the_total() -> None:
    cfg = _ff_cfg()
    plain = make_law("hinf-paper", ControlConfig(), 0.125)
    law = make_law("hinf-paper", cfg, 0.125)
    ff = Feedforward(CURVE_Y, CURVE_T, cfg.feedforward.peltier, cfg.feedforward.grid_points)
    for lw in (plain, law):
        lw.reset(0.0)
    # hold 35 um exactly (e = 0): u = u_ff(35) once started; bumpless from 0 first
    u_first = law.step(0.0, 35.0)
    assert u_first == pytest.approx(0.0)
    law.reset(ff(35.0))
    u = [law.step(0.0, 35.0) for _ in range(5)]
    np.testing.assert_allclose(u, ff(35.0), atol=1e-12)
    # a large error saturates the total at limits.min_A, not the feedback part alone
    law.applied(u[-1])
    big = [law.step(80.0, 0.0) for _ in range(20)]
    assert min(big) == pytest.approx(cfg.limits.min_A)


def test_feedforward_removes_the_holding_error(sim: Sim, synth_dir: Path) -> None:
    """Hold 35 um on a plant linearised where 35 um needs u_op = u_ff(35) ~ -0.7 A.

    Without feedforward the paper's controller (no integrator) must stand off by
    e = G(1) u_op / (1 + G(1) K(1)) ~ 12 um (the issue's "about 13 um"); with it, ~0.
    """
    ff = Feedforward(CURVE_Y, CURVE_T, PeltierMapConfig())
    u_op = ff(35.0)
    g1 = -50.0 * 5.9
    for name, enabled in (("hinf-paper", False), ("hinf-paper", True), ("hinf-integral", False)):
        c = _ff_cfg(enabled)
        law = make_law(name, c, 0.125, controllers_dir=synth_dir)
        e = sim(law, c, lambda k: 35.0, 4000, u_op=u_op, y_op=35.0,
                u0=u_op if enabled else 0.0)["e"]
        if name == "hinf-paper" and not enabled:
            k1 = law.describe()["num"]
            den = law.describe()["den"]
            kdc = sum(k1) / sum(den)
            assert e[-1] == pytest.approx(g1 * u_op / (1 + g1 * kdc), rel=1e-4)
            assert e[-1] > 10.0
        else:
            assert abs(e[-1]) < 1e-4, (name, enabled)


def test_enabled_without_curve_is_a_config_error() -> None:
    cfg = ControlConfig()
    cfg = dataclasses.replace(cfg, feedforward=dataclasses.replace(cfg.feedforward,
                                                                   enabled=True))
    with pytest.raises(ConfigError, match="feedforward"):
        make_law("pid", cfg, 0.125)
    law = make_law("pid", cfg, 0.125, branch_curve=(CURVE_Y, CURVE_T))
    assert "feedforward" in law.describe()
