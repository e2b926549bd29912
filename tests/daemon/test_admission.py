"""The control socket's admission and rate policy with plain numbers: no sockets, no clock."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from vo2rig.daemon import admission
from vo2rig.daemon.admission import Admission, Admit, Budget, Refuse


@dataclass
class Slot:
    reserve: bool = False
    since: float = 0.0
    received: int = 0
    in_progress: bool = False
    closing: bool = False

    @property
    def busy(self) -> bool:
        return self.in_progress or self.closing


def test_ordinary_slots_then_reserve_slots() -> None:
    policy = Admission(max_clients=3, reserve_clients=2)
    slots: list[Slot] = []
    kinds = []
    for t in range(5):
        decision = policy.admit(slots)
        assert isinstance(decision, Admit) and decision.evict is None
        kinds.append(decision.reserve)
        slots.append(Slot(reserve=decision.reserve, since=float(t)))
    assert kinds == [False, False, False, True, True]
    # a dropped ordinary client frees an ordinary slot, not a reserve one
    del slots[0]
    decision = policy.admit(slots)
    assert isinstance(decision, Admit) and not decision.reserve


def test_a_full_reserve_gives_the_oldest_silent_slot_to_the_newcomer() -> None:
    policy = Admission(max_clients=1, reserve_clients=3)
    ordinary = Slot()
    talked = Slot(reserve=True, since=0.0, received=10)  # oldest, but it has sent something
    silent_new = Slot(reserve=True, since=2.0)
    silent_old = Slot(reserve=True, since=1.0)
    decision = policy.admit([ordinary, talked, silent_new, silent_old])
    assert isinstance(decision, Admit) and decision.reserve and decision.evict is silent_old
    # with every slot having sent something, the oldest goes
    silent_new.received = silent_old.received = 5
    decision = policy.admit([ordinary, talked, silent_new, silent_old])
    assert isinstance(decision, Admit) and decision.evict is talked


def test_a_reserve_slot_busy_with_its_stop_is_never_taken_over() -> None:
    policy = Admission(max_clients=1, reserve_clients=2)
    waiting = Slot(reserve=True, since=0.0, in_progress=True)  # its stop waits on the loop
    answered = Slot(reserve=True, since=1.0, closing=True)  # its reply is going out
    decision = policy.admit([Slot(), waiting, answered])
    assert isinstance(decision, Refuse) and "try again" in decision.message
    answered.closing = False
    decision = policy.admit([Slot(), waiting, answered])
    assert isinstance(decision, Admit) and decision.evict is answered


def test_at_most_half_the_reserve_turns_over_per_pass() -> None:
    policy = Admission(max_clients=0, reserve_clients=4, evictions_per_pass=2)
    slots = [Slot(reserve=True, since=float(t)) for t in range(4)]
    evicted = []
    while policy.may_accept():
        decision = policy.admit(slots)
        assert isinstance(decision, Admit) and decision.evict is not None
        evicted.append(decision.evict)
        slots.remove(decision.evict)
        slots.append(Slot(reserve=True, since=10.0 + len(evicted)))
    assert [s.since for s in evicted] == [0.0, 1.0]
    policy.begin_pass()
    assert policy.may_accept()
    assert admission.EVICTIONS_PER_PASS == admission.RESERVE_CLIENTS // 2


def test_a_reserve_slot_serves_stop_and_abort_only_and_expires() -> None:
    assert admission.reserve_allows("stop") and admission.reserve_allows("abort")
    for cmd in ("status", "start", "subscribe", "reset", "set"):
        assert not admission.reserve_allows(cmd)
    grace = admission.RESERVE_GRACE_S
    slot = Slot(reserve=True, since=100.0)
    assert not admission.reserve_expired(slot, 100.0 + grace)
    assert admission.reserve_expired(slot, 100.0 + grace + 0.01)
    slot.in_progress = True  # a stop in progress is answered, however long the loop takes
    assert not admission.reserve_expired(slot, 100.0 + 10 * grace)
    assert not admission.reserve_expired(Slot(since=0.0), 1e6)  # an ordinary slot: no expiry


def test_the_reserve_is_served_first_then_in_turn() -> None:
    a, b, r, c = Slot(since=0.0), Slot(since=1.0), Slot(reserve=True), Slot(since=2.0)
    assert admission.serve_order([a, b, r, c]) == [r, a, b, c]


def test_the_request_bucket_empties_at_its_burst_and_refills_at_its_rate() -> None:
    b = Budget()
    sent = 0
    while b.may_request():
        b.spend_request()
        sent += 1
    assert sent == admission.REQUEST_BURST
    assert not b.refill(0.5 / admission.REQUEST_RATE)  # half a token: still out
    assert not b.may_request()
    assert b.refill(0.5 / admission.REQUEST_RATE)  # a whole one: ready again, said once
    assert b.may_request() and not b.refill(0.001)
    b.refill(3600.0)
    assert b.requests == admission.REQUEST_BURST  # never beyond the burst


@pytest.mark.parametrize("spent", [0, 1000, 64 * 1024 - 1, 64 * 1024])
def test_the_byte_bucket_bounds_each_read(spent: int) -> None:
    b = Budget()
    b.spend_bytes(spent)
    left = admission.BYTE_BURST - spent
    assert b.read_size() == min(admission.READ_CHUNK, int(left))
    assert b.may_read() == (left >= 1)
    b.refill(1.0 / admission.BYTE_RATE * 100)  # 100 bytes' worth
    assert b.bytes == pytest.approx(min(admission.BYTE_BURST, left + 100))
