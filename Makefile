# Two entry points that work on a fresh machine with only Python 3.11+:
#   make demo   -> virtual environment, install, run the demo (writes demo.png)
#   make test   -> virtual environment, install with the test and ros extras, run the test suite
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-integration bench bench-peers clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[test,ros]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/biased-mppi demo --out demo.png

# test: the unit, property and task-level tests (a few minutes on 2 cores).
# test-integration: the end-to-end ones (campaigns and reproduce through the command line, ROS 2 node
# processes, Ray clusters, the report in a browser); CI runs both. loadgroup: each ROS process test module
# (tests/ros, xdist_group) runs on one worker, beside the rest.
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup -m "not docs and not integration"

test-integration: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup -m "integration"

# docs: the documentation site into site/ (strict: a broken link or reference fails; runs the tutorials)
DOCS_STAMP := $(VENV)/.installed-docs

$(DOCS_STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[docs]"
	touch $(DOCS_STAMP)

.PHONY: docs docs-check
docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# docs-check: build the site once, then the docs tests on it (tutorials' figures, API reference, the index
# page in headless Chromium)
docs-check: docs $(STAMP)
	DOCS_SITE=site $(BIN)/python -m pytest -q -m docs tests/test_docs.py

bench: $(STAMP)
	$(BIN)/biased-mppi bench

bench-peers: $(STAMP)
	bash benchmarks/peers.sh

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis build site src/*.egg-info
