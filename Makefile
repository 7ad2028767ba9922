# One-shot set-up on a fresh Debian machine, then the demo or the tests.
SHELL := /bin/bash
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
APT_PKGS := liggghts openmpi-bin libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 libxrender1 libgomp1 \
            chromium slurmctld slurmd slurm-client munge
STAMP_APT := $(VENV)/.apt-done
STAMP_PIP := $(VENV)/.pip-done
DEMO_OUT ?= demo-run
NP ?= $(shell nproc 2>/dev/null | awk '{print ($$1 > 1) ? 2 : 1}')

.PHONY: setup demo test test-fast lint bench bench-physics clean

setup: $(STAMP_PIP)

$(STAMP_APT): Makefile
	@mkdir -p $(VENV)
	@if ! command -v liggghts >/dev/null || ! command -v mpirun >/dev/null \
	   || ! ldconfig -p | grep -q libEGL_mesa || ! command -v chromium >/dev/null \
	   || ! command -v sbatch >/dev/null || ! [ -x /usr/sbin/munged ]; then \
	  echo "installing Debian packages: $(APT_PKGS)"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] && echo "" || echo sudo ); \
	  $$SUDO apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $(APT_PKGS); \
	fi
	@touch $@

$(STAMP_PIP): $(STAMP_APT) pyproject.toml
	@[ -x $(BIN)/python ] || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	@touch $@

demo: setup
	$(BIN)/taplab run default --out $(DEMO_OUT) --np $(NP)
	$(BIN)/taplab analyze $(DEMO_OUT)
	$(BIN)/taplab fit $(DEMO_OUT)
	$(BIN)/taplab report $(DEMO_OUT)
	@echo "demo finished: $(DEMO_OUT)/report.html, $(DEMO_OUT)/summary.json, $(DEMO_OUT)/figures/"

test: setup
	$(BIN)/ruff check workflow analysis api tests benchmarks
	OPENBLAS_NUM_THREADS=1 $(BIN)/python -m pytest -q --durations=12

# The fast tier (docs/testing.md): no LIGGGHTS, no rendering, nothing marked slow.
test-fast: setup
	$(BIN)/ruff check workflow analysis api tests benchmarks
	OPENBLAS_NUM_THREADS=1 $(BIN)/python -m pytest -q -m "not liggghts and not render and not slow"

lint: setup
	$(BIN)/ruff check workflow analysis api tests benchmarks

# the quick benchmarks (minutes); the DEM physics ones take hours: make bench-physics
QUICK_BENCH := bench_trap_model bench_dumps bench_render
PHYSICS_WORK ?= runs/bench

bench: setup
	@for b in $(QUICK_BENCH); do echo "== $$b"; $(BIN)/python benchmarks/$$b.py || exit 1; done

bench-physics: setup
	$(BIN)/python benchmarks/bench_janssen.py --out $(PHYSICS_WORK)/janssen
	$(BIN)/python benchmarks/bench_stiffness.py --work $(PHYSICS_WORK)/stiffness --replicas 2 --bare
	$(BIN)/python benchmarks/bench_dem_knobs.py --work $(PHYSICS_WORK)/stiffness --packs 2
	$(BIN)/python benchmarks/bench_overhead.py --work $(PHYSICS_WORK)/stiffness
	$(BIN)/python benchmarks/bench_fig3.py --out $(PHYSICS_WORK)/fig3

clean:
	rm -rf $(DEMO_OUT) .pytest_cache .ruff_cache build *.egg-info
