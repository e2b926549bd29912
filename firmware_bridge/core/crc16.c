/* CRC-16/CCITT-FALSE, four bits at a time from a 16-entry table: a quarter of
 * the bitwise loop's work for 32 bytes of table, which matters on a Cortex-M0+
 * (and in its emulator) where every frame is checked once and sent once. */
#include "crc16.h"

static const uint16_t NIBBLE[16] = {
    0x0000, 0x1021, 0x2042, 0x3063, 0x4084, 0x50A5, 0x60C6, 0x70E7,
    0x8108, 0x9129, 0xA14A, 0xB16B, 0xC18C, 0xD1AD, 0xE1CE, 0xF1EF,
};

uint16_t vb_crc16_update(uint16_t crc, const uint8_t *data, size_t len)
{
    uint32_t c = crc;
    for (size_t i = 0; i < len; i++) {
        c = ((c << 4) & 0xFFFFu) ^ NIBBLE[((c >> 12) ^ (data[i] >> 4)) & 0xFu];
        c = ((c << 4) & 0xFFFFu) ^ NIBBLE[((c >> 12) ^ (data[i] & 0xFu)) & 0xFu];
    }
    return (uint16_t)c;
}
