"""ms per optimizer step, samples/s and peak memory of training, per preset, vs a plain eager loop.

For each preset, two variants train on the same synthetic batch from the same initialization:

- ``engineered``: what ``xembody train`` does: channels_last convolutions, the fused AdamW
  kernel (foreach where fused is unavailable), bf16 autocast on CUDA, optionally
  ``torch.compile`` (``--compile``);
- ``plain``: the same architecture in a plain eager fp32 loop: contiguous tensors, the
  per-parameter for-loop AdamW, no autocast, no compile.

Each (preset, variant) runs in its own process so peak memory is its own. Prints a table and
writes JSON.

    python benchmarks/train_step.py [--presets cpu-tiny cpu-small paper-27m] [--out ...]
    python benchmarks/train_step.py --presets cpu-small --sweep noise_draws=1,2,4 \
        --set diffusion_prediction=sample --variants engineered

``--set KEY=VALUE`` changes a model config field of every preset; ``--sweep KEY=V1,V2,..``
runs each value in turn (one process each), so a setting's cost per step is read in one run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

DEFAULT_BATCH = {"cpu-tiny": 64, "cpu-small": 64}


def synthetic_batch(config, batch: int, device):
    import torch

    g = torch.Generator().manual_seed(0)
    s, n, k = config.image_size, config.num_frames, config.chunk
    out = {
        "obs": torch.randint(0, 255, (batch, n, s, s, 3), generator=g, dtype=torch.uint8),
        "goal": torch.randint(0, 255, (batch, s, s, 3), generator=g, dtype=torch.uint8),
        "goal_mask": torch.rand(batch, generator=g) < 0.5,
        "actions": torch.rand(batch, k, 7, generator=g) * 2 - 1,
        "action_pad": torch.zeros(batch, k, dtype=torch.bool),
        "distance": torch.rand(batch, generator=g) * 20,
    }
    return {key: v.to(device) for key, v in out.items()}


def run_one(preset: str, variant: str, batch: int, steps: int, compile_model: bool,
            overrides: list[str] = ()) -> dict:
    import torch

    from xembody.models.config import get_preset
    from xembody.models.policy_model import PolicyModel

    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    config = get_preset(preset)
    if overrides:
        from xembody.config import apply_overrides, from_dict, to_dict
        from xembody.models.config import ModelConfig

        config = from_dict(ModelConfig, apply_overrides(to_dict(config), list(overrides)))
    torch.manual_seed(0)
    model = PolicyModel(config).to(device)
    engineered = variant == "engineered"
    if engineered:
        model = model.to(memory_format=torch.channels_last)
        try:
            optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4, fused=True)
        except (RuntimeError, TypeError):
            optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4, foreach=True)
        forward = torch.compile(model) if compile_model else model
        amp = torch.bfloat16 if device.type == "cuda" else None
    else:
        optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4, foreach=False, fused=False)
        forward, amp = model, None
    data = synthetic_batch(config, batch, device)

    def step():
        with torch.autocast(device.type, dtype=amp, enabled=amp is not None):
            loss = forward(data)["loss"]
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        if device.type == "cuda":
            torch.cuda.synchronize()

    for _ in range(2 if compile_model else 1):  # warm-up (and compilation)
        step()
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        step()
        times.append(time.perf_counter() - t0)
    times.sort()
    ms = 1000 * times[len(times) // 2]
    peak = (torch.cuda.max_memory_allocated() / 2**20 if device.type == "cuda"
            else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    return {"preset": preset, "variant": variant, "device": str(device), "batch": batch,
            "device_name": torch.cuda.get_device_name() if device.type == "cuda" else "cpu",
            "ms_per_step": round(ms, 1), "samples_per_s": round(batch / (ms / 1000), 1),
            "peak_memory_mb": round(peak, 1), "threads": torch.get_num_threads(),
            "params": sum(p.numel() for p in model.parameters()),
            "overrides": list(overrides)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--presets", nargs="+", default=["cpu-tiny", "cpu-small", "paper-27m",
                                                         "paper-56m"])
    parser.add_argument("--batch", type=int, help="batch per step (default 64 for cpu-*, 8 otherwise)")
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--compile", action="store_true", help="also torch.compile the engineered variant")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="model config override for every run")
    parser.add_argument("--sweep", metavar="KEY=V1,V2",
                        help="run every preset and variant once per value of this field")
    parser.add_argument("--variants", nargs="+", default=["plain", "engineered"],
                        choices=["plain", "engineered"])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/train_step.json"))
    parser.add_argument("--one", nargs=2, metavar=("PRESET", "VARIANT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        preset, variant = args.one
        batch = args.batch or DEFAULT_BATCH.get(preset, 8)
        print(json.dumps(run_one(preset, variant, batch, args.steps, args.compile,
                                 args.overrides)))
        return
    sweep = [[]]
    if args.sweep:
        key, _, values = args.sweep.partition("=")
        sweep = [[f"{key}={v}"] for v in values.split(",") if v]

    rows = []
    print(f"{'preset':<11} {'variant':<11} {'setting':<22} {'batch':>5} {'ms/step':>9} "
          f"{'samples/s':>10} {'peak MB':>9} {'speed-up':>9}")
    for preset, extra in ((p, e) for p in args.presets for e in sweep):
        by_variant = {}
        for variant in args.variants:
            cmd = [sys.executable, __file__, "--one", preset, variant, "--steps", str(args.steps)]
            for kv in args.overrides + extra:
                cmd += ["--set", kv]
            if args.batch:
                cmd += ["--batch", str(args.batch)]
            if args.compile:
                cmd.append("--compile")
            done = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
            if done.returncode != 0:
                print(f"{preset} {variant}: failed\n{done.stderr[-2000:]}")
                continue
            row = json.loads(done.stdout.strip().splitlines()[-1])
            by_variant[variant] = row
            rows.append(row)
            speed = ""
            if variant == "engineered" and "plain" in by_variant:
                row["speedup_vs_plain"] = round(by_variant["plain"]["ms_per_step"] / row["ms_per_step"], 2)
                speed = f"{row['speedup_vs_plain']:.2f}x"
            setting = ",".join(extra) or "-"
            print(f"{preset:<11} {variant:<11} {setting:<22} {row['batch']:>5} "
                  f"{row['ms_per_step']:>9.1f} {row['samples_per_s']:>10.1f} "
                  f"{row['peak_memory_mb']:>9.0f} {speed:>9}")
    result = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                          "python": platform.python_version()}, "runs": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
