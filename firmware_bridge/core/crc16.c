/* Bitwise CRC: frames are < 128 bytes at 8 Hz, so a 512-byte table would buy
 * nothing but flash; this costs a few microseconds per frame on a Cortex-M0+. */
#include "crc16.h"

uint16_t vb_crc16_update(uint16_t crc, const uint8_t *data, size_t len)
{
    uint32_t c = crc;
    for (size_t i = 0; i < len; i++) {
        c ^= (uint32_t)data[i] << 8;
        for (int bit = 0; bit < 8; bit++) {
            c = (c & 0x8000u) ? ((c << 1) ^ 0x1021u) : (c << 1);
        }
        c &= 0xFFFFu;
    }
    return (uint16_t)c;
}
