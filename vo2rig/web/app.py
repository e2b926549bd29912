"""The HTTP side of `vo2rig web`: one page, its static files, a JSON API and a live stream.

Routes (all answers JSON except the page, its files, figures and the stream):
    GET  /                          the page (`static/index.html`)
    GET  /static/NAME               the page's script, style and the vendored uPlot
    GET  /api/status                the daemon's last status (polled by `DaemonLink`), plus
                                    remaining_s, whether the daemon answers and whether this
                                    browser may act (holds the token)
    GET  /api/stream                server-sent events: `tick` (one per loop tick, as the
                                    daemon's `subscribe` sends it) and `status` (on change)
    GET  /api/experiments           the experiment definitions with their parameters, each
                                    with its duration, peak, confirmation question and
                                    recommended controller (`panel`)
    GET  /api/experiments/NAME?set= one definition's profile with parameter overrides (`set`:
                                    a JSON object), checked as a start would check them
    GET  /api/panel                 what the page enables and draws: the loop's state table
                                    (which command each state accepts), the safety limits,
                                    the confirmation thresholds, the controllers' descriptions
    GET  /api/runs?limit=&offset=   the run records, newest first, read from the runs
                                    directory (works with the daemon down)
    GET  /api/runs/ID               one record: summary, meta.json, metrics.json, figure files
    GET  /api/runs/ID/samples       its samples, decimated to at most `max_points` rows
    GET  /api/runs/ID/samples.csv   its samples.csv as recorded, as a download
    GET  /api/runs/ID/record.nc     the record as one NetCDF4 file (`Run.to_netcdf`: units,
                                    long names, meta and config as attributes; needs the
                                    `data` extra)
    GET  /api/runs/ID/files/NAME    an image file of the record (.png or .svg)
    GET  /api/runs/ID/report.png    `vo2rig report`'s figure of the record (needs matplotlib)
    POST /api/start                 {"experiment", "controller"?, "set"?, "seed"?}
    POST /api/stop | abort | reset
    POST /api/set                   {"value", "tolerance_um"?, "tolerance_C"?}: a hold run's
                                    new setpoint (refused outside one, or out of range)

Every refusal and error is a 4xx (or 5xx for the daemon's own trouble) with
`{"error": {"code", "message"}}`: no traceback ever reaches a client.
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib.util
import json
import math
import re
import sys
import tempfile
import threading
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import FileResponse, RedirectResponse, Response, StreamingResponse
from starlette.responses import JSONResponse as _JSONResponse
from starlette.routing import Route
from starlette.types import ASGIApp, Receive, Scope, Send

from vo2rig.api.errors import RecordUnreadable
from vo2rig.api.records import open_run
from vo2rig.config.rig import ViewConfig
from vo2rig.config.schema import ConfigError
from vo2rig.daemon.client import ClientError
from vo2rig.experiments.definitions import available, load_experiment
from vo2rig.experiments.report import report_figure
from vo2rig.recording import load_run
from vo2rig.recording.catalog import UNREADABLE, list_runs, resolve_runs_dir, summary
from vo2rig.recording.files import is_record_file, read_record_bytes, read_record_json
from vo2rig.web.link import DaemonLink
from vo2rig.web.panel import (
    controller_descriptions,
    experiment_profile,
    metrics_note,
    recommendation,
    request_table,
)
from vo2rig.web.security import COOKIE, Guard, Refused, lower_headers

STATIC_DIR = Path(__file__).parent / "static"
STATIC = {  # name -> media type: nothing else under static/ is served
    "app.js": "text/javascript; charset=utf-8",
    "setpoint.js": "text/javascript; charset=utf-8",  # the hold run's setpoint box
    "app.css": "text/css; charset=utf-8",
    "vendor/uplot/uPlot.iife.min.js": "text/javascript; charset=utf-8",
    "vendor/uplot/uPlot.min.css": "text/css; charset=utf-8",
    "vendor/uplot/LICENSE": "text/plain; charset=utf-8",
}
MAX_BODY_BYTES = 16 * 1024
MAX_STREAMS = 16  # browsers watching at once without the token (with --read-only-open)
TOKEN_STREAMS = 4  # kept beyond those for browsers with the token: a crowd never locks it out
# ticks buffered per browser (a minute at 8 Hz) before it is dropped; a browser that takes
# no data at all is dropped sooner, by its connection (vo2rig.web.connections)
_STREAM_QUEUE = 512
_KEEPALIVE_S = 15.0
_STATUS_CHECK_S = 0.25
RUN_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,199}")
FILE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,199}\.(png|svg)")
_MEDIA = {"png": "image/png", "svg": "image/svg+xml"}
# the daemon's error codes as HTTP statuses
HTTP_FOR_CODE = {
    "bad_request": 400, "too_large": 413, "invalid_parameter": 400,
    "unknown_experiment": 404, "unknown_controller": 404, "unknown_command": 400,
    "busy": 409, "faulted": 409, "not_running": 409, "not_hold": 409,
    "daemon_down": 503, "too_many_clients": 503, "record_io": 507, "internal": 502,
}
# The codes of the live view's own refusals; a daemon's refusal passes through with its own
# code and the status HTTP_FOR_CODE gives it. The troubleshooting page
# (docs/howto/troubleshooting.md) explains each, and a test checks every code this package
# hands to Refused or problem against this list.
WEB_CODES = (
    "bad_host", "cross_origin", "token_required", "bad_token", "bad_request", "too_large",
    "not_found", "method_not_allowed", "unknown_run", "unknown_experiment", "invalid_parameter",
    "bad_record", "no_matplotlib", "no_netcdf",
    "too_many_streams", "record_io", "daemon_error", "internal",
)
_START_KEYS = {"experiment": (str,), "controller": (str, type(None)),
               "set": (dict, type(None)), "seed": (int, type(None))}
# POST /api/set: a hold run's new setpoint (the daemon's `set`, docs/howto/hold-and-set.md)
_SET_KEYS = {"value": (int, float), "tolerance_um": (int, float, type(None)),
             "tolerance_C": (int, float, type(None))}


@dataclass
class Settings:
    socket_path: Path
    guard: Guard
    runs_dir: Path | None = None  # None: the daemon's (from its status), else ./runs
    experiments_dir: Path | tuple[Path, ...] | None = None
    config_error: str | None = None  # why no experiment list (the config did not load)
    rig: Any = None  # the config's ViewConfig (limits, loop period, `web:`); None: defaults
    controller_dirs: tuple[Path, ...] = ()  # where saved controllers are looked for
    # the calibration's (deflection_um, temperature_C) branch-average curve, if there is one
    curve: tuple[Any, Any] | None = None
    # what this rig can follow (`vo2rig.experiments.reach.RigReach`); None: not predicted
    reach: Any = None

    def rig_or_default(self) -> Any:
        if self.rig is None:
            self.rig = ViewConfig()
        return self.rig


def finite(x: Any) -> Any:
    """`x` with every NaN or infinity made null (metrics.json may hold NaN; JSON has none)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [finite(v) for v in x]
    return x


class JSONResponse(_JSONResponse):
    def render(self, content: Any) -> bytes:
        return json.dumps(finite(content), ensure_ascii=False, allow_nan=False,
                          separators=(",", ":")).encode("utf-8")


def problem(status: int, code: str, message: str) -> JSONResponse:
    return JSONResponse({"error": {"code": code, "message": message}}, status_code=status)


class GuardMiddleware:
    """Host, Origin and token checks before any route (see `security`)."""

    def __init__(self, app: ASGIApp, guard: Guard) -> None:
        self.app = app
        self.guard = guard

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        request = Request(scope)
        headers = lower_headers(scope["headers"])
        g = self.guard
        try:
            g.check_host(headers)
            g.check_origin(headers)
            token, how = g.presented(headers, request.cookies, request.query_params)
            act = scope["method"] not in ("GET", "HEAD")
            authorized = g.authorize(token, how, headers, act)
        except Refused as exc:
            await problem(exc.status, exc.code, exc.message)(scope, receive, send)
            return
        scope.setdefault("state", {})["authorized"] = authorized
        if how == "query" and scope["path"] == "/":
            # the printed URL: keep the token in a cookie and out of the address bar
            response = RedirectResponse("/", status_code=303)
            response.set_cookie(COOKIE, str(token), httponly=True, samesite="strict")
            await response(scope, receive, send)
            return
        await self.app(scope, receive, send)


class Hub:
    """Ticks from the link's thread to every browser's queue on the event loop."""

    def __init__(self) -> None:
        self.loop: asyncio.AbstractEventLoop | None = None
        self.queues: set[asyncio.Queue[dict[str, Any] | None]] = set()

    def from_thread(self, line: dict[str, Any]) -> None:
        loop = self.loop
        if loop is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
                loop.call_soon_threadsafe(self._deliver, line)

    def _deliver(self, line: dict[str, Any]) -> None:
        for q in list(self.queues):
            try:
                q.put_nowait(line)
            except asyncio.QueueFull:  # a browser not reading: end its stream (it reconnects)
                self.queues.discard(q)
                with contextlib.suppress(asyncio.QueueFull):
                    q.get_nowait()
                    q.put_nowait(None)


def status_body(link: DaemonLink, authorized: bool) -> dict[str, Any]:
    s = link.status
    remaining = None
    if s is not None:
        elapsed, progress = s.get("elapsed_s"), s.get("progress")
        if isinstance(elapsed, int | float) and isinstance(progress, int | float) and \
                progress > 0 and s.get("experiment"):
            remaining = max(0.0, elapsed / progress - elapsed)
    return {"daemon": "down" if s is None else "up", "down_reason": link.down, "status": s,
            "remaining_s": remaining, "can_act": authorized}


def _plain(x: Any) -> Any:
    if isinstance(x, tuple | list):
        return [_plain(v) for v in x]
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    return x


def list_experiments(directory: Path | tuple[Path, ...] | None,
                     config_error: str | None, rig: Any = None,
                     curve: tuple[Any, Any] | None = None, reach: Any = None) -> dict[str, Any]:
    if directory is None:
        return {"experiments": [], "error": config_error or "no experiments directory"}
    if rig is None:
        rig = ViewConfig()
    out: list[dict[str, Any]] = []
    for name in available(directory):
        try:
            e = load_experiment(directory, name)
            profile = experiment_profile(e, rig.loop.period_s, rig.web.confirm_longer_than_s,
                                         rig.web.confirm_above_C, curve, reach)
        except (ConfigError, ValueError) as exc:
            out.append({"name": name, "error": str(exc)})
            continue
        out.append({"name": name, "kind": e.kind, "description": " ".join(e.description.split()),
                    "controllers": list(e.controllers),
                    "default_controller": e.default_controller,
                    "recommended": recommendation(e),
                    "params": _plain(e.plain_params()), **profile})
    return {"experiments": out, "error": None}


def panel_body(settings: Settings) -> dict[str, Any]:
    rig = settings.rig_or_default()
    safety = rig.safety
    return {**request_table(),
            "limits": {"current_A": safety.current_limit_A,
                       "temperature_min_C": safety.temperature_min_C,
                       "temperature_max_C": safety.temperature_max_C},
            "confirm": {"longer_than_s": rig.web.confirm_longer_than_s,
                        "above_C": rig.web.confirm_above_C},
            "period_s": rig.loop.period_s,
            "controllers": controller_descriptions(settings.controller_dirs)}


def _decimate(columns: dict[str, Any], max_points: int) -> dict[str, list[float | None]]:
    n = len(next(iter(columns.values()), []))
    step = max(1, -(-n // max_points))
    out: dict[str, list[float | None]] = {}
    for name, col in columns.items():
        arr = np.asarray(col, dtype=float)[::step]
        out[name] = [None if not np.isfinite(v) else float(v) for v in arr]
    return out


class ReportCache:
    """`vo2rig report`'s figures by (run id, samples.csv mtime): drawn once, kept for 32 runs."""

    SIZE = 32

    def __init__(self) -> None:
        self.lock = threading.Lock()  # matplotlib draws one figure at a time
        self.pngs: dict[tuple[str, float], bytes] = {}

    def png(self, d: Path) -> bytes:
        if importlib.util.find_spec("matplotlib") is None:
            raise Refused(404, "no_matplotlib", "the report figure needs matplotlib: pip "
                          "install 'vo2rig[plot]'")
        try:
            key = (d.name, (d / "samples.csv").lstat().st_mtime)
        except OSError:
            raise Refused(404, "bad_record", f"run {d.name} has no samples.csv") from None
        with self.lock:
            if key not in self.pngs:
                with tempfile.TemporaryDirectory() as tmp:
                    out = Path(tmp) / "report.png"
                    try:
                        report_figure([d], out, title=d.name)
                    except ConfigError as exc:
                        raise Refused(422, "bad_record", str(exc)) from None
                    except KeyError as exc:  # a record of another version or a stray file
                        raise Refused(422, "bad_record", f"run {d.name}: samples.csv has no "
                                      f"column {exc}") from None
                    if len(self.pngs) >= self.SIZE:
                        self.pngs.pop(next(iter(self.pngs)))
                    self.pngs[key] = out.read_bytes()
            return self.pngs[key]


# -- what the endpoints read from `app.state` (set by `create_app`) ------------------------------

def _settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


def _link(request: Request) -> DaemonLink:
    link: DaemonLink = request.app.state.link
    return link


def _hub(request: Request) -> Hub:
    hub: Hub = request.app.state.hub
    return hub


def runs_dir(settings: Settings, link: DaemonLink) -> Path:
    """The runs directory: the configured one, else the daemon's (its last run's parent), else
    ./runs."""
    if settings.runs_dir is not None:
        return settings.runs_dir
    last = (link.status or {}).get("run_dir")
    if last:
        return Path(last).parent
    return resolve_runs_dir(None, None)


def record_dir(request: Request) -> Path:
    """The record directory the path's `run_id` names, or a 400/404 refusal."""
    run_id = request.path_params["run_id"]
    if not RUN_ID.fullmatch(run_id) or ".." in run_id:
        raise Refused(400, "bad_request", "a run id is letters, digits and _ . + - "
                      "(at most 200), as the run list gives it")
    base = runs_dir(_settings(request), _link(request))
    d = base / run_id
    if d.is_symlink() or not d.is_dir() or d.resolve().parent != base.resolve():
        raise Refused(404, "unknown_run", f"no run {run_id!r} in {base}")
    return d


def _int_query(request: Request, key: str, default: int, lo: int, hi: int) -> int:
    text = request.query_params.get(key)
    if text is None:
        return default
    if not re.fullmatch(r"[0-9]{1,9}", text) or not lo <= int(text) <= hi:
        raise Refused(400, "bad_request", f"{key} must be a whole number {lo}..{hi}")
    return int(text)


# -- the page and the live state ---------------------------------------------------------------

async def page(request: Request) -> Response:
    return FileResponse(STATIC_DIR / "index.html", media_type="text/html; charset=utf-8",
                        headers={"Cache-Control": "no-store"})


async def static(request: Request) -> Response:
    name = request.path_params["name"]
    if name not in STATIC:
        raise Refused(404, "not_found", f"no static file {name[:80]!r}")
    return FileResponse(STATIC_DIR / name, media_type=STATIC[name],
                        headers={"Cache-Control": "no-cache"})


async def status(request: Request) -> Response:
    return JSONResponse(status_body(_link(request), request.state.authorized))


async def stream(request: Request) -> Response:
    # a stream without the token exists only with --read-only-open (the guard refuses it
    # otherwise); those take at most MAX_STREAMS, the token's streams TOKEN_STREAMS more
    authorized = request.state.authorized
    hub, link = _hub(request), _link(request)
    held = len(hub.queues)
    if held >= MAX_STREAMS + TOKEN_STREAMS or (held >= MAX_STREAMS and not authorized):
        more = "" if authorized else (f" (the {TOKEN_STREAMS} kept for browsers with the "
                                      "token are not for read-only viewing)")
        raise Refused(503, "too_many_streams", f"{held} browsers are watching{more}; "
                      "close one and reload")
    q: asyncio.Queue[dict[str, Any] | None] = asyncio.Queue(maxsize=_STREAM_QUEUE)
    hub.queues.add(q)
    return StreamingResponse(_events(hub, link, q, authorized), media_type="text/event-stream",
                             headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"})


async def _events(hub: Hub, link: DaemonLink, q: asyncio.Queue[dict[str, Any] | None],
                  authorized: bool) -> AsyncIterator[bytes]:
    """One browser's event stream: `status` on change, `tick` per tick, a keepalive comment."""
    seq = -1
    idle = 0.0
    try:
        while True:
            if link.status_seq != seq:
                seq = link.status_seq
                body = json.dumps(finite(status_body(link, authorized)), allow_nan=False)
                yield f"event: status\ndata: {body}\n\n".encode()
            try:
                line = await asyncio.wait_for(q.get(), _STATUS_CHECK_S)
            except TimeoutError:
                idle += _STATUS_CHECK_S
                if idle >= _KEEPALIVE_S:
                    idle = 0.0
                    yield b": keepalive\n\n"
                continue
            if line is None:
                return  # fell behind: the browser's EventSource reconnects
            idle = 0.0
            tick = json.dumps(finite(line), allow_nan=False)
            yield f"event: tick\ndata: {tick}\n\n".encode()
    finally:
        hub.queues.discard(q)


# -- experiments and the panel -------------------------------------------------------------------

async def experiments(request: Request) -> Response:
    settings = _settings(request)
    body = await run_in_threadpool(list_experiments, settings.experiments_dir,
                                   settings.config_error, settings.rig_or_default(),
                                   settings.curve, settings.reach)
    return JSONResponse(body)


def experiment_body(settings: Settings, name: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """One definition's profile with `overrides`, checked as a start would check them."""
    if settings.experiments_dir is None:
        raise Refused(404, "unknown_experiment", settings.config_error or
                      "no experiments directory")
    rig = settings.rig_or_default()
    try:
        e = load_experiment(settings.experiments_dir, name, overrides or None)
        return {"name": e.name, **experiment_profile(
            e, rig.loop.period_s, rig.web.confirm_longer_than_s, rig.web.confirm_above_C,
            settings.curve, settings.reach)}
    except ConfigError as exc:
        code = exc.code  # unknown_experiment, or invalid_parameter for a bad value
        raise Refused(HTTP_FOR_CODE.get(code, 400), code, str(exc)) from None
    except ValueError as exc:  # a program that cannot be built from these parameters
        raise Refused(400, "invalid_parameter", f"{name}: {exc}") from None


async def profile(request: Request) -> Response:
    text = request.query_params.get("set") or "{}"
    if len(text) > MAX_BODY_BYTES:
        raise Refused(413, "too_large", f"set: over {MAX_BODY_BYTES} bytes")
    overrides = json_object(text, "set: not JSON", "set: expected a JSON object of parameters")
    body = await run_in_threadpool(experiment_body, _settings(request),
                                   request.path_params["name"], overrides)
    return JSONResponse(body)


async def panel(request: Request) -> Response:
    return JSONResponse(await run_in_threadpool(panel_body, _settings(request)))


# -- run records -------------------------------------------------------------------------------

async def runs(request: Request) -> Response:
    limit = _int_query(request, "limit", 50, 1, 500)
    offset = _int_query(request, "offset", 0, 0, 10**9)
    base = runs_dir(_settings(request), _link(request))
    try:
        page_ = await run_in_threadpool(list_runs, base, limit + 1, offset)
    except OSError as exc:
        raise Refused(500, "record_io", f"{base}: cannot read the runs directory: "
                      f"{exc.strerror}") from None
    return JSONResponse({"runs_dir": str(base), "runs": page_[:limit], "offset": offset,
                         "next_offset": offset + limit if len(page_) > limit else None})


def _read_json(path: Path) -> Any:
    try:
        return read_record_json(path)
    except ConfigError as exc:  # a symlink (never followed), not JSON
        return {"unreadable": f"{path.name}: {exc.detail}"}


def run_detail_body(settings: Settings, d: Path) -> dict[str, Any]:
    """One record: summary, meta.json, metrics.json (with its note), its figure files."""
    meta = _read_json(d / "meta.json")
    meta = meta if isinstance(meta, dict) else {UNREADABLE: "meta.json: not a JSON object"}
    figures = sorted(p.name for p in d.iterdir()
                     if FILE_NAME.fullmatch(p.name) and is_record_file(p))
    metrics = _read_json(d / "metrics.json")
    if not (d / "metrics.json").exists():
        metrics = None
    head = summary(d, meta)
    period = (meta.get("loop") or {}).get("period_s") if isinstance(
        meta.get("loop"), dict) else None
    if not isinstance(period, int | float):
        period = settings.rig_or_default().loop.period_s
    return {"summary": head, "meta": meta, "metrics": metrics,
            "metrics_note": metrics_note(metrics, head.get("outcome"), float(period)),
            "figures": figures,
            "has_samples": is_record_file(d / "samples.csv"),
            "report": importlib.util.find_spec("matplotlib") is not None}


async def run_detail(request: Request) -> Response:
    d = record_dir(request)
    return JSONResponse(await run_in_threadpool(run_detail_body, _settings(request), d))


def samples_body(d: Path, max_points: int) -> dict[str, Any]:
    """A record's samples, decimated to at most `max_points` rows, time from 0."""
    try:
        data = load_run(d)
    except ConfigError as exc:
        raise Refused(404 if "no samples.csv" in str(exc) else 422, "bad_record",
                      str(exc)) from None
    cols = dict(data.samples)
    if "t_s" in cols and len(cols["t_s"]):
        cols["t_s"] = cols["t_s"] - cols["t_s"][0]
    mode = None
    prog = (data.meta.get("experiment") or {}).get("mode") or data.meta.get("mode")
    if isinstance(prog, str):
        mode = prog
    return {"rows": len(data), "mode": mode, "columns": _decimate(cols, max_points)}


async def run_samples(request: Request) -> Response:
    d = record_dir(request)
    max_points = _int_query(request, "max_points", 4000, 10, 100_000)
    return JSONResponse(await run_in_threadpool(samples_body, d, max_points))


def _samples_csv(d: Path) -> bytes:
    try:
        data = read_record_bytes(d / "samples.csv")  # a symlink is refused, never followed
    except ConfigError as exc:
        raise Refused(404, "bad_record", f"run {d.name}: samples.csv: {exc.detail}") from None
    if data is None:
        raise Refused(404, "bad_record", f"run {d.name} has no samples.csv")
    return data


async def run_samples_csv(request: Request) -> Response:
    d = record_dir(request)
    data = await run_in_threadpool(_samples_csv, d)
    return Response(data, media_type="text/csv; charset=utf-8", headers={
        "Content-Disposition": f'attachment; filename="{d.name}-samples.csv"',
        "Cache-Control": "no-cache"})


def _netcdf(d: Path) -> bytes:
    if importlib.util.find_spec("h5netcdf") is None or importlib.util.find_spec(
            "xarray") is None:
        raise Refused(404, "no_netcdf", "the NetCDF download needs xarray and h5netcdf: "
                      "pip install 'vo2rig[data]'")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "record.nc"
        try:
            open_run(d).to_netcdf(out)  # reads through the no-symlink record reader
        except RecordUnreadable as exc:
            raise Refused(422, "bad_record", str(exc)) from None
        return out.read_bytes()


async def run_netcdf(request: Request) -> Response:
    d = record_dir(request)
    data = await run_in_threadpool(_netcdf, d)
    return Response(data, media_type="application/x-netcdf", headers={
        "Content-Disposition": f'attachment; filename="{d.name}.nc"',
        "Cache-Control": "no-cache"})


async def run_report(request: Request) -> Response:
    d = record_dir(request)
    reports: ReportCache = request.app.state.reports
    png = await run_in_threadpool(reports.png, d)
    return Response(png, media_type="image/png", headers={"Cache-Control": "no-cache"})


def _figure(d: Path, name: str) -> bytes:
    try:
        data = read_record_bytes(d / name)  # a symlink is refused, never followed
    except ConfigError as exc:
        raise Refused(404, "not_found", f"figure {name} in run {d.name}: "
                      f"{exc.detail}") from None
    if data is None:
        raise Refused(404, "not_found", f"no figure {name!r} in run {d.name}")
    return data


async def run_file(request: Request) -> Response:
    d = record_dir(request)
    name = request.path_params["name"]
    m = FILE_NAME.fullmatch(name)
    if not m:
        raise Refused(404, "not_found", f"no figure {name[:80]!r} in run {d.name}")
    data = await run_in_threadpool(_figure, d, name)
    return Response(data, media_type=_MEDIA[m.group(1)])


# -- commands to the daemon ------------------------------------------------------------------

async def _body(request: Request) -> dict[str, Any]:
    size = request.headers.get("content-length")
    if size is not None and (not size.isdigit() or int(size) > MAX_BODY_BYTES):
        raise Refused(413, "too_large", f"request body over {MAX_BODY_BYTES} bytes")
    raw = b""
    async for chunk in request.stream():
        raw += chunk
        if len(raw) > MAX_BODY_BYTES:
            raise Refused(413, "too_large", f"request body over {MAX_BODY_BYTES} bytes")
    if not raw.strip():
        return {}
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype != "application/json":
        raise Refused(415, "bad_request", "the body must be JSON (Content-Type: "
                      "application/json)")
    return json_object(raw, "the body is not JSON", "the body must be a JSON object")


def json_object(text: str | bytes, not_json: str, not_object: str) -> dict[str, Any]:
    """`text` parsed as a JSON object, else a 400 refusal: `not_json` (with the parser's
    reason) or `not_object`."""
    try:
        value = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise Refused(400, "bad_request", f"{not_json}: {exc}") from None
    if not isinstance(value, dict):
        raise Refused(400, "bad_request", not_object)
    return value


async def command(request: Request) -> Response:
    cmd = request.path_params["cmd"]
    body = await _body(request)
    args: dict[str, Any] = {}
    if cmd == "start":
        args = _start_args(body)
    elif cmd == "set":
        args = _set_args(body)
    elif body:
        raise Refused(400, "bad_request", f"{cmd} takes no arguments")
    try:
        reply = await run_in_threadpool(_link(request).request, cmd, **args)
    except ClientError as exc:
        raise Refused(HTTP_FOR_CODE.get(exc.code, 502), exc.code or "daemon_error",
                      str(exc)) from None
    return JSONResponse(reply)


# -- errors ------------------------------------------------------------------------------------

async def refused(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, Refused)
    return problem(exc.status, exc.code, exc.message)


async def http_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, HTTPException)
    code = {404: "not_found", 405: "method_not_allowed"}.get(exc.status_code, "bad_request")
    message = {404: f"no such page or API: {request.url.path[:100]}",
               405: f"{request.method} is not allowed on {request.url.path[:100]}"}.get(
        exc.status_code, str(exc.detail))
    return problem(exc.status_code, code, message)


async def crashed(request: Request, exc: Exception) -> Response:
    print(f"vo2rig web: {request.method} {request.url.path}: {type(exc).__name__}: {exc}",
          file=sys.stderr)
    return problem(500, "internal", f"internal error ({type(exc).__name__}); see the "
                   "server's log")


@contextlib.asynccontextmanager
async def lifespan(app: Starlette) -> AsyncIterator[None]:
    hub: Hub = app.state.hub
    hub.loop = asyncio.get_running_loop()
    yield
    hub.loop = None
    for q in list(hub.queues):
        with contextlib.suppress(asyncio.QueueFull):
            q.put_nowait(None)


# -- wiring ------------------------------------------------------------------------------------

COMMANDS = ("start", "stop", "abort", "reset", "set")


def create_app(settings: Settings, link: DaemonLink) -> Starlette:
    """The live view's app: the routes above over `settings` and `link` (in `app.state`)."""
    routes = [
        Route("/", page, methods=["GET"]),
        Route("/static/{name:path}", static, methods=["GET"]),
        Route("/api/status", status, methods=["GET"]),
        Route("/api/stream", stream, methods=["GET"]),
        Route("/api/experiments", experiments, methods=["GET"]),
        Route("/api/experiments/{name}", profile, methods=["GET"]),
        Route("/api/panel", panel, methods=["GET"]),
        Route("/api/runs", runs, methods=["GET"]),
        Route("/api/runs/{run_id}", run_detail, methods=["GET"]),
        Route("/api/runs/{run_id}/samples", run_samples, methods=["GET"]),
        Route("/api/runs/{run_id}/samples.csv", run_samples_csv, methods=["GET"]),
        Route("/api/runs/{run_id}/record.nc", run_netcdf, methods=["GET"]),
        Route("/api/runs/{run_id}/files/{name}", run_file, methods=["GET"]),
        Route("/api/runs/{run_id}/report.png", run_report, methods=["GET"]),
        Route("/api/{cmd:str}", _only(COMMANDS, command), methods=["POST"]),
    ]
    handlers: dict[Any, Callable[[Request, Exception], Awaitable[Response]]] = {
        Refused: refused, HTTPException: http_error, Exception: crashed}
    app = Starlette(routes=routes, exception_handlers=handlers, lifespan=lifespan)
    hub = Hub()
    link.add_listener(hub.from_thread)
    app.state.settings = settings
    app.state.link = link
    app.state.hub = hub
    app.state.reports = ReportCache()
    app.add_middleware(GuardMiddleware, guard=settings.guard)
    return app


def _start_args(body: dict[str, Any]) -> dict[str, Any]:
    """POST /api/start's body checked: known fields of the right types, an experiment named."""
    for key, value in body.items():
        if key not in _START_KEYS:
            raise Refused(400, "bad_request", f"start: unknown field {key[:40]!r} "
                          f"(expected {', '.join(_START_KEYS)})")
        if isinstance(value, bool) or not isinstance(value, _START_KEYS[key]):
            raise Refused(400, "bad_request", f"start: {key} has the wrong type")
    if not isinstance(body.get("experiment"), str):
        raise Refused(400, "bad_request", "start: missing 'experiment' (a name)")
    return {k: body.get(k) for k in _START_KEYS}


def _set_args(body: dict[str, Any]) -> dict[str, Any]:
    """POST /api/set's body checked as the socket checks it: a finite `value`, optionally
    one tolerance."""
    for key, value in body.items():
        if key not in _SET_KEYS:
            raise Refused(400, "bad_request", f"set: unknown field {key[:40]!r} "
                          f"(expected {', '.join(_SET_KEYS)})")
        if isinstance(value, bool) or not isinstance(value, _SET_KEYS[key]) or (
                isinstance(value, float) and not math.isfinite(value)):
            raise Refused(400, "bad_request", f"set: {key} must be a number")
    if "value" not in body:
        raise Refused(400, "bad_request", "set: missing 'value' (the setpoint)")
    return {k: body.get(k) for k in _SET_KEYS}


def _only(names: tuple[str, ...], endpoint: Callable[[Request], Awaitable[Response]]
          ) -> Callable[[Request], Awaitable[Response]]:
    async def wrapped(request: Request) -> Response:
        if request.path_params["cmd"] not in names:
            raise Refused(404, "not_found", f"no command {request.path_params['cmd'][:40]!r} "
                          f"(expected one of {', '.join(names)})")
        return await endpoint(request)

    return wrapped
