# Two entry points: `make demo` (main job on the simulated rig) and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint venv clean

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

test: $(STAMP) lint
	$(BIN)/ruff check vo2rig tests bench
	$(BIN)/python -m pytest

clean:
	rm -rf $(VENV) out
