/* CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, not reflected, no final xor.
 * Check value: vb_crc16("123456789", 9) == 0x29B1. */
#ifndef VB_CRC16_H
#define VB_CRC16_H

#include <stddef.h>
#include <stdint.h>

#define VB_CRC16_INIT 0xFFFFu

uint16_t vb_crc16_update(uint16_t crc, const uint8_t *data, size_t len);

static inline uint16_t vb_crc16(const uint8_t *data, size_t len)
{
    return vb_crc16_update(VB_CRC16_INIT, data, len);
}

#endif
