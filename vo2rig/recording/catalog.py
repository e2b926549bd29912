"""The runs directory as a catalogue: listing records, telling live runs from dead ones,
marking interrupted records, discarding a record that never ran.

Used by the daemon (`runs` requests, start-up) and by `vo2rig runs` when no daemon
answers, so both show the same thing.

Live or dead: a record's writer holds an exclusive `flock` on its `.lock` file
until the final meta.json is written (see `writer`). A record whose meta.json
has no outcome is `running` while that lock is held and `interrupted` once it
can be taken: the kernel drops the lock when the writing process dies, by
SIGKILL, a crash or a power cut, so no PID file can go stale. The meta.json's
`owner` (pid, host, boot id) is kept for people, not used for the decision.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import errno
import fcntl
import os
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from vo2rig.config.schema import ConfigError
from vo2rig.recording.files import open_record_file, read_record_json
from vo2rig.recording.writer import LOCK_NAME, RESERVE_NAME, TMP_PREFIX, atomic_write_json

INTERRUPTED = "interrupted"
UNREADABLE = "unreadable"  # the outcome listed for a record whose meta.json cannot be read
_TAIL_BYTES = 4096  # enough for the last rows of samples.csv

Log = Callable[..., None]


def resolve_runs_dir(explicit: str | Path | None, configured: Path | None) -> Path:
    """--runs-dir/--out, else recording.runs_dir (resolved), else $STATE_DIRECTORY/runs,
    else ./runs: the same lookup for the daemon, `simulate` and `vo2rig runs`."""
    if explicit:
        return Path(explicit)
    if configured is not None:
        return configured
    state = os.environ.get("STATE_DIRECTORY")
    if state:
        return Path(state.split(":")[0]) / "runs"
    return Path("runs")


def owner() -> dict[str, Any]:
    """Who writes a record: for people reading meta.json (liveness is the lock)."""
    boot_id = None
    with contextlib.suppress(OSError):
        boot_id = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    return {"pid": os.getpid(), "host": os.uname().nodename, "boot_id": boot_id}


def is_live(run_dir: Path) -> bool:
    """True while a process holds the record's writer lock."""
    try:
        fd = os.open(run_dir / LOCK_NAME, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return False  # no lock file: no writer ever held one (or it is gone)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError as exc:
        return exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN)
    finally:
        os.close(fd)  # releases the shared lock if we got it
    return False


def _read_meta(run_dir: Path) -> dict[str, Any] | None:
    """meta.json; None when there is none; {UNREADABLE: reason} when it cannot be read
    (a symlink, which is never followed, or not a JSON object)."""
    try:
        meta = read_record_json(run_dir / "meta.json")
    except ConfigError as exc:
        return {UNREADABLE: str(exc)}
    if meta is None:
        return None
    return meta if isinstance(meta, dict) else {
        UNREADABLE: f"{run_dir / 'meta.json'}: corrupt: not a JSON object"}


def _record_names(runs_dir: Path) -> list[str]:
    """Run directory names, newest first (names begin with the UTC start time)."""
    try:
        entries = list(os.scandir(runs_dir))
    except FileNotFoundError:
        return []
    names = [e.name for e in entries
             if not e.name.startswith(".") and e.is_dir(follow_symlinks=False)]
    names.sort(reverse=True)
    return names


def outcome_of(run_dir: Path, meta: Mapping[str, Any]) -> str | None:
    """The recorded outcome; None while the run is live; `interrupted` when it died;
    `unreadable` when its meta.json cannot be read."""
    if UNREADABLE in meta:
        return UNREADABLE
    outcome = meta.get("outcome")
    if outcome is not None:
        return str(outcome)
    if is_live(run_dir):
        return None
    # the writer releases its lock only after the final meta.json: read it again
    outcome = (_read_meta(run_dir) or {}).get("outcome")
    return INTERRUPTED if outcome is None else str(outcome)


def summary(run_dir: Path, meta: Mapping[str, Any]) -> dict[str, Any]:
    """One line of the catalogue; a record whose meta.json cannot be read has the outcome
    `unreadable` and the reason under `unreadable` (none of its metadata is shown)."""
    if UNREADABLE in meta:
        return {"run_dir": str(run_dir), "run_id": run_dir.name, "experiment": None,
                "controller": None, "started": None, "ended": None, "outcome": UNREADABLE,
                "fault": None, UNREADABLE: str(meta[UNREADABLE])}
    return {
        "run_dir": str(run_dir), "run_id": run_dir.name,
        "experiment": (meta.get("experiment") or {}).get("name"),
        "controller": (meta.get("controller") or {}).get("name"),
        "started": meta.get("started"), "ended": meta.get("ended"),
        "outcome": outcome_of(run_dir, meta), "fault": meta.get("fault"),
    }


def list_runs(runs_dir: Path, limit: int | None = None, offset: int = 0,
              pending: Mapping[str, Mapping[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Run records newest first, `offset` skipped, at most `limit`.

    Only the page's meta.json files are read, so this costs the directory listing plus
    `limit` small reads however many records there are. `pending` overlays final metadata
    not yet on disk (run_id -> meta), as the daemon knows it while a full disk refuses it.
    """
    out: list[dict[str, Any]] = []
    skip = max(0, offset)
    if limit is not None and limit <= 0:
        return out
    for name in _record_names(runs_dir):
        d = runs_dir / name
        meta = None if skip else (pending or {}).get(name) or _read_meta(d)
        if skip or meta is None:
            # a record has meta.json or samples.csv (an empty name reservation, a stray
            # directory has neither); records skipped by the offset are only checked so
            if not any(os.path.lexists(d / n) for n in ("meta.json", "samples.csv")):
                continue
            if skip:
                skip -= 1
                continue
        out.append(summary(d, meta or {}))
        if limit is not None and len(out) >= limit:
            break
    return out


def last_sample_t_s(run_dir: Path) -> float | None:
    """t_s of the last complete row of samples.csv (reads only the file's tail)."""
    try:
        f = open_record_file(run_dir / "samples.csv")
        if f is None:
            return None
        with f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - _TAIL_BYTES))
            tail = f.read()
    except (OSError, ConfigError):
        return None
    lines = tail.split(b"\n")
    complete = lines[:-1]  # the text after the last newline is a torn row
    for line in reversed(complete):
        with contextlib.suppress(ValueError):
            return float(line.split(b",", 1)[0])
    return None


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")


def mark_interrupted(runs_dir: Path, log: Log | None = None) -> list[str]:
    """Give every dead record without an outcome the outcome `interrupted` (atomically).

    Also removes the hidden leftovers of record creations that died half-way. Returns
    the run ids marked."""
    log = log or (lambda event, **kw: None)
    marked: list[str] = []
    try:
        entries = list(os.scandir(runs_dir))
    except FileNotFoundError:
        return marked
    except OSError as exc:  # the daemon still starts; the journal says why nothing was marked
        log("record_io", error=f"{runs_dir}: cannot read the runs directory: {exc.strerror}")
        return marked
    for e in entries:
        d = Path(e.path)
        if e.name.startswith(TMP_PREFIX) and e.is_dir(follow_symlinks=False):
            if not is_live(d):
                shutil.rmtree(d, ignore_errors=True)
            continue
        if e.name.startswith(".") or not e.is_dir(follow_symlinks=False):
            continue
        meta = _read_meta(d)
        if meta is None or UNREADABLE in meta or meta.get("outcome") is not None or is_live(d):
            continue  # an unreadable meta.json is left as it is, for people to look at
        meta = _read_meta(d)  # read after the lock was free: final if the writer finished
        if meta is None or UNREADABLE in meta or meta.get("outcome") is not None:
            continue
        last_write = None
        with contextlib.suppress(OSError):
            mtime = (d / "samples.csv").stat().st_mtime
            last_write = dt.datetime.fromtimestamp(mtime, dt.UTC).isoformat(
                timespec="milliseconds")
        meta.update(outcome=INTERRUPTED, interrupted={
            "found": _now(), "last_sample_t_s": last_sample_t_s(d),
            "last_write": last_write,
            "reason": "the process writing the record died before it ended",
        })
        try:
            atomic_write_json(d / "meta.json", meta)
        except OSError as exc:
            log("record_io", run=e.name, error=f"cannot mark interrupted: {exc}")
            continue
        with contextlib.suppress(OSError):
            (d / RESERVE_NAME).unlink()
        marked.append(e.name)
        log("run_interrupted", run=e.name, last_sample_t_s=meta["interrupted"][
            "last_sample_t_s"])
    return marked


def discard(run_dir: Path) -> None:
    """Remove a record that never ran (its start was refused after creation)."""
    shutil.rmtree(run_dir, ignore_errors=True)
