"""Over VISA, the current that really flows: the loop against the emulated instruments.

The control cycle on the wall clock drives the visa driver (pyvisa-py sockets) into the LAN
emulator; the current source's replies go through the reply-rewriting proxy. What the source
drives is the emulator's (`InstrumentDevice.driven_A`), not what the driver believes.

- after an abort, a start drives current again (the source's output, switched off by the
  abort, goes on again with the run's first current); so after a fault and its reset;
- an output switched off behind the driver's back trips `actuator_mismatch` (output off);
- a read-back of NaN, INF or SCPI's 9.91E37 trips `actuator_mismatch` within 0.5 s.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

from vo2rig.clock import WallClock
from vo2rig.experiments.bench import NoEstimator
from vo2rig.instruments.driver import VisaDriver
from vo2rig.instruments.emulator import socket_port
from vo2rig.loop import safety as sf
from vo2rig.loop.config import SafetyConfig, SchedulerConfig
from vo2rig.loop.cycle import FAULTED, IDLE, RUNNING, ActiveRun, ControlCycle, Request
from vo2rig.loop.runner import LoopRunner
from vo2rig.loop.safety import OutputLimiter, Safety
from vo2rig.loop.scheduler import Scheduler
from vo2rig.sensing.config import ChannelsConfig

from _instruments_emulator import lan_emulator
from _reply_proxy import ReplyProxy

pytest.importorskip("pyvisa_py", reason="the visa extra (pip install 'vo2rig[visa]')")
pytestmark = [pytest.mark.wallclock]

PERIOD = 0.125
CURRENT = -0.2  # A, heating


@dataclass
class Hold:
    """Open loop: the program is this current."""

    reference_value: float = CURRENT
    duration_s: float = 600.0
    mode: str = "current"

    def reference(self, t_s: float) -> float:
        return self.reference_value

    def disturbance(self, t_s: float) -> float:
        return 0.0


@dataclass
class Bench:
    emu: Any
    proxy: ReplyProxy
    driver: VisaDriver
    cycle: ControlCycle
    runner: LoopRunner
    rows: list[dict[str, Any]] = field(default_factory=list)
    driven: list[float] = field(default_factory=list)  # the emulator's source, after each tick
    at: dict[int, Callable[[], None]] = field(default_factory=dict)  # tick -> action

    @property
    def source(self) -> Any:
        return next(s.parser.device for s in self.emu.served if s.name == "current_source")

    def start(self, name: str = "hold") -> None:
        self.cycle.submit(Request("start", ActiveRun(
            Hold(), record=lambda r: self.rows.append(
                {k: getattr(r, k) for k in r.__slots__} | {"run": name}), name=name)))

    def submit(self, kind: str) -> None:
        self.cycle.submit(Request(kind))

    def run(self, until: Callable[[ControlCycle], bool], max_ticks: int) -> None:
        self.runner.run(until=until, max_ticks=max_ticks)


@contextlib.contextmanager
def bench() -> Iterator[Bench]:
    """The emulated instruments, the proxy before the current source, the loop on them."""
    with lan_emulator() as (emu, opts):
        proxy = ReplyProxy(socket_port(opts.current_source.resource)).start()
        opts = dataclasses.replace(opts, current_source=dataclasses.replace(
            opts.current_source, resource=proxy.resource))
        clock = WallClock()
        channels = ChannelsConfig()
        driver = VisaDriver(options=opts, channels=channels, clock=clock)
        cfg = SafetyConfig()
        cycle = ControlCycle(driver, channels, NoEstimator(), Safety(cfg, self_sensing=False),
                             OutputLimiter(cfg, PERIOD))
        runner = LoopRunner(cycle, Scheduler(clock, PERIOD, SchedulerConfig(freeze_gc=False)))
        b = Bench(emu, proxy, driver, cycle, runner)

        def after_tick(rec: Any) -> None:
            b.driven.append(b.source.driven_A())
            action = b.at.pop(rec.k, None)
            if action is not None:
                action()

        cycle.listeners.append(after_tick)
        driver.open()
        try:
            yield b
        finally:
            driver.close()
            proxy.close()


def _run_rows(b: Bench, name: str) -> list[dict[str, Any]]:
    return [r for r in b.rows if r["run"] == name]


def test_abort_then_start_drives_current_again_and_so_does_reset_after_a_fault() -> None:
    with bench() as b:
        b.start("first")
        b.at[12] = lambda: b.submit("abort")
        b.at[16] = lambda: b.start("second")
        # the source's output switched off behind the driver (front panel, interlock)
        b.at[30] = lambda: b.emu.command("output-off current_source")
        b.run(lambda c: c.state == FAULTED, 60)
        first, second = _run_rows(b, "first"), _run_rows(b, "second")
        fault = b.cycle.fault
        k_fault = b.rows[-1]["k"]
        b.at[2] = lambda: b.submit("reset")  # (each run of the loop counts its ticks from 0)
        b.at[3] = lambda: b.start("third")
        b.run(lambda c: c.state == RUNNING and len(_run_rows(b, "third")) >= 12, 40)
        third = _run_rows(b, "third")
        driven = list(b.driven)
    assert first[-1]["current_meas_A"] == pytest.approx(CURRENT, abs=1e-6)
    assert driven[11] == pytest.approx(CURRENT, abs=1e-6)
    assert driven[13] == 0.0  # the abort (applied at the next tick): zero, the output off
    # the second run: the emulated source drives it and the driver measures it
    assert second[0]["current_cmd_A"] == pytest.approx(CURRENT)
    assert driven[17:30] == pytest.approx([CURRENT] * 13, abs=1e-6)
    assert [r["current_meas_A"] for r in second[2:14]] == pytest.approx([CURRENT] * 12,
                                                                        abs=1e-6)
    # off behind its back: actuator_mismatch, named, after actuator_time_s
    assert fault is not None and fault.code == sf.ACTUATOR_MISMATCH
    assert fault.message.startswith("output off: the source reports its output off")
    assert 30 + 4 <= k_fault <= 30 + 6 and second[-1]["current_cmd_A"] == 0.0
    # reset and a third run: the source drives again
    assert third[-1]["current_meas_A"] == pytest.approx(CURRENT, abs=1e-6)
    assert driven[-1] == pytest.approx(CURRENT, abs=1e-6)


@pytest.mark.parametrize("mode", ["nan", "inf", "9.91e37"])
def test_a_read_back_of_no_number_faults_the_run_within_half_a_second(mode: str) -> None:
    with bench() as b:
        b.start()
        b.at[8] = lambda: b.proxy.rewrite(mode)
        faulted_at: list[float] = []
        b.cycle.listeners.append(lambda rec: b.cycle.state == FAULTED and not faulted_at
                                 and faulted_at.append(time.monotonic()))
        b.run(lambda c: c.state == FAULTED, 40)
        fault = b.cycle.fault
        first_bad = b.proxy.first_rewritten_at
        driven, output = b.source.driven_A(), b.source.output
        state_after = b.cycle.state
    assert fault is not None and fault.code == sf.ACTUATOR_MISMATCH, fault
    assert "not a measurement" in fault.message
    assert first_bad is not None and faulted_at
    assert faulted_at[0] - first_bad < 0.5
    assert driven == 0.0 and not output and state_after == FAULTED
    assert b.rows[-1]["current_cmd_A"] == 0.0 and b.rows[-1]["flags"] & 4


def test_the_proxy_passes_everything_until_told() -> None:
    with bench() as b:
        b.start()
        b.run(lambda c: False, 8)
        assert b.proxy.rewritten == 0 and b.cycle.fault is None
        assert b.rows[-1]["current_meas_A"] == pytest.approx(CURRENT, abs=1e-6)
        b.proxy.rewrite("silence")
        b.run(lambda c: c.state == FAULTED, 16)
        fault = b.cycle.fault
    # silence is a timeout: ridden through max_missed_ticks times, then a driver error
    assert fault is not None and fault.code == sf.DRIVER and "no reply" in fault.message
    assert b.cycle.state in (FAULTED, IDLE)
