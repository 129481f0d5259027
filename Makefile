# caveat: the two Quickstart targets (demo, test) install what they need first ([ray]: the Ray
# runner is part of the tests).
PYTHON ?= python
PIP ?= $(PYTHON) -m pip

.PHONY: install demo test test-fast lint bench clean

install:
	$(PIP) install --quiet -e ".[dev,ray]"

demo: install
	$(PYTHON) -m caveat.demo

test: install
	$(PYTHON) -m ruff check .
	$(PYTHON) -m pytest -q

test-fast: install
	$(PYTHON) -m pytest -q -m "not slow"

lint:
	$(PYTHON) -m ruff check .

bench: install
	$(PYTHON) -m caveat.bench sim

clean:
	rm -rf demo_out .pytest_cache .ruff_cache build *.egg-info
