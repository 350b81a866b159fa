"""ms per training step, eager vs ``torch.compile`` (inductor), per preset, in ONE process.

For each preset: two copies of the same freshly initialized model, each with its own AdamW,
train on the same synthetic batch (``benchmarks/train_step.py``'s) with the loop's step:
the summed losses of ``PolicyModel.forward(..., noise, timesteps, reduction="sum")``
normalized by their counts, backward, gradient clipping, AdamW. One copy runs eagerly, the
other through ``torch.compile(model)``, as ``xembody train`` with ``compile: true`` does.
The compiled copy's first steps (the compilation) are timed apart; then the two alternate,
step by step, so load from other processes hits both alike, and p50/p90 are over the
alternated steps. Also: the two copies' losses after the same steps (they should agree to
float rounding), and with ``--profile`` the ``torch.profiler`` top entries of one step of
each. Prints a table and writes ``benchmarks/results/train_compile.json``.

    python benchmarks/train_compile.py [--presets cpu-tiny cpu-small] [--steps 20] [--profile]
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from common import machine, write_result  # noqa: E402


def make_step(model, forward, optimizer, data, noise, timesteps):
    import torch

    def step() -> float:
        terms = forward(data, noise=noise, timesteps=timesteps, reduction="sum")
        loss = (terms["action_sum"] / terms["action_count"].clamp(min=1)
                + model.config.distance_weight
                * terms["distance_sum"] / terms["distance_count"].clamp(min=1))
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        return float(loss.detach())

    return step


def profile_table(step, rows: int) -> str:
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        step()
    return prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=rows,
                                     max_name_column_width=44)


def run(preset: str, batch: int, steps: int, warmup: int, profile: bool) -> dict:
    import numpy as np
    import torch

    from train_step import synthetic_batch
    from xembody.models.config import get_preset
    from xembody.models.policy_model import PolicyModel

    config = get_preset(preset)
    torch.manual_seed(0)
    eager = PolicyModel(config)
    compiled_model = copy.deepcopy(eager)
    eager.train()
    compiled_model.train()
    data = synthetic_batch(config, batch, torch.device("cpu"))
    g = torch.Generator().manual_seed(1)
    noise = torch.randn(batch, config.chunk, 7, generator=g)
    timesteps = torch.randint(0, config.diffusion_iters, (batch,), generator=g)
    opt_e = torch.optim.AdamW(eager.parameters(), lr=1e-4)
    opt_c = torch.optim.AdamW(compiled_model.parameters(), lr=1e-4)
    step_e = make_step(eager, eager, opt_e, data, noise, timesteps)
    step_c = make_step(compiled_model, torch.compile(compiled_model), opt_c, data, noise, timesteps)
    out = {"preset": preset, "batch": batch, "threads": torch.get_num_threads()}
    t0 = time.perf_counter()
    losses_c = [step_c() for _ in range(warmup)]  # compiles (forward and backward)
    out["compile_and_warmup_s"] = round(time.perf_counter() - t0, 1)
    losses_e = [step_e() for _ in range(warmup)]
    times = {"eager": [], "compiled": []}
    for i in range(steps):
        order = (("eager", step_e), ("compiled", step_c)) if i % 2 else (("compiled", step_c),
                                                                           ("eager", step_e))
        for name, step in order:
            t0 = time.perf_counter()
            loss = step()
            times[name].append(time.perf_counter() - t0)
            (losses_e if name == "eager" else losses_c).append(loss)
    for name, t in times.items():
        t = 1000 * np.asarray(t)
        out[f"{name}_ms_p50"] = round(float(np.median(t)), 1)
        out[f"{name}_ms_p90"] = round(float(np.percentile(t, 90)), 1)
    out["speedup"] = round(out["eager_ms_p50"] / out["compiled_ms_p50"], 2)
    out["eager_samples_per_s"] = round(batch / out["eager_ms_p50"] * 1000, 1)
    out["compiled_samples_per_s"] = round(batch / out["compiled_ms_p50"] * 1000, 1)
    out["max_loss_diff"] = float(np.max(np.abs(np.asarray(losses_e) - np.asarray(losses_c))))
    out["last_loss"] = losses_e[-1]
    if profile:
        out["profile_eager"] = profile_table(step_e, 15)
        out["profile_compiled"] = profile_table(step_c, 15)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--presets", nargs="+", default=["cpu-tiny", "cpu-small"])
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--steps", type=int, default=20, help="timed steps of each")
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/train_compile.json")
    args = parser.parse_args()
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    rows = []
    print(f"{'preset':<10} {'eager ms':>9} {'compiled ms':>12} {'speed-up':>9} {'compile s':>10} "
          f"{'max loss diff':>14}", flush=True)
    for preset in args.presets:
        row = run(preset, args.batch, args.steps, args.warmup, args.profile)
        rows.append(row)
        print(f"{preset:<10} {row['eager_ms_p50']:>9.1f} {row['compiled_ms_p50']:>12.1f} "
              f"{row['speedup']:>8.2f}x {row['compile_and_warmup_s']:>10.0f} "
              f"{row['max_loss_diff']:>14.2e}", flush=True)
        if args.profile:
            print(f"\n{preset}, one eager step:\n{row['profile_eager']}\n"
                  f"{preset}, one compiled step:\n{row['profile_compiled']}", flush=True)
    write_result(args.out, {"machine": machine(), "steps": args.steps, "warmup": args.warmup,
                            "runs": rows})


if __name__ == "__main__":
    main()
