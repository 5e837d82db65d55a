# robotapp: setup, demo and tests. Every install step of the project lives here.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Debian packages: libusb for open3d, espeak-ng for speech, alsa-utils for aplay,
# sox to measure the audio the tests write, systemd for systemd-analyze (unit file check).
DEB_PACKAGES := libusb-1.0-0 espeak-ng alsa-utils sox systemd
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: setup system-deps demo test lint dist clean

setup: system-deps $(STAMP)

system-deps:
	@missing=""; for p in $(DEB_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	$(PYTHON) -c "import ensurepip, venv" 2>/dev/null || missing="$$missing python3-venv"; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends $$missing; \
	fi

$(STAMP): pyproject.toml
	@[ -x $(BIN)/python ] || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,train,view]'
	@touch $(STAMP)

# The closed-loop guidance demo: two visitors (a walker user, then a pedestrian) in the simulated
# world, in real time (110 s), each event printed as a line; it ends by itself and leaves the
# operator view of the run as a video (docs/view.md).
demo: setup
	@mkdir -p runs
	$(BIN)/robotapp simulate config/scenarios/guidance/two_visitors.toml --realtime \
	    --events runs/demo-events.jsonl --video runs/demo.mp4 --set logging.level=warning
	@echo "events: runs/demo-events.jsonl"
	@echo "video:  runs/demo.mp4 (the operator view of this run)"

# The product: a wheel with the shipped model, configurations, tracking parameters,
# scenarios, systemd unit and udev rules as package data (setup.py). docs/deploy.md installs
# it on the robot.
dist: setup
	rm -rf dist build
	$(BIN)/python -m pip wheel -q --no-deps --no-build-isolation -w dist .
	@ls dist/*.whl

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: setup
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis dist build
