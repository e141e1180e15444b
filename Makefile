# eBert stack: set-up, build, tests.  `make setup`, `make test`, `make run`.
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

PYTHON ?= python3.11
VENV   := $(CURDIR)/.venv
VPY    := $(VENV)/bin/python
# tf2_msgs (TFMessage for /tf): the ROS the build uses provides it (an apt Jazzy, a future wheel),
# or vendor/tf2_msgs builds its TFMessage here (the PyPI wheels have no tf2_msgs).
TF2_MSGS := $(if $(wildcard $(VENV)/share/tf2_msgs/package.xml),,vendor/tf2_msgs)
COLCON_PATHS := . ebert_msgs ebert_bringup ebert_description ebert_emulation $(TF2_MSGS)

# DDS never leaves the machine: shared-memory-only Fast DDS profile, a domain per run.
export FASTRTPS_DEFAULT_PROFILES_FILE := $(CURDIR)/config/fastdds_shm_only.xml
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp
ROS_DOMAIN_ID ?= $(shell $(PYTHON) -c 'import random; print(random.randint(1, 200))')
export ROS_DOMAIN_ID

# Environment of a venv-based Jazzy plus this workspace's install/ tree.
# (colcon's setup scripts read unset variables: source them with nounset off)
ENV := set +u && source $(VENV)/bin/activate && export AMENT_PREFIX_PATH=$(VENV) CMAKE_PREFIX_PATH=$(VENV) && source $(CURDIR)/install/setup.bash && set -u

RUN_DIR ?= runs/main_$(shell date -u +%Y%m%d_%H%M%S)
STRESS_RUNS ?= 3
STRESS_CORES ?= 1
EXCITE ?= 10

.PHONY: help setup system-packages build lint test test-stress bench results experiments gaits gaitmap run clean

help:
	@echo "make setup   create .venv, install ROS 2 Jazzy wheels + deps, build the workspace"
	@echo "make lint    ruff over the repository, mypy over the typed core modules (pyproject.toml)"
	@echo "make test    make lint, then the test suite (pytest over test/)"
	@echo "make test-stress  the suite STRESS_RUNS times (default 3), STRESS_CORES cores (default 1) kept busy; failures per test"
	@echo "make run     the main job: the stack on the fake hardware, mode 3 excited, recorded, summarised"
	@echo "make bench   the benchmarks, written to docs/results/ (about 20 minutes)"
	@echo "make gaits   the gait figures (eta variants, gait costs, robustness) to docs/results/"
	@echo "make gaitmap config/gaitmap.yaml for the robust gaits (ebert-sim gaitmap: 72 points, 20 s simulated each)"
	@echo "make results the quick experiments (modal analysis, excitation), written to docs/results/"
	@echo "make experiments  the long ones (step optimisation, posture grid), written to docs/results/"
	@echo "make clean   remove build/, install/, log/ (keeps .venv)"

setup: system-packages $(VENV)/.ros-stamp $(VENV)/.py-stamp build
	@echo
	@echo "Set-up done. To use the stack in a shell:"
	@echo "  source .venv/bin/activate && source install/setup.bash"
	@echo "  export FASTRTPS_DEFAULT_PROFILES_FILE=$$PWD/config/fastdds_shm_only.xml"

# Debian packages: valgrind (callgrind: the cycle-cost guard in the tests) and postgresql (the
# server a shared optimisation study runs on, and the throwaway cluster of its test), installed
# with apt where this runs as root; elsewhere the tests say why they skip.
system-packages:
	@if command -v valgrind >/dev/null 2>&1; then \
	  echo "valgrind: installed"; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends valgrind; \
	else \
	  echo "valgrind: not installed (needs root and apt-get): the cycle-cost guard test will skip"; \
	fi
	@if command -v initdb >/dev/null 2>&1 || compgen -G '/usr/lib/postgresql/*/bin/initdb' >/dev/null; then \
	  echo "postgresql: installed"; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends postgresql; \
	else \
	  echo "postgresql: not installed (needs root and apt-get): the PostgreSQL study test will skip"; \
	fi

$(VPY):
	$(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip

# ROS 2 Jazzy from PyPI wheels, then repair the build paths baked into their CMake exports.
$(VENV)/.ros-stamp: requirements/ros-jazzy.txt tools/repair_wheel_cmake.py | $(VPY)
	$(VPY) -m pip install --quiet -r requirements/ros-jazzy.txt
	$(VPY) tools/repair_wheel_cmake.py $(VENV)
	touch $@

$(VENV)/.py-stamp: requirements/python.txt $(VENV)/.ros-stamp
	$(VPY) -m pip install --quiet -r requirements/python.txt
	touch $@

# colcon stops descending at the root package.xml: name the base paths explicitly.
build: $(VENV)/.ros-stamp $(VENV)/.py-stamp
	source $(VENV)/bin/activate && export AMENT_PREFIX_PATH=$(VENV) CMAKE_PREFIX_PATH=$(VENV) && \
	  colcon --log-base log build --base-paths $(COLCON_PATHS) --symlink-install \
	    --event-handlers console_cohesion- summary+
	$(VPY) -m pip install --quiet --no-deps --no-build-isolation -e .
	# a path entry, not an import hook: ebert_emulation/ (the project) must not shadow the package
	$(VPY) -m pip install --quiet --no-deps --no-build-isolation -e ebert_emulation --config-settings editable_mode=compat

# ruff over the repository, mypy over the typed core modules; both configured in pyproject.toml
lint:
	$(VPY) -m ruff check .
	$(VPY) -m mypy

# make lint first: a finding stops the run before pytest starts
test: lint
	$(ENV) && python -m pytest -q $(or $(TESTS),test)

test-stress:
	$(ENV) && python tools/stress_test.py --runs $(STRESS_RUNS) --cores $(STRESS_CORES) $(or $(TESTS),test)

# the bag's parent directory (runs/ on a fresh clone) is made here; ebert-up refuses a
# --record whose directory is missing
run:
	mkdir -p $(dir $(RUN_DIR))
	$(ENV) && ebert-up --composed --plant sim --mode 3 --posture standing --excite $(EXCITE) \
	  --duration $$(( $(EXCITE) + 2 )) --record $(RUN_DIR)

# Figures for docs/results/: each generator of tools/results.py writes one file (date, commit, machine).
bench:
	$(ENV) && python tools/results.py --group bench

results:
	$(ENV) && python tools/results.py --group results

experiments:
	$(ENV) && python tools/results.py --group experiments

# The gait figures: eta per model variant, each gait's cost (published, optimised and robust
# rows) and the robust rows over randomised models; docs/results/{eta_variants,gaits,robustness}.md
gaits:
	$(ENV) && nice -n 10 python tools/eta_variants.py && nice -n 10 python tools/gait_table.py \
	  && nice -n 10 python tools/robustness_table.py

# config/gaitmap.yaml from the robust rows of config/controller_robust.yaml (72 points of 3 s
# excitation + 17 s stepping, speeds over the last 10 s: what `ebert-sim drive --seconds 20`
# reports; GAITMAP_WORKERS processes; a study in out/sim/optuna.db, continued if interrupted)
GAITMAP_WORKERS ?= 1
gaitmap:
	$(ENV) && nice -n 10 python -m ebert_control.cli.sim gaitmap --controller-config config/controller_robust.yaml \
	  --theta-hat-factors 0.75,1,1.25 --step-scales 0.5,0.75,1,1.25 --excite 3 --seconds 17 --window 10 \
	  --workers $(GAITMAP_WORKERS) --map-out config/gaitmap.yaml --out out/sim
	cp out/sim/gaitmap_speed.png out/sim/gaitmap_cost.png docs/img/

clean:
	rm -rf build install log
