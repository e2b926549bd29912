"""The request parser: any bytes give a request or a ProtocolError, fast, whatever they are."""

from __future__ import annotations

import json
import time

from hypothesis import given, settings
from hypothesis import strategies as st

from vo2rig.daemon import protocol

from _hypothesis_budget import examples

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(), inner, max_size=5),
    max_leaves=30)


@settings(max_examples=examples(400), deadline=None)
@given(st.one_of(st.binary(max_size=5000), json_values.map(lambda v: json.dumps(v).encode()),
                 st.integers(1, 3000).map(lambda n: b"[" * n + b"]" * n)))
def test_any_input_gives_a_request_or_a_protocol_error_quickly(line: bytes) -> None:
    t0 = time.perf_counter()
    try:
        req = protocol.parse_request(line)
    except protocol.ProtocolError as exc:
        assert exc.code in ("bad_request", "too_large", "unknown_command")
    else:
        assert req["cmd"] in protocol.COMMANDS
    assert time.perf_counter() - t0 < 0.1


def test_bounds_before_parsing() -> None:
    for line, message in [
        (b"1" * 5000, "request over 4096 bytes"),
        (b'{"cmd":"start","experiment":"step","seed":' + b"1" * 65 + b"}", "number longer"),
        (b'{"cmd":"status","x":' + b"[" * 16 + b"]" * 16 + b"}", "nesting deeper than 16"),
    ]:
        try:
            protocol.parse_request(line)
        except protocol.ProtocolError as exc:
            assert exc.code == "too_large" and message in exc.message
        else:
            raise AssertionError(line)
    deep_ok = b'{"cmd":"status","x":' + b"[" * 15 + b"]" * 15 + b"}"
    try:
        protocol.parse_request(deep_ok)
    except protocol.ProtocolError as exc:
        assert exc.code == "bad_request"  # parsed (unknown argument), not refused for depth
    seed = protocol.parse_request(b'{"cmd":"start","experiment":"step","seed":4294967295}')
    assert seed["seed"] == 2**32 - 1  # the largest seed anywhere (SEED_MAX)
    for too_big in (2**32, 2**40, int("9" * 18)):
        try:
            protocol.parse_request(b'{"cmd":"start","experiment":"step","seed":%d}' % too_big)
        except protocol.ProtocolError as exc:
            assert exc.code == "bad_request"
            assert "seed must be between 0 and 4294967295" in exc.message
        else:
            raise AssertionError(too_big)


def test_duplicate_keys_at_any_depth_are_bad_requests() -> None:
    for line in (b'{"cmd":"status","cmd":"abort"}',
                 b'{"cmd":"start","experiment":"step","set":{"a":1,"a":2}}'):
        try:
            protocol.parse_request(line)
        except protocol.ProtocolError as exc:
            assert exc.code == "bad_request" and "duplicate key" in exc.message
        else:
            raise AssertionError(line)
