"""The emulated board as a subprocess on a pty, and configs pointing at it.

Two boards: `bridge-emulator` (the protocol core in Python) and `board-sim` (the
firmware image itself in the RP2040 emulator). The firmware one needs the
cross-built image and the harness's npm packages (`make firmware-deps board`);
without them its tests are skipped as NOT RUN, except under CI=true, where a
missing prerequisite fails them.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[2]
FIRMWARE_UF2 = REPO / "firmware_bridge" / "build" / "board" / "vo2rig_board.uf2"
RP2040JS = REPO / "firmware_bridge" / "sim" / "node_modules" / "rp2040js"
BOARDS = ("emulator", "firmware")
_COMMAND = {"emulator": "bridge-emulator", "firmware": "board-sim"}


def require_firmware() -> None:
    """Skip (NOT RUN) or, under CI, fail when the firmware-in-the-loop tier cannot run."""
    import pytest

    missing = [str(p.relative_to(REPO)) for p in (FIRMWARE_UF2, RP2040JS) if not p.exists()]
    if not missing:
        return
    why = (f"firmware tests NOT RUN: missing {', '.join(missing)} "
           "(make firmware-deps board, as root or after installing the packages it names)")
    if os.environ.get("CI") == "true":
        pytest.fail(why)
    pytest.skip(why)


# The emulated firmware answers in 6-35 ms (median, loaded 2-core machine) where the board
# takes ~1 ms: its tests allow 60 ms per reply, the most two replies per 125 ms tick permit.
FIRMWARE_REPLY_TIMEOUT_S = 0.06


def serial_config(tmp: Path, link: Path, board: str = "emulator",
                  accept_sim_model: bool = True) -> Path:
    """config/rig-serial.yaml with its port at `link` and repo paths made absolute.

    The emulated board is backed by the simulated rig, so by default the config accepts the
    shipped model made on it (`sensing.accept_model_rig_id: sim-rig`); rig-serial.yaml itself
    does not."""
    data = yaml.safe_load((REPO / "config" / "rig-serial.yaml").read_text())
    data["driver"]["options"]["port"] = str(link)
    if board == "firmware":
        data["driver"]["options"]["reply_timeout_s"] = FIRMWARE_REPLY_TIMEOUT_S
    data["sensing"]["model_file"] = str(REPO / "config" / "models" / "self_sensing.yaml")
    if accept_sim_model:
        data["sensing"]["accept_model_rig_id"] = "sim-rig"
    data["control"]["controllers_dir"] = str(REPO / "config" / "controllers")
    cfg_dir = tmp / "etc"
    cfg_dir.mkdir(exist_ok=True)
    with contextlib.suppress(FileExistsError):
        (cfg_dir / "experiments").symlink_to(REPO / "config" / "experiments")
    path = cfg_dir / "rig-serial.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@dataclass
class Emulator:
    proc: subprocess.Popen[str]
    link: Path
    lines: queue.Queue[dict] = field(default_factory=queue.Queue)
    statuses: list[dict] = field(default_factory=list)

    def command(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def last_status(self) -> dict:
        return self.statuses[-1]


@contextlib.contextmanager
def emulator(tmp: Path, config: Path, board: str = "emulator") -> Iterator[Emulator]:
    """The board `board` ("emulator" or "firmware") serving the config's port."""
    if board == "firmware":
        require_firmware()
    link = Path(yaml.safe_load(config.read_text())["driver"]["options"]["port"])
    proc = subprocess.Popen(
        [sys.executable, "-m", "vo2rig", _COMMAND[board], "--config", str(config),
         "--link", str(link), "--status-interval", "0.05"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)})
    emu = Emulator(proc, link)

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
        # the firmware board warms its emulator up and waits until it keeps the wall clock
        deadline = time.monotonic() + (20.0 if board == "emulator" else 60.0)
        while True:
            try:
                obj = emu.lines.get(timeout=max(0.1, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"{_COMMAND[board]} not ready: "
                                     f"{proc.stderr.read() if proc.poll() is not None else ''}"
                                     ) from None
            if obj.get("event") == "ready":
                break
        yield emu
    finally:
        with contextlib.suppress(OSError, ValueError):
            emu.command("quit")
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
