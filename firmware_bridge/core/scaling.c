#include "scaling.h"

/* The vo2rig Pico board (see ../README.md for the circuit):
 *  film: ADS1220 #2 AIN0 single-ended, PGA bypassed; 2.5 V is the ratiometric
 *        range (reference REFP0 = the REF5025 that also excites the divider),
 *        the others use the internal 2.048 V reference with gain 1, 2, 4.
 *  PSD:  INA159 (gain 0.2) into ADS1115 AIN0-AIN1; FSR 2.048..0.256 V at the ADC.
 *  RTD:  ADS1220 #1, IDAC 500 uA through the Pt100 and R_REF = 1.62 kOhm;
 *        PGA gain 8, 4, 2.
 *  current monitor: INA240A1 (gain 20) across 50 mOhm into ADS1115 AIN2-AIN3
 *        at FSR 2.048 V. */
static const int32_t FILM_RANGES[] = {512000, 1024000, 2048000, 2500000};
static const int32_t PSD_RANGES[] = {1280000, 2560000, 5120000, 10240000};
static const int32_t RTD_RANGES[] = {202500000, 405000000, 810000000};
static const int32_t CURRENT_RANGES[] = {2048000};

const vb_channel_t VB_FILM = {"film", 24, 4, FILM_RANGES};
const vb_channel_t VB_PSD = {"psd", 16, 4, PSD_RANGES};
const vb_channel_t VB_RTD = {"rtd", 24, 3, RTD_RANGES};
const vb_channel_t VB_CURRENT = {"current", 16, 1, CURRENT_RANGES};
const vb_channel_t *const VB_ADC_CHANNELS[VB_NCH] = {&VB_FILM, &VB_PSD, &VB_RTD};

int64_t vb_floor_div_pow2(int64_t num, unsigned shift)
{
    /* >> of a negative value is implementation-defined in C: shift magnitudes
     * only (a 64-bit division would be a slow library call on the Cortex-M0+). */
    uint64_t mask = ((uint64_t)1 << shift) - 1u;
    if (num >= 0) return (int64_t)((uint64_t)num >> shift);
    return -(int64_t)((((uint64_t)0 - (uint64_t)num) + mask) >> shift);
}

int32_t vb_scale(int32_t code, uint8_t bits, int32_t fs)
{
    int64_t num = (int64_t)code * fs + ((int64_t)1 << (bits - 2));
    return (int32_t)vb_floor_div_pow2(num, (unsigned)(bits - 1));
}

bool vb_at_rail(int32_t code, uint8_t bits)
{
    /* int32_t, not long: the same width on the board (32 bit) and the host (64 bit). */
    int32_t max = (int32_t)((INT32_C(1) << (bits - 1)) - 1);
    return code >= max || code <= -max - 1;
}

int vb_select_range(const vb_channel_t *ch, int64_t requested)
{
    if (requested <= 0) return -1;
    for (uint8_t i = 0; i < ch->nranges; i++) {
        if (ch->ranges[i] >= requested) return i;
    }
    return -1;
}

static int32_t round_div(int32_t num, int32_t den)
{
    int32_t mag = num < 0 ? -num : num;
    int32_t q = mag / den;
    if (2 * (mag % den) >= den) q++;
    return num < 0 ? -q : q;
}

vb_cmd_t vb_command_current(int32_t i_ua, int32_t ilim_ua)
{
    vb_cmd_t cmd;
    int32_t code;
    cmd.limited = false;
    if (i_ua > ilim_ua) {
        i_ua = ilim_ua;
        cmd.limited = true;
    } else if (i_ua < -ilim_ua) {
        i_ua = -ilim_ua;
        cmd.limited = true;
    }
    code = (int32_t)VB_DAC_MID + round_div(i_ua, VB_DAC_LSB_UA);
    if (code > (int32_t)VB_DAC_MAX) {
        code = (int32_t)VB_DAC_MAX;
        cmd.limited = true;
    } else if (code < 0) {
        code = 0;
        cmd.limited = true;
    }
    cmd.dac = (uint16_t)code;
    cmd.i_set_ua = (code - (int32_t)VB_DAC_MID) * VB_DAC_LSB_UA;
    return cmd;
}
