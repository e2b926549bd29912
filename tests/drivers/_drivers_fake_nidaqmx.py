"""A fake of NI's `nidaqmx` package at its API boundary, for the nidaqmx driver's tests.

`install(monkeypatch)` puts modules `nidaqmx`, `nidaqmx.constants` and `nidaqmx.errors`
into sys.modules and returns the `FakeDaq` that records every task's configuration
(the calls and their keyword arguments), every output written, and replays the analog
input samples queued in `FakeDaq.samples` (film V, PSD V, RTD value). `fail` names
calls that raise DaqError.

A fourth analog input (the driver's `current_channel`) reads the current source's monitor:
the source drives the analog output's volts / `source_V_per_A` while its enable line (if
any) is high, none while `output_off` (a source disabled behind the driver's back) and at
most `compliance_A` (a source at its voltage limit), and its monitor gives
`monitor_V_per_A` volts per ampere.
"""

from __future__ import annotations

import enum
import sys
import types
from collections import deque
from typing import Any

import pytest


class DaqError(Exception):
    def __init__(self, message: str, error_code: int = -200000) -> None:
        super().__init__(message)
        self.error_code = error_code


def _enum(name: str, *members: str) -> type[enum.Enum]:
    return enum.Enum(name, {m: i for i, m in enumerate(members)})  # type: ignore[return-value]


TerminalConfiguration = _enum("TerminalConfiguration", "DEFAULT", "RSE", "NRSE", "DIFF",
                              "PSEUDO_DIFF")
AcquisitionType = _enum("AcquisitionType", "FINITE", "CONTINUOUS", "HW_TIMED_SINGLE_POINT")
LineGrouping = _enum("LineGrouping", "CHAN_PER_LINE", "CHAN_FOR_ALL_LINES")
TemperatureUnits = _enum("TemperatureUnits", "DEG_C", "DEG_F", "K")
RTDType = _enum("RTDType", "PT_3750", "PT_3851", "PT_3911", "PT_3916", "PT_3920", "PT_3928",
                "CUSTOM")
ResistanceConfiguration = _enum("ResistanceConfiguration", "TWO_WIRE", "THREE_WIRE",
                                "FOUR_WIRE")
ExcitationSource = _enum("ExcitationSource", "INTERNAL", "EXTERNAL", "NONE")


class FakeDaq:
    def __init__(self) -> None:
        self.tasks: list[FakeTask] = []
        self.samples: deque[tuple[float, float, float]] = deque()
        self.last = (1.25, 0.0, 25.0)  # replayed when the queue is empty
        self.fail: set[str] = set()  # e.g. {"ai.read", "ao.write", "start", "add_ai_rtd_chan"}
        self.late = False
        # the current source behind the analog output (config/rig-nidaqmx.yaml's)
        self.source_V_per_A = 5.0
        self.monitor_V_per_A = 1.0
        self.output_off = False
        self.compliance_A: float | None = None

    def _latest(self, name: str) -> FakeTask | None:
        return next((t for t in reversed(self.tasks) if t.name == name), None)

    def source_current_A(self) -> float:
        """What the current source drives now (see the module docstring)."""
        ao, do = self._latest("vo2rig-ao"), self._latest("vo2rig-do")
        if self.output_off or ao is None or not ao.written or (
                do is not None and not (do.written and do.written[-1])):
            return 0.0
        current = float(ao.written[-1]) / self.source_V_per_A
        if self.compliance_A is not None:
            current = max(-self.compliance_A, min(self.compliance_A, current))
        return current

    def monitor_V(self) -> float:
        return self.source_current_A() * self.monitor_V_per_A

    def task(self, name: str) -> FakeTask:
        return next(t for t in reversed(self.tasks) if t.name == name)  # the latest

    @property
    def ao_volts(self) -> list[float]:
        return self.task("vo2rig-ao").written

    def check(self, what: str) -> None:
        if what in self.fail:
            raise DaqError(f"fake DAQmx error in {what}")

    def next_sample(self) -> tuple[float, float, float]:
        if self.samples:
            self.last = self.samples.popleft()
        return self.last


class _Channels:
    def __init__(self, task: FakeTask, kind: str) -> None:
        self.task = task
        self.kind = kind
        self.props: dict[str, types.SimpleNamespace] = {}

    def _add(self, call: str, physical: str, **kw: Any) -> None:
        self.task.daq.check(call)
        self.task.calls.append((call, physical, kw))
        name = kw.get("name_to_assign_to_channel") or physical
        self.props[name] = types.SimpleNamespace()

    def add_ai_voltage_chan(self, physical: str, **kw: Any) -> None:
        self._add("add_ai_voltage_chan", physical, **kw)

    def add_ai_rtd_chan(self, physical: str, **kw: Any) -> None:
        self._add("add_ai_rtd_chan", physical, **kw)

    def add_ao_voltage_chan(self, physical: str, **kw: Any) -> None:
        self._add("add_ao_voltage_chan", physical, **kw)

    def add_do_chan(self, physical: str, **kw: Any) -> None:
        self._add("add_do_chan", physical, **kw)

    def __getitem__(self, name: str) -> types.SimpleNamespace:
        return self.props[name]


class _Timing:
    def __init__(self, task: FakeTask) -> None:
        self.task = task

    def cfg_samp_clk_timing(self, rate: float, **kw: Any) -> None:
        self.task.daq.check("cfg_samp_clk_timing")
        self.task.calls.append(("cfg_samp_clk_timing", "", {"rate": rate, **kw}))


class FakeTask:
    def __init__(self, daq: FakeDaq, new_task_name: str = "") -> None:
        self.daq = daq
        self.name = new_task_name
        self.calls: list[tuple[str, str, dict[str, Any]]] = []
        self.written: list[Any] = []
        self.closed = False
        self.started = False
        self.ai_channels = _Channels(self, "ai")
        self.ao_channels = _Channels(self, "ao")
        self.do_channels = _Channels(self, "do")
        self.timing = _Timing(self)
        daq.tasks.append(self)

    @property
    def kind(self) -> str:
        return self.name.rsplit("-", 1)[-1]

    def start(self) -> None:
        self.daq.check("start")
        self.started = True

    def write(self, data: Any, **kw: Any) -> None:
        if self.closed:
            raise DaqError("task closed")
        self.daq.check(f"{self.kind}.write")
        self.written.append(data)

    def wait_for_next_sample_clock(self, timeout: float = 10.0) -> bool:
        return self.daq.late

    def read(self, number_of_samples_per_channel: int | None = None,
             timeout: float = 10.0) -> Any:
        if self.closed:
            raise DaqError("task closed")
        self.daq.check(f"{self.kind}.read")
        n = len(self.ai_channels.props)  # film, PSD, RTD and (with a current channel) the monitor
        if number_of_samples_per_channel is None:
            return [*self.daq.next_sample(), self.daq.monitor_V()][:n]
        rows = [(*self.daq.next_sample(), self.daq.monitor_V())
                for _ in range(number_of_samples_per_channel)]
        return [[r[i] for r in rows] for i in range(n)]

    def close(self) -> None:
        self.closed = True

    def configuration(self) -> list[tuple[str, str, dict[str, Any]]]:
        """The calls with enums as their names (for comparing to a written-out table)."""
        return [(c, p, {k: (v.name if isinstance(v, enum.Enum) else v) for k, v in kw.items()})
                for c, p, kw in self.calls]


def install(monkeypatch: pytest.MonkeyPatch) -> FakeDaq:
    daq = FakeDaq()
    root = types.ModuleType("nidaqmx")
    constants = types.ModuleType("nidaqmx.constants")
    errors = types.ModuleType("nidaqmx.errors")
    for e in (TerminalConfiguration, AcquisitionType, LineGrouping, TemperatureUnits, RTDType,
              ResistanceConfiguration, ExcitationSource):
        setattr(constants, e.__name__, e)
    errors.DaqError = DaqError  # type: ignore[attr-defined]
    root.Task = lambda new_task_name="": FakeTask(daq, new_task_name)  # type: ignore[attr-defined]
    root.constants = constants  # type: ignore[attr-defined]
    root.errors = errors  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "nidaqmx", root)
    monkeypatch.setitem(sys.modules, "nidaqmx.constants", constants)
    monkeypatch.setitem(sys.modules, "nidaqmx.errors", errors)
    return daq
