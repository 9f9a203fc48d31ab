# Quick start: `make run` and `make test` each create .venv if missing and install what they need.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: run test test-fast bench lint docs docs-serve clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

# the tests build the site too (tests/project/test_docs_site.py), so the dev install has the docs extra
$(VENV)/.installed-dev: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[dev,mp4,docs]"
	touch $(VENV)/.installed $(VENV)/.installed-docs $@

# the site's pages draw figures with MuJoCo and Gymnasium too (docs/figures.py)
$(VENV)/.installed-docs: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[docs,gym]"
	touch $(VENV)/.installed $@

run: $(VENV)/.installed
	$(BIN)/dipcontrol run --name default --out runs/default --force

# In parallel on every core (pytest-xdist); the tests of the built site share one worker
# (xdist_group, --dist loadgroup). tests/README.md gives the layout and the budget.
PYTEST := $(BIN)/python -m pytest -q -n auto --dist loadgroup

test: $(VENV)/.installed-dev
	$(PYTEST)

test-fast: $(VENV)/.installed-dev  # everything but the tests marked slow
	$(PYTEST) -m "not slow"

bench: $(VENV)/.installed-dev
	$(BIN)/python benchmarks/run_all.py

lint: $(VENV)/.installed-dev
	$(BIN)/python -m ruff check src tests benchmarks docs
	$(BIN)/python -m ruff format --check src tests benchmarks docs

# The site, into site/ (git-ignored): figures and notebooks are made by the build (docs/hooks.py);
# a warning (a broken reference, a missing page, an undocumented public name) fails it.
docs: $(VENV)/.installed-docs
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

docs-serve: $(VENV)/.installed-docs  # http://127.0.0.1:8000, rebuilt on each change
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs serve

clean:
	rm -rf $(VENV) runs site docs/generated
