#include "mcp4725.h"

#include "hw.h"
#include "pins.h"

#define I2C_TIMEOUT_US 2000u

bool mcp4725_write(uint16_t code)
{
    /* Fast mode write: power-down bits 00, then the 12-bit code. */
    uint8_t b[2] = {(uint8_t)((code >> 8) & 0x0Fu), (uint8_t)code};
    return hw_i2c_write(MCP4725_ADDR, b, 2, false, I2C_TIMEOUT_US);
}

bool mcp4725_ensure_powerup_code(uint16_t code)
{
    uint8_t r[5], w[3];
    uint16_t eeprom;
    if (!hw_i2c_read(MCP4725_ADDR, r, 5, I2C_TIMEOUT_US)) return false;
    eeprom = (uint16_t)(((r[3] & 0x0Fu) << 8) | r[4]);
    if (eeprom == code) return true;
    w[0] = 0x60u; /* write DAC register and EEPROM */
    w[1] = (uint8_t)(code >> 4);
    w[2] = (uint8_t)((code & 0x0Fu) << 4);
    if (!hw_i2c_write(MCP4725_ADDR, w, 3, false, I2C_TIMEOUT_US)) return false;
    for (int i = 0; i < 60; i++) { /* RDY/BSY (bit 7 of the status byte) goes high when done */
        hw_delay_us(1000);
        if (hw_i2c_read(MCP4725_ADDR, r, 1, I2C_TIMEOUT_US) && (r[0] & 0x80u)) return true;
    }
    return false;
}
