# Two commands do all the set-up on a fresh machine:
#   make demo   creates .venv, installs, runs every stage that exists on the quick preset
#   make test   creates .venv, installs, runs the whole test suite on 2 cores
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
STAMP := $(VENV)/.installed
PRESET ?= quick
SEED ?= 7
# default folder names come from the package (cadence_bullet/folders.py), as the scripts' defaults do
folder = $(shell $(PYTHON) -m cadence_bullet.folders $(1) $(PRESET) $(SEED))
WORLD := $(call folder,world)
DATASET := $(call folder,dataset)
CACHE := $(call folder,cache)
PATHS := $(call folder,paths)
RUNS := $(call folder,runs)
# the depth network: the committed one where the preset has one (models/quick-7/mde-slim-I, what the
# quick recipe trains in 20 minutes), else trained here; TRAIN_MDE=1 trains it anew and also runs the
# paper's static-vs-slimmable experiments (about 9 more minutes)
COMMITTED_MODEL := models/$(notdir $(WORLD))/mde-slim-I
TRAIN_MDE ?= $(if $(wildcard $(COMMITTED_MODEL)/best.safetensors),,1)
MODEL := $(if $(TRAIN_MDE),$(RUNS)/mde-slim-I,$(COMMITTED_MODEL))
MDE_TRAINED_WORDS := trained, evaluated, the paper's static-vs-slimmable experiments
# environment steps per navigation policy; empty: the preset's dqn.total_timesteps
NAV_STEPS ?=
TIMESTEPS := $(if $(NAV_STEPS),--timesteps $(NAV_STEPS),)

.PHONY: demo test lint bench clean install lock chromium

$(STAMP): setup.cfg pyproject.toml constraints.txt cadence_bullet/experiment/shims/pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -c constraints.txt -e '.[dev]' ./cadence_bullet/experiment/shims
	touch $(STAMP)

install: $(STAMP)

# what the demo runs and about how long it takes on 2 cores (its stages' measured times added up; README)
DEMO_MINUTES_quick := $(if $(TRAIN_MDE),about 90 minutes,about an hour (TRAIN_MDE=1: about 90 minutes))
DEMO_MINUTES_tiny := about 1 minute
DEMO_MINUTES_paper := many hours (never run end to end; cadence experiment --preset paper --smoke prices it)

demo: $(STAMP)
	@echo "make demo PRESET=$(PRESET): world $(WORLD), RGB-D data set, cache, episode sets, the slimmable depth"
	@echo "  network ($(if $(TRAIN_MDE),$(MDE_TRAINED_WORDS),the committed $(MODEL))), its predictions,"
	@echo "  the energy benchmark, three navigation"
	@echo "  policies (ground truth, static rho 1, adaptive I; seed 0), one flown live, the report:"
	@echo "  $(or $(DEMO_MINUTES_$(PRESET)),an unknown time) on 2 cores; every finished stage is skipped"
	$(PY) scripts/generate_world.py --preset $(PRESET) --seed $(SEED) --out $(WORLD)
	$(PY) scripts/collect_rgbd.py --preset $(PRESET) --world $(WORLD) --out $(DATASET) --workers 2
	$(PY) scripts/build_cache.py --preset $(PRESET) --world $(WORLD) --out $(CACHE) --workers 2
	$(PY) scripts/make_paths.py --preset $(PRESET) --world $(WORLD) --out $(PATHS)
	$(if $(TRAIN_MDE),$(PY) scripts/train_mde.py --preset $(PRESET) --dataset $(DATASET) --out $(MODEL))
	$(if $(TRAIN_MDE),$(VENV)/bin/cadence mde eval --model $(MODEL))
	$(VENV)/bin/cadence mde predict --cache $(CACHE) --model $(MODEL)
	$(if $(TRAIN_MDE),$(VENV)/bin/cadence mde experiments --preset $(PRESET) --dataset $(DATASET) \
		--out $(call folder,mde-experiments))
	$(PY) scripts/benchmark_mde.py --alpha 256 --rhos 1,0.5,0.25,0.125,1/32,1/64 --out runs/energy/local-cpu.json
	$(PY) scripts/train_dqn.py --preset $(PRESET) --world $(WORLD) --mode ground_truth --seed 0 \
		$(TIMESTEPS) --out $(RUNS)/ground-truth-s0
	$(PY) scripts/train_dqn.py --preset $(PRESET) --world $(WORLD) --mode static --static-rho 1 --seed 0 \
		$(TIMESTEPS) --out $(RUNS)/static-1-s0
	$(PY) scripts/train_dqn.py --preset $(PRESET) --world $(WORLD) --mode adaptive --rhos 1,0.5,0.25,0.125,0 \
		--seed 0 $(TIMESTEPS) --out $(RUNS)/adaptive-I-s0
	$(PY) scripts/evaluate.py --run $(RUNS)/adaptive-I-s0 --split test --backend live --n-paths 50
	$(PY) scripts/nav_report.py --runs $(RUNS)/ground-truth-s0 $(RUNS)/static-1-s0 \
		$(RUNS)/adaptive-I-s0 --baselines random,greedy,astar,seen_map,map_plan,map_route --baseline-paths 200 \
		--out $(RUNS)/report
	@echo "demo done: $(WORLD)/map.png, $(DATASET)/preview.png, $(CACHE), $(PATHS),"
	@echo "           $(MODEL)/metrics.json, $(if $(TRAIN_MDE),$(call folder,mde-experiments)/,) runs/energy/local-cpu.md,"
	@echo "           $(RUNS)/*/test.json, $(RUNS)/adaptive-I-s0/eval_test_live.json, $(RUNS)/report/"

# the numerics-sensitive tests run a second time on ATen's portable kernels (no AVX2/AVX-512), as
# on a CPU other than this one: they must hold whatever SIMD path torch picks
test: $(STAMP)
	$(VENV)/bin/ruff check cadence_bullet scripts tests
	$(VENV)/bin/pytest -n 2 -q
	ATEN_CPU_CAPABILITY=default $(VENV)/bin/pytest -n 2 -q -m numerics

lint: $(STAMP)
	$(VENV)/bin/ruff check cadence_bullet scripts tests

bench: $(STAMP)
	$(PY) -m cadence_bullet.bench world
	$(PY) -m cadence_bullet.bench render
	$(PY) -m cadence_bullet.bench cache
	$(PY) -m cadence_bullet.bench moves
	$(PY) -m cadence_bullet.bench network
	$(PY) -m cadence_bullet.bench env
	$(PY) -m cadence_bullet.bench smoke
	$(PY) -m cadence_bullet.bench cluster

# constraints.txt is a lock: every package the install resolves, pinned. `make lock` resolves it
# anew in a fresh venv from the two pins below (after a change to setup.cfg's requirements); the
# suite checks that the environment it runs in is exactly the locked set (tests/test_dependencies.py)
LOCK_PINS := torch==2.13.0 pybullet==3.2.7
LOCK_VENV := .lock-venv
lock:
	test ! -e $(LOCK_VENV) || { echo "$(LOCK_VENV) exists (a killed make lock?): remove it first"; exit 2; }
	$(PYTHON) -m venv $(LOCK_VENV)
	printf '%s\n' $(LOCK_PINS) > $(LOCK_VENV)/pins.txt
	$(LOCK_VENV)/bin/pip install -q --upgrade pip
	$(LOCK_VENV)/bin/pip install -q -c $(LOCK_VENV)/pins.txt -e '.[dev]' ./cadence_bullet/experiment/shims
	{ printf '%s\n' "# Every install command uses this file (pip install -c constraints.txt ...): a lock of every" \
	  "# package the install resolves, written by make lock. torch is the CPU build pip takes from" \
	  "# this machine's disk; an unpinned torch drags in a multi-GB CUDA build."; \
	  $(LOCK_VENV)/bin/pip freeze --exclude-editable | grep -v '^amdsmi' | sed 's/^\(torch==[^+]*\)+cpu$$/\1/'; \
	} > .constraints.txt.tmp
	mv .constraints.txt.tmp constraints.txt
	rm -rf $(LOCK_VENV)

# headless Chromium for scripts/screenshot_page.py (Debian's package; needs root)
chromium:
	command -v chromium >/dev/null || apt-get install -y chromium

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache *.egg-info
