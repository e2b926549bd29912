#include "ads1220.h"

#include "hw.h"

#define CMD_RESET 0x06u
#define CMD_START 0x08u
#define CMD_WREG(first, n) ((uint8_t)(0x40u | ((first) << 2) | ((n) - 1u)))

static void command(const ads1220_t *adc, const uint8_t *bytes, size_t n)
{
    hw_gpio_put(adc->cs, 0);
    hw_spi_transfer(bytes, NULL, n);
    hw_gpio_put(adc->cs, 1);
}

void ads1220_init(ads1220_t *adc, unsigned cs, unsigned drdy)
{
    uint8_t reset = CMD_RESET;
    adc->cs = cs;
    adc->drdy = drdy;
    adc->last_us = hw_time_us();
    hw_gpio_output(cs, 1);
    hw_gpio_input_pullup(drdy, true);
    command(adc, &reset, 1);
    hw_delay_us(100); /* 50 us + 32 t_CLK after RESET */
}

void ads1220_configure(ads1220_t *adc, uint8_t r0, uint8_t r1, uint8_t r2, uint8_t r3)
{
    uint8_t wr[5] = {CMD_WREG(0u, 4u), r0, r1, r2, r3};
    uint8_t start = CMD_START;
    adc->reg[0] = r0;
    adc->reg[1] = r1;
    adc->reg[2] = r2;
    adc->reg[3] = r3;
    command(adc, wr, sizeof(wr));
    command(adc, &start, 1); /* in continuous mode, START restarts the digital filter */
    adc->last_us = hw_time_us();
}

bool ads1220_poll(ads1220_t *adc, int32_t *code)
{
    uint8_t raw[3];
    uint32_t u;
    if (hw_gpio_get(adc->drdy)) return false; /* DRDY is low while a result waits */
    hw_gpio_put(adc->cs, 0);
    hw_spi_transfer(NULL, raw, 3); /* direct read: data shifts out on DRDY */
    hw_gpio_put(adc->cs, 1);
    u = ((uint32_t)raw[0] << 16) | ((uint32_t)raw[1] << 8) | raw[2];
    *code = (u & 0x800000u) ? (int32_t)(u | 0xFF000000u) : (int32_t)u;
    adc->last_us = hw_time_us();
    return true;
}
