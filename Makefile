# Two entry points: `make demo` (main job on the simulated rig) and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint venv clean service-deps

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/vo2rig plant characterize --plot out/plant.png
	$(BIN)/vo2rig reproduce --out out/reproduce

# The import contract (.importlinter): layers, config sections, no import circle.
lint: $(STAMP)
	$(BIN)/lint-imports

test: $(STAMP) lint service-deps
	$(BIN)/ruff check vo2rig tests bench
	$(BIN)/python -m pytest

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
