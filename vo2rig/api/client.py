"""`vo2rig.connect()`: the daemon's control socket as Python methods.

Each request opens a connection when none is open and keeps it; a failed connection is
dropped and the next request opens a new one. `subscribe()` streams on its own connection.
Failures raise `vo2rig.api.errors` exceptions, never exit codes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

from vo2rig.api.errors import DaemonNotRunning, InvalidParameter, RigError, error_for
from vo2rig.config.schema import ConfigError
from vo2rig.daemon.client import DAEMON_DOWN, Client, ClientError, wait_settled
from vo2rig.daemon.paths import resolve_socket

_ACTIVE = ("running", "stopping")


def _resolve(socket: str | Path | None, config: str | Path | None) -> Path:
    loaded = None
    if socket is None:
        from vo2rig.config.rig import load_config  # here: 0.2 s, only without a socket

        try:
            loaded = load_config(str(config) if config is not None else None)
        except ConfigError as exc:
            if config is not None:
                raise InvalidParameter(str(exc)) from None
            loaded = None  # the socket may still be found from the environment
    return resolve_socket(loaded, str(socket) if socket is not None else None)


class RigClient:
    """A connection to a running daemon (`vo2rig daemon`): its control socket as methods.

    Make one with `vo2rig.connect()`. Each request reuses one connection (opened again after
    a failure); `subscribe()` streams on a connection of its own. A `RigClient` is a context
    manager: `with vo2rig.connect() as rig: ...` closes it at the end.

    Every method raises a `vo2rig.RigError` subclass for a refused or failed request:
    `DaemonNotRunning` (no daemon answers), `Busy`, `Faulted`, `NotRunning`, `UnknownName`,
    `InvalidParameter`, `RecordIOError`; each carries the daemon's `code`.

    Attributes:
        socket_path: the daemon's control socket.
        timeout_s: how long one request waits for its reply, s.
    """

    def __init__(self, socket_path: Path, timeout_s: float = 10.0) -> None:
        self.socket_path = socket_path
        self.timeout_s = timeout_s
        self._client: Client | None = None

    # -- plumbing ----------------------------------------------------------------------------

    def _open(self) -> Client:
        try:
            return Client(self.socket_path, self.timeout_s)
        except ClientError as exc:
            raise error_for(exc.code, str(exc)) from None

    def request(self, cmd: str, **args: Any) -> dict[str, Any]:
        """Send one request of the control socket protocol and return its reply.

        Args:
            cmd: the protocol's command (`status`, `start`, `stop`, `abort`, `reset`, `runs`).
            **args: the command's arguments.

        Returns:
            The reply's fields, without `ok`.

        Raises:
            RigError: the subclass for the reply's error code."""
        if self._client is None:
            self._client = self._open()
        try:
            reply = self._client.request(cmd, **args)
        except ClientError as exc:
            if exc.code == DAEMON_DOWN:
                self.close()
            raise error_for(exc.code, str(exc)) from None
        reply.pop("ok", None)
        return reply

    def close(self) -> None:
        """Close the connection (the next request opens a new one). Idempotent."""
        if self._client is not None:
            client, self._client = self._client, None
            client.close()

    def __enter__(self) -> RigClient:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- commands ----------------------------------------------------------------------------

    def status(self) -> dict[str, Any]:
        """The daemon's state and the present run.

        Returns:
            `state` (`idle`, `running`, `stopping`, `faulted`), `experiment`, `controller`,
            `run_dir`, `elapsed_s`, `remaining_s`, `duration_s` (s), `progress` (0 .. 1),
            `mode` and `reference_unit` (what the reference is: deflection in um, temperature
            in C or current in A), `last` (the last sample), `loop` (timing statistics) and
            `fault` (`code` and `message`, or None); the control socket reference lists
            every field.

        Raises:
            DaemonNotRunning: no daemon answers."""
        return self.request("status")

    def start(self, experiment: str, controller: str | None = None, *, seed: int | None = None,
              **params: Any) -> dict[str, Any]:
        """Start an experiment on the rig.

        Args:
            experiment: an experiment's name (`vo2rig experiments` lists them).
            controller: the controller to run with; None: the experiment's default.
            seed: seed of the experiment's random parts (a noise program); None: its own.
            **params: the experiment's parameters to override, by name (`hold_s=20`).

        Returns:
            `state` (`running`), `run_dir` (the new run record), `experiment`, `controller`.

        Raises:
            Busy: an experiment is already running or stopping.
            Faulted: the rig is faulted; `reset()` first.
            UnknownName: no experiment or controller of that name.
            InvalidParameter: a parameter that does not validate (the message names it).
            RecordIOError: the run record cannot be created (nothing started)."""
        return self.request("start", experiment=experiment, controller=controller,
                            set=params or None, seed=seed)

    def stop(self) -> str:
        """Ramp the current to zero at the slew limit; the run then ends `stopped`.

        Returns:
            The new state (`stopping`).

        Raises:
            NotRunning: no experiment is running."""
        return str(self.request("stop")["state"])

    def abort(self) -> str:
        """Zero the current at once; the run ends `aborted`.

        Returns:
            The new state (`idle`).

        Raises:
            NotRunning: no experiment is running."""
        return str(self.request("abort")["state"])

    def set(self, value: float, wait: bool = False, *, tolerance_um: float | None = None,
            tolerance_C: float | None = None, timeout_s: float | None = 60.0
            ) -> dict[str, Any]:
        """Move a hold run's setpoint to `value` (um; C in temperature mode). Returns the
        reply (state, seq, setpoint, unit, tolerance); with `wait`, once it has settled:
        within the tolerance (`tolerance_um`, else the run's settle_tolerance_um) of the
        setpoint for the run's settle_dwell_s, from the self-sensed deflection (the
        status' `hold`), with that status as `settled`.

        Raises NotRunning outside a hold run, InvalidParameter outside the rig's range,
        Faulted when the rig faults while settling, SettleTimeout (a TimeoutError) after
        `timeout_s` (None: no limit), RigError (`superseded`) when another client moved it."""
        reply = self.request("set", value=float(value), tolerance_um=tolerance_um,
                             tolerance_C=tolerance_C)
        if wait:
            try:
                reply["settled"] = wait_settled(self.status, int(reply["seq"]), timeout_s)
            except ClientError as exc:
                raise error_for(exc.code, str(exc)) from None
        return reply

    def reset(self) -> str:
        """Clear a latched fault: the driver is opened again and the rig goes `idle`.

        Returns:
            The new state (`idle`).

        Raises:
            InvalidParameter: the rig is not faulted, or the driver does not open again
                (code `bad_request`; the message says which)."""
        return str(self.request("reset")["state"])

    def runs(self, limit: int | None = None, offset: int = 0) -> list[dict[str, Any]]:
        """The run records the daemon knows, newest first.

        Args:
            limit: at most this many; None: all of them (fetched page by page).
            offset: skip this many of the newest first.

        Returns:
            One dict per run: `run_id`, `run_dir`, `experiment`, `controller`, `started`,
            `ended`, `outcome` (None while running) and `fault` (None, or its `code` and
            `message`)."""
        if self._client is None:
            self._client = self._open()
        try:
            return self._client.runs(limit, offset)
        except ClientError as exc:
            if exc.code == DAEMON_DOWN:
                self.close()
            raise error_for(exc.code, str(exc)) from None

    def subscribe(self, max_samples: int | None = None,
                  until_idle: bool = False) -> Iterator[dict[str, Any]]:
        """Live samples, one dict per tick of the loop, on a connection of its own.

        Args:
            max_samples: stop after this many samples; None: no limit.
            until_idle: stop at the first sample after a run whose state is no longer
                `running` or `stopping` (the run ended).

        Yields:
            One dict per tick: `run_t_s` (the run's time, s, as in its record), `reference`,
            `deflection_self_um` and `deflection_actual_um` (um), `temperature_C`,
            `current_cmd_A` (commanded) and `current_meas_A` (measured; None when the driver
            cannot), `current_A` (= `current_cmd_A`), `state`, and `t_s` (the loop's own
            clock, s).

        Raises:
            DaemonNotRunning: no daemon answers, or it went away while streaming."""
        client = self._open()
        try:
            try:
                client.request("subscribe")
            except ClientError as exc:
                raise error_for(exc.code, str(exc)) from None
            n = 0
            seen_active = False
            stream = client.stream()
            while max_samples is None or n < max_samples:
                try:
                    sample = next(stream)
                except ClientError as exc:
                    raise error_for(exc.code, str(exc)) from None
                n += 1
                yield sample
                active = sample.get("state") in _ACTIVE
                seen_active = seen_active or active
                if until_idle and seen_active and not active:
                    return
        finally:
            client.close()

    def wait(self, timeout_s: float | None = None, poll_s: float = 0.25) -> dict[str, Any]:
        """Poll `status()` until no run is running or stopping.

        Args:
            timeout_s: give up after this long, s; None: wait as long as the run takes.
            poll_s: time between two polls, s.

        Returns:
            The first status whose state is neither `running` nor `stopping`.

        Raises:
            RigError: still running after `timeout_s` (code `timeout`)."""
        deadline = math.inf if timeout_s is None else time.monotonic() + timeout_s
        while True:
            s = self.status()
            if s["state"] not in _ACTIVE:
                return s
            if time.monotonic() >= deadline:
                raise RigError(f"the run is still {s['state']} after {timeout_s:g} s", "timeout")
            time.sleep(poll_s)


def connect(socket: str | Path | None = None, config: str | Path | None = None,
            timeout_s: float = 10.0) -> RigClient:
    """Connect to the running daemon.

    The socket is looked for as `vo2rig status` does: `socket`, else the socket of the rig
    config `config` (else of the config found by the usual lookup), else
    `$RUNTIME_DIRECTORY/control.sock`, else `./run/control.sock`.

    Args:
        socket: the daemon's control socket.
        config: a rig config file whose `daemon.socket_path` names the socket.
        timeout_s: how long each request waits for its reply, s.

    Returns:
        A connected `RigClient`.

    Raises:
        DaemonNotRunning: no daemon answers on the socket (it connects at once).
        InvalidParameter: `config` does not validate (the message names the key)."""
    client = RigClient(_resolve(socket, config), timeout_s)
    client._client = client._open()
    return client


__all__ = ["DaemonNotRunning", "RigClient", "connect"]
