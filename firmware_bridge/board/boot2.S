/* Second-stage boot for any standard SPI/QSPI flash: serial read command 03h,
 * 24-bit address, clk_sys / 4 (slow and universal, like the pico-sdk's
 * generic_03h). The boot ROM copies these 256 bytes to SRAM (0x20041f00),
 * checks the CRC32 in the last 4 (appended by tools/boot2.py) and calls the
 * code with lr = 0; it sets the SSI (XIP controller) up for memory-mapped
 * reads, then starts the application as the boot ROM would: VTOR = the vector
 * table at 0x10000100, SP and PC from its first two words. */
    .syntax unified
    .cpu cortex-m0plus
    .thumb
    .section .text
    .global boot2_entry
    .type boot2_entry, %function
    .thumb_func
boot2_entry:
    push {lr}
    ldr r3, =0x18000000      /* XIP_SSI_BASE */
    movs r1, #0
    str r1, [r3, #0x08]      /* SSIENR = 0: off while configuring */
    movs r1, #4
    str r1, [r3, #0x14]      /* BAUDR: clk_sys / 4 */
    ldr r1, =0x001f0300      /* CTRLR0: DFS_32 = 31 (32-bit frames), TMOD = EEPROM read, standard SPI */
    str r1, [r3, #0x00]
    ldr r1, =0x03000218      /* SPI_CTRLR0: XIP_CMD 03h, INST_L 8 bit, ADDR_L 24 bit, 1-1-1 */
    ldr r0, =0x180000f4
    str r1, [r0]
    movs r1, #0
    str r1, [r3, #0x04]      /* CTRLR1: NDF = 0, one 32-bit word per access */
    movs r1, #1
    str r1, [r3, #0x08]      /* SSIENR = 1 */
    pop {r0}
    cmp r0, #0
    beq vector_into_flash
    bx r0                    /* called by someone else: return */
vector_into_flash:
    ldr r0, =0x10000100      /* the application's vector table */
    ldr r1, =0xe000ed08      /* VTOR */
    str r0, [r1]
    ldmia r0, {r0, r1}
    msr msp, r0
    bx r1
    .ltorg
