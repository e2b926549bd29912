#include "ads1115.h"

#include "hw.h"
#include "pins.h"

#define REG_CONVERSION 0x00u
#define REG_CONFIG 0x01u
#define OS_START 0x8000u
#define MODE_SINGLE 0x0100u
#define DR_475SPS (0x6u << 5)
#define COMP_DISABLE 0x0003u
#define I2C_TIMEOUT_US 2000u

static bool write_reg(uint8_t reg, uint16_t value)
{
    uint8_t b[3] = {reg, (uint8_t)(value >> 8), (uint8_t)value};
    return hw_i2c_write(ADS1115_ADDR, b, 3, false, I2C_TIMEOUT_US);
}

static bool read_reg(uint8_t reg, uint16_t *value)
{
    uint8_t b[2];
    if (!hw_i2c_write(ADS1115_ADDR, &reg, 1, true, I2C_TIMEOUT_US)) return false;
    if (!hw_i2c_read(ADS1115_ADDR, b, 2, I2C_TIMEOUT_US)) return false;
    *value = (uint16_t)((b[0] << 8) | b[1]);
    return true;
}

bool ads1115_start(uint8_t mux, uint8_t pga)
{
    uint16_t cfg = (uint16_t)(OS_START | ((mux & 0x7u) << 12) | ((pga & 0x7u) << 9) | MODE_SINGLE |
                              DR_475SPS | COMP_DISABLE);
    return write_reg(REG_CONFIG, cfg);
}

bool ads1115_poll(int32_t *code)
{
    uint16_t cfg, raw;
    if (!read_reg(REG_CONFIG, &cfg) || !(cfg & OS_START)) return false; /* OS = 1: idle/done */
    if (!read_reg(REG_CONVERSION, &raw)) return false;
    *code = (int16_t)raw;
    return true;
}
