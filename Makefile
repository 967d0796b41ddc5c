# navbook: the two commands a newcomer needs are `make book` and `make test`.
# Both create .venv when it is missing and install navbook with everything it needs.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: book book-instructors test lint unit notebooks notebooks-portable browser chromium bubblewrap benchmarks clean help data lab

help:
	@echo "make book   - build the rendered book into _build/html (creates .venv if needed)"
	@echo "make test   - run everything CI checks (lint, unit tests, notebooks, exercises)"
	@echo "make benchmarks - print the speed and memory tables"
	@echo "make notebooks - check the chapters' committed outputs against the library (nbval)"
	@echo "make notebooks-portable - the same under other BLAS threads, CPU kernels and SIMD paths"
	@echo "make browser - open every built page in headless Chromium (after make book)"
	@echo "make data   - check the CAS datasets the book needs, fetch those missing (unless NAVBOOK_DATA is set)"
	@echo "make book-instructors - the book with worked solutions (never published)"
	@echo "make lab    - JupyterLab on the chapters and exercises, live sliders (installs the lab extra)"

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e ".[dev]"
	touch $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check navbook tests benchmarks exercises chapters

# The grader runs submissions under bubblewrap (tests/test_grading*.py exercise it), with a
# seccomp filter built by libseccomp (libseccomp2; python3-seccomp for /usr/bin/python3).
bubblewrap:
	@(command -v bwrap >/dev/null 2>&1 && [ -e /usr/lib/python3/dist-packages/seccomp.cpython-*.so ] \
	  && ldconfig -p | grep -q libseccomp.so.2) \
	  || (apt-get update && apt-get install -y bubblewrap libseccomp2 python3-seccomp) \
	  || echo "bubblewrap or libseccomp could not be installed: the grading tests use the fallbacks"

# Tests run on every core (pytest-xdist; JOBS=1 runs them in one process), a test file's
# tests in one worker (its module fixtures are computed once). One BLAS thread per worker:
# the workers already use every core, and OpenBLAS's own threads would only compete.
JOBS ?= logical
XDIST := -n $(JOBS) --dist loadfile
ONE_BLAS_THREAD := OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1

unit: $(STAMP) data bubblewrap
	@start=$$(date +%s); \
	$(ONE_BLAS_THREAD) $(BIN)/python -m pytest $(XDIST) || exit 1; \
	echo "unit tests passed in $$(( $$(date +%s) - start )) s"

test: data lint unit notebooks book browser

# --- the datasets -----------------------------------------------------------------------
# Without NAVBOOK_DATA (CI sets it, so CI never downloads), make sure every file the book
# needs is in the folder navbook uses (the repository's data/cas/ when it exists, else the
# user data folder): `navbook datasets fetch --book` checks them, does nothing when all are
# verified in place (no network needed, e.g. after `navbook datasets fetch --from DIR`) and
# downloads and verifies only what is missing. If that fails, stop here with its message
# rather than in eleven chapters.
data: $(STAMP)
	@if [ -z "$(NAVBOOK_DATA)" ]; then \
	  $(BIN)/navbook datasets fetch --book --quiet || { \
	    echo "make: stopped: the CAS datasets are not here and could not be fetched (see above)." >&2; \
	    echo "make: run '$(BIN)/navbook datasets fetch --from DIR' with a folder holding them, or set NAVBOOK_DATA to it." >&2; \
	    exit 1; }; \
	fi

# --- the book ---------------------------------------------------------------------------
# The chapters (exercise and instructor notebooks are checked by their own targets).
CHAPTERS := $(filter-out chapters/exercises% chapters/instructors%,$(wildcard chapters/*.ipynb))
# The book's JavaScript (MathJax, the ipywidgets embedder) comes from npm, not from a CDN.
NPM_STAMP := node_modules/.navbook-installed
# The venv first on PATH, so that the notebooks' kernels are the venv's Python.
VENV_PATH := PATH="$(CURDIR)/$(BIN):$$PATH"

$(NPM_STAMP): package.json package-lock.json
	@command -v npm >/dev/null 2>&1 || (apt-get update && apt-get install -y nodejs npm)
	npm ci --no-audit --no-fund
	touch $(NPM_STAMP)

# Every chapter runs in a kernel and its outputs must match the committed ones. Static
# widgets, as in the book: non-interactive runs create no ipywidgets (see run_chapters.py).
# The chapters run in parallel, one kernel per worker (a notebook's cells in one worker).
notebooks: $(STAMP) data
	@start=$$(date +%s); \
	$(VENV_PATH) $(ONE_BLAS_THREAD) NAVBOOK_STATIC=1 $(BIN)/python -m pytest -p no:cacheprovider $(XDIST) \
	  --nbval --nbval-current-env --nbval-sanitize-with chapters/nbval_sanitize.cfg \
	  --nbval-cell-timeout=600 $(CHAPTERS) || exit 1; \
	echo "chapters checked (nbval) in $$(( $$(date +%s) - start )) s"

# The instructors' edition: the book plus worked solutions of every exercise and project,
# into _build/instructors/ (never published; the chapters' committed outputs are shown).
book-instructors: $(STAMP) $(NPM_STAMP)
	$(BIN)/python chapters/_tools/instructors_edition.py
	$(VENV_PATH) NAVBOOK_STATIC=1 $(BIN)/jupyter-book build . --toc _instructors/_toc.yml \
	  --config _instructors/_config.yml --path-output _build/instructors -W -n --keep-going
	@echo "The instructors' edition is at $(CURDIR)/_build/instructors/_build/html/index.html"

# The same check on "another machine": other BLAS thread counts, OpenBLAS's kernels for an
# older CPU and numpy without its SIMD paths above the baseline (a student's laptop is not
# CI's). A chapter must print nothing whose digits depend on these. Not part of `make test`:
# it runs every chapter three more times.
NPY_SIMD = $(shell $(BIN)/python -c "import numpy; m = getattr(numpy, '_core', None) or numpy.core; \
  u = m._multiarray_umath; print(' '.join(k for k in u.__cpu_dispatch__ if u.__cpu_features__.get(k)))" 2>/dev/null)
PORTABLE_ENVS := "OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1" \
                 "OPENBLAS_NUM_THREADS=3 OMP_NUM_THREADS=3" \
                 "OPENBLAS_CORETYPE=Prescott NPY_DISABLE_CPU_FEATURES='$(NPY_SIMD)'"

notebooks-portable: $(STAMP) data
	@export $(VENV_PATH) NAVBOOK_STATIC=1; for e in $(PORTABLE_ENVS); do \
	  echo "make notebooks-portable: nbval with $$e"; \
	  eval "env $$e $(BIN)/python -m pytest -q -p no:cacheprovider \
	    --nbval --nbval-current-env --nbval-sanitize-with chapters/nbval_sanitize.cfg \
	    --nbval-cell-timeout=600 $(CHAPTERS)" || { echo "make: the chapters differ with $$e" >&2; exit 1; }; \
	done

# A clean build that executes every notebook; any warning fails it.
book: $(STAMP) data $(NPM_STAMP)
	rm -rf _build
	@start=$$(date +%s); \
	$(VENV_PATH) NAVBOOK_STATIC=1 $(BIN)/jupyter-book build . -W -n --keep-going || exit 1; \
	echo "Built (executing every chapter) in $$(( $$(date +%s) - start )) s"
	@echo "The book is at $(CURDIR)/_build/html/index.html"

chromium:
	@command -v chromium >/dev/null 2>&1 || (apt-get update && apt-get install -y chromium)

# Every built page in headless Chromium: images, errors, math; screenshots in _build/screenshots.
browser: $(STAMP) chromium
	NAVBOOK_REQUIRE_BOOK=1 $(BIN)/python -m pytest -p no:cacheprovider tests/test_book_browser.py tests/test_book_html.py

benchmarks: $(STAMP)
	$(BIN)/python -m benchmarks

# --- working interactively ---------------------------------------------------------------
# JupyterLab in the project's venv with the `lab` extra, rooted at the repository and
# opened on the chapters (exercises/ is beside them). NAVBOOK_STATIC stays unset, so the
# interactive figures are live sliders. LAB_ARGS adds options, e.g. LAB_ARGS=--no-browser.
LAB_STAMP := $(VENV)/.lab-installed
LAB_ARGS  ?=

$(LAB_STAMP): $(STAMP) pyproject.toml
	$(BIN)/python -m pip install -e ".[dev,lab]"
	touch $(LAB_STAMP)

lab: $(LAB_STAMP)
	$(VENV_PATH) $(BIN)/jupyter lab --ServerApp.root_dir="$(CURDIR)" \
	  --LabApp.default_url=/lab/tree/chapters $(if $(filter 0,$(shell id -u)),--allow-root) $(LAB_ARGS)

clean:
	rm -rf _build .pytest_cache .ruff_cache node_modules
