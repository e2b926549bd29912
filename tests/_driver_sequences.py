"""The property every driver keeps under the loop: the current that flows is the one in force.

A plan is a sequence of operator actions (start a run at a current, stop, abort, reset, a
fault) each followed by some ticks. `run_plan` drives the control cycle through it in one
run of the loop (the scheduler on a virtual clock, the driver on whatever it talks to: the
simulated rig, a fake, an emulator over a pty or sockets) and checks every tick:

- the measured current is the command in force when the sample was taken (the one written
  the tick before), within `tol_A`: after every start it follows the command;
- after an abort, a fault or a reset it is zero by the next tick's sample, and a stop ramps
  it to zero the same way (the run's last command is zero);
- no fault but the plan's own: in particular no `actuator_mismatch`.

`plans()` is the Hypothesis strategy of plans; tests run `check(make_driver, ...)` under
`@given(plans())` for each driver against its emulator or fake.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from hypothesis import strategies as st

from vo2rig.clock import VirtualClock
from vo2rig.drivers.base import Driver
from vo2rig.experiments.bench import NoEstimator
from vo2rig.loop import safety as sf
from vo2rig.loop.config import SafetyConfig, SchedulerConfig
from vo2rig.loop.cycle import FAULTED, ActiveRun, ControlCycle, Request
from vo2rig.loop.runner import LoopRunner
from vo2rig.loop.safety import Fault, OutputLimiter, Safety
from vo2rig.loop.scheduler import Scheduler
from vo2rig.sensing.config import ChannelsConfig

PERIOD = 0.125
ACTIONS = ("start", "stop", "abort", "reset", "fault")
DRILL = "drill"  # the message of the plan's own faults

Plan = Sequence[tuple[str, int, float]]  # (action, ticks after it, the start's current A)

# The reproduction and every way back to a run, as an explicit example of each test:
# a run after an abort, after a stop, after a fault and its reset
AGAIN: Plan = [("start", 3, -0.2), ("abort", 2, 0.0), ("start", 3, -0.2), ("stop", 4, 0.0),
               ("start", 2, 0.15), ("fault", 2, 0.0), ("reset", 2, 0.0), ("start", 3, -0.1)]


def plans(max_actions: int = 8, max_ticks: int = 5, max_A: float = 0.3) -> Any:
    return st.lists(st.tuples(st.sampled_from(ACTIONS), st.integers(1, max_ticks),
                              st.floats(-max_A, max_A, allow_nan=False).map(
                                  lambda a: round(a, 3))),
                    min_size=1, max_size=max_actions)


@dataclass
class Hold:
    """Open loop: the program is this current."""

    reference_value: float
    duration_s: float = 3600.0
    mode: str = "current"

    def reference(self, t_s: float) -> float:
        return self.reference_value

    def disturbance(self, t_s: float) -> float:
        return 0.0


Ticks = list[tuple[int, str, float, float]]  # (k, state, commanded A, measured A)


def run_plan(driver: Driver, plan: Plan, channels: ChannelsConfig | None = None,
             at_tick: dict[int, Callable[[], object]] | None = None
             ) -> tuple[Ticks, list[tuple[int, Request]], set[int], ControlCycle]:
    """Run `plan` on an opened `driver`; the ticks (k, state, commanded, measured), the
    requests with the tick they were submitted after, and the ticks a drill fault followed.
    `at_tick` runs more after the ticks it names (a fault of the rig, say)."""
    clock = VirtualClock()
    cfg = SafetyConfig(stuck_s=3600.0)  # a fake's constant samples are not a frozen ADC here
    cycle = ControlCycle(driver, channels or ChannelsConfig(), NoEstimator(),
                         Safety(cfg, self_sensing=False), OutputLimiter(cfg, PERIOD))
    runner = LoopRunner(cycle, Scheduler(clock, PERIOD, SchedulerConfig(freeze_gc=False)))
    at: dict[int, tuple[str, float]] = {}
    k = 1  # one idle tick first
    for action, ticks, level in plan:
        at[k] = (action, level)
        k += ticks
    total = max(k, *(at_tick or {0: None})) + 2
    ticks: Ticks = []
    requests: list[tuple[int, Request]] = []
    faulted_after: set[int] = set()

    def after_tick(rec: Any) -> None:
        ticks.append((rec.k, rec.state, rec.current_cmd_A, rec.current_meas_A))
        extra = (at_tick or {}).get(rec.k)
        if extra is not None:
            extra()
        step = at.pop(rec.k, None)
        if step is None:
            return
        action, level = step
        if action == "fault":  # a fault found on this tick, whatever its check
            cycle.trip(Fault(sf.EXCEPTION, DRILL))
            faulted_after.add(rec.k)
        elif action == "start":
            requests.append((rec.k, cycle.submit(Request("start", ActiveRun(
                Hold(level), name=f"hold {level:g} A")))))
        else:
            requests.append((rec.k, cycle.submit(Request(action))))

    cycle.listeners.append(after_tick)
    runner.run(max_ticks=total)
    return ticks, requests, faulted_after, cycle


def check(make_driver: Callable[[], Driver], plan: Plan, tol_A: float,
          channels: ChannelsConfig | None = None) -> None:
    """`run_plan` on a new driver, and the property of the module docstring; AssertionError
    naming the tick and what it saw."""
    driver = make_driver()
    driver.open()
    try:
        ticks, requests, faulted_after, cycle = run_plan(driver, plan, channels)
    finally:
        driver.close()
    zeroed = {k + 1 for k in faulted_after}  # safe() right after the tick: zero at the next
    for k, req in requests:
        assert req.done.is_set(), (k, req.kind)
        if req.error is None and req.kind in ("abort", "reset"):
            zeroed.add(k + 1)  # applied at the next tick's start, before its read
    fault = cycle.fault
    assert fault is None or fault.message == DRILL, f"{fault} in {plan}"
    for (k0, state0, cmd0, _), (k, _, _, meas) in zip(ticks, ticks[1:], strict=False):
        assert k == k0 + 1, (k0, k)
        expected = 0.0 if (k in zeroed or state0 == FAULTED) else cmd0
        assert abs(meas - expected) <= tol_A, (
            f"tick {k}: measured {meas!r} A, expected {expected!r} A (the command in force; "
            f"state before {state0}) in {plan}: {ticks}")
