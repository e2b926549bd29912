/* The probe block: a few words at a fixed RAM address (0x20000000, see
 * memmap.ld) that the firmware refreshes every main-loop pass, for a debugger
 * (`x/10wx 0x20000000` over SWD) and the emulator harness (sim/harness.mjs)
 * to read the board's state without a byte on the host link. Word offsets are
 * part of the harness's interface: append, never reorder. */
#ifndef VB_PROBE_H
#define VB_PROBE_H

#include <stdint.h>

#define VB_PROBE_MAGIC 0x76623270u /* "vb2p" */

typedef struct {
    uint32_t magic;           /* 0: VB_PROBE_MAGIC once the main loop runs */
    uint32_t state;           /* 4: core state letter: U I A T */
    uint32_t dac_code;        /* 8: the code the core commanded */
    uint32_t rx_ok;           /* 12 */
    uint32_t rx_bad;          /* 16 */
    uint32_t flags;           /* 20: the status flags the next reply carries */
    uint32_t loop_max_cycles; /* 24: longest main-loop pass (clk_sys cycles, sleep excluded) */
    uint32_t loop_passes;     /* 28 */
    uint32_t rx_overflows;    /* 32: received bytes lost to a full ring buffer */
} vb_probe_t;

#endif
