# Two entry points: `make demo` (set-up + the main job) and `make test` (set-up + tests).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-dev

.PHONY: demo test venv lint bench clean browser

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --quiet --upgrade pip

# -qq: setuptools prints an "Editable installation" note on every editable build (the
# flat layout's meta-path finder); errors still show.
$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet --quiet -e ".[dev]"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/hrcmap demo --out runs/demo

# The browser tests (tests/test_explore.py, tests/test_report_browser.py) drive Debian's
# headless Chromium through its chromedriver; installed here when missing.
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
browser:
	@if ! command -v chromium >/dev/null || ! command -v chromedriver >/dev/null; then \
		$(SUDO) apt-get update -qq && \
		DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq chromium chromium-driver; \
	fi

# Two pytest workers (pytest-xdist), one file per worker at a time: most tests are bound by
# one core (JAX compiles, subprocesses), so the suite takes ~11 minutes on the 2-core CI
# machine instead of ~17; `--dist loadfile` keeps each file's module fixtures in one worker.
TEST_WORKERS ?= 2
test: $(STAMP) browser
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_core.py
	$(BIN)/python benchmarks/bench_validation.py --quick

clean:
	rm -rf runs .pytest_cache
