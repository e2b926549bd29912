"""Run-time laws: sign convention, bumpless start, PID filter/limits/anti-windup, tick cost."""

from __future__ import annotations

import json
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.control.config import CONTROLLER_NAMES, ControlConfig
from vo2rig.control.controllers import controller_models
from vo2rig.control.conventions import PLANT_SIGN
from vo2rig.control.factory import make_law
from vo2rig.control.laws import Law, Limits, PidLaw, StateSpaceLaw

from _hypothesis_budget import examples

Sim = Callable[..., dict[str, np.ndarray]]  # the `sim` fixture
DT = 0.125


def _pid(**kw: object) -> PidLaw:
    args: dict[str, object] = {"derivative_filter_s": 0.25}
    args.update(kw)
    return PidLaw("pid", 0.059, 0.004, 0.0136, DT, **args)


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_positive_error_drives_heating(name: str, cfg: ControlConfig, synth_dir: Path) -> None:
    """Deflection below the reference (e > 0) must heat: negative current, every law."""
    assert PLANT_SIGN == -1.0
    law = make_law(name, cfg, DT, controllers_dir=synth_dir)
    law.reset(0.0)
    law.step(0.0, 0.0)  # start at rest
    u = [law.step(2.0, 0.0) for _ in range(5)]
    assert all(v < 0 for v in u), u


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_law_protocol_and_describe(name: str, cfg: ControlConfig, synth_dir: Path) -> None:
    law = make_law(name, cfg, DT, controllers_dir=synth_dir)
    assert isinstance(law, Law) and law.name == name
    d = law.describe()
    json.dumps(d, allow_nan=False)
    assert d["sample_time_s"] == DT and len(d["den"]) >= 2


@pytest.mark.slow
@settings(max_examples=examples(40), deadline=None)
@given(st.floats(-1.0, 0.5), st.floats(-30, 30), st.sampled_from(["pid", "hinf-paper"]))
def test_bumpless_start(u0: float, e0: float, name: str) -> None:
    """The first output after reset(u0) is u0, whatever the error; the next stays close.

    (A law without integral action cannot hold u0 at zero error: it then relaxes towards
    K(1) e with its own slowest pole, z ~ 0.88 for Eq. (11), hence the 0.15 |u0| allowance.)
    """
    cfg = ControlConfig()
    law = make_law(name, cfg, DT)
    law.reset(u0)
    u1 = law.step(e0, 10.0)
    assert u1 == pytest.approx(u0, abs=1e-12)
    law.applied(u1)
    u2 = law.step(e0, 10.0)
    # one tick later: no proportional-size kick (that would be ~0.06 |e0|)
    assert abs(u2 - u1) <= 0.02 * abs(e0) + 0.15 * abs(u0) + 1e-9


def test_bumpless_start_holds_steady_with_integral_action(cfg: ControlConfig,
                                                           synth_dir: Path) -> None:
    """With zero error, an integrating law started at u0 keeps commanding u0."""
    for name in ("pid", "hinf-integral"):
        law = make_law(name, cfg, DT, controllers_dir=synth_dir)
        law.reset(-0.7)
        out = []
        for _ in range(50):
            out.append(law.step(0.0, 35.0))
            law.applied(out[-1])
        np.testing.assert_allclose(out, -0.7, atol=1e-9)


def test_derivative_filter_time_constant() -> None:
    """A unit error step: the D part jumps by Kd/(Tf+dt), then decays by Tf/(Tf+dt) a tick."""
    law = PidLaw("pid", 0.0, 0.0, 0.0136, DT, derivative_filter_s=0.5)
    law.reset(0.0)
    law.step(0.0, 0.0)
    u = np.array([law.step(1.0, 0.0) for _ in range(30)])
    d = PLANT_SIGN * u
    assert d[0] == pytest.approx(0.0136 / (0.5 + DT))
    np.testing.assert_allclose(d[1:] / d[:-1], 0.5 / (0.5 + DT), rtol=1e-12)
    # continuous-time equivalent: decays with time constant ~ Tf + dt/2
    tau = -DT / np.log(0.5 / 0.625)
    assert tau == pytest.approx(0.5 + DT / 2, rel=0.02)


def test_derivative_on_measurement_has_no_setpoint_kick() -> None:
    on_e = _pid(derivative_on_measurement=False)
    on_y = _pid(derivative_on_measurement=True)
    for law in (on_e, on_y):
        law.reset(0.0)
        law.step(0.0, 0.0)
    # reference steps by 10 um while the measurement stays put
    du_e = on_e.step(10.0, 0.0)
    du_y = on_y.step(10.0, 0.0)
    assert du_y == pytest.approx(PLANT_SIGN * 0.059 * 10.0)
    assert du_e == pytest.approx(PLANT_SIGN * (0.059 + 0.0136 / (0.25 + DT)) * 10.0)


def test_pid_law_matches_its_transfer_function() -> None:
    law = _pid()
    Kd = law.discrete()
    e = np.random.default_rng(7).normal(size=300)
    e[0] = 0.0
    law.reset(0.0)
    got = []
    for ek in e:
        got.append(law.step(float(ek), 0.0))
        law.applied(got[-1])
    ref = ct.forced_response(ct.ss(Kd.A, Kd.B, Kd.C, Kd.D, DT), T=np.arange(e.size) * DT, U=e)
    np.testing.assert_allclose(got, np.asarray(ref.outputs).ravel(), rtol=1e-10, atol=1e-13)


def test_output_and_slew_limits() -> None:
    law = _pid(limits=Limits(-0.3, 0.2, slew_A_per_s=0.8))
    law.reset(0.0)
    u = []
    for k in range(200):
        u.append(law.step(50.0 if k < 100 else -50.0, 0.0))
        law.applied(u[-1])
    u = np.array(u)
    assert u.min() >= -0.3 - 1e-12 and u.max() <= 0.2 + 1e-12
    assert np.max(np.abs(np.diff(u))) <= 0.8 * DT + 1e-12
    assert u[99] == pytest.approx(-0.3) and u[-1] == pytest.approx(0.2)


@pytest.mark.parametrize("where", ["law", "loop"])
@pytest.mark.parametrize("mode", ["back-calculation", "conditional"])
def test_pid_anti_windup_recovers_without_overshoot(cfg: ControlConfig, sim: Sim, where: str,
                                                     mode: str) -> None:
    """A 20 um step with the current limited to 0.1 A (the unlimited PID wants ~1.2 A).

    Without anti-windup the integrator winds up and the response overshoots by ~1/3;
    with it, the overshoot stays below 2 % (the paper's PID spec) and it settles.
    """
    lim = Limits(-0.1, 0.1)

    def run(aw: str) -> np.ndarray:
        law = _pid(anti_windup=aw, limits=lim if where == "law" else Limits())
        loop = (-0.1, 0.1) if where == "loop" else (-np.inf, np.inf)
        out = sim(law, cfg, lambda k: 0.0 if k < 8 else 20.0, 3200, loop_limits=loop)
        assert np.min(out["u"]) == pytest.approx(-0.1)  # it did saturate
        return out["y"]

    wound = run("none")
    y = run(mode)
    assert (wound.max() - 20.0) / 20.0 > 0.2
    assert (y.max() - 20.0) / 20.0 < 0.02
    assert abs(y[-1] - 20.0) < 0.05


def test_state_space_anti_windup(cfg: ControlConfig, sim: Sim, synth_dir: Path) -> None:
    """The integrating H-infinity law, limited to 0.1 A: observer-form anti-windup."""
    _, Kd, _ = controller_models("hinf-integral", cfg, DT, synth_dir)

    def run(aw: bool) -> np.ndarray:
        law = StateSpaceLaw("hinf-integral", Kd, Limits(-0.1, 0.1), anti_windup=aw)
        return sim(law, cfg, lambda k: 0.0 if k < 8 else 20.0, 3200)["y"]

    assert (run(False).max() - 20) / 20 > 0.2
    y = run(True)
    assert (y.max() - 20) / 20 < 0.02 and abs(y[-1] - 20) < 0.01


@pytest.mark.parametrize("name", ["pid", "hinf-paper", "hinf-integral"])
def test_tick_cost_and_no_growth(name: str, cfg: ControlConfig, synth_dir: Path) -> None:
    """Well under 50 us a tick (~2 us measured) and no memory retained per tick.

    The cost is CPU time of this process: a loaded machine preempting the test stretches
    the wall time, not what a tick costs (bench/loop.py measures the loop's wall timing).
    """
    law = make_law(name, cfg, DT, controllers_dir=synth_dir)
    law.reset(0.0)
    es = [float(v) for v in np.random.default_rng(1).normal(size=2000)]
    t0 = time.process_time()
    for e in es:
        law.applied(law.step(e, 1.0))
    per_tick = (time.process_time() - t0) / len(es)
    assert per_tick < 50e-6
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for e in es:
        law.applied(law.step(e, 1.0))
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(s.size_diff for s in after.compare_to(before, "filename")
                if "vo2rig" in str(s.traceback))
    assert grown < 1024
