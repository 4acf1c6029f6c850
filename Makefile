# Set-up is two commands on a fresh machine: `make demo` and `make test`. Both build .venv first.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
export MUJOCO_GL ?= egl

.PHONY: install demo test lint results clean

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

# The paper grid runs in the background, across sessions if need be:
#   .venv/bin/pmdc reproduce --grid paper --out runs/paper --workers 2 --no-report
# `make results` copies its small files (no checkpoints or TensorBoard files) into results/paper
# and reports them there, then copies the report's tables into the README's results section.
results: install
	test -f runs/paper/sweep.json || { echo "make results: no sweep in runs/paper" >&2; exit 1; }
	rm -rf results/paper.tmp && mkdir -p results/paper.tmp
	tar -C runs/paper --exclude=checkpoints --exclude=tensorboard --exclude=.lock \
		--exclude='*.tmp' --exclude=REPORT.md --exclude='*.png' -cf - . | tar -C results/paper.tmp -xf -
	rm -rf results/paper && mv results/paper.tmp results/paper
	$(BIN)/pmdc report results/paper --update README.md

lint: install
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy

test: lint
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV)
