"""Worst-case main-loop pass of the board firmware, in clk_sys cycles, measured in the emulator.

Runs firmware_bridge/build/board/vo2rig_board.uf2 in rp2040js in virtual time with the SPI
and I2C transfer times modelled (--bus-timing), once idle (the baseline: converters only)
and once under the heaviest host traffic of a run (a configure, then set-current and query
at 16 frames/s, as an 8 Hz loop sends), and prints the firmware's own maximum from its probe
block (SysTick cycles from wake-up to sleep, one pass) side by side.

    .venv/bin/python bench/firmware_loop.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from vo2rig.bridge import protocol as p
from vo2rig.bridge.board_sim import DEFAULT_IMAGE, HARNESS, check_prerequisites

CLK_SYS_HZ = 125e6


def run(seconds: float, rx_file: Path | None) -> dict[str, object]:
    node = check_prerequisites(DEFAULT_IMAGE)
    cmd = [node, str(HARNESS), "--image", str(DEFAULT_IMAGE), "--virtual", str(seconds),
           "--bus-timing"]
    if rx_file is not None:
        cmd += ["--rx-file", str(rx_file), "--rx-period-ms", "62.5"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, timeout=600).stdout
    status = next(json.loads(line)["status"] for line in out.splitlines() if '"status"' in line)
    return status


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="virtual seconds per run")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        traffic = Path(tmp) / "host.txt"
        lines = [p.encode("C", 0, [1, 1, 500, 2_500_000, 10_240_000, 202_500_000, 1_000_000])]
        for k in range(1, 200):
            lines += [p.encode("Q", (2 * k) & 0xFF),
                      p.encode("S", (2 * k + 1) & 0xFF, [-300_000 + 3_000 * (k % 200)])]
        lines.append(p.encode("C", 1, [1, 1, 200, 1_000_000, 2_000_000, 400_000_000, 300_000]))
        traffic.write_bytes(b"".join(lines))
        idle = run(args.seconds, None)
        busy = run(args.seconds, traffic)
    print(f"{'':28s} {'idle (baseline)':>16s} {'host traffic':>16s}")
    for key in ("loop_max_cycles", "loop_passes", "rx_ok", "rx_bad", "rx_overflows"):
        print(f"{key:28s} {idle[key]!s:>16s} {busy[key]!s:>16s}")
    for name, st in (("idle", idle), ("traffic", busy)):
        us = float(st["loop_max_cycles"]) / CLK_SYS_HZ * 1e6  # type: ignore[arg-type]
        print(f"worst pass, {name}: {st['loop_max_cycles']} cycles = {us:.0f} us at 125 MHz")
    return 0 if busy["rx_bad"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
