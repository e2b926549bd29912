"""Shared helpers of the bridge tests: paths, the emulator bench, a raw serial client,
the receive path and a strategy for valid messages."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import serial
from hypothesis import strategies as st

from vo2rig.bridge import protocol as p
from vo2rig.bridge.config import SerialDriverConfig
from vo2rig.bridge.emulator import PtyEmulator
from vo2rig.bridge.serial_driver import SerialDriver

from _bridge_fakes import FakeRig

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
VECTORS = REPO / "firmware_bridge" / "vectors" / "frames.json"
SHARED: dict[str, Any] = json.loads(VECTORS.read_text())


def shared_cases(*keys: str) -> list[Any]:
    """The shared vectors under `keys` as pytest parameters, each named by its `name`.

    An empty list is an error, not zero passing tests (and pyproject sets
    empty_parameter_set_mark = fail_at_collect for any parametrize that ends up empty).
    """
    cases: Any = SHARED
    for key in keys:
        cases = cases[key]
    assert isinstance(cases, list) and cases, f"no shared vectors under {'.'.join(keys)}"
    return [pytest.param(c, id=str(c.get("name", i))) for i, c in enumerate(cases)]


class Bench:
    """An emulated board on a pty, its fake rig, and helpers to talk to it."""

    def __init__(self, tmp: Path) -> None:
        self.rig = FakeRig()
        self.link = tmp / "ttyVO2"
        # Tests tick far faster than 8 Hz and want every sample fresh.
        self.emu = PtyEmulator(self.rig, self.link, seed=1, scan_reuse_s=0.0)
        self.emu.start_thread()
        self.drivers: list[SerialDriver] = []

    def config(self, **kw: Any) -> SerialDriverConfig:
        return replace(SerialDriverConfig(port=str(self.link)), **kw)

    def driver(self, **kw: Any) -> SerialDriver:
        drv = SerialDriver(self.config(**kw))
        self.drivers.append(drv)
        return drv

    def wait_for(self, cond: Callable[[], bool], timeout_s: float = 3.0) -> float:
        """Poll `cond` until true; returns the monotonic time it became true."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if cond():
                return time.monotonic()
            time.sleep(0.002)
        raise AssertionError(f"condition not met within {timeout_s} s")

    def close(self) -> None:
        for drv in self.drivers:
            drv.close()
        self.emu.close()


class RawClient:
    """A bare pyserial client speaking frames by hand, as a terminal user would."""

    def __init__(self, port: str) -> None:
        self.port = serial.serial_for_url(port, timeout=0.5)
        self.deframer = p.Deframer()
        self.seq = 0

    def send(self, type_: str, values: list[Any] | tuple[Any, ...] = ()) -> int:
        self.seq = (self.seq + 1) & 0xFF
        self.port.write(p.encode(type_, self.seq, values))
        return self.seq

    def lines(self, timeout_s: float = 0.5, count: int = 1) -> list[bytes]:
        out: list[bytes] = []
        end = time.monotonic() + timeout_s
        while len(out) < count and time.monotonic() < end:
            out += self.deframer.feed(self.port.read(self.port.in_waiting or 1))
        return out

    def ask(self, type_: str, values: list[Any] | tuple[Any, ...] = ()) -> tuple[p.Frame, tuple]:
        seq = self.send(type_, values)
        lines = self.lines()
        assert lines, f"no reply to {type_}"
        frame = p.decode_line(lines[0])
        assert frame.seq == seq
        return frame, p.parse_payload(frame, p.BOARD_TYPES)

    def close(self) -> None:
        self.port.close()


def receive(data: bytes, accept: str) -> tuple[list[p.Frame], list[str]]:
    """The whole receive path: deframe, frame layer, message layer. (accepted, error kinds)"""
    accepted, errors = [], []
    for line in p.Deframer().feed(data):
        try:
            frame = p.decode_line(line)
            p.parse_payload(frame, accept)
        except p.FrameError as exc:
            errors.append(exc.kind)
        else:
            accepted.append(frame)
    return accepted, errors


def accept_for(direction: str) -> str:
    return p.HOST_TYPES if direction == "to_board" else p.BOARD_TYPES


def _value(f: p.Field) -> st.SearchStrategy[Any]:
    if f.kind == "u":
        return st.integers(0, 10**f.width - 1)
    if f.kind == "s":
        return st.integers(-(10**f.width) + 1, 10**f.width - 1)
    if f.kind == "x":
        return st.integers(0, 16**f.width - 1)
    return st.text("0123456789abcXYZ.-_", max_size=f.width).filter(lambda t: not t.endswith("_"))


def frames() -> st.SearchStrategy[tuple[str, int, tuple[Any, ...]]]:
    """Any valid message: a type, a sequence number and field values."""
    return st.sampled_from(sorted(p.LAYOUTS)).flatmap(
        lambda t: st.tuples(st.just(t), st.integers(0, 255),
                            st.tuples(*(_value(f) for f in p.LAYOUTS[t].fields))))
