"""Optional real-time measures for the loop thread, each applied only when permitted.

Without the privilege (no CAP_SYS_NICE, RLIMIT_MEMLOCK too small, no write
access to /dev/cpu_dma_latency) the loop runs normally; what could not be
applied is reported once.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import struct
from collections.abc import Iterator
from contextlib import contextmanager

from vo2rig.loop.config import SchedulerConfig

_MCL_CURRENT, _MCL_FUTURE = 1, 2
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"


def apply_realtime(cfg: SchedulerConfig) -> dict[str, str]:
    """Apply what the config asks for to the calling thread; returns what happened."""
    report: dict[str, str] = {}
    if cfg.realtime_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.realtime_priority))
            report["sched_fifo"] = f"priority {cfg.realtime_priority}"
        except (PermissionError, OSError, AttributeError) as exc:
            report["sched_fifo"] = f"not applied: {exc}"
    if cfg.lock_memory:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
            report["mlockall"] = "locked"
        else:
            report["mlockall"] = f"not applied: {os.strerror(ctypes.get_errno())}"
    if cfg.freeze_gc:
        gc.collect()
        gc.freeze()  # start-up objects leave the collector's view: no long full collections
        report["gc"] = "frozen after start-up"
    return report


@contextmanager
def realtime_setup(cfg: SchedulerConfig) -> Iterator[dict[str, str]]:
    """Everything the config asks for, for the loop thread, held while the block runs;
    yields the report of what was applied (logged once by the caller)."""
    with cpu_latency_request(cfg.cpu_latency_us) as latency:
        report = apply_realtime(cfg)
        if latency is not None:
            report["cpu_latency"] = latency
        yield report


@contextmanager
def cpu_latency_request(latency_us: int | None,
                        device: str = CPU_LATENCY_DEVICE) -> Iterator[str | None]:
    """Hold a PM QoS CPU-latency request while the block runs; yields what happened.

    The kernel keeps the request as long as the file stays open (see the kernel's
    Documentation/power/pm_qos_interface.rst), so it ends with the block, or with the
    process however it dies.
    """
    if latency_us is None:
        yield None
        return
    try:
        f = open(device, "wb", buffering=0)  # noqa: SIM115 - held open for the whole block
    except OSError as exc:
        yield f"not applied: {exc.strerror or exc}"
        return
    try:
        f.write(struct.pack("=i", latency_us))
        yield f"{latency_us} us"
    finally:
        f.close()
