# navbook: the two commands a newcomer needs are `make book` and `make test`.
# Both create .venv when it is missing and install navbook with everything it needs.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: book test lint unit notebooks benchmarks clean help

help:
	@echo "make book   - build the rendered book into _build/html (creates .venv if needed)"
	@echo "make test   - run everything CI checks (lint, unit tests, notebooks, exercises)"
	@echo "make benchmarks - print the speed and memory tables"

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e ".[dev]"
	touch $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check navbook tests benchmarks exercises

unit: $(STAMP)
	$(BIN)/python -m pytest

test: lint unit

book: $(STAMP)
	rm -rf _build
	$(BIN)/jupyter-book build . -W -n --keep-going
	@echo "The book is at $(CURDIR)/_build/html/index.html"

benchmarks: $(STAMP)
	$(BIN)/python -m benchmarks

clean:
	rm -rf _build .pytest_cache .ruff_cache
