# Two entry points: `make demo` (main job on the simulated rig) and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast lint venv clean service-deps firmware-deps board firmware-report \
	web-deps web-report

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/vo2rig plant characterize --plot out/plant.png
	$(BIN)/vo2rig reproduce --out out/reproduce

# The import contract (.importlinter): layers, config sections, no import circle; then
# ruff (style, imports, stale noqa) and mypy (files and options in pyproject.toml)
lint: $(STAMP)
	$(BIN)/lint-imports
	$(BIN)/ruff check vo2rig tests bench
	$(BIN)/mypy

# everything: lint and every test tier
# Bytecode is cached even where the environment says PYTHONDONTWRITEBYTECODE (as some
# containers and CI images do): without the cache every run recompiles vo2rig and pytest
# rewrites the asserts of every test module again, about half of `make test-fast`'s time,
# and every `vo2rig` process a test starts compiles the package from source.
PYTEST := env -u PYTHONDONTWRITEBYTECODE $(BIN)/python -m pytest

test: $(STAMP) lint service-deps board web-deps
	$(PYTEST)
	@$(MAKE) --no-print-directory firmware-report
	@$(MAKE) --no-print-directory web-report

# ---- the board firmware: cross toolchain, emulator harness, build ---------------------------
# Installed with apt-get when missing and running as root; otherwise the packages are named
# and the firmware-in-the-loop tests are reported NOT RUN (and fail under CI=true).
FIRMWARE_APT := gcc-arm-none-eabi libnewlib-arm-none-eabi nodejs npm
FIRMWARE_UF2 := firmware_bridge/build/board/vo2rig_board.uf2
RP2040JS := firmware_bridge/sim/node_modules/rp2040js

firmware-deps:
	@if ! command -v arm-none-eabi-gcc >/dev/null || ! command -v npm >/dev/null \
	    || [ ! -f /usr/lib/arm-none-eabi/newlib/libc.a ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "firmware: installing $(FIRMWARE_APT)"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(FIRMWARE_APT); \
	  else \
	    echo "firmware: missing packages; install them with: sudo apt-get install $(FIRMWARE_APT)"; \
	  fi; \
	fi
	@if command -v npm >/dev/null && [ ! -d $(RP2040JS) ]; then \
	  npm ci --prefix firmware_bridge/sim --no-audit --no-fund --loglevel=error; fi

board: firmware-deps
	@if command -v arm-none-eabi-gcc >/dev/null; then $(MAKE) --no-print-directory -C firmware_bridge board; \
	else echo "firmware: no cross compiler, board image not built"; fi

firmware-report:
	@if [ ! -f $(FIRMWARE_UF2) ] || [ ! -d $(RP2040JS) ]; then \
	  echo; echo "!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!"; \
	  echo "!!  firmware-in-the-loop tests NOT RUN: no $(FIRMWARE_UF2) or no $(RP2040JS)"; \
	  echo "!!  install: sudo apt-get install $(FIRMWARE_APT); then: make board"; \
	  echo "!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!"; \
	  if [ "$$CI" = true ]; then exit 1; fi; \
	else echo "firmware-in-the-loop tests ran against $(FIRMWARE_UF2)"; fi

# ---- the browser tests (tests/web): Debian's Chromium, driven by Playwright -----------------
# Playwright comes with the test extra and drives the system browser by its path (it downloads
# none of its own). Chromium is installed with apt-get when missing and running as root;
# otherwise it is named and the browser tests are NOT RUN (and fail under CI=true).
web-deps:
	@if ! command -v chromium >/dev/null; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "web: installing chromium"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; \
	  else \
	    echo "web: no chromium; install it with: sudo apt-get install chromium"; \
	  fi; \
	fi

web-report:
	@if ! command -v chromium >/dev/null; then \
	  echo "!!  browser tests (tests/web) NOT RUN: no chromium (sudo apt-get install chromium)"; \
	  if [ "$$CI" = true ]; then exit 1; fi; \
	else echo "browser tests ran in $$(command -v chromium)"; fi

# the inner loop: in-process tests on the virtual clock that compute for less than a second
# (no wall-clock, subprocess, hardware-in-the-loop or slow tests)
FAST := not wallclock and not subprocess and not hil and not slow and not service
test-fast: $(STAMP)
	VO2RIG_HYPOTHESIS_PROFILE=fast $(PYTEST) -m "$(FAST)" --timeout 60

# The service tier (tests/service) boots the unit under systemd in a container: it needs root,
# debootstrap and systemd-nspawn (package systemd-container). As root they are installed here;
# otherwise the tier is reported NOT RUN at the end of the test output (and fails under CI=true).
service-deps:
	@if [ "$$(id -u)" = 0 ]; then \
	  if ! command -v debootstrap >/dev/null || ! command -v systemd-nspawn >/dev/null; then \
	    apt-get update -qq && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap systemd-container; \
	  fi; \
	else \
	  echo "service-deps: not root: the service tier (tests/service) will be NOT RUN"; \
	fi

clean:
	rm -rf $(VENV) out
