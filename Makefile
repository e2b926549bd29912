# Two entry points: `make demo` (main job on the simulated rig) and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo dist docs test test-fast test-latest lint lock venv clean sysdeps service-deps firmware-deps \
	board firmware-report web-deps web-report screenshots

# The venv holds exactly the lock's versions (requirements/test.txt, hashes checked), then
# vo2rig itself, editable, without dependencies of its own choosing. The installer is uv
# (about 10x pip's speed on the lock's ~130 packages: parallel downloads, a cache of unpacked
# wheels linked into the venv), itself installed by the venv's pip from its own hashed pin
# (requirements/uv.txt), so a fresh machine needs nothing but Python; its cache is uv's
# default (~/.cache/uv, UV_CACHE_DIR to move it). --system-certs: the machine's certificate
# authorities, as pip's. Not compiled at install (uv's default; pip's --no-compile): a
# module is compiled when first imported (and cached, see PYTEST below), not every file of
# every package at install (half of the install's time, most of it for modules no command
# imports). `make lock` refreshes both locks from pyproject's ranges and requirements/uv.in;
# `make test-latest` tries the newest versions those ranges allow.
LOCK := requirements/test.txt
UV_LOCK := requirements/uv.txt
VENV_UV := $(BIN)/uv pip install --quiet --system-certs --python $(BIN)/python
$(STAMP): pyproject.toml $(LOCK) $(UV_LOCK)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-compile \
	    --only-binary :all: --require-hashes -r $(UV_LOCK)
	$(VENV_UV) --require-hashes -r $(LOCK)
	$(VENV_UV) --no-deps --no-build-isolation -e .
	touch $(STAMP)

# uv resolves the ranges of pyproject.toml (extra `test`, which pulls in every other extra the
# tests use) and the build requirement for CPython 3.11 on x86_64 Linux, with hashes; and the
# pin of uv itself (requirements/uv.in: bump the release there)
UV ?= uv
lock:
	$(UV) pip compile pyproject.toml requirements/build.in --extra test --python-version 3.11 \
	    --python-platform x86_64-unknown-linux-gnu --generate-hashes --no-emit-package vo2rig \
	    --custom-compile-command "make lock" -q -o $(LOCK)
	$(UV) pip compile requirements/uv.in --python-version 3.11 \
	    --python-platform x86_64-unknown-linux-gnu --generate-hashes \
	    --custom-compile-command "make lock" -q -o $(UV_LOCK)

# the newest versions pyproject's ranges allow, in a venv of their own, on the fast tier and
# lint: what a lab's `pip install vo2rig` may resolve today
LATEST := .venv-latest
test-latest:
	rm -rf $(LATEST) && $(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/python -m pip install --quiet --disable-pip-version-check --upgrade \
	    -e '.[test]'
	$(LATEST)/bin/python -m pip freeze --exclude-editable > $(LATEST)/freeze.txt
	$(LATEST)/bin/lint-imports && $(LATEST)/bin/ruff check vo2rig tests bench && $(LATEST)/bin/mypy
	VO2RIG_HYPOTHESIS_PROFILE=fast env -u PYTHONDONTWRITEBYTECODE $(LATEST)/bin/python -m pytest \
	    -m "$(FAST)" --timeout 60 -p no:cacheprovider

venv: $(STAMP)

# the wheel and the sdist a lab installs (pip, pipx, a venv under /opt/vo2rig): the package
# with its defaults inside (vo2rig/defaults); built with the lock's setuptools, no download
dist: $(STAMP)
	rm -rf dist && $(BIN)/python -m build --no-isolation --outdir dist . >/dev/null
	@ls dist

demo: $(STAMP)
	$(BIN)/vo2rig plant characterize --plot out/plant.png
	$(BIN)/vo2rig reproduce --out out/reproduce

# The import contract (.importlinter): layers, config sections, no import circle; then
# ruff (style, imports, stale noqa) and mypy (files and options in pyproject.toml)
lint: $(STAMP)
	$(BIN)/lint-imports
	$(BIN)/ruff check vo2rig tests bench tools/docgen.py
	$(BIN)/mypy

# the documentation site (mkdocs.yml) into out/site, offline; --strict turns every warning into an
# error: a broken internal link or anchor, a page missing from the nav, a generated reference
# that cannot be made from the code (tools/docgen.py)
# (not --quiet: it hides the warnings, and then --strict has none to count)
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# everything: the system packages, lint and every test tier, each phase timed; the last lines
# are each phase's wall time and (from pytest) each tier's tests, summed time and wall span.
# Bytecode is cached even where the environment says PYTHONDONTWRITEBYTECODE (as some
# containers and CI images do): without the cache every run recompiles vo2rig and pytest
# rewrites the asserts of every test module again, about half of `make test-fast`'s time,
# and every `vo2rig` process a test starts compiles the package from source.
PYTEST := env -u PYTHONDONTWRITEBYTECODE $(BIN)/python -m pytest
# pytest-xdist workers: the tiers that mostly wait (wall clock, subprocesses, the board in its
# emulator, the containers) overlap with those that compute; each container's tests stay on
# one worker (--dist loadgroup, tests/service/conftest.py)
WORKERS ?= 3
TIMES := out/phase-times.txt
TIMED := TIMES=$(TIMES) tools/timed

test:
	@mkdir -p out && rm -f $(TIMES)
	@$(TIMED) "venv (from the lock)" $(MAKE) --no-print-directory venv
	@$(TIMED) "system packages" $(MAKE) --no-print-directory sysdeps
	@$(TIMED) "board firmware" $(MAKE) --no-print-directory board
	@$(TIMED) "lint" $(MAKE) --no-print-directory lint
	@$(TIMED) "docs" $(MAKE) --no-print-directory docs
	@$(TIMED) "pytest, every tier" $(PYTEST) -n $(WORKERS) --dist loadgroup
	@$(MAKE) --no-print-directory firmware-report
	@$(MAKE) --no-print-directory web-report
	@echo "phase                        wall time"; cat $(TIMES)

# the system packages of the firmware, browser and (as root) container tiers, where missing
sysdeps: firmware-deps web-deps service-deps

# ---- the board firmware: cross toolchain, emulator harness, build ---------------------------
# tools/sysdeps checks each prerequisite by what it provides and, as root, installs only the
# missing ones (never nodejs/npm over a working node and npm); otherwise it names the packages
# and the firmware-in-the-loop tests are reported NOT RUN (and fail under CI=true).
FIRMWARE_UF2 := firmware_bridge/build/board/vo2rig_board.uf2
RP2040JS := firmware_bridge/sim/node_modules/rp2040js

firmware-deps:
	@tools/sysdeps firmware
	@if command -v npm >/dev/null && [ ! -d $(RP2040JS) ]; then \
	  npm ci --prefix firmware_bridge/sim --no-audit --no-fund --loglevel=error; fi

board: firmware-deps
	@if command -v arm-none-eabi-gcc >/dev/null; then $(MAKE) --no-print-directory -C firmware_bridge board; \
	else echo "firmware: no cross compiler, board image not built"; fi

firmware-report:
	@if [ ! -f $(FIRMWARE_UF2) ] || [ ! -d $(RP2040JS) ]; then \
	  echo; echo "!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!"; \
	  echo "!!  firmware-in-the-loop tests NOT RUN: no $(FIRMWARE_UF2) or no $(RP2040JS)"; \
	  echo "!!  install what tools/sysdeps firmware names; then: make board"; \
	  echo "!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!!"; \
	  if [ "$$CI" = true ]; then exit 1; fi; \
	else echo "firmware-in-the-loop tests ran against $(FIRMWARE_UF2)"; fi

# ---- the browser tests (tests/web): Debian's Chromium, driven by Playwright -----------------
# Playwright comes with the test extra and drives the system browser by its path (it downloads
# none of its own). Chromium is installed with apt-get when missing and running as root;
# otherwise it is named and the browser tests are NOT RUN (and fail under CI=true).
web-deps:
	@tools/sysdeps web

web-report:
	@if ! command -v chromium >/dev/null; then \
	  echo "!!  browser tests (tests/web) NOT RUN: no chromium (sudo apt-get install chromium)"; \
	  if [ "$$CI" = true ]; then exit 1; fi; \
	else echo "browser tests ran in $$(command -v chromium)"; fi

# The live view's screenshots in the documentation (docs/figures/live-view-*.png, shown by
# docs/howto/live-view.md): the browser tests take them on the simulated rig as they go.
screenshots: $(STAMP) web-deps
	VO2RIG_SCREENSHOTS=docs/figures $(PYTEST) -p no:cacheprovider -n 0 -q tests/web/test_web_browser.py

# the inner loop: in-process tests on the virtual clock that compute for less than a second
# (no wall-clock, subprocess, hardware-in-the-loop or slow tests)
FAST := not wallclock and not subprocess and not hil and not slow and not service
test-fast: $(STAMP)
	VO2RIG_HYPOTHESIS_PROFILE=fast $(PYTEST) -m "$(FAST)" --timeout 60

# The service tier (tests/service) boots the unit under systemd in a container: it needs root,
# debootstrap and systemd-nspawn (package systemd-container). As root they are installed here;
# otherwise the tier is reported NOT RUN at the end of the test output (and fails under CI=true).
service-deps:
	@if [ "$$(id -u)" = 0 ]; then tools/sysdeps service; \
	else echo "service-deps: not root: the service tier (tests/service) will be NOT RUN"; fi

clean:
	rm -rf $(VENV) $(LATEST) out dist
