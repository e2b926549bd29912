/* TI ADS1220, 24-bit delta-sigma ADC on SPI (mode 1). Continuous conversion at
 * 20 SPS with simultaneous 50/60 Hz rejection; results are fetched when DRDY
 * falls, so the main loop never waits for a conversion. */
#ifndef VB_ADS1220_H
#define VB_ADS1220_H

#include <stdbool.h>
#include <stdint.h>

typedef struct {
    unsigned cs;
    unsigned drdy;
    uint8_t reg[4];
    uint64_t last_us; /* last conversion read (or restart): DRDY watch */
} ads1220_t;

/* Register values, named after the datasheet fields (SBAS501). */
#define ADS1220_MUX_AIN1_AIN2 (0x3u << 4)
#define ADS1220_MUX_AIN0_AVSS (0x8u << 4)
#define ADS1220_GAIN(log2g) ((uint8_t)((log2g) << 1))
#define ADS1220_PGA_BYPASS 0x01u
#define ADS1220_DR_20SPS (0x0u << 5)
#define ADS1220_CONTINUOUS 0x04u
#define ADS1220_VREF_INTERNAL (0x0u << 6)
#define ADS1220_VREF_REF0 (0x1u << 6)
#define ADS1220_REJECT_50_60 (0x1u << 4)
#define ADS1220_IDAC_500UA 0x5u
#define ADS1220_I1MUX_AIN0 (0x1u << 5)

void ads1220_init(ads1220_t *adc, unsigned cs, unsigned drdy);
/* Write all four configuration registers and restart conversions. */
void ads1220_configure(ads1220_t *adc, uint8_t r0, uint8_t r1, uint8_t r2, uint8_t r3);
/* If a new conversion is ready, store it in *code and return true. */
bool ads1220_poll(ads1220_t *adc, int32_t *code);

#endif
