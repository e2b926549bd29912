/* vo2rig DAQ board firmware: Raspberry Pi Pico (RP2040) + 2x ADS1220 + ADS1115
 * + MCP4725 driving an OPA548 Peltier current source. See ../README.md.
 *
 * One cooperative main loop, no interrupts of our own:
 *   - bytes from USB CDC go to the protocol core, replies go straight back;
 *   - the core's communication watchdog is polled every pass;
 *   - the ADCs convert continuously and their latest results are collected
 *     whenever they are ready, so a sample request is answered at once;
 *   - the RP2040 hardware watchdog (100 ms) reboots a hung firmware, and a
 *     reboot is the power-up state: output stage disabled, DAC at mid-scale.
 * Nothing but protocol frames is ever written to the USB port. */
#include <stdio.h>
#include <string.h>

#include "hardware/gpio.h"
#include "hardware/i2c.h"
#include "hardware/spi.h"
#include "hardware/watchdog.h"
#include "pico/stdlib.h"
#include "pico/unique_id.h"

#include "ads1115.h"
#include "ads1220.h"
#include "core.h"
#include "mcp4725.h"
#include "pins.h"

#define RX_BYTES_PER_PASS 256 /* at most this many received bytes between watchdog polls */
#define FIRMWARE_VERSION "1.0.0"
#define BOARD_NAME "pico-ads1220"
#define ADS1115_CONVERSION_US 2200u /* 475 SPS */
#define ADS1115_STUCK_US 20000u
#define HW_WATCHDOG_MS 100u

/* Range index -> converter setting, in the order of the tables in core/scaling.c. */
static const uint8_t FILM_GAIN_LOG2[] = {2, 1, 0, 0};          /* 0.512, 1.024, 2.048, 2.5 V */
static const uint8_t FILM_VREF[] = {ADS1220_VREF_INTERNAL, ADS1220_VREF_INTERNAL,
                                    ADS1220_VREF_INTERNAL, ADS1220_VREF_REF0};
static const uint8_t PSD_PGA[] = {5, 4, 3, 2};                  /* 1.28 .. 10.24 V at the PSD */
static const uint8_t RTD_GAIN_LOG2[] = {3, 2, 1};              /* 202.5, 405, 810 ohm */
#define CURRENT_PGA 2                                          /* +-2.048 V = +-2.048 A */

typedef struct {
    ads1220_t rtd, film;
    vb_codes_t latest;
    uint8_t psd_pga;
    bool converting_psd;
    uint64_t ads1115_started_us;
} board_t;

static board_t board;
static vb_core_t core;
static vb_ident_t ident;

/* ---- the core's I/O ---------------------------------------------------------- */

static uint64_t io_now_us(void *ctx)
{
    (void)ctx;
    return time_us_64();
}

static void io_set_dac(void *ctx, uint16_t code)
{
    (void)ctx;
    if (code == VB_DAC_MID) {
        /* Zero current: shut the output stage down as well, so zero does not
         * depend on the DAC and the level shifter being exactly at mid-scale. */
        gpio_put(PIN_DRIVE_ENABLE, 0);
        (void)mcp4725_write(code);
        return;
    }
    if (mcp4725_write(code)) {
        gpio_put(PIN_DRIVE_ENABLE, 1);
    } else {
        gpio_put(PIN_DRIVE_ENABLE, 0); /* the setpoint did not land: fail safe */
    }
}

static void io_set_ranges(void *ctx, uint8_t film, uint8_t psd, uint8_t rtd)
{
    (void)ctx;
    ads1220_configure(&board.film,
                      ADS1220_MUX_AIN0_AVSS | ADS1220_GAIN(FILM_GAIN_LOG2[film]) |
                          ADS1220_PGA_BYPASS,
                      ADS1220_DR_20SPS | ADS1220_CONTINUOUS,
                      (uint8_t)(FILM_VREF[film] | ADS1220_REJECT_50_60), 0x00);
    ads1220_configure(&board.rtd, ADS1220_MUX_AIN1_AIN2 | ADS1220_GAIN(RTD_GAIN_LOG2[rtd]),
                      ADS1220_DR_20SPS | ADS1220_CONTINUOUS,
                      ADS1220_VREF_REF0 | ADS1220_REJECT_50_60 | ADS1220_IDAC_500UA,
                      ADS1220_I1MUX_AIN0);
    board.psd_pga = PSD_PGA[psd];
}

static void io_read_codes(void *ctx, vb_codes_t *out)
{
    (void)ctx;
    *out = board.latest;
}

static const vb_io_t IO = {io_now_us, io_set_dac, io_set_ranges, io_read_codes, NULL};

/* ---- acquisition -------------------------------------------------------------- */

static void ads1115_next(void)
{
    board.converting_psd = !board.converting_psd;
    (void)ads1115_start(board.converting_psd ? ADS1115_MUX_AIN0_AIN1 : ADS1115_MUX_AIN2_AIN3,
                        board.converting_psd ? board.psd_pga : CURRENT_PGA);
    board.ads1115_started_us = time_us_64();
}

static void service_adcs(void)
{
    int32_t code;
    uint64_t now = time_us_64();
    if (ads1220_poll(&board.rtd, &code)) {
        board.latest.rtd = code;
        board.latest.t_us = now;
    }
    if (ads1220_poll(&board.film, &code)) {
        board.latest.film = code;
        board.latest.t_us = now;
    }
    if (now - board.ads1115_started_us >= ADS1115_CONVERSION_US) {
        if (ads1115_poll(&code)) {
            if (board.converting_psd) {
                board.latest.psd = code;
            } else {
                board.latest.cur = code;
            }
            board.latest.t_us = now;
            ads1115_next();
        } else if (now - board.ads1115_started_us > ADS1115_STUCK_US) {
            ads1115_next(); /* a bus hiccup lost the conversion: start over */
        }
    }
}

/* ---- main ------------------------------------------------------------------------ */

static void send(const uint8_t *frame, size_t n)
{
    fwrite(frame, 1, n, stdout);
    fflush(stdout);
}

static void make_identity(void)
{
    pico_unique_board_id_t id;
    pico_get_unique_board_id(&id);
    memset(&ident, 0, sizeof(ident));
    strncpy(ident.firmware, FIRMWARE_VERSION, sizeof(ident.firmware) - 1);
    strncpy(ident.board, BOARD_NAME, sizeof(ident.board) - 1);
    for (int i = 0; i < PICO_UNIQUE_BOARD_ID_SIZE_BYTES && i < 8; i++) {
        ident.uid = (ident.uid << 8) | id.id[i];
    }
}

int main(void)
{
    static uint8_t reply[VB_FRAME_CAP];

    /* Safe before anything else: the output stage off (it is also pulled off in hardware). */
    gpio_init(PIN_DRIVE_ENABLE);
    gpio_put(PIN_DRIVE_ENABLE, 0);
    gpio_set_dir(PIN_DRIVE_ENABLE, GPIO_OUT);
    gpio_init(PIN_LED);
    gpio_set_dir(PIN_LED, GPIO_OUT);

    stdio_init_all(); /* USB CDC only (see CMakeLists.txt), no CR/LF translation */

    i2c_init(i2c1, 400 * 1000);
    gpio_set_function(PIN_I2C_SDA, GPIO_FUNC_I2C);
    gpio_set_function(PIN_I2C_SCL, GPIO_FUNC_I2C);
    gpio_pull_up(PIN_I2C_SDA); /* weak; the board has 4.7 kOhm pull-ups */
    gpio_pull_up(PIN_I2C_SCL);

    spi_init(spi0, 1000 * 1000);
    spi_set_format(spi0, 8, SPI_CPOL_0, SPI_CPHA_1, SPI_MSB_FIRST); /* ADS1220: mode 1 */
    gpio_set_function(PIN_SPI_SCK, GPIO_FUNC_SPI);
    gpio_set_function(PIN_SPI_MOSI, GPIO_FUNC_SPI);
    gpio_set_function(PIN_SPI_MISO, GPIO_FUNC_SPI);

    (void)mcp4725_write(VB_DAC_MID);
    (void)mcp4725_ensure_powerup_code(VB_DAC_MID); /* a no-op after the first boot */

    ads1220_init(&board.rtd, PIN_CS_RTD, PIN_DRDY_RTD);
    ads1220_init(&board.film, PIN_CS_FILM, PIN_DRDY_FILM);
    make_identity();
    vb_core_power_up(&core, &IO, &ident); /* zero current, unconfigured, widest ranges */
    board.converting_psd = false;
    ads1115_next();

    watchdog_enable(HW_WATCHDOG_MS, true);
    for (;;) {
        int c;
        int budget = RX_BYTES_PER_PASS; /* a byte flood must not starve the watchdogs */
        watchdog_update();
        while (budget-- > 0 && (c = getchar_timeout_us(0)) >= 0) {
            size_t n = vb_core_rx_byte(&core, (uint8_t)c, reply, sizeof(reply));
            if (n > 0) send(reply, n);
        }
        vb_core_poll(&core);
        service_adcs();
        /* LED: steady while driving current, fast blink when the watchdog tripped. */
        gpio_put(PIN_LED, core.state == VB_ST_ARMED ||
                              (core.state == VB_ST_TRIPPED && (time_us_64() >> 17) & 1u));
    }
}
