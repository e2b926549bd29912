"""Benchmark: the daemon running an experiment on the simulated rig while hostile clients attack
its control socket.

Usage: python bench/socket_hostile.py [--seconds 15] [--experiment multisine]
                                      [--controller hinf-paper] [--realtime-priority N]
                                      [--cpu-latency-us N] [--only SCENARIO...] [--json]

Starts `vo2rig daemon` (config/rig.yaml, wall clock, a temporary socket and runs directory)
and, for each scenario, starts a run, lets it settle, unleashes the hostile client for
`--seconds`, probes `status` once a second from fresh connections, then sends a well-formed
`stop` from a new connection and times its reply. Scenarios:

  baseline     no hostile client (same run, same machine: the reference row)
  number100k   requests with a 100000-digit number, back to back on new connections
  nest100k     requests with 100000 nested brackets, back to back on new connections
  conns1000    1000 connections opened and held open (the bench raises its RLIMIT_NOFILE)
  status100MB  up to 100 MB of `status` requests sent without reading a reply (reconnecting
               whenever the daemon drops the connection)
  newlines     a client sending newlines as fast as the daemon takes them

Per scenario it prints: the stop reply time, the slowest status probe, the time of a whole
`vo2rig status` command (interpreter start included) during the attack, the loop's wake-up
lateness p99 and max over the attack (from the run record's per-tick `lateness_ms`, i.e. the
daemon's own figure), the overruns, the daemon's RSS growth (peak VmRSS of the daemon and its
control server process during the scenario minus the same before it) and how much the
hostile client got sent. Over each attack window cyclictest (rt-tests, when installed) runs
at the loop's interval and priority beside the daemon: its p99 and max (`ct p99`, `ct max`)
are the machine's own wake-up tail in that window, the figure the loop's lateness is judged
against.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from vo2rig.recording import load_run  # noqa: E402

from _cyclictest import run_cyclictest  # noqa: E402  (bench/_cyclictest.py)

STOP = b'{"cmd":"stop"}\n'
STATUS = b'{"cmd":"status"}\n'


def rss_kb(pid: int) -> int:
    """VmRSS of the daemon plus its children (the control server process)."""
    total = 0
    pids = [pid]
    with contextlib.suppress(OSError):
        for task in Path(f"/proc/{pid}/task").iterdir():
            pids += [int(p) for p in (task / "children").read_text().split()]
    for p in pids:
        with contextlib.suppress(OSError):
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1])
    return total


def ask(path: Path, data: bytes, timeout: float = 5.0) -> tuple[float, dict[str, Any]]:
    """One request on a new connection, timed from the first connect to the reply. A full
    listen backlog (EAGAIN) is retried for up to 2 s, as `vo2rig.daemon.client` does."""
    t0 = time.monotonic()
    with socket.socket(socket.AF_UNIX) as s:
        s.settimeout(timeout)
        while True:
            try:
                s.connect(str(path))
                break
            except BlockingIOError:
                if time.monotonic() - t0 > 2.0:
                    raise
                time.sleep(0.005)
        s.sendall(data)
        buf = b""
        while not buf.endswith(b"\n"):
            chunk = s.recv(65536)
            if not chunk:
                break
            buf += chunk
    return time.monotonic() - t0, json.loads(buf.split(b"\n")[0])


class Hostile:
    """One attack, run in threads until `stop` is set; `sent` counts the bytes it got out."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.stop = threading.Event()
        self.sent = 0
        self.connections = 0
        self.dropped = 0
        self.note = ""
        self._threads: list[threading.Thread] = []
        self._held: list[socket.socket] = []

    def start(self, target: Callable[[], None]) -> None:
        t = threading.Thread(target=target, daemon=True)
        t.start()
        self._threads.append(t)

    def finish(self) -> None:
        self.stop.set()
        for t in self._threads:
            t.join(timeout=10.0)
        for s in self._held:
            s.close()

    def _connect(self) -> socket.socket:
        s = socket.socket(socket.AF_UNIX)
        s.settimeout(2.0)
        s.connect(str(self.path))
        self.connections += 1
        return s

    # -- the attacks -----------------------------------------------------------------------------

    def one_shot_loop(self, line: bytes) -> None:
        """The same hostile request on a new connection, again and again."""
        while not self.stop.is_set():
            try:
                with self._connect() as s:
                    s.sendall(line)
                    self.sent += len(line)
                    s.recv(4096)
            except OSError:
                self.dropped += 1
                time.sleep(0.01)

    def hold(self, n: int) -> None:
        refused = 0
        give_up = time.monotonic() + 10.0
        while len(self._held) < n and time.monotonic() < give_up and not self.stop.is_set():
            try:
                self._held.append(self._connect())
            except BlockingIOError:  # the listen backlog is full: the daemon is refusing
                time.sleep(0.002)
            except OSError:
                refused += 1
        time.sleep(0.5)
        told = closed = 0
        for s in self._held:
            s.setblocking(False)
            with contextlib.suppress(BlockingIOError, OSError):
                data = s.recv(4096)
                told += b"too_many_clients" in data
                closed += data == b""
        self.note = (f"{len(self._held)} opened, {refused} failed, {told} told "
                     f"too_many_clients, {closed} closed silently")

    def no_read(self, total: int) -> None:
        chunk = STATUS * 4096
        while not self.stop.is_set() and self.sent < total:
            try:
                s = self._connect()
            except OSError:
                time.sleep(0.05)
                continue
            s.settimeout(0.2)
            try:
                while not self.stop.is_set() and self.sent < total:
                    try:
                        self.sent += s.send(chunk)
                    except TimeoutError:
                        continue
            except OSError:
                self.dropped += 1  # the daemon dropped us: its reply queue was full
            finally:
                s.close()

    def newlines(self) -> None:
        chunk = b"\n" * 65536
        while not self.stop.is_set():
            try:
                s = self._connect()
            except OSError:
                time.sleep(0.05)
                continue
            s.settimeout(0.2)
            try:
                while not self.stop.is_set():
                    try:
                        self.sent += s.send(chunk)
                    except TimeoutError:
                        continue
            except OSError:
                self.dropped += 1
            finally:
                s.close()


SCENARIOS: dict[str, Callable[[Hostile], None]] = {
    "baseline": lambda h: None,
    "number100k": lambda h: h.start(lambda: h.one_shot_loop(
        b'{"cmd":"runs","limit":' + b"7" * 100000 + b"}\n")),
    "nest100k": lambda h: h.start(lambda: h.one_shot_loop(
        b'{"cmd":"status","x":' + b"[" * 100000 + b"]" * 100000 + b"}\n")),
    "conns1000": lambda h: h.start(lambda: h.hold(1000)),
    "status100MB": lambda h: h.start(lambda: h.no_read(100 * 1024 * 1024)),
    "newlines": lambda h: h.start(h.newlines),
}


def write_config(tmp: Path, priority: int, cpu_latency_us: int | None) -> Path:
    """config/rig.yaml with the loop's scheduling options, its relative paths made absolute."""
    src = REPO / "config"
    data = yaml.safe_load((src / "rig.yaml").read_text())
    data["sensing"]["model_file"] = str(src / data["sensing"]["model_file"])
    data["control"]["controllers_dir"] = str(src / data["control"]["controllers_dir"])
    sched = data.setdefault("loop", {}).setdefault("scheduler", {})
    sched["realtime_priority"] = priority
    if cpu_latency_us is not None:
        sched["cpu_latency_us"] = cpu_latency_us
    (tmp / "etc").mkdir()
    (tmp / "etc" / "experiments").symlink_to(src / "experiments")
    path = tmp / "etc" / "rig.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def run_scenario(name: str, path: Path, pid: int, args: argparse.Namespace) -> dict[str, Any]:
    _, started = ask(path, json.dumps({"cmd": "start", "experiment": args.experiment,
                                       "controller": args.controller}).encode() + b"\n",
                     timeout=60.0)
    if not started.get("ok"):
        raise SystemExit(f"start failed: {started}")
    time.sleep(2.0)
    _, st0 = ask(path, STATUS)
    # the run's clock (a record's t_s counts from the run's start) vs. ours
    clock_offset = st0["elapsed_s"] - time.monotonic()
    rss0 = rss_kb(pid)
    peak = [rss0]
    sampling = threading.Event()

    def sample() -> None:
        while not sampling.is_set():
            peak[0] = max(peak[0], rss_kb(pid))
            time.sleep(0.1)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    hostile = Hostile(path)
    SCENARIOS[name](hostile)
    # the machine's own wake-up tail over the same attack window, at the loop's interval and
    # priority: a VM stall delays cyclictest's wake-ups as much as the loop's
    reference: dict[str, float] = {}
    ct_thread = threading.Thread(target=lambda: reference.update(run_cyclictest(
        0.125, args.seconds - 1.0, args.realtime_priority,
        latency_request=args.cpu_latency_us is not None) or {}), daemon=True)
    ct_thread.start()
    probes: list[float] = []
    cli_s = float("nan")
    t_end = time.monotonic() + args.seconds
    while time.monotonic() < t_end:
        time.sleep(1.0)
        try:
            probes.append(ask(path, STATUS, timeout=5.0)[0])
        except (OSError, ValueError):
            probes.append(float("inf"))
        if cli_s != cli_s and time.monotonic() > t_end - args.seconds / 2:
            t0 = time.monotonic()
            subprocess.run([sys.executable, "-m", "vo2rig", "status", "--socket", str(path)],
                           capture_output=True, timeout=60, cwd=REPO)
            cli_s = time.monotonic() - t0
    attack_end = time.monotonic() + clock_offset
    try:
        stop_s, stopped = ask(path, STOP, timeout=5.0)
    except (OSError, ValueError) as exc:
        stop_s, stopped = float("inf"), {"ok": False, "error": {"message": repr(exc)}}
    sampling.set()
    hostile.finish()
    sampler.join()
    ct_thread.join(timeout=30.0)
    rss_peak = peak[0]
    _, st1 = ask(path, STATUS)
    deadline = time.monotonic() + 60.0
    while ask(path, STATUS)[1]["state"] != "idle" and time.monotonic() < deadline:
        time.sleep(0.2)
    run_dir = Path(started["run_dir"])
    while time.monotonic() < deadline:
        meta = json.loads((run_dir / "meta.json").read_text())
        if meta.get("outcome"):
            break
        time.sleep(0.2)
    run = load_run(run_dir)
    t = run["t_s"]
    window = (t >= st0["elapsed_s"]) & (t <= attack_end)
    lat = run["lateness_ms"][window]
    return {
        "scenario": name,
        "stop_ok": bool(stopped.get("ok")),
        "stop_ms": stop_s * 1e3,
        "probe_max_ms": max(probes) * 1e3 if probes else float("nan"),
        "cli_status_s": cli_s,
        "lateness_p99_ms": float(np.percentile(lat, 99)) if len(lat) else float("nan"),
        "lateness_max_ms": float(lat.max()) if len(lat) else float("nan"),
        "cyclictest_p99_ms": reference.get("cyclictest_p99_ms", float("nan")),
        "cyclictest_max_ms": reference.get("cyclictest_max_ms", float("nan")),
        "ticks": int(len(lat)),
        "overruns": st1["loop"]["overruns"] - st0["loop"]["overruns"],
        "rss_growth_MB": (rss_peak - rss0) / 1024.0,
        "rss_MB": rss_peak / 1024.0,
        "hostile_MB": hostile.sent / 1e6,
        "hostile_conns": hostile.connections,
        "dropped": hostile.dropped,
        "note": hostile.note,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=15.0, help="attack length per scenario")
    ap.add_argument("--experiment", default="multisine")
    ap.add_argument("--controller", default="hinf-paper")
    ap.add_argument("--only", nargs="*", choices=list(SCENARIOS), help="a subset (baseline "
                    "always runs first)")
    ap.add_argument("--realtime-priority", type=int, default=0,
                    help="loop.scheduler.realtime_priority for the daemon (SCHED_FIFO)")
    ap.add_argument("--cpu-latency-us", type=int, default=None,
                    help="loop.scheduler.cpu_latency_us for the daemon")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = 4096 if hard == resource.RLIM_INFINITY else min(hard, 4096)
    if soft != resource.RLIM_INFINITY and soft < want:
        resource.setrlimit(resource.RLIMIT_NOFILE, (want, hard))
    names = ["baseline", *[n for n in (args.only or SCENARIOS) if n != "baseline"]]
    with tempfile.TemporaryDirectory(prefix="vo2rig-hostile-") as tmp:
        path = Path(tmp) / "control.sock"
        config = write_config(Path(tmp), args.realtime_priority, args.cpu_latency_us)
        err = open(Path(tmp) / "daemon.log", "w")  # noqa: SIM115
        env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC")}
        env["PYTHONPATH"] = str(REPO)
        proc = subprocess.Popen([sys.executable, "-m", "vo2rig", "daemon", "--config",
                                 str(config), "--socket", str(path),
                                 "--runs-dir", str(Path(tmp) / "runs")],
                                stdout=subprocess.DEVNULL, stderr=err, env=env, cwd=REPO)
        rows = []
        try:
            deadline = time.monotonic() + 60.0
            while True:
                with contextlib.suppress(OSError, ValueError):
                    ask(path, STATUS)
                    break
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise SystemExit("the daemon did not come up: "
                                     + (Path(tmp) / "daemon.log").read_text()[-2000:])
                time.sleep(0.1)
            rss_start = rss_kb(proc.pid)
            for name in names:
                row = run_scenario(name, path, proc.pid, args)
                rows.append(row)
                if not args.json:
                    print(f"  {name} done", file=sys.stderr, flush=True)
            alive = proc.poll() is None
            rss_end = rss_kb(proc.pid)
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
            err.close()
    if args.json:
        print(json.dumps({"rows": rows, "rss_start_MB": rss_start / 1024,
                          "rss_end_MB": rss_end / 1024, "daemon_alive": alive}))
        return 0
    sched = (f"SCHED_FIFO {args.realtime_priority}" if args.realtime_priority else
             "normal scheduling") + ("" if args.cpu_latency_us is None else
                                     f", cpu_latency_us {args.cpu_latency_us}")
    print(f"daemon on the simulated rig, {args.experiment} with {args.controller}, {sched}, "
          f"{args.seconds:.0f} s per attack; limits: stop < 1000 ms, lateness p99 < 5 ms, "
          "RSS growth < 20 MB")
    head = (f"{'scenario':12s} {'stop ms':>8s} {'probe ms':>8s} {'cli s':>6s} "
            f"{'p99 ms':>7s} {'max ms':>7s} {'ct p99':>7s} {'ct max':>7s} {'ticks':>5s} "
            f"{'ovr':>4s} {'RSS +MB':>7s} "
            f"{'sent MB':>8s} {'conns':>6s} {'drops':>5s}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['scenario']:12s} {r['stop_ms']:8.1f} {r['probe_max_ms']:8.1f} "
              f"{r['cli_status_s']:6.2f} {r['lateness_p99_ms']:7.2f} {r['lateness_max_ms']:7.2f} "
              f"{r['cyclictest_p99_ms']:7.2f} {r['cyclictest_max_ms']:7.2f} "
              f"{r['ticks']:5d} {r['overruns']:4d} {r['rss_growth_MB']:7.2f} "
              f"{r['hostile_MB']:8.1f} {r['hostile_conns']:6d} {r['dropped']:5d}"
              + (f"  ({r['note']})" if r["note"] else ""))
    ok = all(r["stop_ok"] and r["stop_ms"] < 1000 for r in rows)
    print(f"daemon alive at the end: {alive}; RSS {rss_start / 1024:.1f} -> "
          f"{rss_end / 1024:.1f} MB over the whole run; every stop answered in time: {ok}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
