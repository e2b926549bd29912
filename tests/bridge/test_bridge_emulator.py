"""The emulated board over a real pty, spoken to with pyserial like hardware."""

from __future__ import annotations

import io
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import serial

from vo2rig.bridge import core
from vo2rig.bridge import protocol as p
from vo2rig.bridge.emulator import PtyEmulator

from _bridge_fakes import FakeRig
from _bridge_helpers import HERE, REPO, Bench, RawClient

CONFIG = (1, 0, 500, 2_500_000, 10_240_000, 202_500_000, 1_000_000)


def test_the_link_is_a_raw_tty_that_pyserial_opens(bench: Bench, client: RawClient) -> None:
    assert bench.link.is_symlink() and os.readlink(bench.link).startswith("/dev/pts/")
    assert os.isatty(client.port.fileno())
    frame, ident = client.ask("I")
    assert frame.type == "i" and ident[:4] == (1, 1, "1.1.0", "vo2rig-emu")


def test_configure_and_set_current_reach_the_inner_rig(bench: Bench, client: RawClient) -> None:
    _, applied = client.ask("C", CONFIG)
    assert applied == (1, p.PROTO_MINOR, *CONFIG[2:])  # the board reports its own version
    frame, sample = client.ask("S", (-300_000,))
    assert frame.type == "s" and sample[p.S_ISET] == -300_000
    assert bench.rig.current_A == -0.3
    assert abs(sample[p.S_IMEAS] + 300_000) <= 32  # the monitor's LSB is 62.5 uA
    _, sample = client.ask("Q")
    assert 100e6 < sample[p.S_RTD] < 115e6  # a Pt100 near 25 C, in micro-ohms


def test_watchdog_zeroes_the_current_when_the_host_goes_silent(
    bench: Bench, client: RawClient
) -> None:
    client.ask("C", CONFIG)  # watchdog 500 ms
    sent = time.monotonic()
    client.ask("S", (-500_000,))  # the board's last feed lies between `sent` and `answered`
    answered = time.monotonic()
    assert bench.rig.current_A == -0.5
    time.sleep(max(0.0, answered + 0.45 - time.monotonic()))
    assert bench.rig.current_A == -0.5  # not before its time
    tripped_at = bench.wait_for(lambda: bench.rig.current_A == 0.0, timeout_s=2.0)
    assert tripped_at - sent >= 0.5
    # trips exactly watchdog_ms after the feed; the slack is only this VM's scheduling
    assert tripped_at - answered < 0.5 + 0.15, tripped_at - answered
    assert bench.emu.status()["watchdog_tripped"] is True
    # flagged in every sample, set-current not obeyed, until the host reconfigures
    for _ in range(3):
        _, sample = client.ask("S", (-500_000,))
        assert sample[p.S_FLAGS] & core.WF_WATCHDOG_TRIPPED and sample[p.S_ISET] == 0
    assert bench.rig.current_A == 0.0
    client.ask("C", CONFIG)
    _, sample = client.ask("S", (-200_000,))
    assert not sample[p.S_FLAGS] & core.WF_WATCHDOG_TRIPPED and bench.rig.current_A == -0.2


def test_heartbeats_keep_the_watchdog_fed(bench: Bench, client: RawClient) -> None:
    client.ask("C", CONFIG)
    client.ask("S", (-100_000,))
    for _ in range(8):
        time.sleep(0.15)
        assert client.ask("H")[1][1] == core.ST_ARMED
    assert bench.rig.current_A == -0.1


@pytest.mark.hil
@pytest.mark.wallclock
def test_status_lines_are_json_once_per_interval(tmp_path: Path) -> None:
    out = io.StringIO()
    with PtyEmulator(FakeRig(), tmp_path / "tty", status_out=out, status_interval_s=0.1) as emu:
        emu.start_thread()
        time.sleep(0.55)
    lines = [json.loads(line) for line in out.getvalue().splitlines()]
    assert 3 <= len(lines) <= 7
    for key in ("current_A", "watchdog_tripped", "frames_ok", "frames_bad"):
        assert key in lines[-1]
    assert not (tmp_path / "tty").exists()  # the link goes away with the emulator


def test_fault_drop_corrupt_delay(bench: Bench, client: RawClient) -> None:
    client.ask("C", CONFIG)
    assert bench.emu.command("drop 1").startswith("ok")
    client.send("Q")
    assert client.lines(timeout_s=0.2) == []
    bench.emu.command("corrupt 1")
    client.send("Q")
    (line,) = client.lines()
    try:
        p.parse_payload(p.decode_line(line), p.BOARD_TYPES)
        raise AssertionError("a corrupted reply was accepted")
    except p.FrameError:
        pass
    bench.emu.command("delay 150")
    t0 = time.monotonic()
    client.send("Q")
    assert client.lines(timeout_s=1.0)
    assert time.monotonic() - t0 >= 0.15
    bench.emu.command("corrupt-rx 1")  # damaged on the way in: the board stays silent
    client.send("Q")
    assert client.lines(timeout_s=0.2) == []
    st = bench.emu.status()
    assert (st["dropped"], st["corrupted"], st["delayed"]) == (1, 2, 1)
    assert st["frames_bad"] == 1


def test_fault_mute_reset_garbage(bench: Bench, client: RawClient) -> None:
    client.ask("C", CONFIG)
    client.ask("S", (-400_000,))
    bench.emu.command("mute")
    client.send("S", (-400_000,))  # never reaches the board
    assert client.lines(timeout_s=0.2) == []
    bench.wait_for(lambda: bench.rig.current_A == 0.0, timeout_s=1.0)  # the watchdog did it
    bench.emu.command("unmute")
    client.lines(timeout_s=0.05)
    client.deframer.reset()
    _, sample = client.ask("Q")
    assert sample[p.S_FLAGS] & core.WF_WATCHDOG_TRIPPED
    bench.emu.command("reset")
    frame, err = client.ask("S", (-100_000,))
    assert frame.type == "e" and err == (p.E_NOT_CONFIGURED, "S")
    assert bench.emu.status()["resets"] == 1
    bench.emu.command("garbage 64")
    garbage = client.port.read(64)
    assert len(garbage) == 64


def test_fault_unplug_removes_and_restores_the_port(bench: Bench) -> None:
    c = RawClient(str(bench.link))
    c.ask("C", CONFIG)
    bench.emu.command("unplug 0.4")
    assert not bench.link.exists()
    try:
        c.port.read(1)
        c.port.write(b"x")
        c.port.read(1)
        raise AssertionError("the old port still works")
    except serial.SerialException:
        pass
    finally:
        c.close()
    bench.wait_for(bench.link.exists, timeout_s=2.0)
    c = RawClient(str(bench.link))
    try:
        frame, err = c.ask("S", (0,))  # the board lost power with the port: unconfigured
        assert frame.type == "e" and err[0] == p.E_NOT_CONFIGURED
    finally:
        c.close()


class _EmulatorProcess:
    """`vo2rig bridge-emulator` as a subprocess; its stdout lines are read by a thread, so a
    silent emulator fails a test after a timeout instead of hanging it."""

    def __init__(self, link: Path, *extra: str) -> None:
        cmd = [sys.executable, "-m", "vo2rig.cli.bridge_emulator", "--link", str(link),
               "--inner", "_bridge_fakes:make_fake", "--status-interval", "0.1", *extra]
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(
            [str(HERE), *filter(None, [os.environ.get("PYTHONPATH")])])}
        self.proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()
        ready = self.next_json()
        assert ready["event"] == "ready" and ready["link"] == str(link), ready

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line)
        self.lines.put("")  # EOF

    def next_json(self, timeout_s: float = 5.0) -> dict:
        try:
            line = self.lines.get(timeout=timeout_s)
        except queue.Empty:
            raise AssertionError(f"the emulator printed nothing for {timeout_s} s") from None
        assert line, "the emulator's output ended"
        return json.loads(line)

    def send(self, text: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(text)
        self.proc.stdin.flush()

    def status_until(self, cond, timeout_s: float = 3.0) -> dict:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            obj = self.next_json(max(0.01, end - time.monotonic()))
            if "current_A" in obj and cond(obj):
                return obj
        raise AssertionError("no matching status line")

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=5)


@pytest.mark.subprocess
@pytest.mark.wallclock
def test_cli_process_watchdog_commands_and_clean_exit(tmp_path: Path) -> None:
    link = tmp_path / "ttyCLI"
    emu = _EmulatorProcess(link)
    try:
        c = RawClient(str(link))
        c.ask("C", CONFIG)
        c.ask("S", (-600_000,))
        emu.status_until(lambda s: s["current_A"] == -0.6 and not s["watchdog_tripped"])
        # the host falls silent: within the watchdog time the board is at zero
        st = emu.status_until(lambda s: s["watchdog_tripped"], timeout_s=2.0)
        assert st["current_A"] == 0.0 and st["frames_ok"] == 2 and st["frames_bad"] == 0
        emu.send("drop 2\nnonsense\n")
        acks = []
        while len(acks) < 2:
            obj = emu.next_json()
            if "command" in obj:
                acks.append(obj["ok"])
        assert acks == [True, False]
        c.close()
        emu.proc.send_signal(signal.SIGTERM)
        assert emu.proc.wait(timeout=5) == 0
        last = None
        while (obj := emu.next_json()).get("event") != "stopped":
            last = obj
        assert obj == {"event": "stopped", "current_A": 0.0}, last
        assert not link.exists()
    finally:
        emu.kill()


@pytest.mark.subprocess
@pytest.mark.wallclock
def test_cli_reports_a_bad_inner_spec_without_a_traceback(tmp_path: Path) -> None:
    run = subprocess.run([sys.executable, "-m", "vo2rig.cli.bridge_emulator", "--link",
                          str(tmp_path / "t"), "--inner", "no.such.module:f"], cwd=REPO,
                         capture_output=True, text=True, timeout=30)
    assert run.returncode == 2
    assert "Traceback" not in run.stderr and "no.such.module" in run.stderr


@pytest.mark.subprocess
@pytest.mark.wallclock
def test_cli_control_fifo(tmp_path: Path) -> None:
    link, fifo = tmp_path / "ttyF", tmp_path / "control"
    emu = _EmulatorProcess(link, "--control", str(fifo))
    try:
        with open(fifo, "w") as f:
            f.write("mute 1\n")
        while "command" not in (obj := emu.next_json()):
            pass
        assert obj == {"command": "mute 1", "ok": True, "detail": "ok mute 1"}
        emu.status_until(lambda s: s["muted"])
    finally:
        emu.proc.terminate()
        emu.proc.wait(timeout=5)


def test_bad_fault_arguments_are_refused_and_the_board_keeps_answering(
        bench: Bench, client: RawClient) -> None:
    for line in ("corrupt nan", "garbage -3", "drop inf", "delay 10 nan", "garbage 1e9",
                 "unplug x"):
        assert bench.emu.command(line).startswith("error:"), line
    frame, _ = client.ask("I")
    assert frame.type == "i" and bench.emu.garbage_bytes == 0


@pytest.mark.subprocess
@pytest.mark.wallclock
def test_cli_reports_a_bad_control_path_without_a_traceback(tmp_path: Path) -> None:
    for control, message in ((tmp_path, "exists and is not a FIFO"),
                             (tmp_path / "missing" / "fifo", "No such file or directory")):
        run = subprocess.run([sys.executable, "-m", "vo2rig.cli.bridge_emulator", "--link",
                              str(tmp_path / "t"), "--control", str(control)], cwd=REPO,
                             capture_output=True, text=True, timeout=30, stdin=subprocess.DEVNULL)
        assert run.returncode == 2, run.stderr
        assert "Traceback" not in run.stderr and message in run.stderr
        assert not (tmp_path / "t").exists()  # the emulator closed its link again
