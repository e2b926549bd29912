"""The board's protocol state machine and communication watchdog.

This is the firmware core (`firmware_bridge/core/core.c`) in Python, statement
for statement, behind the same small I/O interface (`BoardIO`: clock, DAC,
range selection, ADC codes). The emulator runs it against a simulated rig;
the shared scenario vectors run both implementations through the same script
and require byte-identical replies.

States (PROTOCOL.md, "Board states"):

    UNCONFIGURED --C--> IDLE --S--> ARMED --(no S/H for watchdog_ms)--> TRIPPED
         ^  any state --C--> IDLE (current zero)           TRIPPED --C--> IDLE
         +-- power-up / reset

The current is zero in every state but ARMED. In TRIPPED every sample carries
the watchdog flag and set-current requests are answered but not obeyed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Protocol

from vo2rig.bridge import channels as ch
from vo2rig.bridge import protocol as p

ST_UNCONFIGURED: Final = "U"
ST_IDLE: Final = "I"
ST_ARMED: Final = "A"
ST_TRIPPED: Final = "T"

# Wire flag bits; the same values as vo2rig.drivers.base.FLAG_*.
WF_WATCHDOG_TRIPPED: Final = 1 << 0
WF_ADC_OVERRANGE: Final = 1 << 1
WF_CURRENT_LIMITED: Final = 1 << 2
# Board faults (protocol 1.1), reported by the board layer and latched until a configure.
WF_DAC_FAULT: Final = 1 << 3  # a write to the current DAC failed; the output stage is off
WF_ADC_STALE: Final = 1 << 4  # an ADC stopped delivering conversions (no DRDY)
WF_RESET_WATCHDOG: Final = 1 << 5  # the last reset was the board's hardware watchdog
WF_RESET_POWER: Final = 1 << 6  # the last reset was power-on or brown-out
WF_BOARD_FAULTS: Final = WF_DAC_FAULT | WF_ADC_STALE | WF_RESET_WATCHDOG | WF_RESET_POWER
RX_BAD_MAX: Final = 0xFFFF  # the rejected-frame counter saturates here

T_US_MOD: Final = 10**12  # board timestamps wrap here (u12 on the wire, 11.6 days)


class Codes:
    """One scan of the ADCs: raw signed codes and the time the scan completed."""

    __slots__ = ("t_us", "film", "psd", "rtd", "cur")

    def __init__(self, t_us: int = 0, film: int = 0, psd: int = 0, rtd: int = 0,
                 cur: int = 0) -> None:
        self.t_us = t_us
        self.film = film
        self.psd = psd
        self.rtd = rtd
        self.cur = cur


class BoardIO(Protocol):
    """What the core needs from the board (or from the emulator standing in for it)."""

    def now_us(self) -> int:
        """Microseconds since power-up, monotonic."""

    def set_dac(self, code: int) -> None:
        """Drive the current DAC; DAC_MID is zero current."""

    def set_ranges(self, film: int, psd: int, rtd: int) -> None:
        """Select the full scale of each ADC channel (indices into channels.*.ranges)."""

    def read_codes(self) -> Codes:
        """The latest complete scan of the channels."""


class ScriptedIO:
    """Board I/O set by hand, step by step: replays the shared scenarios of
    firmware_bridge/vectors (the generator writes them, the tests check them)."""

    def __init__(self) -> None:
        self.t_us = 0
        self.codes = Codes()
        self.dac = -1
        self.ranges = [-1, -1, -1]

    def now_us(self) -> int:
        return self.t_us

    def set_dac(self, code: int) -> None:
        self.dac = code

    def set_ranges(self, film: int, psd: int, rtd: int) -> None:
        self.ranges = [film, psd, rtd]

    def read_codes(self) -> Codes:
        return self.codes


@dataclass(frozen=True, slots=True)
class Identity:
    firmware: str  # t8
    board: str  # t12
    uid: int  # x16, the board's unique id


class BoardCore:
    """One board's protocol endpoint: feed it received bytes, send what it returns."""

    def __init__(self, io: BoardIO, identity: Identity) -> None:
        self.io = io
        self.identity = identity
        self.power_up()

    def power_up(self) -> None:
        """The state right after reset: current zero, unconfigured, widest ranges."""
        self._deframer = p.Deframer()
        self.state = ST_UNCONFIGURED
        self.host_minor = 0
        self.watchdog_us = ch.WATCHDOG_DEFAULT_MS * 1000
        self.last_feed_us = 0
        self.ilim_uA = 0
        self.ranges = [len(c.ranges) - 1 for c in ch.ADC_CHANNELS]
        self.i_set_uA = 0
        self.dac_code = ch.DAC_MID
        self.limited = False
        self.board_flags = 0
        self.rx_ok = 0
        self.rx_bad = 0
        self.io.set_dac(ch.DAC_MID)
        self.io.set_ranges(*self.ranges)

    @property
    def tripped(self) -> bool:
        return self.state == ST_TRIPPED

    # -- input ---------------------------------------------------------------

    def rx(self, data: bytes) -> list[bytes]:
        """Process received bytes; returns the reply frames, in order."""
        replies = []
        for line in self._deframer.feed(data):
            reply = self._handle_line(line)
            if reply is not None:
                replies.append(reply)
        return replies

    def poll(self) -> None:
        """Run the communication watchdog; call it often (the firmware: every main loop)."""
        if self.state == ST_ARMED and self.io.now_us() - self.last_feed_us > self.watchdog_us:
            self.state = ST_TRIPPED
            self._zero_current()

    # -- internals -----------------------------------------------------------

    def _zero_current(self) -> None:
        self.dac_code = ch.DAC_MID
        self.i_set_uA = 0
        self.limited = False
        self.io.set_dac(ch.DAC_MID)

    def board_fault(self, flags: int) -> None:
        """The board layer reports a fault (WF_BOARD_FAULTS bits); latched until a configure."""
        self.board_flags |= flags & WF_BOARD_FAULTS

    def _bad(self) -> None:
        # Saturating: a counter that wrapped would tell the host fewer frames went bad.
        if self.rx_bad < RX_BAD_MAX:
            self.rx_bad += 1

    def _error(self, seq: int, code: int, type_: str) -> bytes:
        return p.encode("e", seq, [code, type_])

    def _allow_longer(self, frame: p.Frame) -> bool:
        if frame.type == "C":
            # A configure announces the host's version in its first two fields.
            pl = frame.payload
            return (
                len(pl) >= 6 and pl[4:6].isdigit() and pl[1:3] == b"%02d" % p.PROTO_MAJOR
                and int(pl[4:6]) > p.PROTO_MINOR
            )
        return self.host_minor > p.PROTO_MINOR

    def _handle_line(self, line: bytes) -> bytes | None:
        self.poll()  # a late frame must not feed a watchdog that has already expired
        try:
            frame = p.decode_line(line)
        except p.FrameError:
            self._bad()  # the header cannot be trusted: no reply, the host times out
            return None
        if frame.type not in p.HOST_TYPES:
            self._bad()
            return self._error(frame.seq, p.E_UNKNOWN_TYPE, frame.type)
        try:
            values = p.LAYOUTS[frame.type].parse(frame.payload, self._allow_longer(frame))
        except p.FrameError as exc:
            self._bad()
            code = p.E_BAD_LENGTH if exc.kind == p.K_LENGTH else p.E_BAD_FIELD
            return self._error(frame.seq, code, frame.type)
        self.rx_ok += 1
        t, seq = frame.type, frame.seq
        if t == "I":
            ident = self.identity
            return p.encode(
                "i", seq, [p.PROTO_MAJOR, p.PROTO_MINOR, ident.firmware, ident.board, ident.uid]
            )
        if t == "C":
            return self._configure(seq, values)
        if t == "S":
            if self.state == ST_UNCONFIGURED:
                return self._error(seq, p.E_NOT_CONFIGURED, t)
            if self.state != ST_TRIPPED:
                self.state = ST_ARMED
                self.last_feed_us = self.io.now_us()
                cmd = ch.command_current(int(values[0]), self.ilim_uA)
                self.dac_code = cmd.dac_code
                self.i_set_uA = cmd.i_set_uA
                self.limited = cmd.limited
                self.io.set_dac(cmd.dac_code)
            return self._sample(seq)
        if t == "Q":
            return self._sample(seq)
        if t != "H":  # a type in HOST_TYPES without a handler must not act as a heartbeat
            return self._error(seq, p.E_UNKNOWN_TYPE, t)
        now_us = self.io.now_us()  # one clock reading, as in core.c
        if self.state == ST_ARMED:
            self.last_feed_us = now_us
        return p.encode("h", seq, [now_us % T_US_MOD, self.state, self._flags(), self.rx_bad])

    def _configure(self, seq: int, values: tuple[int | str, ...]) -> bytes:
        major, minor, wdt_ms, film_fs, psd_fs, rtd_fs, ilim = (int(v) for v in values)
        if major != p.PROTO_MAJOR:
            return self._error(seq, p.E_VERSION, "C")
        idx = [ch.select_range(c, fs) for c, fs in zip(ch.ADC_CHANNELS, (film_fs, psd_fs, rtd_fs),
                                                       strict=True)]
        if (
            not ch.WATCHDOG_MIN_MS <= wdt_ms <= ch.WATCHDOG_MAX_MS
            or any(i is None for i in idx)
            or ilim > ch.ILIM_MAX_UA
        ):
            return self._error(seq, p.E_RANGE, "C")
        self.ranges = [int(i) for i in idx if i is not None]
        self.io.set_ranges(*self.ranges)
        self.watchdog_us = wdt_ms * 1000
        self.ilim_uA = ilim
        self.host_minor = minor
        self.state = ST_IDLE
        self.board_flags = 0  # a fault that persists is reported again at once
        self._zero_current()
        applied = [c.ranges[i] for c, i in zip(ch.ADC_CHANNELS, self.ranges, strict=True)]
        return p.encode("c", seq, [p.PROTO_MAJOR, p.PROTO_MINOR, wdt_ms, *applied, ilim])

    def _flags(self) -> int:
        flags = self.board_flags
        if self.state == ST_TRIPPED:
            flags |= WF_WATCHDOG_TRIPPED
        if self.limited:
            flags |= WF_CURRENT_LIMITED
        return flags

    def _sample(self, seq: int) -> bytes:
        c = self.io.read_codes()
        flags = self._flags()
        fi, pi, ri = self.ranges
        over = (
            ch.at_rail(c.film, ch.FILM.bits) or ch.at_rail(c.psd, ch.PSD.bits)
            or ch.at_rail(c.rtd, ch.RTD.bits) or ch.at_rail(c.cur, ch.CURRENT.bits)
        )
        if over:
            flags |= WF_ADC_OVERRANGE
        return p.encode(
            "s",
            seq,
            [
                c.t_us % T_US_MOD,
                ch.scale(c.film, ch.FILM.bits, ch.FILM.ranges[fi]),
                ch.scale(c.psd, ch.PSD.bits, ch.PSD.ranges[pi]),
                ch.scale(c.rtd, ch.RTD.bits, ch.RTD.ranges[ri]),
                self.i_set_uA,
                ch.scale(c.cur, ch.CURRENT.bits, ch.CURRENT.ranges[0]),
                flags,
                self.rx_bad,
            ],
        )
