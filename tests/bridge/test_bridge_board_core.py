"""The board's state machine and watchdog, in Python, against the shared scenarios.

The C core replays the same scenarios (test_bridge_c_core.py), so the
emulator and the firmware answer every request byte for byte alike.
"""

from __future__ import annotations

from typing import Any

import pytest

from vo2rig.bridge import channels as ch
from vo2rig.bridge import core
from vo2rig.bridge import protocol as p

from _bridge_helpers import shared_cases


@pytest.mark.parametrize("sc", shared_cases("scenarios"))
def test_python_core_replays_the_shared_scenario(sc: dict[str, Any]) -> None:
    ident = sc["identity"]
    io = core.ScriptedIO()
    board = core.BoardCore(io, core.Identity(ident["firmware"], ident["board"], ident["uid"]))
    assert sc["steps"], sc["name"]
    for k, step in enumerate(sc["steps"]):
        io.t_us = step["t_us"]
        io.codes = core.Codes(*step["codes"])
        if step.get("power_up"):
            board.power_up()
        if step.get("poll"):
            board.poll()
        if "set_rx_bad" in step:
            board.rx_bad = step["set_rx_bad"]
        if "board_fault" in step:
            board.board_fault(step["board_fault"])
        tx = b"".join(board.rx(bytes.fromhex(step["rx_hex"]))) if "rx_hex" in step else b""
        where = f"{sc['name']} step {k}"
        assert tx.hex() == step["tx_hex"], (where, tx)
        assert (io.dac, io.ranges, board.state) == (step["dac"], step["ranges"],
                                                    step["state"]), where
        assert (board.rx_ok, board.rx_bad) == (step["rx_ok"], step["rx_bad"]), where


def _board() -> tuple[core.BoardCore, core.ScriptedIO]:
    io = core.ScriptedIO()
    return core.BoardCore(io, core.Identity("1.0.0", "test", 1)), io


def _ask(board: core.BoardCore, type_: str, values: tuple[Any, ...] = ()) -> tuple[str, tuple]:
    (reply,) = board.rx(p.encode(type_, 1, values))
    frame = p.decode_line(reply[:-1])
    return frame.type, p.parse_payload(frame, p.BOARD_TYPES)


CONFIG = (1, 0, 500, 2_500_000, 10_240_000, 202_500_000, 1_000_000)


def test_power_up_is_zero_current_and_refuses_current_until_configured() -> None:
    board, io = _board()
    assert io.dac == ch.DAC_MID and board.state == core.ST_UNCONFIGURED
    assert _ask(board, "S", (-500_000,)) == ("e", (p.E_NOT_CONFIGURED, "S"))
    assert io.dac == ch.DAC_MID


def test_watchdog_trips_after_the_configured_silence_and_latches_until_configure() -> None:
    board, io = _board()
    _ask(board, "C", CONFIG)
    io.t_us = 1_000
    _ask(board, "S", (-500_000,))
    assert io.dac == ch.DAC_MID - 1000 and board.state == core.ST_ARMED
    io.t_us = 501_000  # exactly the watchdog time: still armed
    board.poll()
    assert board.state == core.ST_ARMED
    io.t_us = 501_001
    board.poll()
    assert board.state == core.ST_TRIPPED and io.dac == ch.DAC_MID
    t, sample = _ask(board, "S", (-500_000,))  # answered, not obeyed
    assert t == "s" and sample[p.S_FLAGS] & core.WF_WATCHDOG_TRIPPED and io.dac == ch.DAC_MID
    assert sample[p.S_ISET] == 0
    _ask(board, "C", CONFIG)
    t, sample = _ask(board, "Q")
    assert board.state == core.ST_IDLE and not sample[p.S_FLAGS] & core.WF_WATCHDOG_TRIPPED


def test_heartbeat_feeds_the_watchdog_without_changing_the_current() -> None:
    board, io = _board()
    _ask(board, "C", CONFIG)
    _ask(board, "S", (250_000,))
    for t in range(400_000, 3_000_000, 400_000):
        io.t_us = t
        assert _ask(board, "H")[1][1] == core.ST_ARMED
    assert io.dac == ch.DAC_MID + 500


def test_a_late_frame_trips_the_watchdog_before_it_is_obeyed() -> None:
    board, io = _board()
    _ask(board, "C", CONFIG)
    _ask(board, "S", (250_000,))
    io.t_us = 600_000  # nobody polled in between
    _, sample = _ask(board, "S", (300_000,))
    assert board.state == core.ST_TRIPPED and io.dac == ch.DAC_MID
    assert sample[p.S_FLAGS] & core.WF_WATCHDOG_TRIPPED


def test_current_is_clamped_to_the_configured_limit_and_flagged() -> None:
    board, io = _board()
    _ask(board, "C", (1, 0, 500, 1, 1, 1, 300_000))
    _, sample = _ask(board, "S", (-900_000,))
    assert sample[p.S_ISET] == -300_000 and sample[p.S_FLAGS] & core.WF_CURRENT_LIMITED
    assert io.ranges == [0, 0, 0]


def test_bad_frames_get_no_reply_and_are_counted() -> None:
    board, _ = _board()
    good = p.encode("Q", 5)
    assert board.rx(good[:-3] + b"00\n") == []
    assert board.rx(b"\x00garbage\n") == []
    _, sample = _ask(board, "Q")
    assert sample[p.S_RXBAD] == 2


def test_board_faults_and_saturation_are_in_the_shared_scenarios(vectors: dict[str, Any]) -> None:
    """The scenario the C core also replays covers each nit it exists for."""
    (sc,) = [s for s in vectors["scenarios"] if s["name"] == "board_faults"]
    steps = sc["steps"]
    replies = [p.decode_line(bytes.fromhex(st["tx_hex"])[:-1]) for st in steps
               if st["tx_hex"] and bytes.fromhex(st["tx_hex"]).count(b"\n") == 1]
    flags = [int(p.parse_payload(f, p.BOARD_TYPES)[p.H_FLAGS if f.type == "h" else p.S_FLAGS])
             for f in replies if f.type in "hs"]
    assert flags[0] == core.WF_RESET_WATCHDOG  # only the board-fault bits are taken
    assert core.WF_DAC_FAULT in flags and core.WF_DAC_FAULT | core.WF_ADC_STALE in flags
    assert flags[-1] == 0  # a configure cleared them
    assert max(st["rx_bad"] for st in steps) == core.RX_BAD_MAX  # saturated, not wrapped
    assert steps[-2]["rx_bad"] == 0 and steps[-1]["rx_bad"] == 1  # empty: not counted


def test_an_empty_line_is_a_syntax_error_and_a_long_one_overlong() -> None:
    with pytest.raises(p.FrameError) as empty:
        p.decode_line(b"")
    assert empty.value.kind == p.K_SYNTAX
    (line,) = p.Deframer().feed(b"$" + b"Q" * 300 + b"\n")
    assert len(line) == p.MAX_LINE + 1
    with pytest.raises(p.FrameError) as long:
        p.decode_line(line)
    assert long.value.kind == p.K_OVERLONG
