# Two commands set everything up on a fresh Debian 12 / Python 3.11 machine:
#   make run    install missing build tools, create .venv, install pinned deps, build the
#               message packages, run the stack
#   make test   the same set-up, then the whole test suite
# Every step is idempotent: a second run skips what is already done.
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
# Every Python package in the workspace (ctramp_msgs is CMake, built by tools/build_msgs.sh).
PKGS := $(sort $(filter-out %/ctramp_msgs,$(patsubst %/setup.py,%,$(wildcard ros2_ws/src/ctramp_*/setup.py))))
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export PIP_DISABLE_PIP_VERSION_CHECK := 1
# torch is pinned (requirements.txt). This machine has the CPU wheel on disk; elsewhere PyPI
# serves the multi-GB CUDA build, so on another machine run
#   make setup TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
# to install the same version's CPU wheel first (requirements.txt then finds it satisfied).
TORCH_INDEX_URL ?=
TORCH_PIN := $(shell grep -m1 '^torch==' requirements.txt)

.PHONY: setup run test msgs bench clean chromium check-tools

setup: $(VENV)/.pkgs-stamp msgs

# What a fresh machine needs besides Python: cmake and a C/C++ compiler (the message packages are
# built from source) and the venv module (Debian ships it apart). Missing ones are installed with
# apt-get (through sudo when not root), as `make chromium` does; INSTALL_TOOLS=0 only names them.
INSTALL_TOOLS ?= 1
define missing_tools
missing=""; \
command -v cmake >/dev/null || missing="$$missing cmake"; \
{ command -v cc >/dev/null && command -v c++ >/dev/null; } || missing="$$missing build-essential"; \
[ -n "$(PYTHON)" ] || missing="$$missing python3"; \
[ -z "$(PYTHON)" ] || $(PYTHON) -c "import ensurepip, venv" 2>/dev/null || missing="$$missing python3-venv"
endef

check-tools:
	@$(missing_tools); \
	if [ -n "$$missing" ] && [ "$(INSTALL_TOOLS)" = 1 ] && command -v apt-get >/dev/null; then \
	  if [ "$$(id -u)" = 0 ]; then S=""; elif command -v sudo >/dev/null; then S=sudo; else S=none; fi; \
	  if [ "$$S" != none ]; then \
	    echo "installing missing build tools:$$missing"; \
	    $$S apt-get update -q && DEBIAN_FRONTEND=noninteractive $$S apt-get install -y -q $$missing; \
	    $(missing_tools); \
	  fi; \
	fi; \
	if [ -n "$$missing" ]; then \
	  echo "error: missing build tools; on Debian/Ubuntu install them with:"; \
	  echo "  sudo apt-get install$$missing"; \
	  echo "(elsewhere: cmake, a C/C++ compiler and Python's venv module from your package manager)"; exit 1; fi

$(PY): | check-tools
	$(PYTHON) -m venv $(VENV)

$(VENV)/.deps-stamp: requirements.txt requirements-build.txt | $(PY)
	$(PY) -m pip install -q --upgrade pip
	$(if $(TORCH_INDEX_URL),$(PY) -m pip install -q "$(TORCH_PIN)" --index-url $(TORCH_INDEX_URL))
	$(PY) -m pip install -q -r requirements.txt -r requirements-build.txt
	touch $@

$(VENV)/.pkgs-stamp: $(VENV)/.deps-stamp $(foreach p,$(PKGS),$(p)/setup.py $(p)/package.xml)
	$(PY) -m pip install -q --no-deps --no-build-isolation $(foreach p,$(PKGS),-e $(p))
	$(PY) -c "from ctramp_navigation import planner_kernels; from ctramp_sim import horizon_kernels; \
		planner_kernels.warm_up(); horizon_kernels.warm_up()"   # numba's cache, once
	touch $@

# Optional extras that only the tests need (make run does without): Ray for --ray.
$(VENV)/.ray-stamp: requirements-ray.txt $(VENV)/.deps-stamp
	$(PY) -m pip install -q -r requirements-ray.txt
	touch $@

# Debian's Chromium for the viewer's browser tests (Playwright drives it; it downloads no browser).
chromium:
	@[ -x /usr/bin/chromium ] || { S=$$([ "$$(id -u)" = 0 ] || echo sudo); $$S apt-get update -q && \
	  DEBIAN_FRONTEND=noninteractive $$S apt-get install -y -q chromium chromium-driver; }

msgs: $(VENV)/.deps-stamp | check-tools
	VENV=$(abspath $(VENV)) tools/build_msgs.sh

run: setup
	$(PY) run_stack.py $(ARGS)

test: setup $(VENV)/.ray-stamp chromium
	$(PY) -m pytest $(PYTEST_ARGS)

clean:
	rm -rf build $(VENV)
