/* RP2040 registers used by the board layer (RP2040 datasheet, chapter 2 and 4).
 * Only what this firmware touches; every address is from the datasheet's
 * register tables. Atomic aliases: +0x1000 XOR, +0x2000 SET, +0x3000 CLR. */
#ifndef VB_RP2040_H
#define VB_RP2040_H

#include <stdint.h>

#define REG(addr) (*(volatile uint32_t *)(uintptr_t)(addr))
#define REG_SET(addr) REG((addr) + 0x2000u)
#define REG_CLR(addr) REG((addr) + 0x3000u)

/* Resets */
#define RESETS_BASE 0x4000c000u
#define RESETS_RESET (RESETS_BASE + 0x0u)
#define RESETS_DONE (RESETS_BASE + 0x8u)
#define RESET_I2C0 (1u << 3)
#define RESET_IO_BANK0 (1u << 5)
#define RESET_PADS_BANK0 (1u << 8)
#define RESET_PLL_SYS (1u << 12)
#define RESET_SPI0 (1u << 16)
#define RESET_TIMER (1u << 21)
#define RESET_UART0 (1u << 22)

/* Power-on state machine: what the watchdog resets */
#define PSM_BASE 0x40010000u
#define PSM_WDSEL (PSM_BASE + 0x8u)
#define PSM_WDSEL_ALL_BUT_OSC 0x1fffcu /* everything except ROSC and XOSC */

/* Clocks */
#define CLOCKS_BASE 0x40008000u
#define CLK_REF_CTRL (CLOCKS_BASE + 0x30u)
#define CLK_REF_DIV (CLOCKS_BASE + 0x34u)
#define CLK_REF_SELECTED (CLOCKS_BASE + 0x38u)
#define CLK_SYS_CTRL (CLOCKS_BASE + 0x3cu)
#define CLK_SYS_DIV (CLOCKS_BASE + 0x40u)
#define CLK_SYS_SELECTED (CLOCKS_BASE + 0x44u)
#define CLK_PERI_CTRL (CLOCKS_BASE + 0x48u)
#define CLK_SYS_RESUS_CTRL (CLOCKS_BASE + 0x78u)
#define CLK_REF_SRC_XOSC 0x2u
#define CLK_SYS_SRC_AUX 0x1u
#define CLK_SYS_AUXSRC_PLL_SYS (0x0u << 5)
#define CLK_PERI_ENABLE (1u << 11)
#define CLK_PERI_AUXSRC_CLK_SYS (0x0u << 5)
#define CLK_DIV_1 (1u << 8)

/* Crystal oscillator (12 MHz on the Pico) */
#define XOSC_BASE 0x40024000u
#define XOSC_CTRL (XOSC_BASE + 0x0u)
#define XOSC_STATUS (XOSC_BASE + 0x4u)
#define XOSC_STARTUP (XOSC_BASE + 0xcu)
#define XOSC_CTRL_1_15MHZ 0xaa0u
#define XOSC_CTRL_ENABLE (0xfabu << 12)
#define XOSC_STATUS_STABLE (1u << 31)

/* System PLL */
#define PLL_SYS_BASE 0x40028000u
#define PLL_CS (PLL_SYS_BASE + 0x0u)
#define PLL_PWR (PLL_SYS_BASE + 0x4u)
#define PLL_FBDIV_INT (PLL_SYS_BASE + 0x8u)
#define PLL_PRIM (PLL_SYS_BASE + 0xcu)
#define PLL_CS_LOCK (1u << 31)
#define PLL_PWR_PD (1u << 0)
#define PLL_PWR_POSTDIVPD (1u << 3)
#define PLL_PWR_VCOPD (1u << 5)

/* Watchdog (also the 1 us tick of the timer) */
#define WATCHDOG_BASE 0x40058000u
#define WATCHDOG_CTRL (WATCHDOG_BASE + 0x0u)
#define WATCHDOG_LOAD (WATCHDOG_BASE + 0x4u)
#define WATCHDOG_REASON (WATCHDOG_BASE + 0x8u)
#define WATCHDOG_SCRATCH0 (WATCHDOG_BASE + 0xcu)
#define WATCHDOG_TICK (WATCHDOG_BASE + 0x2cu)
#define WATCHDOG_CTRL_ENABLE (1u << 30)
#define WATCHDOG_CTRL_PAUSE_ALL (7u << 24) /* JTAG, DBG0, DBG1 */
#define WATCHDOG_REASON_TIMER (1u << 0)
#define WATCHDOG_REASON_FORCE (1u << 1)
#define WATCHDOG_TICK_ENABLE (1u << 9)

/* Chip reset cause */
#define VREG_BASE 0x40064000u
#define VREG_CHIP_RESET (VREG_BASE + 0x8u)
#define CHIP_RESET_HAD_POR (1u << 8)

/* Timer (1 MHz, 64 bit) */
#define TIMER_BASE 0x40054000u
#define TIMER_ALARM0 (TIMER_BASE + 0x10u)
#define TIMER_TIMERAWH (TIMER_BASE + 0x24u)
#define TIMER_TIMERAWL (TIMER_BASE + 0x28u)
#define TIMER_INTR (TIMER_BASE + 0x34u)
#define TIMER_INTE (TIMER_BASE + 0x38u)

/* GPIO */
#define IO_BANK0_BASE 0x40014000u
#define GPIO_CTRL(n) (IO_BANK0_BASE + 0x4u + 8u * (n))
#define IO_INTR(n) (IO_BANK0_BASE + 0xf0u + 4u * ((n) / 8u))
#define IO_PROC0_INTE(n) (IO_BANK0_BASE + 0x100u + 4u * ((n) / 8u))
#define IO_EDGE_LOW(n) (4u << (4u * ((n) % 8u)))
#define FUNC_SPI 1u
#define FUNC_UART 2u
#define FUNC_I2C 3u
#define FUNC_SIO 5u
#define PADS_BANK0_BASE 0x4001c000u
#define PAD(n) (PADS_BANK0_BASE + 0x4u + 4u * (n))
#define PAD_IE (1u << 6)
#define PAD_DRIVE_4MA (1u << 4)
#define PAD_PUE (1u << 3)
#define PAD_PDE (1u << 2)
#define PAD_SCHMITT (1u << 1)
#define SIO_BASE 0xd0000000u
#define SIO_CPUID (SIO_BASE + 0x0u)
#define SIO_GPIO_IN (SIO_BASE + 0x4u)
#define SIO_GPIO_OUT_SET (SIO_BASE + 0x14u)
#define SIO_GPIO_OUT_CLR (SIO_BASE + 0x18u)
#define SIO_GPIO_OE_SET (SIO_BASE + 0x24u)
#define SIO_GPIO_OE_CLR (SIO_BASE + 0x28u)

/* UART0 (PL011) */
#define UART0_BASE 0x40034000u
#define UART_DR (UART0_BASE + 0x0u)
#define UART_RSR (UART0_BASE + 0x4u)
#define UART_FR (UART0_BASE + 0x18u)
#define UART_IBRD (UART0_BASE + 0x24u)
#define UART_FBRD (UART0_BASE + 0x28u)
#define UART_LCR_H (UART0_BASE + 0x2cu)
#define UART_CR (UART0_BASE + 0x30u)
#define UART_IMSC (UART0_BASE + 0x38u)
#define UART_MIS (UART0_BASE + 0x40u)
#define UART_ICR (UART0_BASE + 0x44u)
#define UART_FR_TXFF (1u << 5)
#define UART_FR_RXFE (1u << 4)
#define UART_LCR_8N1_FIFO (0x3u << 5 | 1u << 4)
#define UART_CR_ENABLE (1u << 0 | 1u << 8 | 1u << 9)
#define UART_INT_RX (1u << 4)
#define UART_INT_TX (1u << 5)
#define UART_INT_RT (1u << 6)

/* SPI0 (PL022) */
#define SPI0_BASE 0x4003c000u
#define SPI_CR0 (SPI0_BASE + 0x0u)
#define SPI_CR1 (SPI0_BASE + 0x4u)
#define SPI_DR (SPI0_BASE + 0x8u)
#define SPI_SR (SPI0_BASE + 0xcu)
#define SPI_CPSR (SPI0_BASE + 0x10u)
#define SPI_CR1_SSE (1u << 1)
#define SPI_SR_TNF (1u << 1)
#define SPI_SR_RNE (1u << 2)
#define SPI_SR_BSY (1u << 4)

/* I2C0 (DW_apb_i2c) */
#define I2C0_BASE 0x40044000u
#define IC_CON (I2C0_BASE + 0x00u)
#define IC_TAR (I2C0_BASE + 0x04u)
#define IC_DATA_CMD (I2C0_BASE + 0x10u)
#define IC_FS_SCL_HCNT (I2C0_BASE + 0x1cu)
#define IC_FS_SCL_LCNT (I2C0_BASE + 0x20u)
#define IC_RAW_INTR_STAT (I2C0_BASE + 0x34u)
#define IC_CLR_TX_ABRT (I2C0_BASE + 0x54u)
#define IC_CLR_STOP_DET (I2C0_BASE + 0x60u)
#define IC_ENABLE (I2C0_BASE + 0x6cu)
#define IC_TXFLR (I2C0_BASE + 0x74u)
#define IC_RXFLR (I2C0_BASE + 0x78u)
#define IC_SDA_HOLD (I2C0_BASE + 0x7cu)
#define IC_FS_SPKLEN (I2C0_BASE + 0xa0u)
#define IC_CON_MASTER (1u << 0)
#define IC_CON_FAST (2u << 1)
#define IC_CON_RESTART_EN (1u << 5)
#define IC_CON_SLAVE_DISABLE (1u << 6)
#define IC_CON_TX_EMPTY_CTRL (1u << 8)
#define IC_CMD_READ (1u << 8)
#define IC_CMD_STOP (1u << 9)
#define IC_CMD_RESTART (1u << 10)
#define IC_INTR_TX_ABRT (1u << 6)
#define IC_INTR_STOP_DET (1u << 9)
#define IC_TX_FIFO_DEPTH 16u

/* Cortex-M0+ system */
#define NVIC_ISER 0xe000e100u
#define NVIC_ICPR 0xe000e280u
#define SYST_CSR 0xe000e010u
#define SYST_RVR 0xe000e014u
#define SYST_CVR 0xe000e018u
#define SCB_VTOR 0xe000ed08u
#define IRQ_TIMER0 0u
#define IRQ_IO_BANK0 13u
#define IRQ_UART0 20u

#endif
