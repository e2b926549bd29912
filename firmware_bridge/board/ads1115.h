/* TI ADS1115, 16-bit ADC on I2C, single-shot at 475 SPS, alternating between
 * the PSD (AIN0-AIN1) and the current monitor (AIN2-AIN3). Polled without
 * blocking: start a conversion, come back when the OS bit says it is done. */
#ifndef VB_ADS1115_H
#define VB_ADS1115_H

#include <stdbool.h>
#include <stdint.h>

#define ADS1115_MUX_AIN0_AIN1 0x0u
#define ADS1115_MUX_AIN2_AIN3 0x3u
/* PGA codes: 2 = +-2.048 V, 3 = +-1.024 V, 4 = +-0.512 V, 5 = +-0.256 V */

bool ads1115_start(uint8_t mux, uint8_t pga);
/* true and *code when the conversion started last has finished; false while busy
 * or on a bus error (the caller simply starts again). */
bool ads1115_poll(int32_t *code);

#endif
