"""Shared fixtures for the control tests: default config, synthesised controllers, a sim."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from vo2rig.control.config import ControlConfig
from vo2rig.control.laws import Law
from vo2rig.control.models import discrete_plant

DT = 0.125
Sim = Callable[..., dict[str, np.ndarray]]  # the type of the `sim` fixture


@pytest.fixture(scope="session")
def cfg() -> ControlConfig:
    return ControlConfig()


@pytest.fixture(scope="session")
def synth_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`hinf` and `hinf-integral` synthesised once per session into a temp dir."""
    from vo2rig.control.design import design

    d = tmp_path_factory.mktemp("controllers")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in ("hinf", "hinf-integral"):
            design(name, ControlConfig(), controllers_dir=d)
    return d


@pytest.fixture(scope="session")
def designs(synth_dir: Path) -> dict[str, object]:
    """The `design` result of every controller (analysis included), computed once."""
    from vo2rig.control.design import design

    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in ("pid", "hinf-paper", "hinf", "hinf-integral"):
            out[name] = design(name, ControlConfig(), controllers_dir=synth_dir, synthesise=False)
    return out


def simulate(
    law: Law,
    cfg: ControlConfig,
    reference: Callable[[int], float],
    n: int,
    *,
    delta: float = 0.0,
    loop_limits: tuple[float, float] = (-np.inf, np.inf),
    disturbance_A: Callable[[int], float] | None = None,
    u0: float = 0.0,
    u_op: float = 0.0,
    y_op: float = 0.0,
) -> dict[str, np.ndarray]:
    """Run a law on the sampled linear plant (ZOH, exact dead time) as the loop does.

    The plant is linearised about an operating point: y = y_op + C x, driven by u - u_op.
    """
    A, B, C = discrete_plant(cfg.model, DT, delta)
    x = np.zeros(A.shape[0])
    b = B[:, 0]
    c = C[0]
    y_l, u_l, e_l = np.zeros(n), np.zeros(n), np.zeros(n)
    law.reset(u0)
    for k in range(n):
        y = y_op + float(c @ x)
        e = reference(k) - y
        u = law.step(e, y)
        ua = min(max(u, loop_limits[0]), loop_limits[1])
        law.applied(ua)
        d = 0.0 if disturbance_A is None else disturbance_A(k)
        x = A @ x + b * (ua - u_op + d)
        y_l[k], u_l[k], e_l[k] = y, ua, e
    return {"y": y_l, "u": u_l, "e": e_l}


@pytest.fixture(scope="session")
def sim() -> Callable[..., dict[str, np.ndarray]]:
    """`simulate` as a fixture (tests take it as an argument, not an import)."""
    return simulate
