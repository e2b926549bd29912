/* Start-up: the vector table (at 0x10000100, right after boot2), the reset
 * handler that sets up .data and .bss, and default handlers. An unexpected
 * fault or interrupt parks the core; the hardware watchdog then reboots it
 * into the power-up state (current zero). */
#include <stdint.h>
#include <string.h>

extern uint32_t __stack_top, __data_load, __data_start, __data_end, __bss_start, __bss_end;
extern int main(void);

void reset_handler(void);
void isr_timer0(void);
void isr_io_bank0(void);
void isr_uart0(void);

static void park(void)
{
    for (;;) {
        __asm volatile("wfi");
    }
}

void reset_handler(void)
{
    uint32_t *src = &__data_load;
    for (uint32_t *dst = &__data_start; dst < &__data_end;) *dst++ = *src++;
    for (uint32_t *dst = &__bss_start; dst < &__bss_end;) *dst++ = 0;
    (void)main();
    park();
}

typedef void (*vector_t)(void);

#define NIRQ 32
__attribute__((section(".vectors"), used)) const vector_t vb_vectors[16 + NIRQ] = {
    [0] = (vector_t)(uintptr_t)&__stack_top,
    [1] = reset_handler,
    [2] = park,  /* NMI */
    [3] = park,  /* HardFault */
    [11] = park, /* SVCall */
    [14] = park, /* PendSV */
    [15] = park, /* SysTick (used as a counter only, never as an interrupt) */
    [16 + 0] = isr_timer0,
    [16 + 13] = isr_io_bank0,
    [16 + 20] = isr_uart0,
};
