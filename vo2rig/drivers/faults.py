"""A driver wrapper that injects faults on a schedule, for tests and drills.

Wraps any Driver. Each `Injection` names a fault kind, the read number at
which it starts and how many reads it lasts:

    drop        the read times out (DriverError)
    delay       the read blocks for `delay_s` first (on the wrapper's clock)
    nan         the film voltage is NaN
    open        the film reads as an open circuit (divider at its excitation)
    short       the film reads as a short (0 V)
    stuck       every channel repeats the last good sample bit for bit
    error       the read raises DriverError("injected driver error")
    disconnect  every read and write from then on raises DriverError
    hot         the RTD reads as `value` ohms (e.g. an over-temperature)
    watchdog    the board's watchdog flag is set in the sample
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from vo2rig.drivers.base import FLAG_WATCHDOG_TRIPPED, Driver, DriverError, Health, RawSample

KINDS = ("drop", "delay", "nan", "open", "short", "stuck", "error", "disconnect", "hot",
         "watchdog")


@dataclass(frozen=True)
class Injection:
    kind: str
    at_read: int  # 0-based index of the first affected read
    reads: int = 1
    delay_s: float = 0.0
    value: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown fault kind {self.kind!r}; expected one of {KINDS}")

    def active(self, n: int) -> bool:
        return self.at_read <= n < self.at_read + self.reads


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
            i.kind == "disconnect" and n >= i.at_read)]
        kinds = {i.kind for i in active}
        if "disconnect" in kinds:
            self.disconnected = True
        if self.disconnected:
            raise DriverError("injected disconnect: port gone")
        for inj in active:
            if inj.kind == "delay":
                self.sleep(inj.delay_s)
        if "drop" in kinds:
            raise DriverError("injected timeout: no reply")
        if "error" in kinds:
            raise DriverError("injected driver error")
        sample = self.inner.read()
        out = self._out
        if "stuck" in kinds:
            self._copy(self._last_good, out)
            return out
        self._copy(sample, out)
        self._copy(sample, self._last_good)
        for inj in active:
            if inj.kind == "nan":
                out.film_V = float("nan")
            elif inj.kind == "open":
                out.film_V = self.excitation_V
            elif inj.kind == "short":
                out.film_V = 0.0
            elif inj.kind == "hot":
                out.rtd_ohm = inj.value
            elif inj.kind == "watchdog":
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
