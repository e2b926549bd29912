"""Running a campaign: local worker processes or a Dask cluster, resumable, one table.

Output directory (`--out`, else a new `campaigns/<UTC start>-<campaign>` reserved with
`mkdir`, `-2`, `-3`... when taken, so parallel campaigns never share one):

- `campaign.json`: the campaign's fingerprint (its file, the family and base rig, the
  experiment, sweep and controller files) and the resolved spec. A restart into the same
  directory with a different fingerprint is refused.
- `calibrations/<index>.json`: each draw's calibration (model file text, fit figures),
  written atomically once computed.
- `designs/<index>.json`: each draw's `cascade` design from that calibration (controller
  file text, robust-stability figures), atomically, once the draw has cascade points.
- `tmp/`: the tasks' temporary directories (run records, model files); whatever a killed
  campaign left there is removed when the next one starts in this directory.
- `points.jsonl`: one line per finished point, appended and fsynced as each arrives; a
  truncated last line (a kill mid-write) is dropped on restart.
- `results.csv`, `results.schema.json`, `summary.json`, `summary.md`, `figures/` at the end,
  from `points.jsonl` in the campaign's point order, so they are byte-identical whatever the
  worker count, the scheduler or the number of restarts.
- `timing.json`: wall time, workers, points/s of this invocation (the only run-dependent file).
- `.lock`: held (flock) by the running campaign: a second process on the same directory
  is refused.

A restart (`vo2rig campaign FILE --out DIR` again) computes only what is missing: draws
without a calibration or design, points without a line. The campaign file may have grown
meanwhile (more controllers, experiments, draws or noise seeds): the finished points are
kept as long as nothing they depend on changed (`vo2rig.campaign.spec`, `depends`).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import datetime as dt
import fcntl
import json
import math
import multiprocessing
import os
import shutil
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from vo2rig.campaign.points import (
    METRICS,
    PER_DRAW_DESIGN,
    TMP_PREFIX,
    BatchTask,
    CalibrationBatchTask,
    CalibrationTask,
    DesignTask,
    PointTask,
    calibrate_draw,
    calibrate_draws,
    design_draw,
    run_batch_points,
    run_point,
)
from vo2rig.campaign.spec import Campaign, Point, merge_depends
from vo2rig.config.schema import ConfigError, to_plain
from vo2rig.errors import Vo2rigError
from vo2rig.recording.writer import atomic_write_json, reserve_name


class CampaignBusy(Vo2rigError, RuntimeError):
    """Another process runs a campaign in that directory."""

    code = "campaign_busy"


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
        # here: distributed (the cluster extra) costs 1.1 s, only a Dask run needs it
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
    designing: int = 0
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
        cal += f", designing {self.designing}" if self.designing else ""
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
    designs_computed: int = 0

    @property
    def points_per_s(self) -> float:
        return self.points_computed / self.wall_s if self.wall_s > 0 else 0.0

    def as_dict(self) -> dict[str, Any]:
        return {"out": str(self.out), "points_total": self.points_total,
                "points_computed": self.points_computed, "points_resumed": self.points_resumed,
                "calibrations_computed": self.calibrations_computed,
                "designs_computed": self.designs_computed,
                "wall_s": round(self.wall_s, 3), "workers": self.workers,
                "scheduler": self.scheduler, "points_per_s": round(self.points_per_s, 4),
                "cpu_s": round(self.cpu_s, 3),
                "cpu_s_per_point": (round(self.cpu_s / self.points_computed, 4)
                                    if self.points_computed else None)}


def _prepare_out(campaign: Campaign, out: Path) -> dict[str, Any]:
    """Create `out` or check that it holds this campaign (or an earlier, smaller one); the
    directory's `depends` (what its points run with: each controller's engine)."""
    out.mkdir(parents=True, exist_ok=True)
    meta_path = out / "campaign.json"
    meta = {"campaign": str(campaign.path), "name": campaign.name,
            "fingerprint": campaign.fingerprint, "family": str(campaign.family.path),
            "family_sha256": campaign.family.sha256, "seed": campaign.seed,
            "seed_set": campaign.seed_set, "spec": to_plain(campaign.spec),
            "depends": campaign.depends}
    if meta_path.exists():
        try:
            old = json.loads(meta_path.read_text())
        except ValueError:
            old = {}
        # refuses (ConfigError) when something a finished point depends on changed
        meta["depends"] = merge_depends(campaign, old if isinstance(old, dict) else {},
                                        str(out))
        if meta != old:
            atomic_write_json(meta_path, meta)
    else:
        atomic_write_json(meta_path, meta)
    return meta["depends"]


def _clean_tmp(work: Path) -> None:
    """Remove the temporary directories a killed campaign left (only this runner's own)."""
    work.mkdir(exist_ok=True)
    for child in work.iterdir():
        if child.name.startswith(TMP_PREFIX) and child.is_dir():
            shutil.rmtree(child, ignore_errors=True)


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
    """Compute every missing calibration, design and point of `campaign` into `out`, then
    the tables."""
    # here: 0.1 s (numpy), only once the points are done
    from vo2rig.campaign.summary import write_outputs

    out.mkdir(parents=True, exist_ok=True)
    with _locked(out):
        depends = _prepare_out(campaign, out)
        started = time.monotonic()
        _clean_tmp(out / "tmp")
        cal_dir, design_dir = out / "calibrations", out / "designs"
        cal_dir.mkdir(exist_ok=True)
        points_path = out / "points.jsonl"
        done = read_points(points_path)
        engines = {name: str(dep.get("engine", "scalar"))
                   for name, dep in depends["controllers"].items()}
        state = _State(campaign, out, done, read_calibrations(cal_dir),
                       read_calibrations(design_dir), engines)
        resumed = sum(1 for p in campaign.points() if p.id in done)
        if pool is None:
            pool = DaskPool(scheduler) if scheduler else LocalPool(workers or os.cpu_count() or 1)
        bar = Progress(len(campaign.points()), resumed, progress)
        try:
            with points_path.open("a") as sink:
                _drive(state, pool, sink, bar)
        finally:
            pool.close()
            bar.finish()
        stats = RunStats(out, bar.total, state.n_points, resumed, state.n_cals,
                         time.monotonic() - started, pool.slots,
                         scheduler or "local", state.cpu_s, state.n_designs)
        write_outputs(campaign, out, read_points(points_path), read_calibrations(cal_dir),
                      figures=figures, designs=read_calibrations(design_dir))
        atomic_write_json(out / "timing.json", stats.as_dict())
        _clean_tmp(out / "tmp")
        return stats


def _calibration_task(campaign: Campaign, index: int,
                      work_dir: str | None = None) -> CalibrationTask:
    c, fam = campaign.spec.calibration, campaign.family
    return CalibrationTask(str(fam.path), fam.sha256, campaign.seed, index, c.rate_C_per_s,
                           c.hold_s, c.settle_s, c.seed, c.reversal_curves, work_dir,
                           c.adapt_peak)


def _take_group(queue: deque[Point], size: int) -> list[Point]:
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


def _failed_rows(points: Iterable[Point], outcome: str, message: str) -> list[dict[str, Any]]:
    return [{"point": p.id, "outcome": outcome, "fault_code": None, "message": message,
             "ticks": 0, **dict.fromkeys(METRICS)} for p in points]


@dataclass
class _State:
    """What the scheduling loop knows: finished points, calibrations, designs; the tasks."""

    campaign: Campaign
    out: Path
    done: dict[str, dict[str, Any]]
    cals: dict[int, dict[str, Any]]
    designs: dict[int, dict[str, Any]]
    # per controller, the engine its points run on (`depends`: a directory keeps the one its
    # points were computed with)
    engines: dict[str, str] = field(default_factory=dict)
    n_points: int = 0
    n_cals: int = 0
    n_designs: int = 0
    cpu_s: float = 0.0  # CPU time of the tasks computed now (the workers' process time)
    _batchable: dict[int, bool] = field(default_factory=dict)  # per draw, see batchable

    @property
    def work_dir(self) -> str:
        # absolute: a model file's path in it must not be read relative to the rig config
        return str((self.out / "tmp").resolve())

    def batchable(self, index: int) -> bool:
        """Whether the draw's rig has a batch form (`batch_modelled`: the film's structure
        has one and the film does not age)."""
        known = self._batchable.get(index)
        if known is None:
            # here: the batch plant costs 0.24 s, only a campaign with `engine: batch` asks
            from vo2rig.plant.batch import batch_modelled

            fam = self.campaign.family
            known = self._batchable[index] = batch_modelled(
                fam.apply(fam.draw(self.campaign.seed, index)).plant)
        return known

    def calibration_task(self, index: int) -> CalibrationTask:
        return _calibration_task(self.campaign, index, self.work_dir)

    def design_task(self, index: int) -> DesignTask:
        fam = self.campaign.family
        return DesignTask(str(fam.path), fam.sha256, self.campaign.seed, index,
                          self.cals[index]["model_text"], self.work_dir)

    def point_task(self, p: Point) -> PointTask:
        s, fam = self.campaign.spec, self.campaign.family
        records = self.out / "records" / str(p.index) if s.keep_records else None
        design = self.designs[p.index]["controller_text"] if p.controller in PER_DRAW_DESIGN \
            else None
        return PointTask(str(fam.path), fam.sha256, self.campaign.seed, p.index, p.id,
                         p.experiment, p.controller, p.noise_seed,
                         tuple(sorted(dict(s.overrides.get(p.experiment, {})).items())),
                         self.cals[p.index]["model_text"], str(records) if records else None,
                         design, self.work_dir)

    def batch_task(self, points: list[Point]) -> BatchTask:
        s, fam = self.campaign.spec, self.campaign.family
        p0 = points[0]
        designs = (tuple(self.designs[p.index]["controller_text"] for p in points)
                   if p0.controller in PER_DRAW_DESIGN else None)
        return BatchTask(str(fam.path), fam.sha256, self.campaign.seed,
                         tuple(p.index for p in points), tuple(p.id for p in points),
                         p0.experiment, p0.controller, p0.noise_seed,
                         tuple(sorted(dict(s.overrides.get(p0.experiment, {})).items())),
                         tuple(self.cals[p.index]["model_text"] for p in points), designs,
                         self.work_dir)


def _drive(st: _State, pool: _Pool, sink: TextIO, bar: Progress) -> None:
    """The scheduling loop: points first, then designs, then calibrations, as slots free up.

    A draw's points wait for its calibration, its `cascade` points for its design too. With
    `engine: batch` the draws are calibrated in batches too (up to `batch_size` draws a
    task, `calibrate_draws`), and the batch points wait until every draw is calibrated (a
    batch gathers many draws); `cascade`'s wait for their draws' designs too, and each
    batch point runs its own draw's design.
    """
    campaign = st.campaign
    batch = campaign.spec.engine == "batch"

    def record(row: dict[str, Any]) -> None:
        sink.write(json.dumps(row, sort_keys=True) + "\n")
        sink.flush()
        os.fsync(sink.fileno())
        st.done[row["point"]] = row
        st.n_points += 1
        bar.done += 1
        bar.new += 1

    def batched(p: Point) -> bool:
        # the batch engine runs what has a batch form: not a film structure the batch rig
        # does not model (vo2rig.plant.batch.batch_modelled), nor a controller this
        # directory's points ran scalar (`cascade` under `engine: batch` before its batch
        # form: `depends` keeps its engine)
        return (batch and st.engines.get(p.controller, "batch") == "batch"
                and st.batchable(p.index))

    scalar_queue: deque[Point] = deque()  # ready to run one at a time
    batch_queue: deque[Point] = deque()  # ready, for the batch engine
    cal_queue: deque[int] = deque()
    design_queue: deque[int] = deque()

    def queue(points: list[Point], front: bool) -> None:
        for q, ps in ((scalar_queue, [p for p in points if not batched(p)]),
                      (batch_queue, [p for p in points if batched(p)])):
            if front:  # a draw whose model is fresh: finish it first
                q.extendleft(reversed(ps))
            else:
                q.extend(ps)

    def release(index: int, front: bool) -> None:
        """The draw is calibrated: its points (and its design) go to their queues."""
        missing = [p for p in campaign.points_of(index) if p.id not in st.done]
        cal = st.cals[index]
        if not cal["ok"]:
            for row in _failed_rows(missing, "calibration-failed", cal["error"]):
                record(row)
            return
        later = [p for p in missing if p.controller in PER_DRAW_DESIGN]
        if later and index not in st.designs:
            design_queue.append(index)
            missing = [p for p in missing if p.controller not in PER_DRAW_DESIGN]
        elif later and not st.designs[index]["ok"]:
            for row in _failed_rows(later, "design-failed", st.designs[index]["error"]):
                record(row)
            missing = [p for p in missing if p.controller not in PER_DRAW_DESIGN]
        queue(missing, front)

    for index in campaign.indices:
        if all(p.id in st.done for p in campaign.points_of(index)):
            continue
        if index in st.cals:
            release(index, front=False)
        else:
            cal_queue.append(index)
    inflight: dict[Any, tuple[str, Any]] = {}
    depth = 2 * pool.slots  # keep every worker busy with one task queued behind it

    def calibrating() -> bool:
        return bool(cal_queue) or any(k == "calibration" for k, _ in inflight.values())

    while scalar_queue or batch_queue or cal_queue or design_queue or inflight:
        while len(inflight) < depth:
            if scalar_queue:
                p = scalar_queue.popleft()
                inflight[pool.submit(run_point, st.point_task(p))] = ("point", p)
            elif batch_queue and not calibrating():
                group = _take_group(batch_queue, campaign.spec.batch_size)
                inflight[pool.submit(run_batch_points, st.batch_task(group))] = ("batch", group)
            elif design_queue:
                index = design_queue.popleft()
                inflight[pool.submit(design_draw, st.design_task(index))] = ("design", index)
                bar.designing += 1
            elif cal_queue and batch and st.batchable(cal_queue[0]):
                # batches of up to batch_size draws, spread over the slots; a draw whose
                # film has no batch form stays in the queue, in order, and is calibrated on
                # its own (a family of several structures interleaves them)
                size = max(1, min(campaign.spec.batch_size,
                                  math.ceil(len(cal_queue) / pool.slots)))
                indices: list[int] = []
                alone: list[int] = []
                while cal_queue and len(indices) < size:
                    i = cal_queue.popleft()
                    (indices if st.batchable(i) else alone).append(i)
                cal_queue.extendleft(reversed(alone))
                inflight[pool.submit(calibrate_draws, CalibrationBatchTask(tuple(
                    st.calibration_task(i) for i in indices)))] = ("calibrations", indices)
                bar.calibrating += len(indices)
            elif cal_queue:
                index = cal_queue.popleft()
                inflight[pool.submit(calibrate_draw, st.calibration_task(index))] = (
                    "calibration", index)
                bar.calibrating += 1
            else:
                break
        bar.update()
        if not inflight:
            continue
        for fut in pool.wait_any(set(inflight)):
            kind, what = inflight.pop(fut)
            result = fut.result()
            st.cpu_s += float(result.get("cpu_s") or 0.0)
            if kind in ("calibration", "calibrations"):
                for cal in result["results"] if kind == "calibrations" else [result]:
                    index = int(cal["index"])
                    atomic_write_json(st.out / "calibrations" / f"{index}.json", cal)
                    st.cals[index] = cal
                    st.n_cals += 1
                    bar.calibrating -= 1
                    release(index, front=True)
            elif kind == "design":
                (st.out / "designs").mkdir(exist_ok=True)
                atomic_write_json(st.out / "designs" / f"{what}.json", result)
                st.designs[what] = result
                st.n_designs += 1
                bar.designing -= 1
                waiting = [p for p in campaign.points_of(what)
                           if p.controller in PER_DRAW_DESIGN and p.id not in st.done]
                if result["ok"]:
                    queue(waiting, front=True)
                else:
                    for row in _failed_rows(waiting, "design-failed", result["error"]):
                        record(row)
            elif kind == "batch":
                for row in result["rows"]:
                    record(row)
            else:
                record(result)
        bar.update()


def progress_stream(json_mode: bool) -> TextIO | None:
    """stderr when it is a terminal and the output is not JSON."""
    return sys.stderr if not json_mode and sys.stderr.isatty() else None
