"""Who the control socket serves, what, and when: its admission and rate policy, without I/O.

`ControlServer` (`server.py`) does the sockets, the framing, the worker thread and the fan-out;
it asks this module every question of policy, with the time passed in (nothing here reads a
clock, opens a socket or starts a thread, so each rule is tested with plain numbers):

- Slots (`Admission`): `MAX_CLIENTS` ordinary connections, then `RESERVE_CLIENTS` reserve slots
  that serve only `stop` and `abort`, one request each, sent within `RESERVE_GRACE_S`. When the
  reserve is full, the oldest reserve slot that has sent nothing (else the oldest one not busy
  with its request) goes to the newcomer; at most half the reserve turns over per pass of the
  selector, so a `stop` that came in during the last pass is read before it could be evicted.
  With no slot to give, the newcomer is refused (`too_many_clients`).
- Rates (`Budget`): each client has two token buckets, requests and bytes; a client over
  either is simply not read until the bucket refills.
- Fairness: per pass, at most `REQUESTS_PER_PASS` requests and one read of at most
  `READ_CHUNK` bytes per client, the reserve's requests first (`serve_order`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

from vo2rig.daemon import protocol

MAX_CLIENTS = 64  # ordinary connections served at once
RESERVE_CLIENTS = 8  # further connections served `stop` and `abort` only
RESERVE_COMMANDS = ("stop", "abort")
RESERVE_GRACE_S = 2.0  # a reserve connection must have its request in within this
READ_CHUNK = protocol.MAX_REQUEST_BYTES + 1  # bytes read from one client per pass
REQUESTS_PER_PASS = 4  # requests answered for one client per pass
REQUEST_RATE, REQUEST_BURST = 64.0, 32.0  # per client: requests per second, bucket size
BYTE_RATE, BYTE_BURST = 256.0 * 1024, 64.0 * 1024  # per client: bytes per second, bucket
EVICTIONS_PER_PASS = RESERVE_CLIENTS // 2  # reserve slots taken over per pass at most

RESERVE_ONLY = (f"{MAX_CLIENTS} clients connected; beyond that only "
                f"{' and '.join(RESERVE_COMMANDS)} are served")
FULL = f"{MAX_CLIENTS + RESERVE_CLIENTS} clients connected; try again shortly"


class Slot(Protocol):
    """What the policy reads of a connection."""

    @property
    def reserve(self) -> bool: ...  # holds a reserve slot (stop and abort only)
    @property
    def since(self) -> float: ...  # when it was accepted (monotonic seconds)
    @property
    def received(self) -> int: ...  # bytes it has sent so far
    @property
    def busy(self) -> bool: ...  # its one request is in progress or answered (closing)
    @property
    def in_progress(self) -> bool: ...  # a request of it is in progress


S = TypeVar("S", bound=Slot)


@dataclass(frozen=True)
class Admit(Generic[S]):
    """A newcomer is served: in a reserve slot or an ordinary one; `evict` loses its slot."""

    reserve: bool
    evict: S | None = None


@dataclass(frozen=True)
class Refuse:
    """A newcomer is told `message` (`too_many_clients`) and closed."""

    message: str = FULL


class Admission:
    """The slot rule, with its per-pass count of evictions."""

    def __init__(self, max_clients: int = MAX_CLIENTS, reserve_clients: int = RESERVE_CLIENTS,
                 evictions_per_pass: int = EVICTIONS_PER_PASS) -> None:
        self.max_clients = max_clients
        self.reserve_clients = reserve_clients
        self.evictions_per_pass = evictions_per_pass
        self.evicted = 0  # in this pass

    def begin_pass(self) -> None:
        self.evicted = 0

    def may_accept(self) -> bool:
        """False once this pass has taken over as many reserve slots as it may."""
        return self.evicted < self.evictions_per_pass

    def admit(self, slots: Sequence[S]) -> Admit[S] | Refuse:
        """Where a newcomer goes, given the connections held (`slots`)."""
        reserved = sum(1 for s in slots if s.reserve)
        reserve = len(slots) - reserved >= self.max_clients
        if not reserve or reserved < self.reserve_clients:
            return Admit(reserve)
        # the oldest reserve slot without a stop or abort in progress goes to the newcomer
        open_slots = [s for s in slots if s.reserve and not s.busy]
        if not open_slots:
            return Refuse()
        victim = min(open_slots, key=lambda s: (s.received > 0, s.since))
        self.evicted += 1
        return Admit(True, victim)


def reserve_allows(cmd: str) -> bool:
    """Whether a reserve slot's one request is served (else answered `too_many_clients`)."""
    return cmd in RESERVE_COMMANDS


def reserve_expired(slot: Slot, now: float, grace_s: float = RESERVE_GRACE_S) -> bool:
    """A reserve slot with no request in progress past its grace: it is closed."""
    return slot.reserve and not slot.in_progress and now - slot.since > grace_s


def serve_order(ready: Iterable[S]) -> list[S]:
    """The clients with requests to answer in the order served: the reserve first (a new
    client's stop), else as they became ready (round robin)."""
    return sorted(ready, key=lambda s: not s.reserve)


class Budget:
    """One client's token buckets: requests and bytes, each refilled at its rate up to its
    burst."""

    __slots__ = ("requests", "bytes")

    def __init__(self) -> None:
        self.requests = REQUEST_BURST
        self.bytes = BYTE_BURST

    def may_read(self) -> bool:
        return self.bytes >= 1

    def read_size(self) -> int:
        """How many bytes one read may take now (0: none)."""
        return max(0, min(READ_CHUNK, int(self.bytes)))

    def spend_bytes(self, n: int) -> None:
        self.bytes -= n

    def may_request(self) -> bool:
        return self.requests >= 1

    def spend_request(self) -> None:
        self.requests -= 1

    def refill(self, dt: float) -> bool:
        """`dt` seconds of refill; True when requests were out and are available again."""
        was_out = self.requests < 1
        self.requests = min(REQUEST_BURST, self.requests + REQUEST_RATE * dt)
        self.bytes = min(BYTE_BURST, self.bytes + BYTE_RATE * dt)
        return was_out and self.requests >= 1
