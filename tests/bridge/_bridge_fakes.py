"""A small fake rig behind the Driver interface, standing in for the simulated rig.

First-order Peltier heating on the wall clock (negative current heats), a
Pt100 at the heater, a PSD and a VO2 divider that follow temperature; enough
physics that samples change with the commanded current, nothing more.
"""

from __future__ import annotations

import math
import threading
import time

from vo2rig.drivers.base import DriverError, Health, RawSample


class FakeRig:
    """Implements vo2rig.drivers.base.Driver; thread-safe (the emulator runs in a thread)."""

    def __init__(self, tau_s: float = 5.0, gain_C_per_A: float = 50.0) -> None:
        self.tau_s = tau_s
        self.gain = gain_C_per_A
        self.ambient_C = 25.0
        self.temp_C = self.ambient_C
        self.current_A = 0.0
        self.opened = False
        self.fail_reads = False
        self.writes: list[tuple[float, float]] = []  # (monotonic time, current)
        self.reads = 0
        self._t = time.monotonic()
        self._lock = threading.Lock()
        self._sample = RawSample()

    def _advance(self) -> None:
        now = time.monotonic()
        target = self.ambient_C - self.gain * self.current_A
        self.temp_C = target + (self.temp_C - target) * math.exp(-(now - self._t) / self.tau_s)
        self._t = now

    def open(self) -> None:
        with self._lock:
            self.opened = True
            self.current_A = 0.0

    def read(self) -> RawSample:
        with self._lock:
            if self.fail_reads:
                raise DriverError("fake rig: front end dead")
            self._advance()
            self.reads += 1
            s = self._sample
            s.t_s = self._t
            s.rtd_ohm = 100.0 * (1 + 3.9083e-3 * self.temp_C)
            s.psd_V = 0.111 * max(0.0, self.temp_C - 20.0)
            s.film_V = 5.0 * 1e3 / (1e3 + 1e5 * math.exp(-(self.temp_C - 20.0) / 14.0))
            s.current_A = self.current_A
            s.flags = 0
            return s

    def write(self, current_A: float) -> None:
        with self._lock:
            self._advance()
            self.current_A = current_A
            self.writes.append((time.monotonic(), current_A))

    def safe(self) -> None:
        with self._lock:
            self.current_A = 0.0

    def close(self) -> None:
        self.safe()
        self.opened = False

    def health(self) -> Health:
        return Health(ok=self.opened, detail="fake rig")


def make_fake(config_path: str | None = None) -> FakeRig:
    """Factory for `vo2rig bridge-emulator --inner _bridge_fakes:make_fake`
    (with tests/bridge on PYTHONPATH)."""
    return FakeRig()
