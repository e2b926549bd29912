/* The RP2040 board layer: clocks, GPIO, timer, watchdog, UART0, SPI0, I2C0.
 * Register level (rp2040.h), no SDK; one core, interrupts only to wake the
 * main loop and to move received UART bytes into a ring buffer. */
#ifndef VB_HW_H
#define VB_HW_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define HW_CLK_SYS_HZ 125000000u
#define HW_XOSC_HZ 12000000u

void hw_clocks_init(void); /* XOSC 12 MHz -> PLL_SYS 125 MHz -> clk_sys, clk_peri; 1 us tick */
void hw_unreset(uint32_t mask);

uint64_t hw_time_us(void);
void hw_delay_us(uint32_t us);
void hw_tick_start(uint32_t period_us); /* periodic timer interrupt: wakes the main loop */
void hw_wait_for_interrupt(void);       /* sleep unless a received byte is waiting */

void hw_gpio_output(unsigned pin, bool value);
void hw_gpio_put(unsigned pin, bool value);
void hw_gpio_input_pullup(unsigned pin, bool falling_edge_irq);
bool hw_gpio_get(unsigned pin);
void hw_gpio_function(unsigned pin, uint32_t func, bool pullup);

/* Hardware watchdog: reboots the chip unless fed within `ms`. */
void hw_watchdog_start(uint32_t ms);
void hw_watchdog_feed(void);
bool hw_reset_was_watchdog(void); /* read before hw_watchdog_start */
bool hw_reset_was_power_on(void); /* power-on or brown-out */

void hw_uart_init(uint32_t baud);
int hw_uart_getc(void);             /* -1 when nothing is waiting */
bool hw_uart_rx_overflowed(void);   /* bytes were lost since the last call */
size_t hw_uart_write(const uint8_t *data, size_t n); /* queues; returns bytes queued */
void hw_uart_pump(void);            /* move queued bytes into the TX FIFO */

void hw_spi_init(uint32_t hz);      /* mode 1, 8 bit */
void hw_spi_transfer(const uint8_t *tx, uint8_t *rx, size_t n);

void hw_i2c_init(uint32_t hz);
/* Whole transactions; false on NACK, abort or timeout. */
bool hw_i2c_write(uint8_t addr, const uint8_t *data, size_t n, bool nostop, uint32_t timeout_us);
bool hw_i2c_read(uint8_t addr, uint8_t *data, size_t n, uint32_t timeout_us);

/* SysTick as a free-running cycle counter (24 bit, counts down). */
void hw_cycles_start(void);
static inline uint32_t hw_cycles(void) { return *(volatile uint32_t *)0xe000e018u; }

#endif
