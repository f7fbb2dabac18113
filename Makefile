# Two entry points that work on a fresh machine: `make demo` and `make test`.
# Both create .venv in the repo root, install the project with every extra, and install Debian's
# libllvm19 (needed by sionna-rt's Dr.Jit LLVM backend on the CPU) when it is missing.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LIBLLVM := /usr/lib/x86_64-linux-gnu/libLLVM.so.19.1
export DRJIT_LIBLLVM_PATH ?= $(LIBLLVM)
export MPLBACKEND ?= Agg
DEMO_OUT ?= results/demo

.PHONY: demo test lint format setup system-deps clean

setup: $(STAMP)

system-deps:
	@if [ ! -e "$(LIBLLVM)" ] && [ ! -e /usr/lib/aarch64-linux-gnu/libLLVM.so.19.1 ]; then \
	  echo "installing Debian's libllvm19 for sionna-rt"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq libllvm19; \
	fi

$(STAMP): pyproject.toml | system-deps
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[all]"
	@echo "compiling the ESPRIT stage's numba kernels once (~20 s; cached in radareye/measure/__pycache__)"
	$(BIN)/python -c "from radareye.measure._jit import kernels; kernels()"
	touch $(STAMP)

demo: system-deps $(STAMP)
	$(BIN)/radareye demo --out $(DEMO_OUT)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

# The pipeline's matrices are small: one BLAS thread is several times faster than OpenBLAS's pool on 2 cores.
test: system-deps $(STAMP) lint
	OPENBLAS_NUM_THREADS=1 $(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) results .pytest_cache .ruff_cache
