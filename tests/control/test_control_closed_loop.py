"""Each controller closed around the sampled linear plant (ZOH, exact 3-tick dead time)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from vo2rig.control.config import PAPER_CONTROLLERS, ControlConfig
from vo2rig.control.factory import make_law

Sim = Callable[..., dict[str, np.ndarray]]  # the `sim` fixture
N = 2400  # 300 s at 8 Hz
# Steady-state error per um of step on the linear plant, 1/(1 + L(1)); 0 if integrating.
SS_FRACTION = {"pid": 0.0, "hinf-integral": 0.0, "hinf-paper": 0.0580, "hinf": 0.0434}


def _step(k: int) -> float:
    return 0.0 if k < 8 else 10.0


@pytest.mark.parametrize("delta", [-1.0, 0.0, 1.0])
@pytest.mark.parametrize("name", PAPER_CONTROLLERS)
def test_step_response_stable_and_bounded(name: str, delta: float, cfg: ControlConfig,
                                          synth_dir: Path, sim: Sim) -> None:
    law = make_law(name, cfg, 0.125, controllers_dir=synth_dir)
    out = sim(law, cfg, _step, N, delta=delta)
    e, y = out["e"], out["y"]
    assert np.all(np.isfinite(y))
    assert np.max(np.abs(e[8:])) <= 10.0 + 1e-9  # never worse than the step itself
    assert y.max() <= 10.0 * 1.25  # overshoot bounded
    tail = e[-400:]
    assert np.ptp(tail) < 1e-3  # settled (stable)
    assert abs(tail[-1]) <= 10.0 * SS_FRACTION[name] + 1e-3


def test_steady_state_errors_match_the_analysis(designs: dict, cfg: ControlConfig,
                                                 synth_dir: Path, sim: Sim) -> None:
    for name in PAPER_CONTROLLERS:
        frac = designs[name].report["steady_state"]["error_fraction_of_reference_step"]
        law = make_law(name, cfg, 0.125, controllers_dir=synth_dir)
        e = sim(law, cfg, _step, N)["e"]
        assert e[-1] == pytest.approx(10.0 * frac, abs=1e-6)
        assert frac == pytest.approx(SS_FRACTION[name], abs=5e-4)


def test_hinf_integral_zero_steady_state_error(cfg: ControlConfig, synth_dir: Path,
                                               sim: Sim) -> None:
    """Holding 35 um against a constant -0.7 A-equivalent input disturbance: no error left."""
    law = make_law("hinf-integral", cfg, 0.125, controllers_dir=synth_dir)
    out = sim(law, cfg, lambda k: 0.0 if k < 8 else 35.0, 4800,
              disturbance_A=lambda k: 0.0 if k < 1200 else 0.05)
    assert abs(out["e"][-1]) < 1e-6
    assert np.ptp(out["e"][-200:]) < 1e-6
    # the paper's controller leaves ~5.8 % of the setpoint and 0.05/|K(1)| ~ 0.9 um more
    paper = sim(make_law("hinf-paper", cfg, 0.125), cfg, lambda k: 0.0 if k < 8 else 35.0,
                4800, disturbance_A=lambda k: 0.0 if k < 1200 else 0.05)
    assert abs(paper["e"][-1]) > 1.0


def test_error_bounded_under_multisine(cfg: ControlConfig, synth_dir: Path, sim: Sim) -> None:
    """Sec. V's multisine (0.001, 0.005, 0.01 Hz) about 35 um, as increments: errors small."""
    t = np.arange(8000) * 0.125
    r = 20 / 3 * (np.sin(2 * np.pi * 0.001 * t) + np.sin(2 * np.pi * 0.005 * t)
                  + np.sin(2 * np.pi * 0.01 * t))
    for name in PAPER_CONTROLLERS:
        law = make_law(name, cfg, 0.125, controllers_dir=synth_dir)
        e = sim(law, cfg, lambda k: float(r[k]), t.size)["e"]
        assert np.max(np.abs(e[800:])) < 2.5, name
