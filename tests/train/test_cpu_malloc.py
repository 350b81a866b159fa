"""``xembody.cpu_malloc``: with glibc, a training process's large blocks come from the heap
(and so are reused), not from a fresh mmap each; the setting is process-wide, so each case
runs in a process of its own."""

import platform
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt is glibc's")

TINY = Path(__file__).resolve().parents[2] / "configs/train/fixtures_tiny.yaml"

# Where a 64 MiB tensor lands: inside the [heap] mapping or not.
PROBE = """
import sys
import torch
from xembody.cpu_malloc import keep_freed_memory
if sys.argv[1] == "keep":
    assert keep_freed_memory() and keep_freed_memory()  # a second call: still in force
elif sys.argv[1] == "train":
    from xembody.train.config import TrainConfig
    from xembody.train.runtime import setup_runtime
    setup_runtime(TrainConfig.from_file(sys.argv[2], ["device=cpu", *sys.argv[3:]]))
x = torch.empty(64 * 2**20, dtype=torch.uint8)
heap = [line.split()[0] for line in open("/proc/self/maps") if line.rstrip().endswith("[heap]")]
lo, hi = (int(v, 16) for v in heap[0].split("-")) if heap else (0, 0)
print("heap" if lo <= x.data_ptr() < hi else "mmap")
"""


def _where(*args) -> str:
    done = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout.split()[-1]


def test_large_blocks_come_from_the_heap_once_applied():
    assert _where("default") == "mmap"  # glibc's default for a block this size
    assert _where("keep") == "heap"


def test_the_training_runtime_applies_it_on_the_cpu_unless_told_not_to():
    assert _where("train", str(TINY)) == "heap"
    assert _where("train", str(TINY), "keep_freed_memory=false") == "mmap"
