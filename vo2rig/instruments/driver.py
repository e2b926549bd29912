"""The `visa` driver: bench instruments over VISA (USB-TMC, GPIB, LAN) as the rig's board.

Each of the four roles (see `vo2rig.instruments.config`) names a VISA
resource and a dialect. Roles that name the same resource share one session.
At open every instrument is identified (`*IDN?` against the dialect or the
role's `idn_contains`), reset and configured: function, NPLC, fixed range,
autozero, one reading per trigger; the source's range and compliance voltage
are set and read back, its level zeroed and its output switched on. Then the
error queue must be empty.

One tick's read is one query per instrument: with `pipelined` every meter is
triggered first (`INIT`, no reply) and then each is fetched, so the
integrations overlap; the fetch carries `*ESR?` in the same message
(`:FETC?;*ESR?`), so an instrument's error bits and its power-on bit come
with every reading at no extra round trip. The source's fetch also asks its
output state and, where the dialect has the query, whether it is at its
compliance voltage (`:FETC?;:OUTP?;:SENS:VOLT:PROT:TRIP?;*ESR?`): the sample
carries FLAG_OUTPUT_OFF and FLAG_COMPLIANCE beside the source's read-back of
its current, which is the measured current. An error bit reads the error
queue (`SYST:ERR?`) and raises DriverError with the instrument's message; the
power-on bit (the instrument was reset) raises DriverError; a timeout or a
lost connection raises DriverError; a reply that does not parse is ridden
through `max_bad_replies` times (the last values, flagged stale). `safe` and
`close` switch the source's output off and read it back; the next `write` of
a non-zero current after `safe` sets the level and switches the output on
again (read back), so the run after an abort or a stop drives current.

The film's resistance is reported as the divider voltage the channels config
turns back into the same resistance, and an RTD read in degrees C as its
resistance, so the loop's conversions are those of every other driver.
"""

from __future__ import annotations

import contextlib
import math
import socket
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

from vo2rig.clock import Clock
from vo2rig.drivers.base import (
    FLAG_ADC_OVERRANGE,
    FLAG_COMPLIANCE,
    FLAG_CURRENT_LIMITED,
    FLAG_OUTPUT_OFF,
    FLAG_STALE,
    DriverError,
    Health,
    RawSample,
)
from vo2rig.instruments.config import (
    CurrentSourceRole,
    VisaOptions,
)
from vo2rig.instruments.dialects import DIALECTS, OVERLOAD, Dialect, identity_matches
from vo2rig.instruments.dialects import parse_error as parse_scpi_error
from vo2rig.sensing.channels import divider_voltage, rtd_resistance
from vo2rig.sensing.config import ChannelsConfig

# *ESR? bits: query, device-dependent, execution and command errors; power on
ESR_ERRORS = 0x04 | 0x08 | 0x10 | 0x20
ESR_PON = 0x80
_MAX_ERRORS_READ = 10  # error-queue entries read into one message


class ReplyTimeout(DriverError):
    """No reply within the timeout (ridden through `max_missed_ticks` times)."""

    code = "reply_timeout"


# ticks an instrument stays suspect after a timeout: its input is drained before each query
# (a late reply must not be taken for the next one)
SUSPECT_TICKS = 8


def _fmt(x: float) -> str:
    return f"{x:.6G}"


def role_function(name: str, role: Any) -> str:
    """The driver's function key (see dialects.FUNCTIONS) a role measures."""
    return str(role.function)


def role_range(role: Any) -> float | None:
    for attr in ("range_ohm", "range_V"):
        if hasattr(role, attr):
            return float(getattr(role, attr))
    return None


@dataclass
class Instrument:
    """One VISA session: its dialect and the roles it plays, in the order of its reply."""

    resource: str
    dialect: Dialect
    roles: list[tuple[str, Any]]  # (role name, role options), in reply order
    session: Any = None
    identity: str = ""
    stale_replies: int = 0
    missed: int = 0  # consecutive timeouts
    suspect: int = 0  # ticks left to drain the input first
    values: list[float] = field(default_factory=list)
    # the tick's queries (set by plan_instruments): the reading, the source's state, *ESR?
    fetch_query: str = ""
    read_query: str = ""
    status_fields: int = 0  # the source's state replies between the readings and *ESR?
    status_flags: int = 0  # FLAG_OUTPUT_OFF / FLAG_COMPLIANCE from the last good reply

    @property
    def label(self) -> str:
        return f"{'/'.join(n for n, _ in self.roles)} ({self.resource})"

    @property
    def source(self) -> CurrentSourceRole | None:
        for _, role in self.roles:
            if isinstance(role, CurrentSourceRole):
                return role
        return None


def plan_instruments(options: VisaOptions) -> list[Instrument]:
    """The instruments the roles name, each with its roles in the order of its reply."""
    by_resource: dict[str, Instrument] = {}
    for name, role in options.roles().items():
        dialect = DIALECTS[role.dialect]
        key = role_function(name, role)
        if isinstance(role, CurrentSourceRole) and not dialect.can_source:
            raise DriverError(f"current_source: the {dialect.name} dialect cannot source")
        if key not in dialect.functions:
            raise DriverError(f"{name}: the {dialect.name} dialect cannot measure {key}")
        inst = by_resource.setdefault(role.resource, Instrument(role.resource, dialect, []))
        inst.roles.append((name, role))
    for inst in by_resource.values():
        order = inst.dialect.element_order
        if order:
            inst.roles.sort(key=lambda nr: order.index(
                inst.dialect.functions[role_function(*nr)].split(":")[0]))
        if len(inst.roles) > 1 and not inst.dialect.elements:
            raise DriverError(f"{inst.label}: the {inst.dialect.name} dialect returns one "
                              "reading per trigger; give each role its own instrument")
        d = inst.dialect
        state = ""
        if inst.source is not None:
            queries = [q for q in (d.output_query, d.compliance_trip_query) if q]
            state = "".join(f";{q}" for q in queries)
            inst.status_fields = len(queries)
        inst.fetch_query = f"{d.fetch}{state};*ESR?"
        inst.read_query = f"{d.read}{state};*ESR?"
    return list(by_resource.values())


def configure_commands(inst: Instrument) -> list[str]:
    """What open() sends after *RST and *CLS: every role's function and settings."""
    d = inst.dialect
    out = list(d.setup)
    funcs = []
    for name, role in inst.roles:
        f = d.functions[role_function(name, role)]
        funcs.append(f)
        out.append(d.select.format(f=f))
        fn = f.split(":")[0] if d.elements else f  # an SMU's settings use the bare function
        if role_function(name, role) == "temp":
            out.extend(d.temp_setup)
        if role_function(name, role) == "fres":
            out.extend(d.four_wire_setup)
        out.append(d.nplc.format(f=fn, nplc=_fmt(role.nplc)))
        rng = role_range(role)
        if rng is not None and role_function(name, role) != "temp":
            out.append(d.autorange_off.format(f=fn))
            out.append(d.range.format(f=fn, range=_fmt(rng)))
        out.append(d.autozero[1 if role.autozero else 0].format(f=fn))
    if d.elements:
        out.append(d.elements.format(f=",".join(f.split(":")[0] for f in funcs)))
    out.extend(d.trigger_setup)
    src = inst.source
    if src is not None:
        out.extend(c.format(range=_fmt(src.range_A), compliance=_fmt(src.compliance_V))
                   for c in d.source_setup)
    return out


def _no_delay(session: Any) -> None:
    """TCP_NODELAY on a LAN session: a trigger and the fetch after it are two small writes
    in a row, which Nagle's algorithm would hold until the instrument's delayed ACK (tens
    of ms). The VISA attribute where the library has it, else pyvisa-py's socket."""
    try:
        # here: pyvisa (the visa extra) costs 0.16 s, only a VISA session needs it
        from pyvisa import constants

        session.set_visa_attribute(constants.ResourceAttribute.tcpip_nodelay, True)
        return
    except Exception:  # not a TCPIP resource, or the library lacks the attribute
        pass
    with contextlib.suppress(Exception):
        sock = session.visalib.sessions[session.session].interface
        if isinstance(sock, socket.socket):
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


class VisaDriver:
    """The rig's channels from SCPI instruments over VISA; see the module docstring."""

    simulated: ClassVar[bool] = False
    measures_current: ClassVar[bool] = True  # the source reads back the current it drives
    Options: ClassVar[type] = VisaOptions

    def __init__(self, *, options: VisaOptions, channels: ChannelsConfig, clock: Clock,
                 resource_manager: Any = None) -> None:
        self.options = options
        self.channels = channels
        self.clock = clock
        self.instruments = plan_instruments(options)
        self._rm = resource_manager
        self._own_rm = resource_manager is None
        self._sample = RawSample()
        self._open = False
        self._source = next(i for i in self.instruments if i.source is not None)
        self._src_role: CurrentSourceRole = self._source.source  # type: ignore[assignment]
        self._output_off_checked = True
        self._off_by_safe = False  # safe() switched the output off: a write switches it on
        self._limited = False
        self._fault = ""
        self._tick_io_s = 0.0
        self._read_io_s = 0.0
        self.counters: dict[str, int] = {"reads": 0, "writes": 0, "queries": 0, "timeouts": 0,
                                         "bad_replies": 0, "scpi_errors": 0, "resets": 0,
                                         "opens": 0, "tick_io_us": 0, "tick_io_max_us": 0}

    # -- sessions -------------------------------------------------------------------------

    def _manager(self) -> Any:
        if self._rm is None:
            try:
                import pyvisa
            except ImportError:
                raise DriverError("the visa driver needs pyvisa and pyvisa-py: "
                                  "pip install 'vo2rig[visa]'") from None
            try:
                self._rm = pyvisa.ResourceManager(self.options.backend)
            except (OSError, ValueError, pyvisa.Error) as exc:
                raise DriverError(f"no VISA library for backend {self.options.backend!r}: "
                                  f"{exc}") from exc
        return self._rm

    def _io_errors(self) -> tuple[type[BaseException], ...]:
        try:
            import pyvisa
        except ImportError:
            return (OSError,)
        return (pyvisa.Error, OSError, UnicodeDecodeError)

    def _call(self, inst: Instrument, what: str, fn: Any, *args: Any) -> Any:
        try:
            return fn(*args)
        except self._io_errors() as exc:
            if "VI_ERROR_TMO" in str(exc) or "Timeout" in type(exc).__name__:
                self.counters["timeouts"] += 1
                raise ReplyTimeout(f"{inst.label}: no reply to {what} within "
                                  f"{inst.session.timeout:g} ms") from exc
            raise DriverError(f"{inst.label}: {what}: {exc}") from exc

    def _write(self, inst: Instrument, command: str) -> None:
        self._call(inst, command, inst.session.write, command)

    def _query(self, inst: Instrument, command: str) -> str:
        self.counters["queries"] += 1
        return str(self._call(inst, command, inst.session.query, command)).strip()

    def _close_sessions(self) -> None:
        for inst in self.instruments:
            if inst.session is not None:
                with contextlib.suppress(Exception):
                    inst.session.close()
                inst.session = None

    # -- lifecycle ------------------------------------------------------------------------

    def open(self) -> None:
        """Connect, identify and configure every instrument; the source at 0 A, output on.

        Opening an open driver (the loop's fault reset) closes the sessions first, so a
        reset or re-plugged instrument is configured anew."""
        if any(i.session is not None for i in self.instruments):
            self.safe()
            self._close_sessions()
        self._open = False
        rm = self._manager()
        try:
            for inst in self.instruments:
                self._open_one(rm, inst)
            self._source_on()
        except DriverError:
            self.safe()
            self._close_sessions()
            raise
        self._open = True
        self._fault = ""
        self.counters["opens"] += 1

    def _open_one(self, rm: Any, inst: Instrument) -> None:
        try:
            inst.session = rm.open_resource(inst.resource, read_termination="\n",
                                            write_termination="\n",
                                            timeout=round(self.options.open_timeout_s * 1000))
        except self._io_errors() as exc:
            raise DriverError(f"{inst.label}: cannot open: {exc}") from exc
        _no_delay(inst.session)
        idn = self._query(inst, "*IDN?")
        expected = next((r.idn_contains for _, r in inst.roles if r.idn_contains), "")
        if not identity_matches(inst.dialect, idn, expected):
            want = expected or " or ".join(inst.dialect.idn)
            raise DriverError(f"{inst.label}: *IDN? answered {idn!r}, not the configured "
                              f"{inst.dialect.name} ({want})")
        inst.identity = idn
        self._write(inst, "*RST")
        self._write(inst, "*CLS")
        for command in configure_commands(inst):
            self._write(inst, command)
        self._check_queue(inst, "configuring")
        inst.session.timeout = round(self.options.timeout_s * 1000)
        inst.stale_replies = inst.missed = inst.suspect = 0
        inst.values = [math.nan] * len(inst.roles)

    def _source_on(self) -> None:
        inst, d, src = self._source, self._source.dialect, self._src_role
        if d.compliance_query:
            got = self._query(inst, d.compliance_query)
            try:
                value = float(got)
            except ValueError:
                value = math.nan
            if not math.isclose(value, src.compliance_V, rel_tol=1e-3, abs_tol=1e-6):
                raise DriverError(f"{inst.label}: compliance voltage reads {got!r}, "
                                  f"configured {src.compliance_V:g} V")
        self._write(inst, d.level.format(value=0.0))
        self._write(inst, d.output_on)
        if self._query(inst, d.output_query) not in ("1", "ON"):
            raise DriverError(f"{inst.label}: the output did not switch on")
        self._output_off_checked = False
        self._off_by_safe = False
        self._check_queue(inst, "switching the output on")

    def _check_queue(self, inst: Instrument, doing: str) -> None:
        """*ESR? and the error queue: DriverError naming the errors, if any."""
        esr = self._query(inst, "*ESR?")
        try:
            bits = int(esr)
        except ValueError:
            raise DriverError(f"{inst.label}: *ESR? answered {esr!r}") from None
        if bits & ESR_ERRORS:
            self._raise_queue(inst, doing)

    def _raise_queue(self, inst: Instrument, doing: str) -> None:
        errors = []
        for _ in range(_MAX_ERRORS_READ):
            reply = self._query(inst, inst.dialect.error_query)
            try:
                code, message = parse_scpi_error(reply)
            except ValueError:
                errors.append(reply)
                break
            if code == 0:
                break
            errors.append(f'{code},"{message}"')
        self.counters["scpi_errors"] += 1
        raise DriverError(f"{inst.label}: SCPI error while {doing}: "
                          f"{'; '.join(errors) or 'an error bit in *ESR? with an empty queue'}")

    # -- the tick -------------------------------------------------------------------------

    def read(self) -> RawSample:
        if not self._open:
            raise DriverError("visa driver is not open")
        started = time.perf_counter()
        s = self._sample
        s.flags = FLAG_CURRENT_LIMITED if self._limited else 0  # the last write's clamp
        try:
            for inst in self.instruments:
                if inst.suspect:
                    self._drain(inst)
            if self.options.pipelined:
                for inst in self.instruments:
                    self._write(inst, inst.dialect.init)
            for inst in self.instruments:
                reply = self._reply(inst, inst.fetch_query if self.options.pipelined
                                    else inst.read_query)
                s.flags |= FLAG_STALE if reply is None else self._take(inst, reply)
                s.flags |= inst.status_flags
        except DriverError as exc:
            self._fault = str(exc)
            raise
        finally:
            self._read_io_s = time.perf_counter() - started
        s.t_s = self.clock.now()
        self._fill(s)
        self.counters["reads"] += 1
        return s

    def _reply(self, inst: Instrument, query: str) -> str | None:
        """The instrument's reply; None for a timeout ridden through (the last values)."""
        try:
            reply = self._query(inst, query)
        except ReplyTimeout:
            inst.missed += 1
            inst.suspect = SUSPECT_TICKS
            if inst.missed > self.options.max_missed_ticks:
                raise
            return None
        inst.missed = 0
        inst.suspect = max(0, inst.suspect - 1)
        return reply

    def _take(self, inst: Instrument, reply: str) -> int:
        """Parse `values[;output;compliance];esr` into the instrument's values and state;
        the sample's flags."""
        parts = reply.split(";")
        try:
            if len(parts) != inst.status_fields + 2 or not parts[0]:
                raise ValueError(reply)
            esr = int(parts[-1])
            values = [float(v) for v in parts[0].split(",")]
            if len(values) != len(inst.roles):
                raise ValueError(reply)
            status = 0
            if inst.status_fields:
                output = parts[1].strip().upper()
                if output not in ("0", "1", "ON", "OFF"):
                    raise ValueError(reply)
                status = 0 if output in ("1", "ON") else FLAG_OUTPUT_OFF
                if inst.status_fields > 1:
                    tripped = parts[2].strip()
                    if tripped not in ("0", "1"):
                        raise ValueError(reply)
                    status |= FLAG_COMPLIANCE if tripped == "1" else 0
        except ValueError:
            self.counters["bad_replies"] += 1
            inst.stale_replies += 1
            self._drain(inst)
            if inst.stale_replies > self.options.max_bad_replies:
                raise DriverError(f"{inst.label}: {inst.stale_replies} unreadable replies in "
                                  f"a row, the last {reply[:40]!r}") from None
            return FLAG_STALE
        if esr & ESR_PON:
            self.counters["resets"] += 1
            raise DriverError(f"{inst.label}: the instrument was reset (power-on bit in "
                              "*ESR?): its configuration is lost")
        if esr & ESR_ERRORS:
            self._raise_queue(inst, "measuring")
        inst.stale_replies = 0
        inst.values = values
        inst.status_flags = status
        return FLAG_ADC_OVERRANGE if any(abs(v) >= OVERLOAD for v in values) else 0

    def _drain(self, inst: Instrument) -> None:
        """Discard what else the instrument sent (the rest of a garbled reply)."""
        session = inst.session
        timeout = session.timeout
        try:
            session.timeout = 1
            for _ in range(64):
                session.read_raw()
        except self._io_errors():
            pass
        finally:
            with contextlib.suppress(Exception):
                session.timeout = timeout

    def _fill(self, s: RawSample) -> None:
        ch = self.channels
        for inst in self.instruments:
            for (name, role), value in zip(inst.roles, inst.values, strict=True):
                over = abs(value) >= OVERLOAD
                if name == "current_source":
                    s.current_meas_A = value  # the source's read-back (an overload as is)
                elif name == "film_ohmmeter":
                    # an open film (overload) reads at the excitation: resistance inf
                    s.film_V = ch.divider.excitation_V if over else divider_voltage(
                        ch.divider, value)
                elif name == "rtd_ohmmeter":
                    if over:
                        s.rtd_ohm = math.inf
                    elif role.measure == "temperature":
                        s.rtd_ohm = rtd_resistance(ch.rtd, value)
                    else:
                        s.rtd_ohm = value
                elif name == "psd_voltmeter":
                    s.psd_V = math.copysign(math.inf, value) if over else value

    def write(self, current_A: float) -> None:
        if not self._open:
            raise DriverError("visa driver is not open")
        if not math.isfinite(current_A):
            raise DriverError(f"refusing a non-finite current ({current_A!r})")
        started = time.perf_counter()
        limit = self._src_role.range_A
        value = min(max(current_A, -limit), limit)
        self._limited = value != current_A
        try:
            self._write(self._source, self._source.dialect.level.format(value=value))
            if self._off_by_safe and value != 0.0:
                self._output_on_again(self._source)
        except DriverError as exc:
            self._fault = str(exc)
            raise
        finally:
            self._tick_io_s = self._read_io_s + time.perf_counter() - started
            us = round(self._tick_io_s * 1e6)
            self.counters["tick_io_us"] = us
            self.counters["tick_io_max_us"] = max(self.counters["tick_io_max_us"], us)
        self.counters["writes"] += 1

    def safe(self) -> None:
        """Level 0 A and the output off, read back; over a session that failed (a dropped
        connection, a garbled stream), once more over a new one. Never raises."""
        inst = self._source
        if inst.session is None:
            return
        try:
            self._output_off(inst)
        except DriverError as exc:
            try:
                self._reconnect(inst)
                self._output_off(inst)
            except DriverError as again:
                self._output_off_checked = False
                self._fault = f"cannot switch the source off: {exc}; reconnected: {again}"

    def _output_on_again(self, inst: Instrument) -> None:
        """After safe(): the output on at the level just set, read back (DriverError if it
        stays off). Once per run, on its first non-zero current."""
        d = inst.dialect
        self._write(inst, d.output_on)
        state = self._query(inst, d.output_query)
        if state not in ("1", "ON"):
            raise DriverError(f"{inst.label}: the output did not switch on again (reads "
                              f"{state!r} after {d.output_on})")
        self._off_by_safe = False
        self._output_off_checked = False

    def _output_off(self, inst: Instrument) -> None:
        d = inst.dialect
        self._off_by_safe = True  # from here on the output is off or in doubt
        self._write(inst, d.level.format(value=0.0))
        self._write(inst, d.output_off)
        state = self._query(inst, d.output_query)
        self._output_off_checked = state in ("0", "OFF")
        if not self._output_off_checked:
            self._fault = f"{inst.label}: the output reads {state!r} after OUTP OFF"

    def _reconnect(self, inst: Instrument) -> None:
        with contextlib.suppress(Exception):
            inst.session.close()
        inst.session = None
        try:
            inst.session = self._manager().open_resource(
                inst.resource, read_termination="\n", write_termination="\n",
                timeout=round(self.options.timeout_s * 1000),
                open_timeout=round(self.options.timeout_s * 1000))
        except self._io_errors() as exc:
            raise DriverError(f"{inst.label}: cannot reconnect: {exc}") from exc
        _no_delay(inst.session)
        self._open = False  # the other instruments' sessions are configured anew at open

    def close(self) -> None:
        """Output off (checked), sessions closed. Idempotent; never raises."""
        self.safe()
        self._close_sessions()
        self._open = False
        if self._own_rm and self._rm is not None:
            with contextlib.suppress(Exception):
                self._rm.close()
            self._rm = None

    def health(self) -> Health:
        if not self._open:
            detail = "closed" + ("" if self._output_off_checked else
                                 "; the source output was NOT confirmed off")
            return Health(ok=False, detail=detail, counters=dict(self.counters))
        ok = not self._fault
        detail = self._fault or ", ".join(f"{i.label}: {i.identity.split(',')[1].strip()}"
                                          if "," in i.identity else i.label
                                          for i in self.instruments)
        return Health(ok=ok, detail=detail, counters=dict(self.counters))
