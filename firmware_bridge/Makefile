# The portable firmware core for the host (tests) and the board firmware for the RP2040.
#
#   make -C firmware_bridge test      host build with ASan/UBSan, run against the vectors
#   make -C firmware_bridge board     RP2040 firmware: build/board/vo2rig_board.{elf,bin,uf2}
#   make -C firmware_bridge vectors   regenerate vectors/frames.json (needs the venv)
#   make -C firmware_bridge clean
CC ?= cc
PYTHON ?= ../.venv/bin/python
BUILD ?= build/host
WARN := -std=c99 -pedantic -Wall -Wextra -Werror -Wshadow -Wstrict-prototypes -Wconversion
SAN ?= -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
CFLAGS ?= -O1 -g
CORE := core/crc16.c core/proto.c core/scaling.c core/core.c
HOST := host/test_core.c host/json.c
HDRS := $(wildcard core/*.h host/*.h)

.PHONY: test board size vectors clean

# ---- RP2040 (gcc-arm-none-eabi + libnewlib-arm-none-eabi, no SDK) ------------------
ARM ?= arm-none-eabi-
BOARD_OUT := build/board
BOARD_SRC := board/startup.c board/divider.S board/hw.c board/ads1220.c board/ads1115.c board/mcp4725.c \
             board/main.c $(CORE)
BOARD_HDRS := $(wildcard board/*.h core/*.h)
ARCH := -mcpu=cortex-m0plus -mthumb
BOARD_CFLAGS := $(ARCH) -std=c99 -Wall -Wextra -Werror -Wshadow -Wstrict-prototypes \
                -Os -g -ffunction-sections -fdata-sections -ffreestanding -Icore -Iboard
BOARD_LDFLAGS := $(ARCH) -nostartfiles --specs=nano.specs -T board/memmap.ld \
                 -Wl,--gc-sections -Wl,-Map=$(BOARD_OUT)/vo2rig_board.map
HOSTPY ?= python3

board: $(BOARD_OUT)/vo2rig_board.uf2 $(BOARD_OUT)/vo2rig_board.bin size

$(BOARD_OUT)/boot2.elf: board/boot2.S
	@mkdir -p $(BOARD_OUT)
	$(ARM)gcc $(ARCH) -nostdlib -Wl,-Ttext=0x20041f00 -Wl,-e,boot2_entry -o $@ $<

$(BOARD_OUT)/boot2_padded.S: $(BOARD_OUT)/boot2.elf tools/boot2.py
	$(ARM)objcopy -O binary $< $(BOARD_OUT)/boot2.bin
	$(HOSTPY) tools/boot2.py $(BOARD_OUT)/boot2.bin $@

$(BOARD_OUT)/vo2rig_board.elf: $(BOARD_SRC) $(BOARD_HDRS) board/memmap.ld $(BOARD_OUT)/boot2_padded.S
	$(ARM)gcc $(BOARD_CFLAGS) $(BOARD_LDFLAGS) -o $@ $(BOARD_OUT)/boot2_padded.S $(BOARD_SRC) -lgcc

$(BOARD_OUT)/vo2rig_board.bin: $(BOARD_OUT)/vo2rig_board.elf
	$(ARM)objcopy -O binary $< $@

$(BOARD_OUT)/vo2rig_board.uf2: $(BOARD_OUT)/vo2rig_board.bin tools/uf2.py
	$(HOSTPY) tools/uf2.py $< $@

size: $(BOARD_OUT)/vo2rig_board.elf
	$(ARM)size $<


$(BUILD)/test_core: $(CORE) $(HOST) $(HDRS)
	@mkdir -p $(BUILD)
	$(CC) $(WARN) $(CFLAGS) $(SAN) -o $@ $(CORE) $(HOST)

test: $(BUILD)/test_core
	$(BUILD)/test_core vectors/frames.json

vectors:
	$(PYTHON) vectors/generate.py

clean:
	rm -rf build
