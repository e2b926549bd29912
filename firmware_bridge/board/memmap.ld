/* RP2040 with 2 MB of QSPI flash (Raspberry Pi Pico). Flash: boot2 (256 B),
 * then the vector table at 0x10000100, code and constants. RAM: the probe
 * block at a fixed address (read by debuggers and the emulator harness),
 * .data, .bss, the stack at the top of the 256 KB main SRAM. */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x10000000, LENGTH = 2048K
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 256K
}

ENTRY(reset_handler)

SECTIONS
{
    .boot2 : {
        KEEP(*(.boot2))
    } > FLASH
    ASSERT(SIZEOF(.boot2) == 256, "boot2 must be exactly 256 bytes")

    .text : {
        KEEP(*(.vectors))
        *(.text*)
        *(.rodata*)
        . = ALIGN(4);
    } > FLASH

    .probe (NOLOAD) : {
        KEEP(*(.probe))
    } > RAM
    ASSERT(ADDR(.probe) == 0x20000000, "the probe block must sit at 0x20000000")

    .data : {
        __data_start = .;
        *(.data*)
        . = ALIGN(4);
        __data_end = .;
    } > RAM AT > FLASH
    __data_load = LOADADDR(.data);

    .bss (NOLOAD) : {
        __bss_start = .;
        *(.bss*)
        *(COMMON)
        . = ALIGN(4);
        __bss_end = .;
    } > RAM

    __stack_top = ORIGIN(RAM) + LENGTH(RAM);
    ASSERT(__bss_end + 4096 <= __stack_top, "less than 4 KB left for the stack")

    /DISCARD/ : { *(.ARM.exidx*) *(.ARM.attributes) *(.comment) }
}
