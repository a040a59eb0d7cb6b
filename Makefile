# The two front-door commands (README): `make demo` flies the default scenario through the
# three-node graph, `make test` runs every check. Both set everything up from a fresh clone:
# a virtual environment with the ROS 2 Jazzy wheels, then a colcon build. Re-runs are quick:
# each step is redone only when its inputs change.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
RUN := scripts/ros_env.sh
PKG_SOURCES := $(shell find src -type f \( -name '*.py' -o -name '*.xml' -o -name '*.yaml' \
                 -o -name '*.cfg' \) -not -path '*/__pycache__/*' 2>/dev/null)

.PHONY: all demo test lint bench experiments mutants clean

all: install/.built

$(VENV)/.installed: requirements.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -r requirements.txt
	touch $@

install/.built: $(VENV)/.installed $(PKG_SOURCES)
	$(RUN) colcon build --symlink-install --event-handlers console_direct- > build.log 2>&1 \
	  || { cat build.log; exit 1; }
	touch $@

demo: install/.built
	$(RUN) python scripts/launch.py --scenario demo --goal 2 -2 2 --fast --exit-on-reached \
	  --timeout 300 --out out/demo --record out/demo/bag

lint: $(VENV)/.installed
	$(RUN) ruff check src scripts test
	$(RUN) mypy

# One worker process per core; a test file stays on one worker (its module fixtures, a graph
# flight shared by several checks, are set up once). Graph tests lease their own ROS domains.
test: install/.built lint
	$(RUN) python -m pytest test -n auto --dist loadfile

# The mutation bank (test/mutants.yaml): each planted bug in a scratch copy of the tree, its
# tests run; ends with "K of N mutants killed". CPU-heavy, so not part of `make test`.
mutants: install/.built
	$(RUN) python test/mutants.py

bench: install/.built
	$(RUN) python scripts/bench.py --graph --json out/bench.json

clean:
	rm -rf build install log out
