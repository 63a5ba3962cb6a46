# Set-up and checks. `make demo` and `make test` are the README's quick start.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# The CPU build of torch (pip takes it from a local wheel where one is there); any other version
# downloads a CUDA build.
TORCH := torch==2.13.0

.PHONY: setup demo test lint

$(BIN)/racearena: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q $(TORCH)
	$(BIN)/pip install -q -e '.[dev,play,ray,rl]'
	touch $@

setup: $(BIN)/racearena

demo: setup  # a new demo each time: the last one's folder is replaced
	rm -rf runs/demo
	$(BIN)/racearena tournament --quick --out runs/demo

test: setup  # the suite on every core (pytest-xdist); a bare `pytest` runs it in one process
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/pytest -n auto

lint: setup  # the checks of `make test` without the suite (the code is not ruff-formatted)
	$(BIN)/ruff check .
	$(BIN)/mypy
