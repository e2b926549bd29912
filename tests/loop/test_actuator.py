"""The actuator check: the measured Peltier current against the command, every tick.

The injector's actuator faults (output-off, compliance, peltier-open) make the simulated
source drive something else than the command, and its measurement shows it; a read-back that
is no number is put into the sample directly. Each fault ends with zero current, latched.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest

from vo2rig.config.schema import ConfigError, build
from vo2rig.drivers.base import FLAG_COMPLIANCE, FLAG_OUTPUT_OFF, RawSample
from vo2rig.drivers.config import FaultKind
from vo2rig.drivers.faults import Injection
from vo2rig.loop import safety as sf
from vo2rig.loop.config import SafetyConfig
from vo2rig.loop.cycle import FAULTED, FLAG_TRIPPED, RUNNING, ActiveRun, Request
from vo2rig.loop.safety import ActuatorCheck, SampleView

from _loop_helpers import ConstantProgram, Harness, harness

PERIOD = 0.125


def _run(h: Harness, ticks: int) -> None:
    h.runner.run(max_ticks=ticks)


def _flowing(h: Harness) -> list[float]:
    """The current the simulated Peltier gets at the end of every tick from now on (the
    runner's exit leaves the driver safe, so between runs it is zero)."""
    out: list[float] = []
    h.cycle.listeners.append(lambda rec: out.append(h.driver.inner.rig.thermal.current_A))
    return out


def _readback(h: Harness, value: Callable[[int, RawSample], float]) -> None:
    """From now on the driver's measured current is `value(read number, sample)`."""
    read = h.driver.read

    def patched() -> RawSample:
        s = read()
        s.current_meas_A = value(h.driver.reads, s)
        return s

    h.driver.read = patched  # type: ignore[method-assign]


def _tripped(h: Harness) -> list[dict]:
    return [r for r in h.records if r["flags"] & FLAG_TRIPPED]


@pytest.mark.parametrize("reading", [math.nan, math.inf, -math.inf, 9.91e37, 9.9e37, 1e308])
def test_a_read_back_that_is_no_number_trips_at_once_with_zero_current(reading: float) -> None:
    h = harness()
    flowing = _flowing(h)
    h.start(ConstantProgram(reference_value=30.0, duration_s=60.0))
    _readback(h, lambda n, s: reading if n > 40 else s.current_meas_A)
    _run(h, 43)
    fault = h.cycle.fault
    assert h.cycle.state == FAULTED and fault is not None
    assert fault.code == sf.ACTUATOR_MISMATCH and "not a measurement" in fault.message
    (row,) = _tripped(h)
    assert row["k"] == 40  # the first tick that read it
    assert flowing[39] < -0.05 and flowing[40:] == [0.0, 0.0, 0.0]
    assert h.outcomes[-1][0] == "faulted"


@pytest.mark.parametrize(("kind", "value", "flag", "reason"), [
    (FaultKind.OUTPUT_OFF, 0.0, FLAG_OUTPUT_OFF, "output off: the source reports its output off"),
    (FaultKind.COMPLIANCE, 0.1, FLAG_COMPLIANCE, "compliance: the source is at its compliance "
                                                 "voltage"),
    (FaultKind.PELTIER_OPEN, 0.0, FLAG_COMPLIANCE, "open Peltier: the source is at its "
                                                   "compliance voltage and no current flows"),
])
def test_an_actuator_fault_trips_after_the_time_naming_its_reason(
        kind: FaultKind, value: float, flag: int, reason: str) -> None:
    h = harness([Injection(kind, at_read=40, reads=10**6, value=value)])
    flowing = _flowing(h)
    h.start(ConstantProgram(reference_value=30.0, duration_s=60.0))
    _run(h, 60)
    fault = h.cycle.fault
    assert fault is not None and fault.code == sf.ACTUATOR_MISMATCH, fault
    assert fault.message.startswith(reason), fault.message
    (row,) = _tripped(h)
    # the mismatch began on read 40 and lasted actuator_time_s = 0.5 s: 4 ticks later
    assert row["k"] == 40 + round(SafetyConfig().actuator_time_s / PERIOD)
    assert h.records[39]["current_meas_A"] < -0.05  # it drove until the fault
    assert row["current_meas_A"] == pytest.approx(
        0.0 if value == 0 else -value, abs=1e-12)  # what flowed, recorded
    assert flowing[row["k"]:] == [0.0] * (60 - row["k"])
    assert h.cycle.state == FAULTED


def test_a_mismatch_shorter_than_the_time_does_not_trip() -> None:
    h = harness([Injection(FaultKind.OUTPUT_OFF, at_read=40, reads=3)])  # 0.375 s < 0.5 s
    h.start(ConstantProgram(reference_value=30.0, duration_s=60.0))
    _run(h, 80)
    assert h.cycle.state == RUNNING and h.cycle.fault is None


def test_a_read_back_one_tick_late_on_a_slew_limited_ramp_does_not_trip() -> None:
    h = harness()
    h.cycle.submit(Request("start", ActiveRun(  # open loop: the program is the current
        ConstantProgram(reference_value=-1.0, duration_s=60.0, mode="current"),
        record=h._record, name="ramp")))
    previous = [0.0]

    def one_late(n: int, s: RawSample) -> float:
        late, previous[0] = previous[0], s.current_meas_A
        return late

    _readback(h, one_late)
    _run(h, 40)  # -1 A at 2 A/s: 0.25 A a tick, the measurement one tick (0.25 A) behind
    assert h.cycle.fault is None and h.records[-1]["current_cmd_A"] == -1.0


def test_the_integrator_does_not_wind_up_while_the_current_does_not_follow() -> None:
    from vo2rig.control.base import Limits
    from vo2rig.control.laws import PidLaw

    def outage(actuator_check: str) -> list[float]:
        # near its operating point (about -0.5 A at 10 um) the output goes off for 5 s; a
        # long actuator_time_s lets the loop run on through it
        h = harness([Injection(FaultKind.OUTPUT_OFF, at_read=400, reads=40)],
                    safety=SafetyConfig(actuator_time_s=60.0, actuator_check=actuator_check))
        law = PidLaw("pid", 0.05, 0.01, 0.0, PERIOD, derivative_filter_s=0.5,
                     limits=Limits(-1.2, 1.2, 2.0))
        h.start(ConstantProgram(reference_value=10.0, duration_s=120.0), law=law)  # type: ignore[arg-type]
        _run(h, 440)
        return [r["controller_A"] for r in h.records]

    checked, blind = outage("on"), outage("off")
    assert checked[:401] == blind[:401]  # the same run until the outage is seen
    assert -0.6 < checked[399] < -0.4
    # blind, the integrator winds up towards the limit, which would land the moment the
    # output came back; with the measured current the law tracks what flows (nothing)
    assert blind[-1] < blind[399] - 0.3 and blind[-1] < blind[-9] - 0.05
    assert -0.4 < checked[-1] <= 0.0
    assert abs(checked[-1] - checked[-9]) < 0.05  # not winding up


def test_the_reasons_a_source_that_does_not_say_leaves() -> None:
    check = ActuatorCheck(SafetyConfig())
    assert check.reason(-0.5, 0.0, 0).startswith("no current: ")
    assert check.reason(-0.5, 0.5, 0).startswith("reversed: ")
    assert check.reason(-1.0, -0.1, 0).startswith("wrong range: measured -0.100 A for a "
                                                  "command of -1.000 A, 1e-1 of it")
    assert check.reason(-0.5, -0.3, 0).startswith("wrong range: measured -0.300 A for a command "
                                                  "of -0.500 A: the source delivers less")
    assert check.reason(0.0, -0.3, 0).startswith("current without command: ")
    assert check.reason(-0.5, -0.7, 0).startswith("mismatch: ")


def test_the_time_window_restarts_when_the_current_follows_again() -> None:
    check = ActuatorCheck(SafetyConfig(actuator_time_s=0.5))
    s = SampleView()
    s.current_A = s.current_prev_A = -0.5
    for k, meas in enumerate([0.0, 0.0, 0.0, -0.5, 0.0, 0.0, 0.0, 0.0, 0.0]):
        s.t_s, s.current_meas_A = k * PERIOD, meas
        result = check.test(s)
        assert (result is not None) == (k == 8), (k, result)  # 4 + 0.5 s after the restart


def test_the_reset_of_a_fault_rearms_the_check() -> None:
    h = harness([Injection(FaultKind.OUTPUT_OFF, at_read=20, reads=10)])
    h.start(ConstantProgram(reference_value=30.0, duration_s=60.0))
    _run(h, 30)
    assert h.cycle.fault is not None and h.cycle.fault.code == sf.ACTUATOR_MISMATCH
    h.cycle.submit(Request("reset"))
    _run(h, 2)
    h.start(ConstantProgram(reference_value=30.0, duration_s=60.0))
    _run(h, 40)
    assert h.cycle.state == RUNNING and h.records[-1]["current_meas_A"] < -0.05


def test_the_config_keys_are_bounded() -> None:
    with pytest.raises(ConfigError, match="safety.actuator_check: expected one of"):
        build(SafetyConfig, {"actuator_check": "maybe"}, "rig.yaml", "safety")
    with pytest.raises(ConfigError, match="safety.actuator_tolerance_A: expected a number > 0"):
        build(SafetyConfig, {"actuator_tolerance_A": 0}, "rig.yaml", "safety")
