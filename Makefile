# Set-up is two commands on a fresh machine: `make demo` and `make test`. Both build .venv first.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
export MUJOCO_GL ?= egl

.PHONY: install demo test test-slow lint results restore clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# 2.13.0 is the CPU build on these machines' disk; any other torch pulls a CUDA build.
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

# The quick grid (every method under every delay, 2 seeds, 38 runs; the README gives its time), then its
# report: runs/quick/REPORT.md. Rerunning skips what is finished.
demo: install
	$(BIN)/pmdc reproduce --grid quick --out runs/quick

# A grid runs in the background, across sessions if need be:
#   .venv/bin/pmdc reproduce --grid paper --out runs/paper --workers 2 --no-report
# `make results` copies its record and finished runs' small files (no checkpoints, TensorBoard
# files or saved networks) into results/paper and reports them there, then copies the report's
# tables into the README's blocks of that grid (<!-- pmdc:paper/NAME -->).
# `make results SWEEP=teleop` (or teleop-expert, teleop-paper-io) publishes runs/teleop the same
# way into results/teleop, and updates the README's pmdc:teleop/NAME blocks, if it has any (a
# block names its grid, which for the shipped grids is also their runs/ directory's name).
SWEEP ?= paper
results: install
	test -f runs/$(SWEEP)/sweep.json || { echo "make results: no sweep in runs/$(SWEEP)" >&2; exit 1; }
	$(BIN)/pmdc publish runs/$(SWEEP) results/$(SWEEP)
	$(BIN)/pmdc report results/$(SWEEP) $(if $(shell grep -l '^<!-- pmdc:$(SWEEP)/' README.md),--update README.md)

# A new machine has no runs/: `make restore SWEEP=teleop` copies results/teleop's finished runs
# back into runs/teleop, and the same `pmdc reproduce` command trains only the rest.
restore: install
	$(BIN)/pmdc restore results/$(SWEEP) runs/$(SWEEP)

lint: install
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy

# The suite in TEST_WORKERS processes (pytest-xdist), a test file to a process so that each
# file's shared fixtures are built once: on these 2-core machines about half the serial time.
TEST_WORKERS ?= 2
test: lint
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

# The slow tests, left out of `make test` (pyproject's `-m "not slow"`): each trains short runs
# for minutes, so they are split test by test over the workers: 39 CPU-minutes here.
test-slow: install
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist load -m slow

clean:
	rm -rf $(VENV)
