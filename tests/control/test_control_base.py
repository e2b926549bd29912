"""The one law interface and the output bookkeeping every law shares."""

from __future__ import annotations

import math

import pytest

from vo2rig.control.base import NO_LIMITS, Law, LawOutput, Limits
from vo2rig.control.config import ControlConfig, TemperatureControlConfig
from vo2rig.control.feedforward import Feedforward, FeedforwardLaw, PeltierMap
from vo2rig.control.laws import PidLaw, StateSpaceLaw
from vo2rig.control.lti import discretise
from vo2rig.control.temperature import TemperatureLaw
from vo2rig.loop import cycle


def test_the_loop_runs_the_control_packages_law_interface() -> None:
    assert cycle.Law is Law


def test_every_law_is_a_law() -> None:
    cfg = ControlConfig()
    from vo2rig.control.controllers import paper_controller

    pid = PidLaw("pid", 0.01, 0.001, 0.0, 0.125, derivative_filter_s=1.0)
    ss = StateSpaceLaw("hinf-paper", discretise(paper_controller(cfg), 0.125, "zoh"))
    ff = FeedforwardLaw(pid, Feedforward([0.0, 70.0], [40.0, 80.0], cfg.feedforward.peltier))
    temp = TemperatureLaw(TemperatureControlConfig(), PeltierMap(cfg.feedforward.peltier), 0.125)
    for law in (pid, ss, ff, temp):
        assert isinstance(law, Law), type(law).__name__
        assert law.describe()["name"] == law.name


def test_output_bookkeeping_bumpless_start_limits_and_correction() -> None:
    out = LawOutput(Limits(-1.0, 0.5, slew_A_per_s=2.0), dt_s=0.125)  # 0.25 A per tick
    assert out.pending == 0.0  # a fresh law starts bumplessly from zero
    out.reset(-0.4)
    assert out.pending == -0.4 and out.prev == -0.4 and out.commanded == -0.4
    assert out.start() == -0.4 and out.pending is None
    assert out.limit(-2.0) == pytest.approx(-0.65)  # slew from the last applied current
    assert out.commanded == pytest.approx(-0.65)
    assert out.applied(-0.6) == pytest.approx(0.05)  # what the loop changed, for anti-windup
    assert out.prev == -0.6 and out.commanded == -0.6
    assert out.limit(3.0) == pytest.approx(-0.35)
    out.applied(0.5)
    assert out.limit(3.0) == 0.5  # the clamp
    free = LawOutput(NO_LIMITS, 0.125)
    assert free.limit(-123.0) == -123.0 and math.isnan(free.limit(math.nan))


def test_the_temperature_law_starts_bumplessly() -> None:
    law = TemperatureLaw(TemperatureControlConfig(), None, 0.125)
    law.reset(-0.3)
    u = law.step(0.0, 50.0)
    assert u == pytest.approx(-0.3)
    law.applied(u)
    assert law.step(0.0, 50.0) == pytest.approx(-0.3)  # error held at zero: no drift
