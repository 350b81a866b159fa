"""What the benchmarks share: the machine description and writing the result file."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path


def machine() -> dict:
    """CPUs, platform, Python and torch versions, and the load average now (run it at the end:
    the other jobs on a shared machine are the main source of noise)."""
    import torch

    return {"cpus": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "torch": torch.__version__,
            "load_average_at_end": os.getloadavg()}


def write_result(out: Path, result: dict) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1))
    print(f"wrote {out}")
