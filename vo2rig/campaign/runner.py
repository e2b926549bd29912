"""Running a campaign: local worker processes or a Dask cluster, resumable, one table.

Output directory (`--out`, else a new `campaigns/<UTC start>-<campaign>` reserved with
`mkdir`, `-2`, `-3`... when taken, so parallel campaigns never share one):

- `campaign.json`: the campaign's fingerprint (its file, the family and base rig, the
  experiment, sweep and controller files) and the resolved spec. A restart into the same
  directory with a different fingerprint is refused.
- `calibrations/<index>.json`: each draw's calibration (model file text, fit figures),
  written atomically once computed.
- `points.jsonl`: one line per finished point, appended and fsynced as each arrives; a
  truncated last line (a kill mid-write) is dropped on restart.
- `results.csv`, `results.schema.json`, `summary.json`, `summary.md`, `figures/` at the end,
  from `points.jsonl` in the campaign's point order, so they are byte-identical whatever the
  worker count, the scheduler or the number of restarts.
- `timing.json`: wall time, workers, points/s of this invocation (the only run-dependent file).
- `.lock`: held (flock) by the running campaign: a second process on the same directory
  is refused.

A restart (`vo2rig campaign FILE --out DIR` again) computes only what is missing: draws
without a calibration, points without a line.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import datetime as dt
import fcntl
import json
import multiprocessing
import os
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from vo2rig.campaign.points import (
    BatchTask,
    CalibrationTask,
    PointTask,
    calibrate_draw,
    run_batch_points,
    run_point,
)
from vo2rig.campaign.spec import Campaign, Point
from vo2rig.config.schema import ConfigError, to_plain
from vo2rig.recording.writer import atomic_write_json, reserve_name


class CampaignBusy(RuntimeError):
    """Another process runs a campaign in that directory."""


# -- executors ----------------------------------------------------------------------------------

class _Pool:
    """What the runner needs of an executor: submit, wait for any, the number of slots."""

    slots: int

    def submit(self, fn: Callable[[Any], Any], arg: Any) -> Any:
        raise NotImplementedError

    def wait_any(self, futures: set[Any]) -> set[Any]:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


class LocalPool(_Pool):
    def __init__(self, workers: int) -> None:
        self.slots = workers
        self._ex = cf.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"))

    def submit(self, fn: Callable[[Any], Any], arg: Any) -> Any:
        return self._ex.submit(fn, arg)

    def wait_any(self, futures: set[Any]) -> set[Any]:
        done, _ = cf.wait(futures, return_when=cf.FIRST_COMPLETED)
        return set(done)

    def close(self) -> None:
        self._ex.shutdown(wait=True, cancel_futures=True)


class DaskPool(_Pool):
    """A dask.distributed scheduler (`tcp://host:8786`); the optional `cluster` extra."""

    def __init__(self, address: str) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise ConfigError("--scheduler", "", "dask.distributed is not installed: "
                              "pip install 'vo2rig[cluster]'") from None
        try:
            self._client = Client(address, timeout=30)
        except OSError as exc:
            raise ConfigError("--scheduler", "", f"cannot reach {address}: {exc}") from None
        threads = sum(w.get("nthreads", 1) for w in
                      self._client.scheduler_info().get("workers", {}).values())
        self.slots = max(1, threads)

    def submit(self, fn: Callable[[Any], Any], arg: Any) -> Any:
        return self._client.submit(fn, arg, pure=False)

    def wait_any(self, futures: set[Any]) -> set[Any]:
        from distributed import wait

        done, _ = wait(list(futures), return_when="FIRST_COMPLETED")
        return set(done)

    def close(self) -> None:
        self._client.close()


# -- the output directory ---------------------------------------------------------------------

def default_out(campaign: Campaign, root: Path = Path("campaigns")) -> Path:
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%S")
    return reserve_name(root, f"{stamp}-{campaign.name}")


def read_points(path: Path) -> dict[str, dict[str, Any]]:
    """Finished points by id; a truncated or corrupt line (a kill mid-write) is dropped."""
    rows: dict[str, dict[str, Any]] = {}
    if not path.exists():
        return rows
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(row, dict) and "point" in row:
            rows[row["point"]] = row
    return rows


def read_calibrations(directory: Path) -> dict[int, dict[str, Any]]:
    out: dict[int, dict[str, Any]] = {}
    if not directory.exists():
        return out
    for p in directory.glob("*.json"):
        try:
            cal = json.loads(p.read_text())
            out[int(cal["index"])] = cal
        except (ValueError, KeyError, TypeError):
            continue  # a partial file cannot exist (atomic write); anything else is recomputed
    return out


@dataclass
class Progress:
    """A one-line progress bar with points/s and ETA on a terminal; silent otherwise."""

    total: int
    done: int
    stream: TextIO | None
    started: float = field(default_factory=time.monotonic)
    new: int = 0
    calibrating: int = 0
    _last: float = 0.0

    def update(self, force: bool = False) -> None:
        if self.stream is None:
            return
        now = time.monotonic()
        if not force and now - self._last < 0.5:
            return
        self._last = now
        elapsed = now - self.started
        rate = self.new / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = _hms(left / rate) if rate > 0 else "?"
        width = 30
        fill = int(width * self.done / max(1, self.total))
        cal = f", calibrating {self.calibrating}" if self.calibrating else ""
        self.stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} "
                          f"points, {rate:.2f} points/s, ETA {eta}{cal}   ")
        self.stream.flush()

    def finish(self) -> None:
        if self.stream is not None:
            self.update(force=True)
            self.stream.write("\n")
            self.stream.flush()


def _hms(s: float) -> str:
    s = int(s)
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


# -- the run -------------------------------------------------------------------------------

@dataclass
class RunStats:
    out: Path
    points_total: int
    points_computed: int
    points_resumed: int
    calibrations_computed: int
    wall_s: float
    workers: int
    scheduler: str
    cpu_s: float = 0.0  # CPU time of the tasks computed now (the workers' process time)

    @property
    def points_per_s(self) -> float:
        return self.points_computed / self.wall_s if self.wall_s > 0 else 0.0

    def as_dict(self) -> dict[str, Any]:
        return {"out": str(self.out), "points_total": self.points_total,
                "points_computed": self.points_computed, "points_resumed": self.points_resumed,
                "calibrations_computed": self.calibrations_computed,
                "wall_s": round(self.wall_s, 3), "workers": self.workers,
                "scheduler": self.scheduler, "points_per_s": round(self.points_per_s, 4),
                "cpu_s": round(self.cpu_s, 3),
                "cpu_s_per_point": (round(self.cpu_s / self.points_computed, 4)
                                    if self.points_computed else None)}


def _prepare_out(campaign: Campaign, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    meta_path = out / "campaign.json"
    meta = {"campaign": str(campaign.path), "name": campaign.name,
            "fingerprint": campaign.fingerprint, "family": str(campaign.family.path),
            "family_sha256": campaign.family.sha256, "seed": campaign.seed,
            "seed_set": campaign.seed_set, "spec": to_plain(campaign.spec)}
    if meta_path.exists():
        try:
            old = json.loads(meta_path.read_text())
        except ValueError:
            old = {}
        if old.get("fingerprint") != campaign.fingerprint:
            raise ConfigError(str(out), "campaign.json", "this directory holds another "
                              "campaign (or this one before its files changed): use a new --out")
    else:
        atomic_write_json(meta_path, meta)


@contextlib.contextmanager
def _locked(out: Path) -> Any:
    fd = os.open(out / ".lock", os.O_CREAT | os.O_RDWR, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise CampaignBusy(f"{out}: another campaign process is running here") from None
        yield
    finally:
        os.close(fd)


def run_campaign(campaign: Campaign, out: Path, *, workers: int | None = None,
                 scheduler: str | None = None, progress: TextIO | None = None,
                 pool: _Pool | None = None, figures: bool = True) -> RunStats:
    """Compute every missing calibration and point of `campaign` into `out`, then the tables."""
    from vo2rig.campaign.summary import write_outputs

    _prepare_out(campaign, out)
    with _locked(out):
        started = time.monotonic()
        cal_dir = out / "calibrations"
        cal_dir.mkdir(exist_ok=True)
        points_path = out / "points.jsonl"
        done = read_points(points_path)
        cals = read_calibrations(cal_dir)
        resumed = sum(1 for p in campaign.points() if p.id in done)
        if pool is None:
            pool = DaskPool(scheduler) if scheduler else LocalPool(workers or os.cpu_count() or 1)
        bar = Progress(len(campaign.points()), resumed, progress)
        n_points = n_cals = 0
        cpu = [0.0]
        try:
            with points_path.open("a") as sink:
                n_points, n_cals = _drive(campaign, out, pool, done, cals, sink, bar, cpu)
        finally:
            pool.close()
            bar.finish()
        stats = RunStats(out, bar.total, n_points, resumed, n_cals,
                         time.monotonic() - started, pool.slots,
                         scheduler or "local", cpu[0])
        write_outputs(campaign, out, read_points(points_path), read_calibrations(cal_dir),
                      figures=figures)
        atomic_write_json(out / "timing.json", stats.as_dict())
        return stats


def _calibration_task(campaign: Campaign, index: int) -> CalibrationTask:
    c = campaign.spec.calibration
    return CalibrationTask(str(campaign.family.path), campaign.family.sha256, campaign.seed,
                           index, c.rate_C_per_s, c.hold_s, c.settle_s, c.seed,
                           c.reversal_curves)


def _point_task(campaign: Campaign, p: Point, model_text: str, out: Path) -> PointTask:
    s = campaign.spec
    records = out / "records" / str(p.index) if s.keep_records else None
    return PointTask(str(campaign.family.path), campaign.family.sha256, campaign.seed, p.index,
                     p.id, p.experiment, p.controller, p.noise_seed,
                     tuple(sorted(dict(s.overrides.get(p.experiment, {})).items())),
                     model_text, str(records) if records else None)


def _take_group(queue: deque[Point], cals: dict[int, dict[str, Any]], size: int) -> list[Point]:
    """The first queued point and up to size - 1 others of its experiment, controller, seed."""
    first = queue.popleft()
    group, rest = [first], deque[Point]()
    while queue:
        p = queue.popleft()
        if (len(group) < size and (p.experiment, p.controller, p.noise_seed)
                == (first.experiment, first.controller, first.noise_seed)):
            group.append(p)
        else:
            rest.append(p)
    queue.extend(rest)
    return group


def _batch_task(campaign: Campaign, points: list[Point], models: list[str]) -> BatchTask:
    s = campaign.spec
    p0 = points[0]
    return BatchTask(str(campaign.family.path), campaign.family.sha256, campaign.seed,
                     tuple(p.index for p in points), tuple(p.id for p in points),
                     p0.experiment, p0.controller, p0.noise_seed,
                     tuple(sorted(dict(s.overrides.get(p0.experiment, {})).items())),
                     tuple(models))


def _failed_rows(points: Iterable[Point], cal: dict[str, Any]) -> list[dict[str, Any]]:
    from vo2rig.campaign.points import METRICS

    return [{"point": p.id, "outcome": "calibration-failed", "fault_code": None,
             "message": cal["error"], "ticks": 0, **dict.fromkeys(METRICS)} for p in points]


def _drive(campaign: Campaign, out: Path, pool: _Pool, done: dict[str, dict[str, Any]],
           cals: dict[int, dict[str, Any]], sink: TextIO, bar: Progress,
           cpu: list[float]) -> tuple[int, int]:
    """The scheduling loop: points first, calibrations as slots free up."""

    def record(row: dict[str, Any]) -> None:
        sink.write(json.dumps(row, sort_keys=True) + "\n")
        sink.flush()
        os.fsync(sink.fileno())
        done[row["point"]] = row
        bar.done += 1
        bar.new += 1

    point_queue: deque[Point] = deque()
    cal_queue: deque[int] = deque()
    for index in campaign.indices:
        missing = [p for p in campaign.points_of(index) if p.id not in done]
        if not missing:
            continue
        if index in cals:
            point_queue.extend(missing)
        else:
            cal_queue.append(index)
    inflight: dict[Any, tuple[str, Any]] = {}
    n_points = n_cals = 0
    batch = campaign.spec.engine == "batch"
    depth = 2 * pool.slots  # keep every worker busy with one task queued behind it
    while point_queue or cal_queue or inflight:
        while len(inflight) < depth and (point_queue or cal_queue):
            if point_queue and batch:
                if cal_queue or any(k == "calibration" for k, _ in inflight.values()):
                    # batches gather many draws: calibrate them all first
                    if not cal_queue:
                        break
                else:
                    group = _take_group(point_queue, cals, campaign.spec.batch_size)
                    ok = [p for p in group if cals[p.index]["ok"]]
                    for p in group:
                        if not cals[p.index]["ok"]:
                            record(_failed_rows([p], cals[p.index])[0])
                            n_points += 1
                    if ok:
                        inflight[pool.submit(run_batch_points, _batch_task(
                            campaign, ok, [cals[p.index]["model_text"] for p in ok]))] = (
                            "batch", ok)
                    continue
            if point_queue and not batch:
                p = point_queue.popleft()
                cal = cals[p.index]
                if not cal["ok"]:
                    for row in _failed_rows([p], cal):
                        record(row)
                    n_points += 1
                    continue
                inflight[pool.submit(run_point, _point_task(campaign, p, cal["model_text"],
                                                            out))] = ("point", p)
            else:
                index = cal_queue.popleft()
                inflight[pool.submit(calibrate_draw, _calibration_task(campaign, index))] = (
                    "calibration", index)
                bar.calibrating += 1
        bar.update()
        if not inflight:
            continue
        for fut in pool.wait_any(set(inflight)):
            kind, what = inflight.pop(fut)
            result = fut.result()
            cpu[0] += float(result.get("cpu_s") or 0.0)
            if kind == "calibration":
                atomic_write_json(out / "calibrations" / f"{what}.json", result)
                cals[what] = result
                n_cals += 1
                bar.calibrating -= 1
                # this draw's points go to the front: its model is fresh, finish it first
                point_queue.extendleft(reversed([p for p in campaign.points_of(what)
                                                 if p.id not in done]))
            elif kind == "batch":
                for row in result["rows"]:
                    record(row)
                    n_points += 1
            else:
                record(result)
                n_points += 1
        bar.update()
    return n_points, n_cals


def progress_stream(json_mode: bool) -> TextIO | None:
    """stderr when it is a terminal and the output is not JSON."""
    return sys.stderr if not json_mode and sys.stderr.isatty() else None
