#include "hw.h"

#include "rp2040.h"

/* ---- clocks and resets ------------------------------------------------------------ */

void hw_unreset(uint32_t mask)
{
    REG_CLR(RESETS_RESET) = mask;
    while ((REG(RESETS_DONE) & mask) != mask) {
    }
}

void hw_clocks_init(void)
{
    REG(CLK_SYS_RESUS_CTRL) = 0;
    /* Crystal: 1-15 MHz range, start-up delay ~1 ms in units of 256 cycles. */
    REG(XOSC_CTRL) = XOSC_CTRL_1_15MHZ;
    REG(XOSC_STARTUP) = (HW_XOSC_HZ / 1000u + 128u) / 256u;
    REG_SET(XOSC_CTRL) = XOSC_CTRL_ENABLE;
    while (!(REG(XOSC_STATUS) & XOSC_STATUS_STABLE)) {
    }
    /* Run clk_sys and clk_ref from known sources while the PLL is reconfigured. */
    REG_CLR(CLK_SYS_CTRL) = CLK_SYS_SRC_AUX;
    while (!(REG(CLK_SYS_SELECTED) & 1u)) {
    }
    REG(CLK_REF_CTRL) = CLK_REF_SRC_XOSC;
    while (!(REG(CLK_REF_SELECTED) & (1u << CLK_REF_SRC_XOSC))) {
    }
    REG(CLK_REF_DIV) = CLK_DIV_1;
    /* PLL_SYS: 12 MHz / 1 * 125 = 1500 MHz VCO, / 6 / 2 = 125 MHz. */
    REG_SET(RESETS_RESET) = RESET_PLL_SYS;
    hw_unreset(RESET_PLL_SYS);
    REG(PLL_CS) = 1u; /* REFDIV */
    REG(PLL_FBDIV_INT) = 125u;
    REG_CLR(PLL_PWR) = PLL_PWR_PD | PLL_PWR_VCOPD;
    while (!(REG(PLL_CS) & PLL_CS_LOCK)) {
    }
    REG(PLL_PRIM) = (6u << 16) | (2u << 12);
    REG_CLR(PLL_PWR) = PLL_PWR_POSTDIVPD;
    /* clk_sys from the PLL (glitchless: aux source first, then switch). */
    REG(CLK_SYS_DIV) = CLK_DIV_1;
    REG(CLK_SYS_CTRL) = CLK_SYS_AUXSRC_PLL_SYS;
    REG_SET(CLK_SYS_CTRL) = CLK_SYS_SRC_AUX;
    while (!(REG(CLK_SYS_SELECTED) & 2u)) {
    }
    REG(CLK_PERI_CTRL) = CLK_PERI_ENABLE | CLK_PERI_AUXSRC_CLK_SYS;
    /* 1 us tick for the timer and the watchdog from clk_ref (12 MHz). */
    REG(WATCHDOG_TICK) = WATCHDOG_TICK_ENABLE | (HW_XOSC_HZ / 1000000u);
}

/* ---- timer -------------------------------------------------------------------------- */

static volatile uint32_t tick_period_us;

uint64_t hw_time_us(void)
{
    /* The raw registers have no latch: read high, low, high until consistent. */
    uint32_t hi = REG(TIMER_TIMERAWH), lo, hi2;
    for (;;) {
        lo = REG(TIMER_TIMERAWL);
        hi2 = REG(TIMER_TIMERAWH);
        if (hi == hi2) break;
        hi = hi2;
    }
    return ((uint64_t)hi << 32) | lo;
}

void hw_delay_us(uint32_t us)
{
    uint64_t end = hw_time_us() + us;
    while (hw_time_us() < end) {
    }
}

void hw_tick_start(uint32_t period_us)
{
    tick_period_us = period_us;
    REG(TIMER_INTR) = 1u;
    REG(TIMER_INTE) = 1u;
    REG(TIMER_ALARM0) = REG(TIMER_TIMERAWL) + period_us;
    REG(NVIC_ICPR) = 1u << IRQ_TIMER0;
    REG(NVIC_ISER) = 1u << IRQ_TIMER0;
}

void isr_timer0(void);
void isr_timer0(void)
{
    REG(TIMER_INTR) = 1u;
    REG(TIMER_ALARM0) = REG(TIMER_TIMERAWL) + tick_period_us;
}

/* ---- GPIO ----------------------------------------------------------------------------- */

void hw_gpio_function(unsigned pin, uint32_t func, bool pullup)
{
    REG(PAD(pin)) = PAD_IE | PAD_DRIVE_4MA | PAD_SCHMITT | (pullup ? PAD_PUE : 0u);
    REG(GPIO_CTRL(pin)) = func;
}

void hw_gpio_output(unsigned pin, bool value)
{
    hw_gpio_put(pin, value);
    REG(SIO_GPIO_OE_SET) = 1u << pin;
    hw_gpio_function(pin, FUNC_SIO, false);
}

void hw_gpio_put(unsigned pin, bool value)
{
    if (value) {
        REG(SIO_GPIO_OUT_SET) = 1u << pin;
    } else {
        REG(SIO_GPIO_OUT_CLR) = 1u << pin;
    }
}

void hw_gpio_input_pullup(unsigned pin, bool falling_edge_irq)
{
    REG(SIO_GPIO_OE_CLR) = 1u << pin;
    hw_gpio_function(pin, FUNC_SIO, true);
    if (falling_edge_irq) {
        REG(IO_INTR(pin)) = IO_EDGE_LOW(pin);
        REG_SET(IO_PROC0_INTE(pin)) = IO_EDGE_LOW(pin);
        REG(NVIC_ISER) = 1u << IRQ_IO_BANK0;
    }
}

bool hw_gpio_get(unsigned pin) { return (REG(SIO_GPIO_IN) >> pin) & 1u; }

void isr_io_bank0(void);
void isr_io_bank0(void)
{
    /* Only wakes the main loop, which polls the DRDY levels; clear every edge. */
    for (unsigned r = 0; r < 4u; r++) REG(IO_BANK0_BASE + 0xf0u + 4u * r) = 0xccccccccu;
}

/* ---- watchdog ------------------------------------------------------------------------ */

static uint32_t watchdog_load;

bool hw_reset_was_watchdog(void) { return REG(WATCHDOG_REASON) & WATCHDOG_REASON_TIMER; }

bool hw_reset_was_power_on(void)
{
    return (REG(VREG_CHIP_RESET) & CHIP_RESET_HAD_POR) != 0u;
}

void hw_watchdog_start(uint32_t ms)
{
    /* RP2040-E1: the counter decrements twice per tick, so load twice the time. */
    watchdog_load = ms * 1000u * 2u;
    REG(PSM_WDSEL) = PSM_WDSEL_ALL_BUT_OSC; /* a bite resets the whole chip */
    REG_CLR(WATCHDOG_CTRL) = WATCHDOG_CTRL_ENABLE;
    REG(WATCHDOG_LOAD) = watchdog_load;
    REG_SET(WATCHDOG_CTRL) = WATCHDOG_CTRL_ENABLE | WATCHDOG_CTRL_PAUSE_ALL;
}

void hw_watchdog_feed(void) { REG(WATCHDOG_LOAD) = watchdog_load; }

/* ---- UART0 ------------------------------------------------------------------------------ */

#define RX_RING 512u /* power of two */
#define TX_RING 512u

static volatile uint8_t rx_ring[RX_RING];
static volatile uint16_t rx_head, rx_tail; /* head: ISR writes, tail: main loop */
static volatile bool rx_overflow;
static uint8_t tx_ring[TX_RING];
static uint16_t tx_head, tx_tail;

void hw_uart_init(uint32_t baud)
{
    /* PL011 divisor in 1/64ths: clk_peri / (16 * baud), rounded. */
    uint32_t div = (8u * HW_CLK_SYS_HZ) / baud;
    REG(UART_IBRD) = div >> 7;
    REG(UART_FBRD) = ((div & 0x7fu) + 1u) / 2u;
    REG(UART_LCR_H) = UART_LCR_8N1_FIFO;
    REG(UART_CR) = UART_CR_ENABLE;
    REG(UART_IMSC) = UART_INT_RX | UART_INT_RT;
    REG(NVIC_ISER) = 1u << IRQ_UART0;
}

void isr_uart0(void);
void isr_uart0(void)
{
    while (!(REG(UART_FR) & UART_FR_RXFE)) {
        uint8_t b = (uint8_t)REG(UART_DR);
        uint16_t next = (uint16_t)((rx_head + 1u) & (RX_RING - 1u));
        if (next == rx_tail) {
            rx_overflow = true; /* dropped: the protocol resynchronises at the next '\n' */
        } else {
            rx_ring[rx_head] = b;
            rx_head = next;
        }
    }
    REG(UART_ICR) = UART_INT_RX | UART_INT_RT;
    if (REG(UART_MIS) & UART_INT_TX) {
        REG_CLR(UART_IMSC) = UART_INT_TX; /* the main loop refills the FIFO */
    }
}

int hw_uart_getc(void)
{
    uint8_t b;
    if (rx_tail == rx_head) return -1;
    b = rx_ring[rx_tail];
    rx_tail = (uint16_t)((rx_tail + 1u) & (RX_RING - 1u));
    return b;
}

bool hw_uart_rx_overflowed(void)
{
    bool o = rx_overflow;
    rx_overflow = false;
    return o;
}

size_t hw_uart_write(const uint8_t *data, size_t n)
{
    size_t k = 0;
    while (k < n) {
        uint16_t next = (uint16_t)((tx_head + 1u) & (TX_RING - 1u));
        if (next == tx_tail) break;
        tx_ring[tx_head] = data[k++];
        tx_head = next;
    }
    hw_uart_pump();
    return k;
}

void hw_uart_pump(void)
{
    while (tx_tail != tx_head && !(REG(UART_FR) & UART_FR_TXFF)) {
        REG(UART_DR) = tx_ring[tx_tail];
        tx_tail = (uint16_t)((tx_tail + 1u) & (TX_RING - 1u));
    }
    if (tx_tail != tx_head) {
        REG_SET(UART_IMSC) = UART_INT_TX; /* wake when the FIFO drains */
    }
}

void hw_wait_for_interrupt(void)
{
    /* With PRIMASK set a pending interrupt still ends WFI, so nothing that
     * arrives between the check and the WFI is slept through. */
    __asm volatile("cpsid i" ::: "memory");
    if (rx_tail == rx_head) __asm volatile("wfi" ::: "memory");
    __asm volatile("cpsie i" ::: "memory");
}

/* ---- SPI0 ------------------------------------------------------------------------------- */

void hw_spi_init(uint32_t hz)
{
    /* Bit rate = clk_peri / (CPSDVSR * (1 + SCR)), CPSDVSR = 2. */
    uint32_t scr = (HW_CLK_SYS_HZ / (2u * hz)) - 1u;
    REG(SPI_CPSR) = 2u;
    REG(SPI_CR0) = (scr << 8) | (1u << 7) /* SPH: mode 1 */ | 7u /* 8 bit */;
    REG(SPI_CR1) = SPI_CR1_SSE;
}

void hw_spi_transfer(const uint8_t *tx, uint8_t *rx, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        while (!(REG(SPI_SR) & SPI_SR_TNF)) {
        }
        REG(SPI_DR) = tx ? tx[i] : 0u;
        while (!(REG(SPI_SR) & SPI_SR_RNE)) {
        }
        {
            uint8_t b = (uint8_t)REG(SPI_DR);
            if (rx) rx[i] = b;
        }
    }
    while (REG(SPI_SR) & SPI_SR_BSY) {
    }
}

/* ---- I2C0 --------------------------------------------------------------------------------- */

void hw_i2c_init(uint32_t hz)
{
    uint32_t period = (HW_CLK_SYS_HZ + hz / 2u) / hz;
    uint32_t lcnt = period * 3u / 5u, hcnt = period - lcnt;
    REG(IC_ENABLE) = 0;
    REG(IC_CON) = IC_CON_MASTER | IC_CON_FAST | IC_CON_RESTART_EN | IC_CON_SLAVE_DISABLE |
                  IC_CON_TX_EMPTY_CTRL;
    REG(IC_FS_SCL_HCNT) = hcnt;
    REG(IC_FS_SCL_LCNT) = lcnt;
    REG(IC_FS_SPKLEN) = lcnt < 16u ? 1u : lcnt / 16u;
    REG(IC_SDA_HOLD) = (HW_CLK_SYS_HZ * 3u) / 10000000u + 1u; /* 300 ns */
    REG(IC_ENABLE) = 1;
}

static void i2c_target(uint8_t addr)
{
    REG(IC_ENABLE) = 0;
    REG(IC_TAR) = addr;
    REG(IC_ENABLE) = 1;
}

/* Wait for the STOP of a transaction; false on abort (NACK) or timeout. */
static bool i2c_finish(uint64_t deadline, bool expect_stop)
{
    for (;;) {
        uint32_t raw = REG(IC_RAW_INTR_STAT);
        if (raw & IC_INTR_TX_ABRT) {
            (void)REG(IC_CLR_TX_ABRT);
            while (!(REG(IC_RAW_INTR_STAT) & IC_INTR_STOP_DET) && hw_time_us() < deadline) {
            }
            (void)REG(IC_CLR_STOP_DET);
            return false;
        }
        if (!expect_stop && REG(IC_TXFLR) == 0u) return true;
        if (expect_stop && (raw & IC_INTR_STOP_DET)) {
            (void)REG(IC_CLR_STOP_DET);
            return true;
        }
        if (hw_time_us() >= deadline) return false;
    }
}

bool hw_i2c_write(uint8_t addr, const uint8_t *data, size_t n, bool nostop, uint32_t timeout_us)
{
    uint64_t deadline = hw_time_us() + timeout_us;
    i2c_target(addr);
    (void)REG(IC_CLR_TX_ABRT);
    (void)REG(IC_CLR_STOP_DET);
    for (size_t i = 0; i < n; i++) {
        while (REG(IC_TXFLR) >= IC_TX_FIFO_DEPTH) {
            if (hw_time_us() >= deadline) return false;
        }
        REG(IC_DATA_CMD) = data[i] | ((i + 1u == n && !nostop) ? IC_CMD_STOP : 0u);
        if (REG(IC_RAW_INTR_STAT) & IC_INTR_TX_ABRT) break;
    }
    return i2c_finish(deadline, !nostop);
}

bool hw_i2c_read(uint8_t addr, uint8_t *data, size_t n, uint32_t timeout_us)
{
    uint64_t deadline = hw_time_us() + timeout_us;
    if (REG(IC_TAR) != addr) i2c_target(addr);
    (void)REG(IC_CLR_TX_ABRT);
    (void)REG(IC_CLR_STOP_DET);
    for (size_t i = 0; i < n; i++) {
        REG(IC_DATA_CMD) = IC_CMD_READ | (i == 0 ? IC_CMD_RESTART : 0u) |
                           (i + 1u == n ? IC_CMD_STOP : 0u);
        while (REG(IC_RXFLR) == 0u) {
            if (REG(IC_RAW_INTR_STAT) & IC_INTR_TX_ABRT) return i2c_finish(deadline, true);
            if (hw_time_us() >= deadline) return false;
        }
        data[i] = (uint8_t)REG(IC_DATA_CMD);
    }
    return i2c_finish(deadline, true);
}

/* ---- cycle counter ----------------------------------------------------------------------- */

void hw_cycles_start(void)
{
    REG(SYST_RVR) = 0x00ffffffu;
    REG(SYST_CVR) = 0;
    REG(SYST_CSR) = 0x5u; /* enabled, processor clock, no interrupt */
}
