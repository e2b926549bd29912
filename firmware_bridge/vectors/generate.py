#!/usr/bin/env python3
"""Generate firmware_bridge/vectors/frames.json, the test vectors both codecs must pass.

    .venv/bin/python firmware_bridge/vectors/generate.py          # rewrite frames.json
    .venv/bin/python firmware_bridge/vectors/generate.py --check  # exit 1 if it is stale

The Python codec and board core (vo2rig.bridge) produce the expected bytes; the
C core (firmware_bridge/core) and the Python tests must then agree with the file
byte for byte. A few anchors are spelled out literally here so that the file
does not merely restate the Python code: the CRC check value and complete
frames written by hand.

Output is deterministic (seeded), so a regenerated file differs only when the
protocol does.
"""

from __future__ import annotations

import argparse
import binascii
import json
import random
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from vo2rig.bridge import channels as ch  # noqa: E402
from vo2rig.bridge import core  # noqa: E402
from vo2rig.bridge import protocol as p  # noqa: E402

OUT = Path(__file__).with_name("frames.json")
TO_BOARD = "to_board"
TO_HOST = "to_host"

# Frames written out by hand; their CRCs are those of binascii.crc_hqx(body, 0xFFFF), an
# implementation of the same CRC independent of ours. The generator fails if the codec
# disagrees.
LITERAL = [
    ("literal_identify_request", TO_BOARD, b"$I0000*7292\n", "I", 0, []),
    ("literal_set_current", TO_BOARD, b"$S0709 -0250000*56B6\n", "S", 7, [-250000]),
]


def frame_vec(name: str, direction: str, wire: bytes, **meaning: Any) -> dict[str, Any]:
    return {"name": name, "dir": direction, "wire_hex": wire.hex(),
            "text": wire.decode("latin-1"), **meaning}


def valid(name: str, direction: str, type_: str, seq: int, values: list[Any]) -> dict[str, Any]:
    wire = p.encode(type_, seq, values)
    return frame_vec(name, direction, wire, valid=True, type=type_, seq=seq, fields=values)


def invalid(name: str, direction: str, wire: bytes, error: str,
            expect_seq: int | None = None) -> dict[str, Any]:
    vec = frame_vec(name, direction, wire, valid=False, error=error)
    if expect_seq is not None:
        vec["expect_seq"] = expect_seq
    return vec


def raw_frame(type_: str, seq: int, payload: bytes, ln: int | None = None) -> bytes:
    """A frame with a correct CRC but possibly a lying LEN field."""
    ln = len(payload) if ln is None else ln
    body = b"%c%02X%02X" % (ord(type_), seq, ln) + payload
    return b"$" + body + b"*%04X\n" % p.crc16(body)


CONFIG = [1, 0, 500, 2_500_000, 10_240_000, 202_500_000, 1_000_000]
IDENT = core.Identity("1.0.0", "vectors", 0x0123456789ABCDEF)


def frames() -> list[dict[str, Any]]:
    v: list[dict[str, Any]] = []
    for name, direction, wire, type_, seq, fields in LITERAL:
        assert p.encode(type_, seq, fields) == wire, (name, p.encode(type_, seq, fields))
        v.append(frame_vec(name, direction, wire, valid=True, type=type_, seq=seq, fields=fields))
    v += [
        valid("identify", TO_BOARD, "I", 0x00, []),
        valid("configure", TO_BOARD, "C", 0x01, CONFIG),
        valid("configure_min", TO_BOARD, "C", 0x02, [1, 0, 50, 1, 1, 1, 0]),
        valid("set_zero", TO_BOARD, "S", 0x03, [0]),
        valid("set_positive", TO_BOARD, "S", 0x7F, [1_000_000]),
        valid("set_max", TO_BOARD, "S", 0x80, [9_999_999]),
        valid("set_min", TO_BOARD, "S", 0xFF, [-9_999_999]),
        valid("query", TO_BOARD, "Q", 0x10, []),
        valid("heartbeat", TO_BOARD, "H", 0xFE, []),
        valid("identity", TO_HOST, "i", 0x00, [1, 0, "1.0.0", "pico-ads1220", 0x0123456789ABCDEF]),
        valid("identity_short_text", TO_HOST, "i", 0x01, [1, 7, "x", "", 0]),
        valid("config_reply", TO_HOST, "c", 0x01, CONFIG),
        valid("sample", TO_HOST, "s", 0x2A,
              [123_456, 1_234_567, -7_654_321, 108_000_000, -250_000, -249_937, 0x0001, 0x0000]),
        valid("sample_extremes", TO_HOST, "s", 0xFF,
              [999_999_999_999, -99_999_999, 99_999_999, -999_999_999, 9_999_999, -9_999_999,
               0xFFFF, 0xFFFF]),
        valid("sample_zero", TO_HOST, "s", 0x00, [0, 0, 0, 0, 0, 0, 0, 0]),
        valid("heartbeat_reply", TO_HOST, "h", 0x05, [42_000_000, "A", 0x0004, 0x0003]),
        valid("error_reply", TO_HOST, "e", 0x06, [p.E_NOT_CONFIGURED, "S"]),
    ]
    good_s = p.encode("S", 0x07, [-250_000])
    good_sample = p.encode("s", 0x2A, [1, 2, 3, 4, 5, 6, 0, 0])
    v += [
        invalid("bad_crc", TO_BOARD, good_s[:-5] + b"0000\n", p.K_CRC),
        invalid("bad_crc_one_bit", TO_HOST, good_sample.replace(b" 000000000001", b" 000000000003"),
                p.K_CRC),
        invalid("crc_lowercase_hex", TO_HOST, _lower_crc(p.encode("h", 0x05, [1, "A", 0, 0])),
                p.K_SYNTAX),
        invalid("no_sof", TO_BOARD, good_s[1:], p.K_SYNTAX),
        invalid("bad_type_char", TO_BOARD, raw_frame("1", 1, b""), p.K_SYNTAX),
        invalid("bad_seq_hex", TO_BOARD, b"$S0G09 -0250000*0000\n", p.K_SYNTAX),
        invalid("no_star", TO_BOARD, good_s.replace(b"*", b"#"), p.K_SYNTAX),
        invalid("too_short", TO_BOARD, b"$S07\n", p.K_LENGTH),
        invalid("len_field_lies", TO_BOARD, raw_frame("S", 7, b" -0250000", ln=8), p.K_LENGTH),
        invalid("truncated", TO_HOST, good_sample[:40] + b"\n", p.K_LENGTH),
        invalid("extra_byte", TO_BOARD, good_s[:-1] + b"0\n", p.K_LENGTH),
        invalid("cr_before_lf", TO_BOARD, good_s[:-1] + b"\r\n", p.K_LENGTH),
        invalid("wrong_length_for_type", TO_BOARD, raw_frame("S", 7, b" -02500000"), p.K_LENGTH),
        invalid("payload_on_query", TO_BOARD, raw_frame("Q", 7, b" 1"), p.K_LENGTH),
        invalid("bad_field_char", TO_BOARD, raw_frame("S", 7, b" -025000x"), p.K_FIELD),
        invalid("missing_sign", TO_BOARD, raw_frame("S", 7, b" 00250000"), p.K_FIELD),
        invalid("negative_zero", TO_BOARD, raw_frame("S", 7, b" -0000000"), p.K_FIELD),
        invalid("no_space_before_field", TO_BOARD, raw_frame("S", 7, b"--0250000"), p.K_FIELD),
        invalid("lowercase_hex_field", TO_HOST,
                raw_frame("h", 5, b" 000042000000 A 000a 0003"), p.K_FIELD),
        invalid("bad_text_char", TO_HOST,
                raw_frame("i", 0, b" 01 00 1.0.0___ pico ads1220 0123456789ABCDEF"), p.K_FIELD),
        invalid("unknown_type", TO_BOARD, raw_frame("Z", 7, b""), p.K_TYPE),
        invalid("board_type_to_board", TO_BOARD, good_sample, p.K_TYPE),
        invalid("host_type_to_host", TO_HOST, good_s, p.K_TYPE),
        invalid("garbage_text", TO_HOST, b"Pico booting...\n", p.K_SYNTAX),
        invalid("garbage_binary", TO_HOST, bytes([0xFF, 0x00, 0x24, 0x13, 0x37]) + b"\n",
                p.K_SYNTAX),
        invalid("overlong", TO_HOST, b"$" + b"A" * 200 + b"\n", p.K_OVERLONG),
        invalid("unexpected_seq", TO_HOST, good_sample, p.K_SEQ, expect_seq=0x29),
    ]
    v.append(valid("expected_seq", TO_HOST, "s", 0x2A, [1, 2, 3, 4, 5, 6, 0, 0]))
    v[-1]["expect_seq"] = 0x2A
    return v


def _lower_crc(frame: bytes) -> bytes:
    lowered = frame[:-5] + frame[-5:-1].lower() + b"\n"
    assert lowered != frame, "pick a frame whose CRC has a letter"
    return lowered


def streams(rng: random.Random) -> list[dict[str, Any]]:
    s1 = p.encode("s", 1, [10, 20, 30, 40, 50, 60, 0, 0])
    s2 = p.encode("s", 2, [11, 21, 31, 41, 51, 61, 0, 0])
    garbage = bytearray(rng.randrange(256) for _ in range(90))
    garbage[20] = garbage[41] = garbage[42] = garbage[70] = 0x0A  # several lines, one blank
    garbage = bytes(garbage)
    n_garbage_lines = sum(1 for part in garbage.split(b"\n")[:-1] if part)
    # the trailing partial garbage line is completed by the newline we append
    tail = garbage.split(b"\n")[-1]
    out = [
        {"name": "garbage_then_frames", "dir": TO_HOST,
         "wire_hex": (garbage + b"\n" + s1 + s2).hex(),
         "accepted": [["s", 1], ["s", 2]], "rejected": n_garbage_lines + (1 if tail else 0)},
        {"name": "lost_newline_merges", "dir": TO_HOST, "wire_hex": (s1[:-1] + s2).hex(),
         "accepted": [], "rejected": 1},
        {"name": "cut_frame_then_frame", "dir": TO_HOST, "wire_hex": (s1[:30] + s2).hex(),
         "accepted": [], "rejected": 1},
        {"name": "overlong_then_frame", "dir": TO_HOST,
         "wire_hex": (b"x" * 300 + b"\n" + s1).hex(), "accepted": [["s", 1]], "rejected": 1},
        {"name": "blank_lines_ignored", "dir": TO_HOST,
         "wire_hex": (b"\n\n" + s1 + b"\n" + s2).hex(), "accepted": [["s", 1], ["s", 2]],
         "rejected": 0},
        {"name": "host_burst", "dir": TO_BOARD,
         "wire_hex": (p.encode("I", 0) + b"noise\n" + p.encode("C", 1, CONFIG)
                      + p.encode("S", 2, [5]) + p.encode("S", 3, [6])[:-6] + b"0000\n"
                      + p.encode("Q", 4)).hex(),
         "accepted": [["I", 0], ["C", 1], ["S", 2], ["Q", 4]], "rejected": 2},
    ]
    return out


def scaling(rng: random.Random) -> dict[str, Any]:
    cases = []
    for chan in (*ch.ADC_CHANNELS, ch.CURRENT):
        for fs in chan.ranges:
            codes = [0, 1, -1, 2, -2, 3, -3, chan.code_max, chan.code_min, chan.code_max - 1,
                     chan.code_min + 1]
            codes += [rng.randint(chan.code_min, chan.code_max) for _ in range(6)]
            for code in codes:
                cases.append({"channel": chan.name, "bits": chan.bits, "fs": fs, "code": code,
                              "value": ch.scale(code, chan.bits, fs),
                              "rail": ch.at_rail(code, chan.bits)})
    currents = []
    requests = [0, 1, 249, 250, 251, -249, -250, -251, 500, -500, 999_750, 1_000_000, 1_000_001,
                -1_000_001, 1_023_500, 1_023_750, -1_024_000, 9_999_999, -9_999_999]
    for ilim in (1_000_000, 300_000, 0, 1_100_000):
        for i in requests + [rng.randint(-1_200_000, 1_200_000) for _ in range(4)]:
            cmd = ch.command_current(i, ilim)
            currents.append({"i_uA": i, "ilim_uA": ilim, "dac": cmd.dac_code,
                             "i_set_uA": cmd.i_set_uA, "limited": cmd.limited})
    ranges = []
    for chan in ch.ADC_CHANNELS:
        for req in [0, 1, *chan.ranges, *(r + 1 for r in chan.ranges)]:
            idx = ch.select_range(chan, req)
            ranges.append({"channel": chan.name, "requested": req,
                           "index": -1 if idx is None else idx})
    return {"adc": cases, "current": currents, "ranges": ranges}


def run_scenario(name: str, script: list[dict[str, Any]]) -> dict[str, Any]:
    io = core.ScriptedIO()
    board = core.BoardCore(io, IDENT)
    steps = []
    codes = [0, 0, 0, 0, 0]
    for st in script:
        io.t_us = st["t_us"]
        codes = st.get("codes", codes)
        io.codes = core.Codes(*codes)
        step: dict[str, Any] = {"t_us": st["t_us"], "codes": list(codes)}
        tx = b""
        if st.get("power_up"):
            board.power_up()
            step["power_up"] = True
        if st.get("poll"):
            board.poll()
            step["poll"] = True
        if "set_rx_bad" in st:  # start the counter near its top (saturation)
            board.rx_bad = st["set_rx_bad"]
            step["set_rx_bad"] = st["set_rx_bad"]
        if "board_fault" in st:  # the board layer reports a fault (flag bits 3-6)
            board.board_fault(st["board_fault"])
            step["board_fault"] = st["board_fault"]
        if "rx" in st:
            tx = b"".join(board.rx(st["rx"]))
            step["rx_hex"] = st["rx"].hex()
            step["rx_text"] = st["rx"].decode("latin-1")
        step.update(tx_hex=tx.hex(), tx_text=tx.decode("latin-1"), dac=io.dac,
                    ranges=list(io.ranges), state=board.state, rx_ok=board.rx_ok,
                    rx_bad=board.rx_bad)
        steps.append(step)
    return {"name": name, "identity": {"firmware": IDENT.firmware, "board": IDENT.board,
                                       "uid": IDENT.uid}, "steps": steps}


def scenarios() -> list[dict[str, Any]]:
    e = p.encode
    codes = [1000, 2_000_000, -8_000, 1_290_000, 4_000]  # t, film, psd, rtd, cur codes
    codes2 = [2000, 2_100_000, 9_000, 1_300_000, -7_999]
    rail = [3000, ch.FILM.code_max, 0, 0, 0]
    wd = [
        {"t_us": 0, "codes": codes, "rx": e("Q", 0)},
        {"t_us": 1_000, "rx": e("S", 1, [100_000])},
        {"t_us": 2_000, "rx": e("I", 2)},
        {"t_us": 3_000, "rx": e("C", 3, CONFIG)},
        {"t_us": 4_000, "rx": e("H", 4)},
        {"t_us": 900_000, "poll": True},  # IDLE: the watchdog is not armed yet
        {"t_us": 1_000_000, "codes": codes2, "rx": e("S", 5, [250_000])},
        {"t_us": 1_125_000, "rx": e("S", 6, [-1_200_000])},
        {"t_us": 1_250_000, "rx": e("S", 7, [12_345])},
        {"t_us": 1_300_000, "rx": e("H", 8)},
        {"t_us": 1_800_000, "poll": True},  # exactly watchdog_ms after the heartbeat: not yet
        {"t_us": 1_800_001, "poll": True},  # tripped
        {"t_us": 1_810_000, "rx": e("S", 9, [100_000])},  # answered, not obeyed
        {"t_us": 1_820_000, "rx": e("Q", 10)},
        {"t_us": 1_830_000, "rx": e("H", 11)},
        {"t_us": 1_840_000, "rx": e("C", 12, [1, 0, 200, 1_000_000, 2_000_000, 400_000_000,
                                               300_000])},
        {"t_us": 1_850_000, "rx": e("S", 13, [-400_000])},
        {"t_us": 1_860_000, "codes": rail, "rx": e("Q", 14)},
        {"t_us": 2_061_000, "rx": e("S", 15, [-100_000])},  # late: trips before it is handled
        {"t_us": 2_070_000, "power_up": True, "rx": e("Q", 16)},
    ]
    bad_s = e("S", 0x21, [5])
    bad = [
        {"t_us": 0, "codes": codes, "rx": e("C", 0x20, CONFIG)},
        {"t_us": 10, "rx": bad_s[:-5] + b"FFFF\n"},  # bad CRC: silence
        {"t_us": 20, "rx": b"\x00\xff garbage\n"},
        {"t_us": 30, "rx": raw_frame("Z", 0x22, b"")},
        {"t_us": 40, "rx": raw_frame("S", 0x23, b" +00000001")},
        {"t_us": 50, "rx": raw_frame("S", 0x24, b" +000000x")},
        {"t_us": 60, "rx": e("C", 0x25, [1, 0, 49, 1, 1, 1, 0])},
        {"t_us": 70, "rx": e("C", 0x26, [2, 0, 500, 1, 1, 1, 0])},
        {"t_us": 80, "rx": e("C", 0x27, [1, 0, 500, 2_500_001, 1, 1, 0])},
        {"t_us": 90, "rx": e("C", 0x28, [1, 0, 500, 1, 1, 1, 1_000_001])},
        {"t_us": 100, "rx": e("s", 0x29, [1, 2, 3, 4, 5, 6, 0, 0])},
        {"t_us": 110, "rx": b"$" + b"9" * 150 + b"\n"},
        {"t_us": 120, "rx": e("Q", 0x2A) + e("H", 0x2B) + e("S", 0x2C, [-3])},
        {"t_us": 130, "rx": raw_frame("Q", 0x2D, b" 12")},  # host not newer: rejected
    ]
    newer = [
        {"t_us": 0, "codes": codes, "rx": raw_frame("C", 0x30, p.LAYOUTS["C"].format(
            [1, 1, 500, 2_500_000, 10_240_000, 202_500_000, 1_000_000]) + b" 77")},
        {"t_us": 10, "rx": raw_frame("Q", 0x31, b" 12 abc")},  # host announced 1.1: accepted
        {"t_us": 20, "rx": raw_frame("S", 0x32, b" +0001000 1")},
        {"t_us": 30, "rx": raw_frame("S", 0x33, b" +0001000 ")},  # not a field: rejected
        {"t_us": 40, "rx": raw_frame("C", 0x34, p.LAYOUTS["C"].format(CONFIG) + b" 77")},
    ]
    faults = [
        # power-up: the board layer reports why it booted; a configure clears it
        {"t_us": 0, "codes": codes, "board_fault": core.WF_RESET_WATCHDOG | 0x0100,
         "rx": e("H", 0x40)},
        {"t_us": 10, "rx": e("C", 0x41, CONFIG)},
        {"t_us": 20, "rx": e("S", 0x42, [-200_000])},
        {"t_us": 30, "board_fault": core.WF_DAC_FAULT, "rx": e("Q", 0x43)},  # latched
        {"t_us": 40, "rx": e("S", 0x44, [-100_000])},
        {"t_us": 50, "board_fault": core.WF_ADC_STALE, "rx": e("H", 0x45)},
        {"t_us": 60, "rx": e("C", 0x46, CONFIG)},  # cleared
        {"t_us": 70, "rx": e("Q", 0x47)},
        # rx_bad saturates at FFFF instead of wrapping to a small number
        {"t_us": 80, "set_rx_bad": 0xFFFE, "rx": b"$Q0000*0000\n"},
        {"t_us": 90, "rx": b"$Q0000*0000\n$Q0000*0000\n" + e("H", 0x48)},
        # an empty line is no frame and not counted; an overlong one is counted
        {"t_us": 100, "set_rx_bad": 0, "rx": b"\n\n" + e("H", 0x49)},
        {"t_us": 110, "rx": b"$" + b"Q" * 127 + b"\n" + e("H", 0x4A)},
    ]
    return [run_scenario("watchdog_lifecycle", wd), run_scenario("bad_input", bad),
            run_scenario("newer_minor_host", newer), run_scenario("board_faults", faults)]


def layouts() -> dict[str, list[list[Any]]]:
    return {t: [[f.name, f.kind, f.width] for f in lay.fields] for t, lay in p.LAYOUTS.items()}


def generate() -> str:
    rng = random.Random(20240808)
    data = {
        "protocol": f"{p.PROTO_MAJOR}.{p.PROTO_MINOR}",
        "about": "Shared test vectors of the vo2rig bridge protocol; see PROTOCOL.md. "
                 "Generated by firmware_bridge/vectors/generate.py - do not edit.",
        "crc": {"algorithm": "CRC-16/CCITT-FALSE", "poly": 0x1021, "init": 0xFFFF,
                "check_input": "123456789", "check": 0x29B1,
                "cases": [{"hex": d.hex(), "crc": p.crc16(d)} for d in
                          (b"", b"123456789", b"S0709 -0250000", bytes(range(256)))]},
        "max_line": p.MAX_LINE,
        "layouts": layouts(),
        "frames": frames(),
        "streams": streams(rng),
        "scaling": scaling(rng),
        "scenarios": scenarios(),
    }
    assert data["crc"]["cases"][1]["crc"] == 0x29B1
    for case in data["crc"]["cases"]:
        assert case["crc"] == binascii.crc_hqx(bytes.fromhex(case["hex"]), 0xFFFF)
    return json.dumps(data, indent=1) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="fail if frames.json is out of date")
    args = ap.parse_args()
    text = generate()
    if args.check:
        if not OUT.exists() or OUT.read_text() != text:
            print(f"{OUT} is out of date; run {Path(__file__).name}", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
