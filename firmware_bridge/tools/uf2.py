#!/usr/bin/env python3
"""Write a raw RP2040 flash image as a UF2 file (for the BOOTSEL drive).

UF2 (https://github.com/microsoft/uf2): 512-byte blocks, each carrying 256
bytes of payload for one flash address, with the RP2040 family id so the boot
ROM accepts it.

    uf2.py IMAGE.bin OUT.uf2 [BASE_ADDRESS]     (default 0x10000000)
"""

from __future__ import annotations

import struct
import sys
from pathlib import Path

MAGIC_START0 = 0x0A324655  # "UF2\n"
MAGIC_START1 = 0x9E5D5157
MAGIC_END = 0x0AB16F30
FLAG_FAMILY_ID = 0x00002000
RP2040_FAMILY = 0xE48BFF56
PAYLOAD = 256


def to_uf2(image: bytes, base: int) -> bytes:
    chunks = [image[k : k + PAYLOAD] for k in range(0, len(image), PAYLOAD)]
    out = bytearray()
    for n, chunk in enumerate(chunks):
        data = chunk.ljust(476, b"\x00")  # 256 used, the rest of the data area zero
        out += struct.pack("<8I", MAGIC_START0, MAGIC_START1, FLAG_FAMILY_ID,
                           base + n * PAYLOAD, PAYLOAD, n, len(chunks), RP2040_FAMILY)
        out += data + struct.pack("<I", MAGIC_END)
    return bytes(out)


def from_uf2(blob: bytes) -> tuple[int, bytes]:
    """(base address, image): the inverse, for the tests and the emulator."""
    if len(blob) % 512:
        raise ValueError(f"UF2 of {len(blob)} bytes is not a whole number of 512-byte blocks")
    parts: dict[int, bytes] = {}
    for k in range(0, len(blob), 512):
        block = blob[k : k + 512]
        m0, m1, _flags, addr, size, _n, _total, _fam = struct.unpack_from("<8I", block)
        (end,) = struct.unpack_from("<I", block, 508)
        if (m0, m1, end) != (MAGIC_START0, MAGIC_START1, MAGIC_END):
            raise ValueError(f"UF2 block {k // 512} has bad magic numbers")
        parts[addr] = block[32 : 32 + size]
    base = min(parts)
    image = bytearray()
    for addr in sorted(parts):
        image += bytes(addr - base - len(image)) + parts[addr]
    return base, bytes(image)


def main(argv: list[str]) -> int:
    if len(argv) not in (3, 4):
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        return 2
    base = int(argv[3], 0) if len(argv) == 4 else 0x10000000
    Path(argv[2]).write_bytes(to_uf2(Path(argv[1]).read_bytes(), base))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
