# The two commands of the README: `make serve` and `make test`. Each creates what it needs.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
HOST ?= 127.0.0.1
PORT ?= 8000

.PHONY: serve test lint install bench chromium clean

# The environment: a virtualenv with the dependencies (re-made when pyproject.toml changes).
$(VENV)/.deps: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet ".[test]"
	touch $@

# Reinstall the package itself, non-editable, so tests run what a user installs (data files too).
install: $(VENV)/.deps
	$(BIN)/python -m pip install --quiet --no-deps --force-reinstall .

serve: install
	$(BIN)/biped-workbench serve --host $(HOST) --port $(PORT)

lint: $(VENV)/.deps
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy robot_description server

# The browser tests drive Debian's Chromium; install it when missing (as root, like CI).
chromium:
	@if [ ! -x /usr/bin/chromium ]; then \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium; \
	  else echo "the browser tests need Debian's chromium: sudo apt-get install chromium" >&2; exit 1; fi; \
	fi

test: install lint chromium
	$(BIN)/pytest

# Every benchmark, each figure beside its target; the soak runs 180 s (over 60 s memory still settles).
SOAK_SECONDS ?= 180
bench: install chromium
	$(BIN)/python benchmarks/bench_all.py --soak-seconds $(SOAK_SECONDS)

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache
