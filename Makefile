# Two entry points, each bootstrapping a local virtual environment (.venv) from the package registries.
#   make demo   set up, then run the main job on the paper's sparse pattern
#   make test   set up, then run the whole test suite
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_PROBLEM := problems/paper_sparse.toml
DEMO_OUT := out/paper_sparse

.PHONY: demo test setup clean chromium

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/coordplan check $(DEMO_PROBLEM)
	$(BIN)/coordplan plan $(DEMO_PROBLEM) --out $(DEMO_OUT) --mode paper --report
	$(BIN)/coordplan validate $(DEMO_OUT)/plan.json

# Debian's chromium for the report's browser test (as root, from the package registry); without it
# that one test is skipped.
chromium:
	@command -v chromium >/dev/null 2>&1 || { command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ] && \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium \
	  >/dev/null; } || echo "chromium not installed: the browser test will be skipped"

# Two workers (the machine's two cores); each test file whole on one worker but for the files tests/conftest.py
# splits, the longest units first (docs/testing.md). mypy runs beside the tests (one core for ~20 s from a cold
# cache, while the workers wait on solvers' subprocesses and the run's tail); its report is printed after theirs,
# either failing fails the target, and an interrupt stops it too.
test: $(STAMP) chromium
	$(BIN)/ruff check coordplan tests benchmarks problems examples
	$(BIN)/lint-imports --no-cache
	$(BIN)/mypy >$(VENV)/mypy.log 2>&1 & typing=$$!; \
	trap 'kill $$typing 2>/dev/null; exit 130' INT TERM; \
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup --no-loadscope-reorder; tests=$$?; \
	wait $$typing; typed=$$?; echo "mypy:"; cat $(VENV)/mypy.log; \
	[ $$tests -eq 0 ] && [ $$typed -eq 0 ]

clean:
	rm -rf $(VENV) out .pytest_cache
