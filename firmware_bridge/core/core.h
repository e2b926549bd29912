/* The board's protocol endpoint: state machine, communication watchdog and
 * sample formatting, behind a small I/O interface so the same code runs on
 * the Pico and in the host tests. vo2rig/bridge/core.py is the same machine in
 * Python (the emulator); the shared scenario vectors hold both to identical
 * replies.
 *
 *   UNCONFIGURED --C--> IDLE --S--> ARMED --(no S/H for watchdog_ms)--> TRIPPED
 *   any state --C--> IDLE (current zero); power-up/reset --> UNCONFIGURED
 *
 * The current is zero in every state but ARMED. */
#ifndef VB_CORE_H
#define VB_CORE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "proto.h"
#include "scaling.h"

#define VB_FLAG_WATCHDOG_TRIPPED (1u << 0)
#define VB_FLAG_ADC_OVERRANGE (1u << 1)
#define VB_FLAG_CURRENT_LIMITED (1u << 2)
/* Board faults (protocol 1.1), latched until the next configure: */
#define VB_FLAG_DAC_FAULT (1u << 3)      /* a write to the current DAC failed (output stage off) */
#define VB_FLAG_ADC_STALE (1u << 4)      /* an ADC stopped delivering conversions (no DRDY) */
#define VB_FLAG_RESET_WATCHDOG (1u << 5) /* the last reset was the hardware watchdog's */
#define VB_FLAG_RESET_POWER (1u << 6)    /* the last reset was power-on or brown-out */
#define VB_FLAGS_BOARD 0x0078u

#define VB_T_US_MOD 1000000000000ULL /* board timestamps wrap here (u12 on the wire) */

typedef struct {
    uint64_t t_us; /* when the scan completed */
    int32_t film, psd, rtd, cur;
} vb_codes_t;

typedef struct {
    uint64_t (*now_us)(void *ctx);                 /* since power-up, monotonic */
    void (*set_dac)(void *ctx, uint16_t code);     /* VB_DAC_MID = zero current */
    void (*set_ranges)(void *ctx, uint8_t film, uint8_t psd, uint8_t rtd);
    void (*read_codes)(void *ctx, vb_codes_t *out); /* the latest complete scan */
    void *ctx;
} vb_io_t;

typedef struct {
    char firmware[9]; /* t8 */
    char board[13];   /* t12 */
    uint64_t uid;     /* x16 */
} vb_ident_t;

typedef enum {
    VB_ST_UNCONFIGURED = 'U',
    VB_ST_IDLE = 'I',
    VB_ST_ARMED = 'A',
    VB_ST_TRIPPED = 'T',
} vb_state_t;

typedef struct {
    const vb_io_t *io;
    const vb_ident_t *ident;
    vb_deframer_t rx;
    vb_state_t state;
    uint8_t host_minor;
    uint32_t watchdog_us;
    uint64_t last_feed_us;
    int32_t ilim_ua;
    uint8_t ranges[VB_NCH];
    int32_t i_set_ua;
    uint16_t dac_code;
    bool limited;
    uint16_t board_flags; /* VB_FLAGS_BOARD bits reported by the board layer */
    uint32_t rx_ok;
    uint16_t rx_bad; /* saturates at 0xFFFF */
} vb_core_t;

/* Power-up state: current zero (DAC at mid-scale), unconfigured, widest ranges. */
void vb_core_power_up(vb_core_t *c, const vb_io_t *io, const vb_ident_t *ident);

/* Feed one received byte. When it completes a frame that warrants a reply, the
 * reply is written to `reply` (cap >= VB_FRAME_CAP) and its length returned. */
size_t vb_core_rx_byte(vb_core_t *c, uint8_t byte, uint8_t *reply, size_t cap);

/* The board layer reports a fault (VB_FLAGS_BOARD bits); latched until a configure. */
void vb_core_board_fault(vb_core_t *c, uint16_t flags);

/* The status flags the next sample or heartbeat reply carries. */
uint16_t vb_core_flags(const vb_core_t *c);

/* The communication watchdog; call it from the main loop at least every few ms. */
void vb_core_poll(vb_core_t *c);

#endif
