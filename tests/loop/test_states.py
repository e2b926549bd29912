"""Run states, requests and fault kinds as data: the tables are complete and the code obeys them."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from vo2rig.clock import VirtualClock
from vo2rig.config.schema import ConfigError, build
from vo2rig.drivers.base import DriverError
from vo2rig.drivers.config import DriverSection, FaultConfig, FaultKind, SimDriverConfig
from vo2rig.drivers.faults import FaultInjectingDriver, Injection
from vo2rig.drivers.sim import SimDriver
from vo2rig.loop.cycle import (
    FAULTED,
    IDLE,
    REQUESTS,
    RUNNING,
    STATES,
    STOPPING,
    TRANSITIONS,
    Request,
)

from _loop_helpers import RIG, ConstantProgram, harness


def test_the_tables_cover_every_state() -> None:
    assert set(TRANSITIONS) == set(STATES)
    assert all(targets <= set(STATES) for targets in TRANSITIONS.values())
    for request, by_state in REQUESTS.items():
        assert set(by_state) == set(STATES), request
    # every state can reach idle again, and a fault is reachable from every state but faulted
    assert all(IDLE in TRANSITIONS[s] for s in (RUNNING, STOPPING, FAULTED))
    assert all(FAULTED in TRANSITIONS[s] for s in (IDLE, RUNNING, STOPPING))


@pytest.mark.parametrize("request_kind", ["stop", "abort", "reset"])
def test_a_refused_request_gets_the_tables_code_and_message(request_kind: str) -> None:
    h = harness()
    refusal = REQUESTS[request_kind][IDLE]
    assert refusal is not None
    req = h.cycle.submit(Request(request_kind))
    h.runner.run(max_ticks=1)
    assert req.done.is_set() and h.cycle.state == IDLE
    assert (req.code, req.error) == (refusal[0], refusal[1].format(state=IDLE, fault=""))


def test_start_while_faulted_names_the_fault_and_stop_while_stopping_is_accepted() -> None:
    h = harness([Injection("nan", at_read=2)])
    h.runner.run(max_ticks=4)
    assert h.cycle.state == FAULTED
    req = h.cycle.submit(Request("start"))
    h.runner.run(max_ticks=1)
    assert req.code == "faulted" and req.error is not None and "NaN" in req.error
    ok = harness()
    ok.start(ConstantProgram(duration_s=60.0))
    ok.runner.run(max_ticks=40)
    first, again = ok.cycle.submit(Request("stop")), ok.cycle.submit(Request("stop"))
    ok.runner.run(max_ticks=1)
    assert first.error is None and again.error is None and ok.cycle.state == STOPPING


def test_a_change_the_table_does_not_list_is_refused() -> None:
    h = harness()
    with pytest.raises(RuntimeError, match="idle cannot change to stopping"):
        h.cycle._set_state(STOPPING, "test")
    assert h.cycle.state == IDLE


def test_fault_kinds_are_one_enumeration_from_config_to_injector() -> None:
    cfg = build(SimDriverConfig, {"faults": [{"kind": "hot", "at_read": 3, "value": 150.0}]},
                "rig.yaml", "driver")
    assert cfg.faults[0].kind is FaultKind.HOT and Injection is FaultConfig
    with pytest.raises(ConfigError, match=r"driver.faults\[0\].kind: expected one of .drop."):
        build(SimDriverConfig, {"faults": [{"kind": "melt"}]}, "rig.yaml", "driver")
    with pytest.raises(ValueError, match="unknown fault kind 'melt'"):
        Injection("melt", at_read=0)


@pytest.mark.parametrize("kind", list(FaultKind))
def test_every_fault_kind_changes_the_read_it_is_scheduled_on(kind: FaultKind) -> None:
    def reads(injections: list[FaultConfig]) -> tuple[list[object], float]:
        clock = VirtualClock()
        sim = SimDriver(SimDriverConfig(), RIG.plant, RIG.channels, clock)
        drv = FaultInjectingDriver(sim, injections, sleep=clock.advance)
        drv.open()
        drv.write(-0.5)  # the actuator's faults change the current that flows
        out: list[object] = []
        for k in range(4):
            clock.sleep_until(k * 0.125)
            try:
                s = drv.read()
                out.append((s.film_V, s.psd_V, s.rtd_ohm, s.current_meas_A, s.flags, s.t_s))
            except DriverError as exc:
                out.append(str(exc))
        return out, clock.now()

    clean, t_clean = reads([])
    value = 0.2 if kind is FaultKind.COMPLIANCE else 150.0  # A that flow; the RTD's ohms
    faulty, t_faulty = reads([Injection(kind, at_read=2, delay_s=0.05, value=value)])
    assert faulty[:2] == clean[:2]  # nothing before the scheduled read
    changed = faulty[2] != clean[2] or t_faulty > t_clean

    def nan_in(x: object) -> bool:
        return isinstance(x, tuple) and any(isinstance(v, float) and math.isnan(v) for v in x)

    assert changed or nan_in(faulty[2]), (kind, faulty[2], clean[2])


def test_rig_config_faults_reach_the_injector(tmp_path: Path) -> None:
    from vo2rig.experiments.bench import make_driver

    options = SimDriverConfig(faults=(FaultConfig("error", at_read=1),))
    rig = RIG.__class__(driver=DriverSection("sim", options=options))
    drv = make_driver(rig, VirtualClock())
    assert isinstance(drv, FaultInjectingDriver) and drv.injections == options.faults
    drv.open()
    drv.read()
    with pytest.raises(DriverError, match="injected driver error"):
        drv.read()
