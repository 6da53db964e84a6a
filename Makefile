# Two commands on a fresh machine:
#   make demo   installs into .venv and runs the paper's first simulation (tuned, configs/cube.yaml,
#               and the literal configs/paper_cube.yaml), writing results and figures to results/
#   make test   installs into .venv (plus the ARM cross-compiler and QEMU where apt is available)
#               and runs the test suite
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test lint install embedded-tools clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/regiontrack run configs/cube.yaml --out results/cube
	$(VENV)/bin/regiontrack run configs/paper_cube.yaml --out results/paper_cube

# arm-none-eabi-gcc and qemu-system-arm for the embedded tests (skipped with a reason if absent)
embedded-tools:
	@bash scripts/install-embedded-tools.sh

test: $(STAMP) embedded-tools
	$(PY) -m pytest

# ruff check (rules in pyproject.toml) and mypy on regiontrack/
lint: $(STAMP)
	$(VENV)/bin/ruff check regiontrack benchmarks scripts
	$(VENV)/bin/mypy

clean:
	rm -rf $(VENV) results build
