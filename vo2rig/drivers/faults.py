"""A driver wrapper that injects faults on a schedule, for tests and drills.

Wraps any Driver. Each injection (`FaultConfig`, the same object the rig
config's `driver.faults` entries build) names a `FaultKind`, the read number
at which it starts and how many reads it lasts; the kinds and what each does
are listed once, in `vo2rig.drivers.config.FaultKind`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from vo2rig.drivers.base import FLAG_WATCHDOG_TRIPPED, Driver, DriverError, Health, RawSample
from vo2rig.drivers.config import FaultConfig, FaultKind

Injection = FaultConfig  # a scheduled fault, from a config or built directly by a test

class FaultInjectingDriver:
    def __init__(self, inner: Driver, injections: Sequence[Injection],
                 sleep: Callable[[float], None] | None = None,
                 excitation_V: float = 2.5) -> None:
        self.inner = inner
        self.injections = tuple(injections)
        self.sleep = sleep or (lambda s: None)
        self.excitation_V = excitation_V
        self.reads = 0
        self.opens = 0
        self.disconnected = False
        self._out = RawSample()
        self._last_good = RawSample()
        self.writes: list[float] = []  # every current written, for assertions

    def open(self) -> None:
        self.opens += 1
        self.inner.open()

    def _copy(self, src: RawSample, dst: RawSample) -> None:
        dst.t_s, dst.film_V, dst.psd_V = src.t_s, src.film_V, src.psd_V
        dst.rtd_ohm, dst.current_A, dst.flags = src.rtd_ohm, src.current_A, src.flags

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
        return out

    def write(self, current_A: float) -> None:
        if self.disconnected:
            raise DriverError("injected disconnect: port gone")
        self.writes.append(current_A)
        self.inner.write(current_A)

    def safe(self) -> None:
        self.writes.append(0.0)
        self.inner.safe()

    def close(self) -> None:
        self.inner.close()

    def health(self) -> Health:
        inner = self.inner.health()
        return Health(ok=inner.ok and not self.disconnected, detail=inner.detail,
                      counters={**inner.counters, "injected_reads": self.reads})
