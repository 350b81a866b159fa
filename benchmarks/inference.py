"""ms per ``Policy.predict`` at batch 1 with 10 denoising steps, per preset, vs a plain eager loop.

- ``engineered``: ``Policy.predict`` as deployed: inference mode, the U-Net's FiLM
  conditioning computed once from z and reused by all 10 denoising steps, channels_last
  convolutions;
- ``plain``: the same weights driven by a plain eager fp32 loop: no_grad only, contiguous
  tensors, and the conditioning recomputed from z at every denoising step.

Both include the same image preprocessing (center crop + resize of C+2 camera frames at
640x480). Each preset runs in its own process for its peak memory. Prints a table and writes
JSON.

    python benchmarks/inference.py [--presets cpu-tiny cpu-small paper-27m ...] [--out ...]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def make_policy(preset: str, folder: Path, device: str):
    """A Policy around a freshly initialized model (latency does not depend on training)."""
    import torch

    from xembody.data.normalization import compute_stats
    from xembody.data.registry import get_spec
    from xembody.deploy.policy import Policy, TrainedDataset
    from xembody.models.config import get_preset
    from xembody.models.policy_model import PolicyModel

    torch.manual_seed(0)
    model = PolicyModel(get_preset(preset))
    actions = np.random.default_rng(0).normal(0, 0.01, (100, 7))
    spec = get_spec("bridge")
    datasets = {"bridge": TrainedDataset(0, spec, compute_stats("bridge", [actions]))}
    return Policy(model.to(device), datasets, torch.device(device), folder)


def plain_predict(policy, obs: np.ndarray, goal: np.ndarray, generator):
    """The same computation as Policy.predict, written as a plain loop without caching."""
    import torch

    model = policy.model
    with torch.no_grad():
        o = torch.from_numpy(np.stack([policy.preprocess(h) for h in obs])).to(policy.device)
        g = torch.from_numpy(policy.preprocess(goal)).to(policy.device)
        mask = torch.zeros(len(obs), dtype=torch.bool, device=policy.device)
        z = model.encode(o, g, mask)
        head = model.action_head
        x = torch.randn((len(obs), head.chunk, head.action_dim), generator=generator,
                        device=z.device)
        for t in head.scheduler.timesteps:
            eps = head.unet(x, t, z)  # conditioning recomputed from z at every step
            x = head.scheduler.step(eps, t, x, generator=generator).prev_sample
        distance = model.predict_distance(z)
    return x, distance


def run_one(preset: str, variant: str, repeats: int) -> dict:
    import torch

    device = "cuda" if torch.cuda.is_available() else "cpu"
    policy = make_policy(preset, Path(tempfile.gettempdir()), device)
    c = policy.config
    rng = np.random.default_rng(0)
    obs = rng.integers(0, 255, (1, c.num_frames, 480, 640, 3), dtype=np.uint8)
    goal = rng.integers(0, 255, (1, 480, 640, 3), dtype=np.uint8)
    if variant == "engineered":
        policy.model.to(memory_format=torch.channels_last)

        def call():
            with torch.inference_mode():
                policy.predict(obs, goal, dataset="bridge", num_samples=1, seed=0)
    else:
        generator = torch.Generator(device=device).manual_seed(0)

        def call():
            plain_predict(policy, obs, goal, generator)

    call()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()
        if device == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t0)
    times.sort()
    peak = (torch.cuda.max_memory_allocated() / 2**20 if device == "cuda"
            else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    return {"preset": preset, "variant": variant, "device": device,
            "device_name": torch.cuda.get_device_name() if device == "cuda" else "cpu",
            "ms_per_predict_p50": round(1000 * times[len(times) // 2], 2),
            "ms_per_predict_p90": round(1000 * times[int(len(times) * 0.9)], 2),
            "peak_memory_mb": round(peak, 1), "threads": torch.get_num_threads(),
            "denoising_steps": c.diffusion_iters}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--presets", nargs="+", default=["cpu-tiny", "cpu-small", "paper-27m",
                                                         "paper-56m", "paper-112m", "paper-186m"])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/inference.json"))
    parser.add_argument("--one", nargs=2, metavar=("PRESET", "VARIANT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(run_one(*args.one, args.repeats)))
        return
    rows = []
    print(f"{'preset':<11} {'variant':<11} {'p50 ms':>8} {'p90 ms':>8} {'peak MB':>9} {'speed-up':>9}")
    for preset in args.presets:
        plain = None
        for variant in ("plain", "engineered"):
            cmd = [sys.executable, __file__, "--one", preset, variant, "--repeats", str(args.repeats)]
            done = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
            if done.returncode != 0:
                print(f"{preset} {variant}: failed\n{done.stderr[-2000:]}")
                continue
            row = json.loads(done.stdout.strip().splitlines()[-1])
            rows.append(row)
            speed = ""
            if variant == "plain":
                plain = row
            elif plain is not None:
                row["speedup_vs_plain"] = round(plain["ms_per_predict_p50"] / row["ms_per_predict_p50"], 2)
                speed = f"{row['speedup_vs_plain']:.2f}x"
            print(f"{preset:<11} {variant:<11} {row['ms_per_predict_p50']:>8.1f} "
                  f"{row['ms_per_predict_p90']:>8.1f} {row['peak_memory_mb']:>9.0f} {speed:>9}")
    result = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                          "python": platform.python_version()}, "batch": 1, "runs": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
