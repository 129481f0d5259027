# caveat: the two Quickstart targets (demo, test) install what they need first ([ray]: the Ray
# runner is part of the tests; [deploy]: the ONNX backend and ROS 2 interop are too; [export]: the
# LeRobot writer; [embree]: the Embree ray backend; [viz]: Rerun recordings).
PYTHON ?= python
PIP ?= $(PYTHON) -m pip
# An already-installed torch is kept. Otherwise this pin takes the CPU build these machines carry on
# disk (an unpinned torch would pull a multi-GB CUDA build); override it elsewhere, e.g.
# make TORCH_SPEC="torch --index-url https://download.pytorch.org/whl/cu124" demo
TORCH_SPEC ?= torch==2.13.0
# one xdist worker per core (at most 4); tests/conftest.py groups each module's tests on one worker (its
# module fixtures are built once) and hands the modules out slow-first (--no-loadscope-reorder keeps it)
XDIST ?= -n auto --maxprocesses=4 --dist loadgroup --no-loadscope-reorder
# every extra a test needs: `make test` and `make test-fast` install the same set, so nothing is skipped
TEST_EXTRAS = dev,ray,deploy,export,embree,viz

.PHONY: install install-test demo test test-fast lint bench clean

install:
	@$(PYTHON) -c "import torch" 2>/dev/null || $(PIP) install --quiet $(TORCH_SPEC)
	$(PIP) install --quiet -e ".[dev,ray]"

demo: install
	$(PYTHON) -m caveat.demo

install-test: install
	$(PIP) install --quiet -e ".[$(TEST_EXTRAS)]"
	# robomimic reads our demo files in tests/data; its declared dependencies would pull a CUDA torch, so
	# it comes without them (its dataset code needs only h5py, numpy, torch, tqdm and termcolor)
	$(PIP) install --quiet --no-deps robomimic==0.3.0 && $(PIP) install --quiet termcolor

# the README's test command (and .ci/run's): every test, every hypothesis example (profile ci)
test: install-test
	$(PYTHON) -m ruff check .
	HYPOTHESIS_PROFILE=ci $(PYTHON) -m pytest -q --durations=15 $(XDIST)

# the inner loop: no `slow` tests, a quarter of the hypothesis examples (profile dev), same extras
test-fast: install-test
	HYPOTHESIS_PROFILE=dev $(PYTHON) -m pytest -q -m "not slow" $(XDIST)

lint:
	$(PYTHON) -m ruff check .

bench: install
	$(PYTHON) -m caveat.bench sim

clean:
	rm -rf demo_out .pytest_cache .ruff_cache build *.egg-info
