"""cyclictest (rt-tests) as the machine's own wake-up reference for the bench scripts.

cyclictest is a C program sleeping to absolute deadlines at a given interval and priority:
what it measures is the kernel's and the VM's scheduling, with no interpreter in the way. The
loop's lateness is judged against its figures from the same run (this VM's stalls give
ms-level p99 even to cyclictest).
"""

from __future__ import annotations

import re
import shutil
import subprocess


def _percentile_from_histogram(hist: dict[int, int], q: float) -> float:
    total = sum(hist.values())
    if total == 0:
        return float("nan")
    need = q / 100.0 * total
    acc = 0
    for us in sorted(hist):
        acc += hist[us]
        if acc >= need:
            return us / 1000.0
    return max(hist) / 1000.0


def run_cyclictest(interval_s: float, seconds: float, priority: int,
                   latency_request: bool) -> dict[str, float] | None:
    exe = shutil.which("cyclictest")
    if exe is None:
        return None
    loops = max(10, int(seconds / interval_s))
    cmd = [exe, "-q", "-m", "-i", str(int(interval_s * 1e6)), "-l", str(loops), "-h", "100000",
           "-t", "1"]
    if not latency_request:
        cmd.append("--laptop")
    if priority > 0:
        cmd += ["-p", str(priority)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds * 2 + 60)
    hist: dict[int, int] = {}
    maximum = None
    for line in proc.stdout.splitlines():
        m = re.match(r"^(\d+)\s+(\d+)$", line.strip())
        if m and int(m.group(2)):
            hist[int(m.group(1))] = int(m.group(2))
        m = re.match(r"# Max Latencies:\s+(\d+)", line)
        if m:
            maximum = int(m.group(1)) / 1000.0
    return {
        "cyclictest_p50_ms": _percentile_from_histogram(hist, 50),
        "cyclictest_p99_ms": _percentile_from_histogram(hist, 99),
        "cyclictest_max_ms": maximum if maximum is not None else float("nan"),
        "cyclictest_samples": sum(hist.values()),
    }
