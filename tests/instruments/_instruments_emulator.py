"""The LAN-instrument emulator for tests: in-process on a thread, or as a subprocess."""

from __future__ import annotations

import contextlib
import json
import os
import queue
import random
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from vo2rig.clock import WallClock
from vo2rig.drivers.config import SimDriverConfig
from vo2rig.drivers.sim import SimDriver
from vo2rig.instruments.config import VisaOptions
from vo2rig.instruments.emulator import build_emulator
from vo2rig.instruments.transport import LanServer
from vo2rig.plant.config import PlantConfig
from vo2rig.sensing.config import ChannelsConfig

from _instruments_roles import emulator_roles, options

REPO = Path(__file__).resolve().parents[2]


def free_ports(n: int = 4) -> int:
    """A base port with `n` free ports above it (probed by binding each)."""
    for _ in range(50):
        base = random.randrange(20000, 60000)
        socks = []
        try:
            for p in range(base, base + n):
                s = socket.socket()
                socks.append(s)
                s.bind(("127.0.0.1", p))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free ports")


@contextlib.contextmanager
def lan_emulator(**extra: object) -> Iterator[tuple[LanServer, VisaOptions]]:
    """The four instruments of config/rig-visa.yaml on free ports, served on a thread, and
    the driver options that name them."""
    base = free_ports()
    opts = options(emulator_roles(base), **extra)
    inner = SimDriver(SimDriverConfig(), PlantConfig(), ChannelsConfig(), WallClock())
    emu = build_emulator(opts, ChannelsConfig(), inner)
    emu.start_thread()
    try:
        yield emu, opts
    finally:
        emu.close()


def visa_config(tmp: Path, port: int) -> Path:
    """config/rig-visa.yaml with its instruments on port .. port + 3, repo paths absolute.

    The emulated instruments are backed by the simulated rig, so the config accepts the shipped
    model made on it (`sensing.accept_model_rig_id: sim-rig`); rig-visa.yaml itself does not."""
    data = yaml.safe_load((REPO / "config" / "rig-visa.yaml").read_text())
    for role, spec in data["driver"]["options"].items():
        if isinstance(spec, dict) and "resource" in spec:
            spec["resource"] = emulator_roles(port)[role]["resource"]
    data["sensing"]["model_file"] = str(REPO / "config" / "models" / "self_sensing.yaml")
    data["sensing"]["accept_model_rig_id"] = "sim-rig"
    data["control"]["controllers_dir"] = str(REPO / "config" / "controllers")
    cfg_dir = tmp / "etc"
    cfg_dir.mkdir(exist_ok=True)
    with contextlib.suppress(FileExistsError):
        (cfg_dir / "experiments").symlink_to(REPO / "config" / "experiments")
    path = cfg_dir / "rig-visa.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@dataclass
class EmulatorProcess:
    proc: subprocess.Popen[str]
    lines: queue.Queue[dict] = field(default_factory=queue.Queue)
    statuses: list[dict] = field(default_factory=list)

    def command(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()


@contextlib.contextmanager
def emulator_process(config: Path) -> Iterator[EmulatorProcess]:
    """`vo2rig instrument-emulator --config CONFIG` until the block ends (or it is killed)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "vo2rig", "instrument-emulator", "--config", str(config),
         "--status-interval", "0.05"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)})
    emu = EmulatorProcess(proc)

    def pump() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            with contextlib.suppress(json.JSONDecodeError):
                obj = json.loads(line)
                emu.lines.put(obj)
                if "current_A" in obj:
                    emu.statuses.append({**obj, "_t": time.monotonic()})

    threading.Thread(target=pump, daemon=True).start()
    try:
        deadline = time.monotonic() + 20.0
        while True:
            try:
                obj = emu.lines.get(timeout=max(0.1, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError("instrument-emulator not ready: " + (
                    proc.stderr.read() if proc.poll() is not None and proc.stderr else "")
                ) from None
            if obj.get("event") == "ready":
                break
        yield emu
    finally:
        if proc.poll() is None:
            with contextlib.suppress(OSError, ValueError):
                emu.command("quit")
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
