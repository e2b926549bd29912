"""The board image's packaging: boot2's CRC and the UF2 writer (firmware_bridge/tools)."""

from __future__ import annotations

import importlib.util
import struct
import sys
from pathlib import Path
from types import ModuleType

import pytest

REPO = Path(__file__).resolve().parents[2]
BUILD = REPO / "firmware_bridge" / "build" / "board"


def _tool(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, REPO / "firmware_bridge" / "tools"
                                                  / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


boot2 = _tool("boot2")
uf2 = _tool("uf2")


def test_boot2_crc_is_crc32_mpeg2() -> None:
    assert boot2.crc32_mpeg2(b"123456789") == 0x0376E6E7  # the catalogue's check value


def test_uf2_round_trips_and_marks_every_block_for_the_rp2040() -> None:
    image = bytes(range(256)) * 3 + b"\x01\x02"
    blob = uf2.to_uf2(image, 0x10000000)
    assert len(blob) == 512 * 4
    for k in range(4):
        words = struct.unpack_from("<8I", blob, 512 * k)
        assert words[3] == 0x10000000 + 256 * k and words[5:] == (k, 4, uf2.RP2040_FAMILY)
    base, back = uf2.from_uf2(blob)
    assert base == 0x10000000 and back == image + bytes(254)  # the last block is padded
    with pytest.raises(ValueError, match="magic"):
        uf2.from_uf2(b"\x00" * 512)


def test_the_built_image_boots_as_the_boot_rom_expects() -> None:
    """boot2 carries a valid CRC and the vector table follows it (run `make board` first)."""
    if not (BUILD / "vo2rig_board.uf2").exists():
        import os

        why = "firmware tests NOT RUN: no firmware_bridge/build/board image (make board)"
        if os.environ.get("CI") == "true":
            pytest.fail(why)
        pytest.skip(why)
    image = (BUILD / "vo2rig_board.bin").read_bytes()
    assert boot2.crc32_mpeg2(image[:252]) == int.from_bytes(image[252:256], "little")
    sp, reset = struct.unpack_from("<2I", image, 0x100)
    assert 0x20000000 < sp <= 0x20042000 and 0x10000100 < reset < 0x10000000 + len(image)
    assert reset & 1  # a Thumb entry point
    base, from_uf2 = uf2.from_uf2((BUILD / "vo2rig_board.uf2").read_bytes())
    assert base == 0x10000000 and from_uf2[: len(image)] == image
