/* Microchip MCP4725, 12-bit DAC on I2C, setting the Peltier current source.
 * Its EEPROM holds the power-up code; the firmware makes sure that is
 * mid-scale (zero current) so the board is safe before it even runs. */
#ifndef VB_MCP4725_H
#define VB_MCP4725_H

#include <stdbool.h>
#include <stdint.h>

bool mcp4725_write(uint16_t code);
/* Program the power-up code into EEPROM if it differs (takes up to 50 ms, once). */
bool mcp4725_ensure_powerup_code(uint16_t code);

#endif
