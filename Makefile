# caveat: the two Quickstart targets (demo, test) install what they need first ([ray]: the Ray
# runner is part of the tests; [deploy]: the ONNX backend and ROS 2 interop are too; [export]: the
# LeRobot writer; [embree]: the Embree ray backend; [viz]: Rerun recordings).
PYTHON ?= python
PIP ?= $(PYTHON) -m pip
# An already-installed torch is kept. Otherwise this pin takes the CPU build these machines carry on
# disk (an unpinned torch would pull a multi-GB CUDA build); override it elsewhere, e.g.
# make TORCH_SPEC="torch --index-url https://download.pytorch.org/whl/cu124" demo
TORCH_SPEC ?= torch==2.13.0
XDIST ?= -n auto --maxprocesses=4 --dist loadgroup

.PHONY: install demo test test-fast lint bench clean

install:
	@$(PYTHON) -c "import torch" 2>/dev/null || $(PIP) install --quiet $(TORCH_SPEC)
	$(PIP) install --quiet -e ".[dev,ray]"

demo: install
	$(PYTHON) -m caveat.demo

test: install
	$(PIP) install --quiet -e ".[dev,ray,deploy,export,embree,viz]"
	# robomimic reads our demo files in tests/data; its declared dependencies would pull a CUDA torch, so
	# it comes without them (its dataset code needs only h5py, numpy, torch, tqdm and termcolor)
	$(PIP) install --quiet --no-deps robomimic==0.3.0 && $(PIP) install --quiet termcolor
	$(PYTHON) -m ruff check .
	# one pytest-xdist worker per core (at most 4), each with its share of the cores (tests/conftest.py);
	# the tests that open loopback ports (xdist_group "loopback") run one at a time on one worker
	$(PYTHON) -m pytest -q --durations=15 $(XDIST)

test-fast: install
	$(PYTHON) -m pytest -q -m "not slow" $(XDIST)

lint:
	$(PYTHON) -m ruff check .

bench: install
	$(PYTHON) -m caveat.bench sim

clean:
	rm -rf demo_out .pytest_cache .ruff_cache build *.egg-info
