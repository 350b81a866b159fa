# Every target sets up what it needs: a venv in .venv with torch 2.13.0 (CPU) installed FIRST,
# so that no dependency can pull a multi-GB CUDA build.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: setup demo demo-quick walkthrough test test-slow lint bench gpu-wheels gpu-check clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0 || $(BIN)/pip install --quiet torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
	$(BIN)/pip install --quiet -e '.[all,dev]'
	touch $(STAMP)

setup: $(STAMP)

# The main job: record a sim mixture, train cpu-small, evaluate in closed loop, write a report.
demo: $(STAMP)
	$(BIN)/xembody demo --out runs/demo

demo-quick: $(STAMP)
	$(BIN)/xembody demo --quick --out runs/demo-quick

# A walk-through of the data pipeline on the TFDS / LeRobot / GNM / BDD100K files in tests/fixtures.
walkthrough: $(STAMP)
	$(BIN)/xembody data walkthrough --out runs/walkthrough

# --durations: the suite's slowest tests, so a test that got slow shows up in every run
test: $(STAMP)
	$(BIN)/python -m pytest -q --durations=15

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks

bench: $(STAMP)
	$(BIN)/python benchmarks/data_throughput.py
	$(BIN)/python benchmarks/train_step.py
	$(BIN)/python benchmarks/inference.py
	$(BIN)/python benchmarks/serve_latency.py
	$(BIN)/python benchmarks/sim_speed.py

# A GPU machine with PyTorch but no network: `make gpu-wheels` here puts the packages such an
# image lacks in .whl/ (for GPU_PYTHON, default 3.12); carry .whl/ there and run
# `bash benchmarks/gpu_check.sh` (the CUDA tests and the GPU benchmarks, see that file).
GPU_PYTHON ?= 3.12
GPU_WHEELS := diffusers==0.43.0 importlib_metadata==10.2.0 google-crc32c==1.9.1 simplejpeg==1.9.0 av==18.1.1
gpu-wheels: $(STAMP)
	$(BIN)/pip download --quiet --no-deps --only-binary=:all: --python-version $(GPU_PYTHON) \
		--implementation cp --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 \
		--platform manylinux2014_x86_64 -d .whl $(GPU_WHEELS)
	$(BIN)/pip wheel --quiet --no-deps -w .whl efficientnet_pytorch==0.7.1  # an sdist on PyPI

gpu-check:
	bash benchmarks/gpu_check.sh

clean:
	rm -rf $(VENV) runs build *.egg-info src/*.egg-info
