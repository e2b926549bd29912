/* Raspberry Pi Pico pin map of the vo2rig DAQ board (see ../README.md, "Wiring"). */
#ifndef VB_PINS_H
#define VB_PINS_H

/* UART0 at 460800 8N1: the host link (a USB-UART adapter or a Pico debug probe). */
#define PIN_UART_TX 0
#define PIN_UART_RX 1
#define HOST_BAUD 460800u

/* SPI0: the two ADS1220 (mode 1, 1 MHz). */
#define PIN_SPI_SCK 18
#define PIN_SPI_MOSI 19
#define PIN_SPI_MISO 16
#define PIN_CS_RTD 17   /* ADS1220 #1: Pt100, ratiometric with IDAC1 and R_REF */
#define PIN_CS_FILM 20  /* ADS1220 #2: VO2 divider */
#define PIN_DRDY_RTD 21 /* active low */
#define PIN_DRDY_FILM 22

/* I2C0 at 400 kHz: ADS1115 (PSD, current monitor) and MCP4725 (current setpoint). */
#define PIN_I2C_SDA 4
#define PIN_I2C_SCL 5
#define ADS1115_ADDR 0x48 /* ADDR to GND */
#define MCP4725_ADDR 0x60 /* A0 to GND (some breakouts: 0x62) */

/* OPA548 E/S through an optocoupler: high enables the output stage. A 10 kOhm
 * pull-down keeps it disabled through reset and until the firmware decides. */
#define PIN_DRIVE_ENABLE 12

#define PIN_LED 25

#endif
