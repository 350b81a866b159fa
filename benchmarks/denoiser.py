"""ms per denoiser call (one of the 10 denoising steps of ``predict``) at batch 1, per route.

In one process per preset, on the same freshly initialized U-Net, the same z and the same
noisy chunk, interleaved in rounds (rotated order, so load from other processes hits every
route alike):

- ``plan``: :class:`~xembody.models.unet_inference.UnetPlan`, the GEMM route that ``predict`` used
  before the workspace (every conv one GEMM; new tensors for every layer);
- ``workspace``: :func:`~xembody.models.unet_workspace.workspace`, what ``predict``
  runs now (the same GEMMs into preallocated buffers, layers in place);
- ``compiled plan``: the plan's :class:`~xembody.models.unet_inference.UnetGemms` through
  ``torch.compile`` (inductor, weights frozen as constants, C++ wrapper), compiled before
  timing (the compile time is reported), with ``--compile``.

Also checks that every route returns the plan's noise within float rounding (max abs
difference in the JSON). Prints a table and writes ``benchmarks/results/denoiser.json``.

    python benchmarks/denoiser.py [--presets cpu-small paper-27m] [--threads 1] [--compile]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from common import machine, write_result  # noqa: E402


class _Gemms(nn.Module):
    """UnetGemms over the U-Net's own parameters, built inside the compiled region (so
    inductor's freezing folds the rearranged weights into constants)."""

    def __init__(self, unet):
        super().__init__()
        self.unet = unet

    def forward(self, sample, scale1s, shifts):
        from xembody.models.unet_inference import UnetGemms

        return UnetGemms(self.unet)(sample, scale1s, shifts)


def run(preset: str, rounds: int, per_round: int, compile_too: bool) -> list[dict]:
    from xembody.models.config import get_preset
    from xembody.models.policy_model import PolicyModel
    from xembody.models.unet_inference import UnetPlan
    from xembody.models.unet_workspace import workspace

    torch.manual_seed(0)
    model = PolicyModel(get_preset(preset)).eval()
    head = model.action_head
    unet, timesteps = head.unet, head.scheduler.timesteps
    z = torch.randn(1, model.config.embed_dim)
    x = torch.randn(1, head.chunk, head.action_dim)
    i = len(timesteps) // 2
    rows = []
    with torch.inference_mode(), workspace(unet, z, 1, timesteps, head.chunk) as ws:
        plan = UnetPlan(unet, unet.condition(z), timesteps)
        routes = {"plan": lambda: plan(x, i), "workspace": lambda: ws(x, i)}
        compile_s = None
        if compile_too:
            compiled = torch.compile(_Gemms(unet), dynamic=False,
                                     options={"freezing": True, "cpp_wrapper": True})
            t0 = time.perf_counter()
            compiled(x, plan.scale1s[i], plan.shifts[i])
            compile_s = time.perf_counter() - t0
            routes["compiled plan"] = lambda: compiled(x, plan.scale1s[i], plan.shifts[i])
        want = routes["plan"]()
        diffs = {k: float((f() - want).abs().max()) for k, f in routes.items()}
        names = list(routes)
        times: dict[str, list[float]] = {k: [] for k in names}
        for r in range(rounds):
            for k in names[r % len(names):] + names[:r % len(names)]:
                for _ in range(per_round):
                    t0 = time.perf_counter()
                    routes[k]()
                    times[k].append(time.perf_counter() - t0)
    base = float(np.median(times["plan"]))
    for k in names:
        t = np.asarray(times[k])
        rows.append({"preset": preset, "route": k, "calls": len(t),
                     "ms_p50": round(1000 * float(np.median(t)), 3),
                     "ms_p90": round(1000 * float(np.percentile(t, 90)), 3),
                     "speedup_vs_plan": round(base / float(np.median(t)), 2),
                     "max_abs_diff_vs_plan": diffs[k],
                     "compile_s": round(compile_s, 1) if k == "compiled plan" else None,
                     "threads": torch.get_num_threads()})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--presets", nargs="+", default=["cpu-small", "paper-27m"])
    parser.add_argument("--rounds", type=int, default=40)
    parser.add_argument("--per-round", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--compile", action="store_true", help="also time the compiled plan")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/denoiser.json")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rows = []
    print(f"{'preset':<10} {'route':<14} {'p50 ms':>8} {'p90 ms':>8} {'vs plan':>8} {'compile s':>10}")
    for preset in args.presets:
        for row in run(preset, args.rounds, args.per_round, args.compile):
            rows.append(row)
            compile_s = "" if row["compile_s"] is None else f"{row['compile_s']:.0f}"
            print(f"{preset:<10} {row['route']:<14} {row['ms_p50']:>8.3f} {row['ms_p90']:>8.3f} "
                  f"{row['speedup_vs_plan']:>7.2f}x {compile_s:>10}", flush=True)
    write_result(args.out, {"machine": machine(), "batch": 1, "runs": rows})


if __name__ == "__main__":
    main()
