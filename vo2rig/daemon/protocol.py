"""The control socket's protocol: newline-delimited JSON, one request -> one reply.

Request:  {"cmd": NAME, ...arguments}\\n      (at most MAX_REQUEST_BYTES)
Reply:    {"ok": true, ...result}\\n   or   {"ok": false, "error": {"code": C, "message": M}}\\n

Commands and their arguments:
    status                       -> state, experiment, controller, run_dir, elapsed_s,
                                    progress, last {...}, loop {...}, fault
    start   experiment: str, controller: str | null, set: {key: value} | null, seed: int | null
    stop | abort | reset         -> state
    runs    limit, offset: int | null -> runs: [{run_dir, experiment, controller, outcome, ...}]
    subscribe                    -> {"ok": true, "subscribed": true}, then one line per tick:
                                    {"t_s", "reference", "deflection_self_um",
                                     "deflection_actual_um", "temperature_C", "current_A",
                                     "state"} until the client disconnects

Error codes: bad_request, too_large, unknown_command, unknown_experiment,
unknown_controller, invalid_parameter, busy, faulted, not_running, record_io, internal.
"""

from __future__ import annotations

import json
from typing import Any

MAX_REQUEST_BYTES = 16 * 1024

COMMANDS: dict[str, dict[str, tuple[type, ...]]] = {
    "status": {},
    "start": {"experiment": (str,), "controller": (str, type(None)), "set": (dict, type(None)),
              "seed": (int, type(None))},
    "stop": {},
    "abort": {},
    "reset": {},
    "runs": {"limit": (int, type(None)), "offset": (int, type(None))},
    "subscribe": {},
}
REQUIRED = {"start": ("experiment",)}


class ProtocolError(Exception):
    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


def parse_request(line: bytes) -> dict[str, Any]:
    if len(line) > MAX_REQUEST_BYTES:
        raise ProtocolError("too_large", f"request over {MAX_REQUEST_BYTES} bytes")
    try:
        req = json.loads(line)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProtocolError("bad_request", f"not JSON: {exc}") from None
    if not isinstance(req, dict):
        raise ProtocolError("bad_request", "expected a JSON object")
    cmd = req.get("cmd")
    if not isinstance(cmd, str):
        raise ProtocolError("bad_request", "missing 'cmd' (a string)")
    if cmd not in COMMANDS:
        raise ProtocolError("unknown_command",
                            f"unknown command {cmd!r} (expected one of {', '.join(COMMANDS)})")
    spec = COMMANDS[cmd]
    for key, value in req.items():
        if key == "cmd":
            continue
        if key not in spec:
            raise ProtocolError("bad_request", f"{cmd}: unknown argument {key!r}")
        if isinstance(value, bool) and bool not in spec[key] or not isinstance(value, spec[key]):
            names = " or ".join("null" if t is type(None) else t.__name__ for t in spec[key])
            raise ProtocolError("bad_request", f"{cmd}: {key} must be {names}")
    for key in REQUIRED.get(cmd, ()):
        if req.get(key) is None:
            raise ProtocolError("bad_request", f"{cmd}: missing {key!r}")
    return req


def ok(**result: Any) -> bytes:
    return encode({"ok": True, **result})


def error(code: str, message: str) -> bytes:
    return encode({"ok": False, "error": {"code": code, "message": message}})


def encode(obj: dict[str, Any]) -> bytes:
    return (json.dumps(obj, separators=(",", ":"), allow_nan=False, default=str) + "\n").encode()
