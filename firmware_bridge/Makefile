# Host build of the portable firmware core and its tests (the board build is
# CMake + pico-sdk, see board/CMakeLists.txt and README.md).
#
#   make -C firmware_bridge test      build with ASan/UBSan, run against the vectors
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

.PHONY: test vectors clean

$(BUILD)/test_core: $(CORE) $(HOST) $(HDRS)
	@mkdir -p $(BUILD)
	$(CC) $(WARN) $(CFLAGS) $(SAN) -o $@ $(CORE) $(HOST)

test: $(BUILD)/test_core
	$(BUILD)/test_core vectors/frames.json

vectors:
	$(PYTHON) vectors/generate.py

clean:
	rm -rf build
