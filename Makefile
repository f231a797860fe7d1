# lfsynth: `make demo` runs the main job on its defaults, `make test` lints and runs the test suite.
# Both bootstrap the system packages and .venv first (scripts/bootstrap.sh).
PYTHON ?= python3.11
VENV := .venv
DEMO_DIR ?= demo-output

.PHONY: demo test lint bootstrap bench clean

bootstrap:
	@PYTHON=$(PYTHON) bash scripts/bootstrap.sh

demo: bootstrap
	$(VENV)/bin/lfsynth demo -o $(DEMO_DIR)

test: bootstrap lint
	$(VENV)/bin/python -m pytest

# The house rules in tools (pyproject.toml [tool.ruff]): the linter and the formatter, whole tree.
lint: bootstrap
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench: bootstrap
	$(VENV)/bin/python benchmarks/io.py
	$(VENV)/bin/python benchmarks/render.py
	$(VENV)/bin/python benchmarks/dataset.py
	$(VENV)/bin/python benchmarks/capture.py
	$(VENV)/bin/python benchmarks/groundtruth.py
	$(VENV)/bin/python benchmarks/plenoptic.py

clean:
	rm -rf $(DEMO_DIR) .pytest_cache
