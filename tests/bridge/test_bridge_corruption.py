"""Corrupted frames are never accepted (PROTOCOL.md, "Integrity").

A single error of any kind - one flipped bit anywhere, one byte inserted or
deleted, a truncation - is rejected by construction (strict syntax, the LEN
and per-type length checks, the CRC). Up to three flipped bits inside the
CRC-covered bytes are rejected because CRC-16/CCITT has Hamming distance 4 at
these lengths. The C core checks the single errors exhaustively on every
vector frame; here hypothesis draws random frames and random errors.
"""

from __future__ import annotations

from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.bridge import protocol as p

from _bridge_helpers import accept_for, frames, receive
from _hypothesis_budget import examples

Msg = tuple[str, int, tuple[Any, ...]]


def accept(type_: str) -> str:
    return p.HOST_TYPES if type_.isupper() else p.BOARD_TYPES


@st.composite
def single_error(draw: st.DrawFn, wire: bytes) -> bytes:
    n = len(wire)
    kind = draw(st.sampled_from(["flip", "insert", "delete", "truncate"]))
    if kind == "flip":  # any byte but the terminating newline
        pos, bit = draw(st.integers(0, n - 2)), draw(st.integers(0, 7))
        out = bytearray(wire)
        out[pos] ^= 1 << bit
        return bytes(out)
    if kind == "insert":  # strictly inside the frame
        pos, byte = draw(st.integers(1, n - 1)), draw(st.integers(0, 255))
        if pos == n - 1 and byte == 0x0A:
            byte = 0x0B  # a blank line after the frame is not a corruption of it
        return wire[:pos] + bytes([byte]) + wire[pos:]
    if kind == "delete":
        pos = draw(st.integers(0, n - 1))
        return wire[:pos] + wire[pos + 1 :]
    k = draw(st.integers(1, n - 2))
    return wire[:k] + draw(st.sampled_from([b"\n", b""]))


@pytest.mark.slow
@settings(max_examples=examples(600))
@given(frames(), st.data())
def test_any_single_error_is_rejected(msg: Msg, data: st.DataObject) -> None:
    wire = p.encode(*msg)
    bad = data.draw(single_error(wire))
    accepted, _ = receive(bad, accept(msg[0]))
    assert accepted == [], (wire, bad)


@pytest.mark.slow
@settings(max_examples=examples(400))
@given(frames(), st.data())
def test_up_to_three_bit_flips_in_the_covered_bytes_are_rejected(
    msg: Msg, data: st.DataObject
) -> None:
    wire = p.encode(*msg)
    covered = range(1, len(wire) - p.TRAILER_LEN - 1)  # TYPE .. end of PAYLOAD
    flips = data.draw(st.lists(st.tuples(st.sampled_from(covered), st.integers(0, 7)),
                               min_size=1, max_size=3, unique=True))
    bad = bytearray(wire)
    for pos, bit in flips:
        bad[pos] ^= 1 << bit
    if bytes(bad) == wire:  # two flips of the same bit cancel
        return
    accepted, _ = receive(bytes(bad), accept(msg[0]))
    assert accepted == []


@pytest.mark.slow
@settings(max_examples=examples(300))
@given(frames(), frames(), st.data())
def test_a_corrupted_frame_never_takes_the_next_one_with_it_wrongly(
    first: Msg, second: Msg, data: st.DataObject
) -> None:
    """Whatever the damage to one frame, at most the intact next frame is accepted."""
    bad = data.draw(single_error(p.encode(*first)))
    good = p.encode(*second)
    both = p.HOST_TYPES + p.BOARD_TYPES
    accepted, _ = receive(bad + good, both)
    assert accepted in ([], [p.decode_line(good[:-1])])


@given(st.binary(max_size=400))
def test_random_bytes_are_rejected(data: bytes) -> None:
    accepted, _ = receive(data, p.HOST_TYPES + p.BOARD_TYPES)
    assert accepted == []


def test_every_single_bit_flip_of_every_vector_frame(vectors: dict[str, Any]) -> None:
    tried = 0
    for vec in vectors["frames"]:
        if not vec["valid"]:
            continue
        wire = bytes.fromhex(vec["wire_hex"])
        for pos in range(len(wire) - 1):
            for bit in range(8):
                bad = bytearray(wire)
                bad[pos] ^= 1 << bit
                assert receive(bytes(bad), accept_for(vec["dir"]))[0] == [], (vec["name"], pos)
                tried += 1
    assert tried > 5_000
