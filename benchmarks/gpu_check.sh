#!/usr/bin/env bash
# Every check that needs a CUDA GPU, in one run, for a GPU machine that has PyTorch but no
# network (the packages it lacks travel as wheels in .whl/, see `make gpu-wheels`):
#   1. the CUDA tests: a training step with the GPU defaults (bf16 autocast, channels_last,
#      fused AdamW) against the CPU's fp32 step, predict on cuda against the CPU, and the
#      2-process NCCL DDP run against one process (skipped with fewer than 2 GPUs);
#   2. benchmarks/train_step.py and benchmarks/inference.py on the GPU (engineered vs plain).
# Logs and JSON go to $OUT (default runs/gpu-check). Exit status: the tests'.
#
#     bash benchmarks/gpu_check.sh            # or: make gpu-check
set -uo pipefail
cd "$(dirname "$0")/.."
out=${OUT:-runs/gpu-check}
mkdir -p "$out"
export PYTHONUNBUFFERED=1 MUJOCO_GL=${MUJOCO_GL:-egl}
py=${PYTHON:-python3}
if compgen -G ".whl/*.whl" >/dev/null; then
    "$py" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
        --target /tmp/xembody-site .whl/*.whl || exit 1
    export PYTHONPATH=/tmp/xembody-site:${PYTHONPATH:-}
fi
export PYTHONPATH=$PWD:$PWD/src:${PYTHONPATH:-}

"$py" - <<'PY' | tee "$out/machine.txt" || exit 1
import importlib, sys
import torch
missing = [m for m in ("numpy", "yaml", "PIL", "tqdm", "safetensors", "diffusers",
                       "efficientnet_pytorch", "google_crc32c", "simplejpeg", "av", "pyarrow",
                       "tensorboard",
                       "pytest")
           if importlib.util.find_spec(m) is None]
print("python", sys.version.split()[0], "torch", torch.__version__, "cuda", torch.version.cuda)
if not torch.cuda.is_available():
    sys.exit("no CUDA device visible to torch: nothing here needs checking on this machine")
for i in range(torch.cuda.device_count()):
    print(f"gpu {i}:", torch.cuda.get_device_name(i))
if missing:
    sys.exit(f"missing Python packages {missing}: put their wheels in .whl/ (make gpu-wheels)")
PY

"$py" -m pytest -q -rs -p no:cacheprovider tests/train/test_train.py tests/deploy/test_policy.py \
    -k "cuda or ddp" 2>&1 | tee "$out/tests.log"
status=${PIPESTATUS[0]}
"$py" benchmarks/train_step.py --batch 64 --out "$out/train_step.json" \
    --presets cpu-tiny cpu-small paper-27m paper-56m paper-66m paper-112m paper-176m paper-186m \
    2>&1 | tee "$out/train_step.log"
"$py" benchmarks/inference.py --out "$out/inference.json" \
    --presets cpu-tiny cpu-small paper-27m paper-56m paper-66m paper-112m paper-176m paper-186m \
    2>&1 | tee "$out/inference.log"
exit "$status"
