"""A driver wrapper that injects faults on a schedule, for tests and drills.

Wraps any Driver. Each injection (`FaultConfig`, the same object the rig
config's `driver.faults` entries build) names a `FaultKind`, the read number
at which it starts and how many reads it lasts; the kinds and what each does
are listed once, in `vo2rig.drivers.config.FaultKind`.

The actuator's faults (`output-off`, `compliance`, `peltier-open`) act on what the
inner driver is told to drive: while one is active (from a read until the next) the
inner driver gets the current the Peltier really gets, so its physics and its
measured current follow that, and the sample carries the flag the source would
report.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from vo2rig.drivers.base import (
    FLAG_COMPLIANCE,
    FLAG_OUTPUT_OFF,
    FLAG_WATCHDOG_TRIPPED,
    Driver,
    DriverError,
    Health,
    RawSample,
)
from vo2rig.drivers.config import FaultConfig, FaultKind

Injection = FaultConfig  # a scheduled fault, from a config or built directly by a test

_ACTUATOR = (FaultKind.OUTPUT_OFF, FaultKind.PELTIER_OPEN, FaultKind.COMPLIANCE)

class FaultInjectingDriver:
    def __init__(self, inner: Driver, injections: Sequence[Injection],
                 sleep: Callable[[float], None] | None = None,
                 excitation_V: float = 2.5, record_writes: bool = True) -> None:
        self.inner = inner
        self.injections = tuple(injections)
        self.sleep = sleep or (lambda s: None)
        self.excitation_V = excitation_V
        self.reads = 0
        self.opens = 0
        self.disconnected = False
        self._out = RawSample()
        self._last_good = RawSample()
        # every current written, for assertions (off in a long-running emulator)
        self.writes: list[float] = []
        self._record_writes = record_writes
        self.commanded_A = 0.0  # the last current written (what the loop asked for)
        self._actuator: Injection | None = None  # the actuator fault of the last read

    def open(self) -> None:
        self.opens += 1
        self.inner.open()

    def inject(self, kind: FaultKind | str, reads: int = 10**9, value: float = 0.0) -> Injection:
        """Start a fault at the next read (a test's or a drill's, beside the schedule)."""
        injection = Injection(kind=str(kind), at_read=self.reads, reads=reads, value=value)
        self.injections = (*self.injections, injection)
        return injection

    def clear(self) -> None:
        """End every injected fault from the next read on (the schedule's included)."""
        self.injections = ()

    def _copy(self, src: RawSample, dst: RawSample) -> None:
        dst.t_s, dst.film_V, dst.psd_V = src.t_s, src.film_V, src.psd_V
        dst.rtd_ohm, dst.current_meas_A, dst.flags = src.rtd_ohm, src.current_meas_A, src.flags

    def read(self) -> RawSample:
        n = self.reads
        self.reads += 1
        active = [i for i in self.injections if i.active(n) or (
            i.kind == FaultKind.DISCONNECT and n >= i.at_read)]
        kinds = {i.kind for i in active}
        if FaultKind.DISCONNECT in kinds:
            self.disconnected = True
        if self.disconnected:
            raise DriverError("injected disconnect: port gone")
        for inj in active:
            if inj.kind == FaultKind.DELAY:
                self.sleep(inj.delay_s)
        if FaultKind.DROP in kinds:
            raise DriverError("injected timeout: no reply")
        if FaultKind.ERROR in kinds:
            raise DriverError("injected driver error")
        actuator = next((i for i in active if i.kind in _ACTUATOR), None)
        if actuator is not self._actuator:  # the Peltier's current changes now
            self._actuator = actuator
            self.inner.write(self._driven(self.commanded_A))
        sample = self.inner.read()
        out = self._out
        if FaultKind.STUCK in kinds:
            self._copy(self._last_good, out)
            return out
        film_V = self._last_good.film_V
        self._copy(sample, out)
        self._copy(sample, self._last_good)
        for inj in active:
            if inj.kind == FaultKind.STUCK_FILM:
                out.film_V = self._last_good.film_V = film_V
            if inj.kind == FaultKind.NAN:
                out.film_V = float("nan")
            elif inj.kind == FaultKind.OPEN:
                out.film_V = self.excitation_V
            elif inj.kind == FaultKind.SHORT:
                out.film_V = 0.0
            elif inj.kind == FaultKind.HOT:
                out.rtd_ohm = inj.value
            elif inj.kind == FaultKind.WATCHDOG:
                out.flags |= FLAG_WATCHDOG_TRIPPED
            elif inj.kind == FaultKind.OUTPUT_OFF:
                out.flags |= FLAG_OUTPUT_OFF
            elif inj.kind in (FaultKind.COMPLIANCE, FaultKind.PELTIER_OPEN):
                out.flags |= FLAG_COMPLIANCE if abs(self.commanded_A) > abs(
                    self._driven(self.commanded_A)) else 0
        return out

    def _driven(self, current_A: float) -> float:
        """The current the Peltier gets for a command, under the active actuator fault."""
        a = self._actuator
        if a is None or not math.isfinite(current_A):
            return current_A
        if a.kind == FaultKind.COMPLIANCE:
            most = abs(a.value)
            return max(-most, min(most, current_A))
        return 0.0  # output off, or an open Peltier

    def write(self, current_A: float) -> None:
        if self.disconnected:
            raise DriverError("injected disconnect: port gone")
        if self._record_writes:
            self.writes.append(current_A)
        self.inner.write(self._driven(current_A))
        self.commanded_A = current_A

    def safe(self) -> None:
        if self._record_writes:
            self.writes.append(0.0)
        self.commanded_A = 0.0
        self.inner.safe()

    def close(self) -> None:
        self.inner.close()

    def health(self) -> Health:
        inner = self.inner.health()
        return Health(ok=inner.ok and not self.disconnected, detail=inner.detail,
                      counters={**inner.counters, "injected_reads": self.reads})
