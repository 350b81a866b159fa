"""ms per ``Policy.predict`` at batch 1 with 10 denoising steps: old code vs new, same run.

For each preset two worker processes build the same freshly initialized model (latency does
not depend on training) and the same inputs (C+2 camera frames at 640x480, center-cropped and
resized inside ``predict``):

- ``old``: the code of a baseline commit (``--baseline-ref``, extracted with ``git archive``,
  or ``--baseline-src`` pointing at a checkout's ``src``);
- ``new``: this checkout, plus ablation rows that switch one change back off:
  ``new, no frame tokens`` (``Policy(frame_tokens=0)``: every frame of every history
  encoded; what keeping the tokens of frames seen in earlier calls buys), ``new, U-Net plan`` (the denoiser's GEMM route without the workspace: what the workspace
  buys), ``new, reference sampler`` (``unet.forward`` + ``DDPMScheduler.step``: what the
  GEMM route, the workspace and the precomputed DDPM step buy together), ``new, 1x1 convs
  as convs`` (what the EfficientNet 1x1 convs as GEMMs buy) and ``new, no encoder prep``
  (what ``prepare_for_inference`` buys); with ``--compile`` also ``new, compiled encoders``
  (``Policy(compile=True)``, compiled during the warm-up; its compile time is reported).

``--frames`` picks the histories: ``rolling`` (default; a control loop: each call's history
is the last one shifted by one new camera frame), ``fixed`` (the same frames every call) or
``fresh`` (all new frames every call: no frame token is ever reused). The frames come from a
pool of 128 random 640x480 images; the goal image is the same every call.

The parent interleaves the variants in rounds (each round runs ``--per-round`` calls of every
variant, in rotated order), so load from other processes hits all of them alike; p50/p90 are
over all calls. It also checks that old and new return the same embedding, distance and
actions for seed 0 (max abs differences in the JSON). Prints a table and writes JSON.

    python benchmarks/inference.py [--presets cpu-tiny cpu-small paper-27m] [--out ...]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common import machine, write_result  # benchmarks/ is the script's folder

ROOT = Path(__file__).resolve().parents[1]
BASELINE_REF = "e6c7175"
NEW_VARIANTS = ("new", "new, no frame tokens", "new, U-Net plan", "new, reference sampler",
                "new, 1x1 convs as convs", "new, no encoder prep")
COMPILED = "new, compiled encoders"
POOL = 128  # camera frames the histories walk: more than Policy keeps tokens of (64)


def make_policy(preset: str, folder: Path, device: str, prepare: bool = True,
                pointwise: bool = True, compile: bool = False, frame_tokens: bool = True):
    """A Policy around a freshly initialized model (seed 0: the same weights in old and new)."""
    import torch

    from xembody.data.normalization import compute_stats
    from xembody.data.registry import get_spec
    from xembody.deploy import policy as policy_module
    from xembody.models.config import get_preset
    from xembody.models.policy_model import PolicyModel

    torch.manual_seed(0)
    model = PolicyModel(get_preset(preset))
    actions = np.random.default_rng(0).normal(0, 0.01, (100, 7))
    spec = get_spec("bridge")
    datasets = {"bridge": policy_module.TrainedDataset(0, spec, compute_stats("bridge", [actions]))}
    options = {}
    if compile:
        options["compile"] = True
    if not frame_tokens:
        options["frame_tokens"] = 0
    with contextlib.ExitStack() as patches:
        if not prepare and hasattr(policy_module, "prepare_for_inference"):
            patches.enter_context(_patched(policy_module, "prepare_for_inference", lambda m: m))
        if not pointwise:
            from xembody.models import encoders

            patches.enter_context(_patched(encoders, "_is_pointwise", lambda conv: False))
        return policy_module.Policy(model.to(device), datasets, torch.device(device), folder,
                                    **options)


@contextlib.contextmanager
def _patched(owner, name: str, value):
    real = getattr(owner, name)
    setattr(owner, name, value)
    try:
        yield
    finally:
        setattr(owner, name, real)


def _without_workspace(sample):
    """``DiffusionHead.sample`` with the workspace route switched off for its calls only: the
    fast sampler then runs on the U-Net plan."""
    from xembody.models import diffusion

    def run(*args, **kwargs):
        applies = diffusion.workspace_applies
        diffusion.workspace_applies = lambda z: False
        try:
            return sample(*args, **kwargs)
        finally:
            diffusion.workspace_applies = applies

    return run


def worker(preset: str, side: str, threads: int | None, compile: bool = False,
           frames: str = "rolling") -> None:
    """Serve timing requests on stdin/stdout: ``VARIANT\\tN`` -> a JSON list of N seconds."""
    import functools

    import torch

    if threads:
        torch.set_num_threads(threads)
    device = "cuda" if torch.cuda.is_available() else "cpu"
    variants = ("old",) if side == "old" else NEW_VARIANTS + ((COMPILED,) if compile else ())
    folder = Path(tempfile.gettempdir())
    policies = {}
    for v in variants:
        p = make_policy(preset, folder, device, prepare=v != "new, no encoder prep",
                        pointwise=v != "new, 1x1 convs as convs", compile=v == COMPILED,
                        frame_tokens=v != "new, no frame tokens")
        if v == "new, reference sampler":
            p.model.sample_actions = functools.partial(p.model.sample_actions, impl="reference")
        if v == "new, U-Net plan":
            p.model.action_head.sample = _without_workspace(p.model.action_head.sample)
        policies[v] = p
    c = policies[variants[0]].config
    rng = np.random.default_rng(0)
    # A pool of camera frames; every variant walks it on its own (see --frames).
    pool = rng.integers(0, 255, (POOL, 480, 640, 3), dtype=np.uint8)
    goal = rng.integers(0, 255, (1, 480, 640, 3), dtype=np.uint8)
    calls = dict.fromkeys(variants, 0)

    def history(v: str) -> np.ndarray:
        i = calls[v]
        if frames == "fixed":
            start = 0
        elif frames == "rolling":
            start = i
        else:  # fresh: a whole new history every call
            start = i * c.num_frames
        calls[v] += 1
        return pool[[(start + j) % POOL for j in range(c.num_frames)]][None]

    def call(v: str, obs: np.ndarray):
        out = policies[v].predict(obs, goal, dataset="bridge", num_samples=1, seed=0)
        if device == "cuda":
            torch.cuda.synchronize()
        return out

    first, warmup_s = {}, {}
    for v in variants:
        t0 = time.perf_counter()
        out = call(v, history(v))  # warm-up (and, compiled, the compile)
        warmup_s[v] = round(time.perf_counter() - t0, 1)
        first[v] = {"actions": out.actions.tolist(), "distance": out.distance.tolist(),
                    "embedding": out.embedding.tolist()}
    print(json.dumps({"outputs": first, "warmup_s": warmup_s,
                      "threads": torch.get_num_threads(), "device": device,
                      "device_name": torch.cuda.get_device_name() if device == "cuda" else "cpu",
                      "steps": c.diffusion_iters}), flush=True)
    for line in sys.stdin:
        v, n = line.rstrip("\n").split("\t")
        times = []
        for _ in range(int(n)):
            obs = history(v)
            t0 = time.perf_counter()
            call(v, obs)
            times.append(time.perf_counter() - t0)
        peak = (torch.cuda.max_memory_allocated() / 2**20 if device == "cuda"
                else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
        print(json.dumps({"times": times, "peak_mb": peak}), flush=True)


def baseline_src(args: argparse.Namespace) -> Path:
    if args.baseline_src:
        return args.baseline_src
    out = Path(tempfile.mkdtemp(prefix="xembody-baseline-"))
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.baseline_ref, "src"],
                             check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    return out / "src"


def start(preset: str, side: str, src: Path, threads: int | None, compile: bool = False,
          frames: str = "rolling") -> tuple[subprocess.Popen, dict]:
    env = os.environ.copy()
    env["PYTHONPATH"] = str(src)
    cmd = [sys.executable, __file__, "--worker", preset, side, "--frames", frames]
    if threads:
        cmd += ["--threads", str(threads)]
    if compile and side == "new":
        cmd.append("--compile")
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
                            cwd=tempfile.gettempdir())  # so the old side cannot import ./src
    line = proc.stdout.readline()
    if not line:
        raise RuntimeError(f"{preset} {side}: worker failed to start (see its stderr)")
    return proc, json.loads(line)


def ask(proc: subprocess.Popen, variant: str, n: int) -> dict:
    proc.stdin.write(f"{variant}\t{n}\n")
    proc.stdin.flush()
    return json.loads(proc.stdout.readline())


def max_diff(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--presets", nargs="+", default=["cpu-tiny", "cpu-small", "paper-27m"])
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--per-round", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None,
                        help="torch intra-op threads in the workers (default: torch's)")
    parser.add_argument("--ablations", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--frames", choices=("rolling", "fixed", "fresh"), default="rolling",
                        help="the history of each call: one new camera frame after the last "
                             "call's (a control loop), the same frames every call, or all new")
    parser.add_argument("--compile", action="store_true",
                        help="also time Policy(compile=True) (compiles in the warm-up: minutes)")
    parser.add_argument("--baseline-ref", default=BASELINE_REF)
    parser.add_argument("--baseline-src", type=Path, default=None,
                        help="the old code's src/ (default: git archive of --baseline-ref)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/inference.json")
    parser.add_argument("--worker", nargs=2, metavar=("PRESET", "SIDE"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(*args.worker, args.threads, args.compile, args.frames)
        return
    old_src = baseline_src(args)
    variants = ["old", *(NEW_VARIANTS if args.ablations else NEW_VARIANTS[:1]),
                *((COMPILED,) if args.compile else ())]
    rows = []
    print(f"{'preset':<10} {'variant':<28} {'p50 ms':>8} {'p90 ms':>8} {'peak MB':>8} {'vs old':>7}")
    for preset in args.presets:
        old, old_info = start(preset, "old", old_src, args.threads, frames=args.frames)
        new, new_info = start(preset, "new", ROOT / "src", args.threads, args.compile, args.frames)
        procs = {"old": old, **{v: new for v in (*NEW_VARIANTS, COMPILED)}}
        times: dict[str, list[float]] = {v: [] for v in variants}
        peak: dict[str, float] = {}
        for r in range(args.rounds):
            for j in range(len(variants)):
                v = variants[(r + j) % len(variants)]  # rotate who goes first
                reply = ask(procs[v], v, args.per_round)
                times[v] += reply["times"]
                peak["old" if v == "old" else "new"] = reply["peak_mb"]
        for p in (old, new):
            p.stdin.close()
            p.wait()
        ref = old_info["outputs"]["old"]
        p50_old = 1000 * float(np.median(times["old"]))
        for v in variants:
            t = 1000 * np.asarray(times[v])
            out = (old_info if v == "old" else new_info)["outputs"][v]
            row = {"preset": preset, "variant": v, "calls": len(t),
                   "ms_per_predict_p50": round(float(np.median(t)), 2),
                   "ms_per_predict_p90": round(float(np.percentile(t, 90)), 2),
                   "speedup_vs_old": round(p50_old / float(np.median(t)), 2),
                   "peak_memory_mb": round(peak["old" if v == "old" else "new"], 1),
                   "max_abs_diff_vs_old": {k: max_diff(out[k], ref[k])
                                           for k in ("actions", "distance", "embedding")},
                   "warmup_s": (old_info if v == "old" else new_info)["warmup_s"][v],
                   "threads": new_info["threads"], "device": new_info["device_name"],
                   "denoising_steps": new_info["steps"]}
            rows.append(row)
            print(f"{preset:<10} {v:<28} {row['ms_per_predict_p50']:>8.1f} "
                  f"{row['ms_per_predict_p90']:>8.1f} {row['peak_memory_mb']:>8.0f} "
                  f"{row['speedup_vs_old']:>6.2f}x", flush=True)
        diffs = rows[-len(variants) + 1]["max_abs_diff_vs_old"]  # the "new" row
        print(f"{'':<10} new vs old, seed 0: max |diff| " +
              ", ".join(f"{k} {d:.1e}" for k, d in diffs.items()), flush=True)
    write_result(args.out, {"machine": machine(), "batch": 1, "num_samples": 1,
                            "frames": args.frames, "baseline_ref": args.baseline_ref,
                            "rounds": args.rounds, "per_round": args.per_round, "runs": rows})


if __name__ == "__main__":
    main()
