"""Hardware in the loop: the serial driver over a real pty to the emulated board.

The emulator is a separate process, as the board is: the host talks to it only through the
tty. Its physics is the simulated rig of the same config, so a run over the link can be
compared with the in-process simulation of the same seed.
"""

from __future__ import annotations

import dataclasses
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vo2rig.clock import WallClock
from vo2rig.config.rig import load_config
from vo2rig.drivers.config import DriverSection
from vo2rig.experiments.bench import Bench
from vo2rig.experiments.simulate import simulate
from vo2rig.loop import safety as sf
from vo2rig.loop.cycle import FAULTED, Request

from _hil_helpers import BOARDS, REPO, emulator, serial_config

pytestmark = [pytest.mark.hil, pytest.mark.wallclock, pytest.mark.subprocess]


# A short step run (16 s: 8 s towards 10 um, then two small steps of 4 s): long enough for
# the link to carry 128 ticks of both directions, short enough for the inner test loop. The
# same config and seed run in-process give the numbers the link must reproduce.
STEP = {"setpoints_um": [14.0, 18.0], "initial_um": 10.0, "initial_s": 8.0,
        "hold_s": 4.0, "settle_s": 1.0}


def _bench(cfg: Path, tmp: Path) -> Bench:
    return Bench(load_config(cfg), WallClock(), runs_dir=str(tmp / "runs"))


@pytest.fixture(params=BOARDS)
def board(request: pytest.FixtureRequest) -> str:
    """Each HIL test runs against the Python emulator and against the firmware image."""
    return str(request.param)


def test_step_over_the_serial_link_matches_the_in_process_simulation(tmp_path: Path,
                                                                    board: str) -> None:
    cfg = serial_config(tmp_path, tmp_path / "board", board)
    with emulator(tmp_path, cfg, board):
        bench = _bench(cfg, tmp_path)
        prepared = bench.prepare("step", "pid", STEP)
        bench.open()
        bench.cycle.submit(Request("start", prepared.run))
        bench.runner.run(until=lambda c: prepared.done)
        bench.close()
        counters = bench.driver.health().counters
    assert prepared.run.outcome == "completed"
    # nothing corrupted on a clean link; a reply late past its timeout (then stale by its
    # sequence number) is the machine's scheduling, ridden through: the run completed
    assert counters["crc_errors"] == counters["syntax_errors"] == 0
    hil = prepared.metrics
    # the same config (limits included), with only the driver swapped for the in-process rig
    loaded = load_config(cfg)
    in_process = dataclasses.replace(loaded, rig=dataclasses.replace(
        loaded.rig, driver=DriverSection("sim")))
    sim = simulate(in_process, "step", "pid", overrides=STEP,
                   runs_dir=str(tmp_path / "sim")).prepared.metrics
    # Same physics and seed on both sides. What differs: on the link the current leaves a few
    # ms after the tick (wall clock) and takes effect at the emulated board's next 15.6 ms
    # physics step, whose phase against the ticks is arbitrary; channels pass the board's ADC
    # codes. Measured differences are under 0.2 um; the tolerance leaves room for a loaded
    # machine delaying writes by tens of ms.
    for key in ("rmse_um", "max_error_um", "steady_state_error_um", "self_sensing_rmse_um"):
        assert hil[key] == pytest.approx(sim[key], abs=0.5), key
    assert hil["effort_sd_ma"] == pytest.approx(sim["effort_sd_ma"], abs=2.0)


def test_rides_through_short_bursts_and_trips_on_a_long_outage(tmp_path: Path,
                                                               board: str) -> None:
    cfg = serial_config(tmp_path, tmp_path / "board", board)
    with emulator(tmp_path, cfg, board) as emu:
        bench = _bench(cfg, tmp_path)
        prepared = bench.prepare("multisine", "hinf-paper", {"duration_s": 60.0,
                                                             "initial_s": 0.0})
        bench.open()
        bench.cycle.submit(Request("start", prepared.run))
        # one burst a second (8 ticks: the driver is back to zero misses in between), then a
        # 3 s silence that must trip it
        plan = {8: "corrupt 2", 16: "drop 2", 24: "garbage 40", 32: "delay 60 2",
                48: "mute 3"}
        bench.cycle.listeners.append(lambda rec: rec.k in plan and emu.command(plan[rec.k]))
        bench.runner.run(until=lambda c: c.state == FAULTED, max_ticks=8 * 30)
        at_fault = bench.cycle.rec.k
        counters = bench.driver.health().counters
        time.sleep(0.8)  # the board's watchdog (0.5 s) has fired meanwhile as well
        emu.command("unmute")
        emu.command("status")
        time.sleep(0.3)
        bench.close()
        last = emu.last_status()
    assert counters["crc_errors"] + counters["syntax_errors"] >= 1
    assert counters["timeouts"] >= 2 and counters["frames_ok"] > 40
    # the bursts before tick 48 were ridden through; the 3 s mute tripped within a few ticks
    assert bench.cycle.fault is not None and bench.cycle.fault.code == sf.DRIVER, bench.cycle.fault
    assert 48 < at_fault <= 48 + 8
    assert prepared.run.outcome == "faulted"
    assert last["current_A"] == 0.0


def test_daemon_killed_mid_run_board_current_zero_within_the_watchdog(tmp_path: Path,
                                                                      board: str) -> None:
    cfg = serial_config(tmp_path, tmp_path / "board", board)
    with emulator(tmp_path, cfg, board) as emu:
        sock = tmp_path / "ctl.sock"
        daemon = subprocess.Popen(
            [sys.executable, "-m", "vo2rig", "daemon", "--config", str(cfg), "--socket",
             str(sock), "--runs-dir", str(tmp_path / "runs")],
            stderr=subprocess.DEVNULL, env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
        try:
            deadline = time.monotonic() + 20
            while not sock.exists() and time.monotonic() < deadline:
                time.sleep(0.05)
            start = subprocess.run(
                [sys.executable, "-m", "vo2rig", "start", "step", "--controller", "pid",
                 "--socket", str(sock)], capture_output=True, text=True, timeout=30,
                env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
            assert start.returncode == 0, start.stderr
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                if emu.statuses and emu.last_status()["current_A"] < -0.05:
                    break
                time.sleep(0.05)
            assert emu.last_status()["current_A"] < -0.05  # heating when it is killed
            t_kill = time.monotonic()
            daemon.send_signal(signal.SIGKILL)
            daemon.wait(timeout=10)
            time.sleep(1.0)
        finally:
            if daemon.poll() is None:
                daemon.kill()
        after = [s for s in emu.statuses if s["_t"] > t_kill]
        zeroed = [s["_t"] - t_kill for s in after if s["current_A"] == 0.0
                  and s["watchdog_tripped"]]
    assert zeroed, after[-3:]
    watchdog_s = 0.5
    assert zeroed[0] <= watchdog_s + 0.15  # + one status interval and scheduling slack


def test_daemon_without_the_board_exits_with_one_message_and_no_socket(tmp_path: Path) -> None:
    cfg = serial_config(tmp_path, tmp_path / "no-board")
    sock = tmp_path / "control.sock"
    proc = subprocess.run(
        [sys.executable, "-m", "vo2rig", "daemon", "--config", str(cfg), "--socket", str(sock),
         "--runs-dir", str(tmp_path / "runs")],
        capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    assert f"vo2rig: serial driver: cannot open {tmp_path / 'no-board'}: No such file" in (
        proc.stderr)
    assert not sock.exists()
