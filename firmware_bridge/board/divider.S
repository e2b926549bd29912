/* 32-bit division through the RP2040's SIO hardware divider (8 cycles) instead
 * of libgcc's shift-and-subtract loop: protocol replies format ~55 decimal
 * digits each. The divider belongs to the core; no interrupt handler of this
 * firmware divides, so the main loop's use of it is never interrupted by
 * another. Division by zero gives the hardware's answer (quotient all ones,
 * remainder the dividend); C leaves it undefined and the firmware never does it. */
    .syntax unified
    .cpu cortex-m0plus
    .thumb

    .section .text.vb_divider, "ax"
    .global __aeabi_uidiv
    .global __aeabi_uidivmod
    .global __aeabi_idiv
    .global __aeabi_idivmod
    .type __aeabi_uidiv, %function
    .type __aeabi_uidivmod, %function
    .type __aeabi_idiv, %function
    .type __aeabi_idivmod, %function
    .thumb_func
__aeabi_uidiv:
    .thumb_func
__aeabi_uidivmod:
    ldr r2, =0xd0000000
    str r0, [r2, #0x60]      /* DIV_UDIVIDEND */
    str r1, [r2, #0x64]      /* DIV_UDIVISOR: starts the 8-cycle division */
    b wait
    .thumb_func
__aeabi_idiv:
    .thumb_func
__aeabi_idivmod:
    ldr r2, =0xd0000000
    str r0, [r2, #0x68]      /* DIV_SDIVIDEND */
    str r1, [r2, #0x6c]      /* DIV_SDIVISOR */
wait:
    b 1f                     /* 4 branches of 2 cycles each, plus the one above */
1:  b 1f
1:  b 1f
1:  b 1f
1:  ldr r1, [r2, #0x74]      /* DIV_REMAINDER */
    ldr r0, [r2, #0x70]      /* DIV_QUOTIENT, read last */
    bx lr
    .ltorg
