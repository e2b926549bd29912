"""The serial driver against the emulated board over a pty (and a socket, and loop://)."""

from __future__ import annotations

import contextlib
import dataclasses
import socket
import statistics
import threading
import time
from typing import Any

import pytest
import serial

from vo2rig.bridge import core
from vo2rig.bridge import protocol as p
from vo2rig.bridge.config import SerialDriverConfig
from vo2rig.bridge.emulator import EMULATOR_IDENTITY, DriverBoardIO, PtyEmulator
from vo2rig.bridge.serial_driver import FLAG_STALE, SerialDriver
from vo2rig.config.schema import ConfigError, build
from vo2rig.drivers.base import FLAG_CURRENT_LIMITED, FLAG_WATCHDOG_TRIPPED, Driver, DriverError

from _bridge_fakes import FakeRig
from _bridge_helpers import Bench


def tick(drv: SerialDriver, current_A: float) -> Any:
    sample = drv.read()
    drv.write(current_A)
    return sample


def test_it_is_a_driver() -> None:
    assert isinstance(SerialDriver(SerialDriverConfig(port="loop://")), Driver)


def test_open_identifies_configures_and_leaves_zero_current(bench: Bench) -> None:
    drv = bench.driver(current_limit_A=0.8, psd_range_V=5.0)
    drv.open()
    h = drv.health()
    assert h.ok and "vo2rig-emu firmware 1.1.0 protocol 1.1" in h.detail
    assert drv.identity == (1, 1, "1.1.0", "vo2rig-emu", EMULATOR_IDENTITY.uid)
    assert drv.applied == {"watchdog_s": 0.5, "film_range_V": 2.5, "psd_range_V": 5.12,
                           "rtd_range_ohm": 202.5, "current_limit_A": 0.8}
    assert bench.emu.core.state == core.ST_IDLE and bench.rig.current_A == 0.0
    assert h.counters["frames_ok"] == 3 and h.counters["frames_bad"] == 0  # I, C, first Q


def test_ticks_are_one_request_reply_each_way(bench: Bench) -> None:
    drv = bench.driver()
    drv.open()
    for k in range(40):
        sample = tick(drv, -0.25 - 0.01 * k)
        assert sample.flags == 0
        assert bench.rig.current_A == pytest.approx(-0.25 - 0.01 * k, abs=250e-6)
    assert 100.0 < sample.rtd_ohm < 140.0 and 0.0 <= sample.film_V <= 2.5
    assert sample.current_A == pytest.approx(-0.25 - 0.01 * 38, abs=100e-6)
    c = drv.health().counters
    assert c["frames_ok"] == 3 + 2 * 40 and c["frames_bad"] == 0 and c["timeouts"] == 0
    assert bench.emu.core.rx_ok == 3 + 2 * 40
    drv.write(-2.0)  # beyond the configured 1 A: clamped by the board, flagged
    assert drv.read().flags & FLAG_CURRENT_LIMITED and bench.rig.current_A == -1.0


def test_corrupted_and_dropped_replies_are_counted_and_ridden_through(bench: Bench) -> None:
    drv = bench.driver()
    drv.open()
    for _ in range(3):
        tick(drv, -0.3)
    bench.emu.command("corrupt 2")  # the read's reply and its retry
    stale = tick(drv, -0.3)
    assert stale.flags & FLAG_STALE
    bench.emu.command("drop 3")  # one read, one write, one read
    stale = tick(drv, -0.31)
    assert stale.flags & FLAG_STALE
    stale = tick(drv, -0.32)
    assert stale.flags & FLAG_STALE
    bench.emu.command("corrupt 1")  # recovered by the retry: no miss at all
    fresh = tick(drv, -0.33)
    assert not fresh.flags & FLAG_STALE
    for _ in range(3):
        fresh = tick(drv, -0.34)
    assert fresh.flags == 0 and bench.rig.current_A == -0.34
    c = drv.health().counters
    assert c["frames_bad"] == 3 and c["crc_errors"] + c["syntax_errors"] + c["length_errors"] == 3
    assert c["retries"] == 2 and c["timeouts"] == 4
    assert (c["missed_reads"], c["missed_writes"], c["stale_samples"]) == (3, 1, 3)
    assert drv.health().ok


def test_a_late_reply_is_rejected_by_its_sequence_number(bench: Bench) -> None:
    drv = bench.driver(reply_timeout_s=0.04)
    drv.open()
    tick(drv, -0.2)
    bench.emu.command("delay 60")  # longer than the reply timeout
    assert drv.read().flags & FLAG_STALE
    time.sleep(0.03)  # the late reply arrives while nothing is outstanding
    drv.write(-0.2)
    sample = drv.read()
    assert not sample.flags & FLAG_STALE
    c = drv.health().counters
    assert c["seq_errors"] == 1 and c["frames_bad"] == 1


def test_a_long_outage_raises_after_max_missed_ticks(bench: Bench) -> None:
    drv = bench.driver(max_missed_ticks=3, reply_timeout_s=0.03)
    drv.open()
    tick(drv, -0.5)
    bench.emu.command("mute")
    t0 = time.monotonic()
    for _ in range(3):
        assert tick(drv, -0.5).flags & FLAG_STALE
    with pytest.raises(DriverError, match="no sample .* for 4 ticks"):
        drv.read()
    assert time.monotonic() - t0 < 1.0  # 7 bounded waits of 30 ms, with slack for a busy VM
    assert not drv.health().ok
    drv.safe()  # best effort into a dead link: returns quickly, never raises
    bench.emu.command("unmute")
    # the board zeroed the current by itself and says so until reconfigured
    bench.wait_for(lambda: bench.rig.current_A == 0.0, timeout_s=1.0)
    assert drv.read().flags & FLAG_WATCHDOG_TRIPPED
    drv.open()
    assert not drv.read().flags & FLAG_WATCHDOG_TRIPPED
    drv.write(-0.1)
    assert bench.rig.current_A == -0.1


def test_unacknowledged_writes_raise_too(bench: Bench) -> None:
    drv = bench.driver(max_missed_ticks=2, reply_timeout_s=0.02)
    drv.open()
    bench.emu.command("mute")
    drv.write(-0.1)
    drv.write(-0.1)
    with pytest.raises(DriverError, match="unacknowledged"):
        drv.write(-0.1)


def _lose_the_port(bench: Bench, command: str, max_missed_ticks: int = 40,
                   timeout_s: float = 3.0) -> tuple[SerialDriver, list[int], DriverError | None]:
    """Drive -0.4 A, run the emulator command that takes the port away, then tick at ~50 Hz
    until a fresh sample (the link is back) or a DriverError."""
    drv = bench.driver(max_missed_ticks=max_missed_ticks, reconnect_initial_s=0.05,
                       reconnect_max_s=0.2)
    drv.open()
    tick(drv, -0.4)
    bench.emu.command(command)
    flags: list[int] = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        try:
            flags.append(tick(drv, -0.4).flags)
        except DriverError as exc:
            return drv, flags, exc
        if len(flags) > 3 and not flags[-1] & FLAG_STALE:
            break
        time.sleep(0.02)
    return drv, flags, None


def test_reconnects_with_backoff_when_the_port_comes_back_to_a_running_board(
        bench: Bench) -> None:
    drv, flags, fault = _lose_the_port(bench, "detach 0.25")  # shorter than the 0.5 s watchdog
    assert fault is None
    assert flags[0] & FLAG_STALE and not flags[-1] & FLAG_STALE
    c = drv.health().counters
    assert c["disconnects"] >= 1 and c["reconnects"] == 1 and c["reconnect_failures"] >= 2
    assert c["board_resets"] == 0
    assert drv.health().ok and bench.rig.current_A == -0.4
    assert bench.emu.core.state == core.ST_ARMED


def test_a_board_that_reset_while_the_port_was_gone_is_a_fault_not_re_armed(
        bench: Bench) -> None:
    drv, flags, fault = _lose_the_port(bench, "unplug 0.25")  # USB-powered: resets with it
    assert fault is not None and "reset while the link was down" in str(fault)
    assert flags and all(f & FLAG_STALE for f in flags)
    assert drv.health().counters["board_resets"] == 1
    assert bench.emu.core.state == core.ST_UNCONFIGURED and bench.rig.current_A == 0.0
    drv.safe()  # what the faulted loop does on every tick: nothing re-arms the board
    assert bench.emu.core.state == core.ST_UNCONFIGURED
    drv.open()  # the explicit reset
    tick(drv, -0.2)
    assert bench.rig.current_A == -0.2


def test_a_board_whose_watchdog_tripped_while_the_port_was_gone_is_a_fault(
        bench: Bench) -> None:
    _, _, fault = _lose_the_port(bench, "detach 0.8", max_missed_ticks=400)  # > the watchdog
    assert fault is not None and "tripped its watchdog" in str(fault)
    assert bench.emu.core.state == core.ST_TRIPPED and bench.rig.current_A == 0.0


def test_a_board_reset_is_a_fault_then_the_driver_reconfigures(bench: Bench) -> None:
    drv = bench.driver()
    drv.open()
    time.sleep(0.01)
    tick(drv, -0.3)
    bench.emu.command("reset")
    with pytest.raises(DriverError, match="reset"):
        tick(drv, -0.3)
    assert drv.health().counters["board_resets"] == 1
    sample = tick(drv, -0.3)  # re-handshake on the next tick
    assert not sample.flags & FLAG_STALE and bench.rig.current_A == -0.3


class _BoardOfAnotherMajor:
    """A port whose board speaks protocol 2.0."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.buf = b""
        self.in_waiting = 0

    def write(self, data: bytes) -> int:
        seq = int(data[2:4], 16)
        self.buf += p.encode("i", seq, [2, 0, "9.0.0", "future", 0])
        self.in_waiting = len(self.buf)
        return len(data)

    def read(self, n: int = 1) -> bytes:
        out, self.buf = self.buf[:n], self.buf[n:]
        self.in_waiting = len(self.buf)
        return out

    def reset_input_buffer(self) -> None:
        self.buf = b""

    def close(self) -> None:
        pass


def test_open_refuses_another_protocol_major() -> None:
    drv = SerialDriver(SerialDriverConfig(port="fake"), serial_factory=_BoardOfAnotherMajor)
    with pytest.raises(DriverError, match=r"protocol 2\.0, this host speaks 1\.1"):
        drv.open()


@pytest.mark.wallclock
def test_loop_url_hears_only_its_own_frames_and_fails_cleanly() -> None:
    drv = SerialDriver(SerialDriverConfig(port="loop://", open_timeout_s=0.2))
    with pytest.raises(DriverError, match="no valid answer"):
        drv.open()
    assert drv.health().counters["type_errors"] >= 1  # host frames are not replies
    drv.close()


@pytest.mark.wallclock
def test_socket_url_works_like_a_port() -> None:
    """serial_for_url("socket://...") against the board core served over TCP."""
    rig = FakeRig()
    io = DriverBoardIO(rig)
    io.active = True
    rig.open()
    board = core.BoardCore(io, EMULATOR_IDENTITY)
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    stop = threading.Event()

    def serve() -> None:
        conn, _ = server.accept()
        conn.settimeout(0.05)
        with conn:
            while not stop.is_set():
                try:
                    data = conn.recv(4096)
                except TimeoutError:
                    continue
                if not data:
                    return
                for reply in board.rx(data):
                    conn.sendall(reply)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    drv = SerialDriver(SerialDriverConfig(port=f"socket://127.0.0.1:{port}"))
    try:
        drv.open()
        for _ in range(5):
            tick(drv, -0.15)
        assert rig.current_A == -0.15 and drv.health().counters["frames_bad"] == 0
    finally:
        drv.close()
        stop.set()
        thread.join(timeout=2)
        server.close()


def test_safe_and_close_never_raise_and_close_is_idempotent(bench: Bench) -> None:
    drv = bench.driver()
    drv.open()
    tick(drv, -0.3)
    drv.close()
    assert bench.rig.current_A == 0.0
    drv.close()
    drv.safe()
    drv2 = bench.driver()
    drv2.open()
    drv2.write(-0.2)
    bench.emu.close()  # the board vanishes under the driver
    drv2.safe()
    drv2.close()


def test_write_refuses_non_finite_currents(bench: Bench) -> None:
    drv = bench.driver()
    drv.open()
    with pytest.raises(DriverError, match="nan"):
        drv.write(float("nan"))


def test_open_fails_clearly_on_a_missing_port(tmp_path: Any) -> None:
    drv = SerialDriver(SerialDriverConfig(port=str(tmp_path / "nothing")))
    with pytest.raises(DriverError, match="cannot open"):
        drv.open()


def test_a_second_driver_on_the_same_port_is_refused(bench: Bench) -> None:
    bench.driver().open()
    with pytest.raises(DriverError, match="cannot open"):
        bench.driver().open()


@pytest.mark.hil
@pytest.mark.wallclock
def test_at_8_hz_the_inner_rig_sees_one_read_and_one_write_per_tick(tmp_path: Any) -> None:
    """As in-process, so a seeded simulation behind the emulator draws the same noise."""
    rig = FakeRig()
    with PtyEmulator(rig, tmp_path / "tty") as emu:  # default scan reuse
        emu.start_thread()
        drv = SerialDriver(SerialDriverConfig(port=str(tmp_path / "tty")))
        drv.open()
        time.sleep(0.05)  # past open()'s own query
        reads, writes = rig.reads, len(rig.writes)
        t0 = time.monotonic()
        for k in range(1, 7):  # at the loop's 0.125 s period, far beyond the board's scan
            tick(drv, -0.2)
            time.sleep(max(0.0, t0 + k * 0.125 - time.monotonic()))
        assert (rig.reads - reads, len(rig.writes) - writes) == (6, 6)
        drv.close()


def test_per_tick_cost(bench: Bench) -> None:
    """What one tick (read + write) costs the loop over a pty, emulator included."""
    drv = bench.driver()
    drv.open()
    for _ in range(20):
        tick(drv, -0.2)
    costs = []
    for _ in range(300):
        t0 = time.perf_counter()
        tick(drv, -0.2)
        costs.append((time.perf_counter() - t0) * 1e3)
    costs.sort()
    p50, p99 = statistics.median(costs), costs[int(0.99 * len(costs))]
    c = drv.health().counters
    print(f"\nserial driver per tick (read + write, ms): p50 {p50:.3f}  p99 {p99:.3f}  "
          f"max {costs[-1]:.3f}; read max {c['read_us_max']} us, write max {c['write_us_max']} us")
    # the figure is printed for PROTOCOL.md; the bound only catches a tick that waits out a
    # timeout (40 ms) instead of taking its reply, loosely enough for a loaded 2-core machine
    assert p50 < 30.0 and c["read_us_last"] > 0 and c["write_us_last"] > 0
    assert c["frames_bad"] == 0


def test_config_is_strict_with_clear_messages() -> None:
    cfg = build(SerialDriverConfig, {"port": "/dev/ttyACM0"}, "rig.yaml",
                "driver.options")
    assert (cfg.port, cfg.baudrate, cfg.watchdog_s, cfg.max_missed_ticks) == (
        "/dev/ttyACM0", 115200, 0.5, 3)
    cases = [
        ({}, "rig.yaml: driver.options.port: missing required key"),
        ({"port": "x", "reply_timeout_s": 0.2},
         "rig.yaml: driver.options.reply_timeout_s: expected a number > 0 and < 0.125, got 0.2"),
        ({"port": "x", "baud": 9600}, "rig.yaml: driver.options.baud: unknown key"),
        ({"port": "x", "watchdog_s": 0.01},
         "rig.yaml: driver.options.watchdog_s: expected a number >= 0.05 and <= 2, got 0.01"),
        ({"port": "x", "reconnect_initial_s": 2.0, "reconnect_max_s": 1.0},
         "rig.yaml: driver.options: reconnect_max_s must be >= reconnect_initial_s"),
    ]
    for data, message in cases:
        with pytest.raises(ConfigError) as err:
            build(SerialDriverConfig, data, "rig.yaml", "driver.options")
        assert str(err.value).startswith(message), str(err.value)


@pytest.mark.wallclock
def test_serial_exceptions_on_a_broken_port_become_misses_not_crashes() -> None:
    class Broken(_BoardOfAnotherMajor):
        def read(self, n: int = 1) -> bytes:
            raise serial.SerialException("device disconnected")

    drv = SerialDriver(SerialDriverConfig(port="fake", open_timeout_s=0.1),
                       serial_factory=Broken)
    with pytest.raises(DriverError):
        drv.open()
    with contextlib.suppress(DriverError):
        drv.close()


def test_safe_retries_until_the_board_acknowledges_zero_current(bench: Bench) -> None:
    drv = bench.driver(reply_timeout_s=0.03)
    drv.open()
    tick(drv, -0.4)
    assert bench.rig.current_A == -0.4
    bench.emu.command("corrupt-rx 1")  # the first zero-current command never reaches the board
    drv.safe()
    assert bench.rig.current_A == 0.0 and bench.emu.core.i_set_uA == 0
    assert drv.health().counters["timeouts"] >= 1


def test_reopening_a_live_link_zeroes_the_current_first(bench: Bench) -> None:
    drv = bench.driver()
    drv.open()
    tick(drv, -0.4)
    drv.config = dataclasses.replace(drv.config, port=str(bench.link) + "-gone")
    with pytest.raises(DriverError, match="cannot open"):
        drv.open()
    assert bench.rig.current_A == 0.0
