# swarmgen — fresh-machine entry points.  Each target is idempotent and quick when
# nothing changed (stamp files record what is installed).
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
SYSTEM_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 libglu1-mesa
DEMO_OUT ?= data/demo
# PyTorch builds that pip takes from this machine's disk (no multi-GB download)
TORCH ?= 2.14.1
TORCHVISION ?= 0.29.1

# pytest workers of `make test` / `make test-fast` (pytest-xdist; 0: one process, no xdist)
TEST_WORKERS ?= 2

.PHONY: install system demo lint test test-fast bench clean-demo docs

install: $(VENV)/.stamp-python

# Offscreen OpenGL (Mesa: EGL and OSMesa on llvmpipe).  apt only runs if a package is missing.
$(VENV)/.stamp-system:
	@missing=$$(for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages: $$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing >/dev/null; \
	fi
	@[ -d $(VENV) ] || python3 -m venv $(VENV)
	@touch $@

# Everything: the core (reading) plus every extra (pyproject.toml).  pyrender pins
# PyOpenGL==3.1.0, which breaks MuJoCo's EGL: its extra holds its other dependencies and
# pyrender itself goes in without its pins; so does imagecorruptions (it asks for
# opencv-python, which would clash with opencv-python-headless).
EXTRAS := render,tools,data,train,test,campaign,pyrender
$(VENV)/.stamp-python: pyproject.toml $(VENV)/.stamp-system
	$(PIP) install -q --upgrade pip
	$(PIP) install -q torch==$(TORCH) torchvision==$(TORCHVISION)
	$(PIP) install -q -e '.[$(EXTRAS)]'
	$(PIP) install -q --no-deps pyrender==0.1.45 imagecorruptions==1.1.2
	# airsim (its read_pfm/write_pfm check the AirSim export): its setup.py imports msgpackrpc, whose
	# msgpack 0.5 would replace ray's, so that build-time dependency lives in build/airsim-build only
	$(PIP) install -q --no-warn-conflicts --upgrade --target build/airsim-build msgpack-rpc-python==0.4.1
	PYTHONPATH=$(abspath build/airsim-build) $(PIP) install -q --no-deps --no-build-isolation airsim==1.8.1
	@touch $@

demo: install
	$(VENV)/bin/swarmgen render --drones 16 --frames 60 --workers 2 --out $(DEMO_OUT)
	@echo "demo dataset: $(abspath $(DEMO_OUT)) (manifest.json + shard-*.h5)"

# ruff (configured in pyproject.toml [tool.ruff]) over the package, tests, bench and docs hooks
lint: install
	$(VENV)/bin/ruff check .

# The whole suite, lint first (what CI runs: .ci/run): in parallel, then the tests that
# budget CPU time alone (markers: pyproject.toml; which tests: tests/conftest.py)
test: lint
	$(VENV)/bin/pytest -q -n $(TEST_WORKERS) -m "not serial"
	$(VENV)/bin/pytest -q -m serial

# The edit loop: everything but the tests marked slow or serial
test-fast: install
	$(VENV)/bin/pytest -q -n $(TEST_WORKERS) -m "not slow and not serial"

bench: install
	$(PY) bench/run_all.py
	$(PY) bench/make_doc.py

clean-demo:
	rm -rf $(DEMO_OUT)

# Documentation site (mkdocs) into site/; the CLI and configuration references are
# generated from the code at build time (docs/hooks.py).
docs: install
	$(PIP) install -q -e '.[docs]'
	$(VENV)/bin/mkdocs build --strict -f mkdocs.yml -d site
