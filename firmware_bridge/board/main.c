/* vo2rig DAQ board firmware: Raspberry Pi Pico (RP2040) + 2x ADS1220 + ADS1115
 * + MCP4725 driving an OPA548 Peltier current source. See ../README.md.
 *
 * One cooperative main loop; interrupts only move received bytes into a ring
 * buffer and wake the loop (UART0 receive, ADS1220 DRDY edges, a 1 ms timer
 * tick), which otherwise sleeps in WFI:
 *   - bytes from UART0 go to the protocol core, replies are queued to UART0;
 *   - the core's communication watchdog is polled every pass;
 *   - the ADCs convert continuously and their latest results are collected
 *     whenever they are ready, so a sample request is answered at once;
 *   - the board's own faults (a DAC write that failed on I2C, an ADC without
 *     conversions, the reason of the last reset) become status flags;
 *   - the RP2040 hardware watchdog (100 ms) reboots a hung firmware, and a
 *     reboot is the power-up state: output stage disabled, DAC at mid-scale.
 * Nothing but protocol frames is ever written to the host link. */
#include <string.h>

#include "ads1115.h"
#include "ads1220.h"
#include "core.h"
#include "hw.h"
#include "mcp4725.h"
#include "pins.h"
#include "probe.h"
#include "rp2040.h"

#define RX_BYTES_PER_PASS 256 /* at most this many received bytes between watchdog polls */
#define FIRMWARE_VERSION "1.1.0"
#define BOARD_NAME "pico-ads1220"
#ifndef BOARD_UID
#define BOARD_UID 0x0000000000000001ULL /* set per board at build time: -DBOARD_UID=0x... */
#endif
#define ADS1115_CONVERSION_US 2200u /* 475 SPS */
#define ADS1115_STUCK_US 20000u
#define ADC_STALE_US 250000u /* no conversion for 5 ADS1220 periods (20 SPS): the ADC is lost */
#define HW_WATCHDOG_MS 100u
#define TICK_US 10000u /* wakes the loop for the ADS1115 and the watchdogs */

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
    uint64_t ads1115_done_us;
    uint8_t range[VB_NCH]; /* the range index each channel's converter is set to */
} board_t;

static board_t board;
static vb_core_t core;
static vb_ident_t ident;

__attribute__((section(".probe"), used)) volatile vb_probe_t vb_probe;

/* ---- the core's I/O ---------------------------------------------------------- */

static uint64_t io_now_us(void *ctx)
{
    (void)ctx;
    return hw_time_us();
}

static void io_set_dac(void *ctx, uint16_t code)
{
    (void)ctx;
    if (code == VB_DAC_MID) {
        /* Zero current: shut the output stage down as well, so zero does not
         * depend on the DAC and the level shifter being exactly at mid-scale. */
        hw_gpio_put(PIN_DRIVE_ENABLE, 0);
        if (!mcp4725_write(code)) vb_core_board_fault(&core, VB_FLAG_DAC_FAULT);
        return;
    }
    if (mcp4725_write(code)) {
        hw_gpio_put(PIN_DRIVE_ENABLE, 1);
    } else {
        hw_gpio_put(PIN_DRIVE_ENABLE, 0); /* the setpoint did not land: fail safe */
        vb_core_board_fault(&core, VB_FLAG_DAC_FAULT);
    }
}

/* The latest code of a channel re-expressed at a new full scale (saturating at the
 * rails, which then read as overrange): until the converter's first result at the
 * new setting arrives, a sample must not scale an old code with the new range. */
static int32_t rescale(int32_t code, const vb_channel_t *ch, uint8_t from, uint8_t to)
{
    int64_t max = ((int64_t)1 << (ch->bits - 1)) - 1;
    int64_t v = (int64_t)code * ch->ranges[from] / ch->ranges[to];
    return (int32_t)(v > max ? max : v < -max - 1 ? -max - 1 : v);
}

static void io_set_ranges(void *ctx, uint8_t film, uint8_t psd, uint8_t rtd)
{
    (void)ctx;
    board.latest.film = rescale(board.latest.film, &VB_FILM, board.range[VB_CH_FILM], film);
    board.latest.psd = rescale(board.latest.psd, &VB_PSD, board.range[VB_CH_PSD], psd);
    board.latest.rtd = rescale(board.latest.rtd, &VB_RTD, board.range[VB_CH_RTD], rtd);
    board.range[VB_CH_FILM] = film;
    board.range[VB_CH_PSD] = psd;
    board.range[VB_CH_RTD] = rtd;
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
    board.ads1115_done_us = hw_time_us();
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
    board.ads1115_started_us = hw_time_us();
}

static void service_adcs(void)
{
    int32_t code;
    uint64_t now = hw_time_us();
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
            board.ads1115_done_us = now;
            ads1115_next();
        } else if (now - board.ads1115_started_us > ADS1115_STUCK_US) {
            ads1115_next(); /* a bus hiccup lost the conversion: start over */
        }
    }
    now = hw_time_us();
    if (now - board.rtd.last_us > ADC_STALE_US || now - board.film.last_us > ADC_STALE_US ||
        now - board.ads1115_done_us > ADC_STALE_US) {
        vb_core_board_fault(&core, VB_FLAG_ADC_STALE);
    }
}

/* ---- main ------------------------------------------------------------------------ */

static void make_identity(void)
{
    memset(&ident, 0, sizeof(ident));
    strncpy(ident.firmware, FIRMWARE_VERSION, sizeof(ident.firmware) - 1);
    strncpy(ident.board, BOARD_NAME, sizeof(ident.board) - 1);
    ident.uid = BOARD_UID;
}

static void publish(uint32_t pass_cycles)
{
    vb_probe.state = (uint32_t)core.state;
    vb_probe.dac_code = core.dac_code;
    vb_probe.rx_ok = core.rx_ok;
    vb_probe.rx_bad = core.rx_bad;
    vb_probe.flags = vb_core_flags(&core);
    if (pass_cycles > vb_probe.loop_max_cycles) vb_probe.loop_max_cycles = pass_cycles;
    vb_probe.loop_passes++;
}

int main(void)
{
    static uint8_t reply[VB_FRAME_CAP];
    uint16_t reset_flags = 0;

    /* Why did we boot? Read before anything re-arms the watchdog. */
    if (hw_reset_was_watchdog()) reset_flags |= VB_FLAG_RESET_WATCHDOG;
    if (hw_reset_was_power_on()) reset_flags |= VB_FLAG_RESET_POWER;

    hw_unreset(RESET_IO_BANK0 | RESET_PADS_BANK0);
    /* Safe before anything else: the output stage off (it is also pulled off in hardware). */
    hw_gpio_output(PIN_DRIVE_ENABLE, 0);
    hw_gpio_output(PIN_LED, 0);

    hw_clocks_init();
    hw_unreset(RESET_TIMER | RESET_UART0 | RESET_SPI0 | RESET_I2C0);
    memset((void *)&vb_probe, 0, sizeof(vb_probe));

    hw_i2c_init(400u * 1000u);
    hw_gpio_function(PIN_I2C_SDA, FUNC_I2C, true); /* weak; the board has 4.7 kOhm pull-ups */
    hw_gpio_function(PIN_I2C_SCL, FUNC_I2C, true);

    hw_spi_init(1000u * 1000u);
    hw_gpio_function(PIN_SPI_SCK, FUNC_SPI, false);
    hw_gpio_function(PIN_SPI_MOSI, FUNC_SPI, false);
    hw_gpio_function(PIN_SPI_MISO, FUNC_SPI, false);

    hw_uart_init(HOST_BAUD);
    hw_gpio_function(PIN_UART_TX, FUNC_UART, false);
    hw_gpio_function(PIN_UART_RX, FUNC_UART, true);

    (void)mcp4725_write(VB_DAC_MID);
    (void)mcp4725_ensure_powerup_code(VB_DAC_MID); /* a no-op after the first boot */

    for (int k = 0; k < VB_NCH; k++) {
        board.range[k] = (uint8_t)(VB_ADC_CHANNELS[k]->nranges - 1);
    }
    ads1220_init(&board.rtd, PIN_CS_RTD, PIN_DRDY_RTD);
    ads1220_init(&board.film, PIN_CS_FILM, PIN_DRDY_FILM);
    make_identity();
    vb_core_power_up(&core, &IO, &ident); /* zero current, unconfigured, widest ranges */
    vb_core_board_fault(&core, reset_flags);
    board.converting_psd = false;
    ads1115_next();

    hw_watchdog_start(HW_WATCHDOG_MS);
    hw_tick_start(TICK_US);
    hw_cycles_start();
    vb_probe.magic = VB_PROBE_MAGIC;
    for (;;) {
        int c;
        int budget = RX_BYTES_PER_PASS; /* a byte flood must not starve the watchdogs */
        uint32_t t0 = hw_cycles();
        hw_watchdog_feed();
        while (budget-- > 0 && (c = hw_uart_getc()) >= 0) {
            size_t n = vb_core_rx_byte(&core, (uint8_t)c, reply, sizeof(reply));
            if (n > 0) (void)hw_uart_write(reply, n);
        }
        if (hw_uart_rx_overflowed()) vb_probe.rx_overflows++;
        vb_core_poll(&core);
        service_adcs();
        hw_uart_pump();
        /* LED: steady while driving current, fast blink when the watchdog tripped. */
        hw_gpio_put(PIN_LED, core.state == VB_ST_ARMED ||
                                 (core.state == VB_ST_TRIPPED && (hw_time_us() >> 17) & 1u));
        publish((t0 - hw_cycles()) & 0x00ffffffu);
        hw_wait_for_interrupt();
    }
}
