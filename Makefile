# gp-overtake — the two commands: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMP := $(VENV)/.installed
DEV_STAMP := $(VENV)/.installed-dev
export SDL_VIDEODRIVER ?= offscreen
export PYGAME_HIDE_SUPPORT_PROMPT := 1
export MPLBACKEND ?= Agg
# One set of math kernels on every x86 machine with AVX2 (AVX-512 ones too): episodes are chaotic,
# and a rounding difference changes their outcome (agents/threads.py, tests/conftest.py).
export MKL_CBWR ?= AVX2
export OPENBLAS_CORETYPE ?= Haswell
export NPY_DISABLE_CPU_FEATURES ?= X86_V4 AVX512_ICL AVX512_SPR
export ATEN_CPU_CAPABILITY ?= avx2

.PHONY: venv dev demo test test-fast lint format bench-env bench-agent bench train-rl clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip

# torch first, pinned: 2.13.0 is a local CPU build here; an open range would pull CUDA.
$(STAMP): $(VENV)/bin/python pyproject.toml
	$(PIP) install --quiet torch==2.13.0
	$(PIP) install --quiet -e ".[all]"
	touch $@

$(DEV_STAMP): $(STAMP)
	$(PIP) install --quiet -e ".[dev]"
	touch $@

venv: $(STAMP)

dev: $(DEV_STAMP)

# The paper scenario with GP-SMPC (figures, video, summary), one overtake at Monza (shots, frames,
# lap overview, video), then a short benchmark table.
demo: $(STAMP)
	$(VENV)/bin/gp-overtake paper --out outputs/paper
	$(VENV)/bin/gp-overtake paper --agent gp_smpc --family circuit_monza --seed 1 --out outputs/circuit
	$(VENV)/bin/gp-overtake bench --families paper,blocking,multi_blocker,noisy --episodes 20 \
		--out outputs/demo_bench --no-progress --overwrite

test: $(DEV_STAMP)
	$(PY) -m pytest -n 2 -q

# Local loop: skips the long soak runs and the slow tests (Ray, RL training, the CLI end to end).
test-fast: $(DEV_STAMP)
	$(PY) -m pytest -n 2 -q -m "not soak and not slow"

lint: $(DEV_STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

format: $(DEV_STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench-env: $(STAMP)
	$(PY) scripts/bench_env.py

bench-agent: $(STAMP)
	$(PY) scripts/bench_agent.py

bench: $(DEV_STAMP)
	$(VENV)/bin/gp-overtake bench --out outputs/bench --overwrite

train-rl: $(DEV_STAMP)
	$(VENV)/bin/gp-overtake train --algo ppo sac --docs-dir docs/rl

clean:
	rm -rf $(VENV) outputs .pytest_cache .ruff_cache .mypy_cache
