/* The board's channels: selectable ADC full scales, code -> wire-unit scaling,
 * and the current DAC. Integer arithmetic only, identical to
 * vo2rig/bridge/channels.py (checked by the shared vectors).
 *
 * Wire units: microvolts (film, PSD), micro-ohms (RTD), microamperes (current). */
#ifndef VB_SCALING_H
#define VB_SCALING_H

#include <stdbool.h>
#include <stdint.h>

typedef struct {
    const char *name;
    uint8_t bits;          /* signed codes in [-2^(bits-1), 2^(bits-1) - 1] */
    uint8_t nranges;
    const int32_t *ranges; /* full scales, ascending */
} vb_channel_t;

enum { VB_CH_FILM = 0, VB_CH_PSD = 1, VB_CH_RTD = 2, VB_NCH = 3 };

extern const vb_channel_t VB_FILM;    /* ADS1220 #2 AIN0, 24 bit */
extern const vb_channel_t VB_PSD;     /* ADS1115 AIN0-AIN1 behind the INA159, 16 bit */
extern const vb_channel_t VB_RTD;     /* ADS1220 #1 AIN1-AIN2, ratiometric to R_REF, 24 bit */
extern const vb_channel_t VB_CURRENT; /* ADS1115 AIN2-AIN3 from the INA240, 16 bit */
extern const vb_channel_t *const VB_ADC_CHANNELS[VB_NCH];

#define VB_DAC_BITS 12
#define VB_DAC_MID 2048u   /* zero current; the MCP4725's EEPROM power-up code */
#define VB_DAC_MAX 4095u
#define VB_DAC_LSB_UA 500
#define VB_ILIM_MAX_UA 1000000
#define VB_WATCHDOG_MIN_MS 50u
#define VB_WATCHDOG_MAX_MS 10000u
#define VB_WATCHDOG_DEFAULT_MS 500u

int64_t vb_floor_div_pow2(int64_t num, unsigned shift);
int32_t vb_scale(int32_t code, uint8_t bits, int32_t fs);
bool vb_at_rail(int32_t code, uint8_t bits);
/* Index of the smallest full scale >= requested, or -1. */
int vb_select_range(const vb_channel_t *ch, int64_t requested);

typedef struct {
    uint16_t dac;
    int32_t i_set_ua;
    bool limited;
} vb_cmd_t;

/* Clamp to +-ilim, quantise to the DAC (half away from zero), clamp to its range. */
vb_cmd_t vb_command_current(int32_t i_ua, int32_t ilim_ua);

#endif
