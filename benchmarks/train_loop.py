"""Samples/s the optimizer consumes in the whole ``xembody train`` loop, data included, on the demo mixture.

Records a small version of ``make demo``'s mixture (``xembody.demo``: the WidowX reaching as
RLDS, the LoCoBot indoor runs as GNM, the car as BDD100K video) into a folder, writes the
demo's own mixture and training configs for it (cpu-small, batch 64, wrist-only views), then
runs, each in a fresh process, one after another in this run:

- ``loop, frame cache, W workers``: ``xembody.train.loop.train`` with ``data.frame_cache=true``
  (the cache built before timing) and W DataLoader workers;
- ``loop, decoding, W workers``: the same loop reading and decoding frames from the files
  (``data.frame_cache=false``); W=1 is the demo's setting;
- ``today's loop`` (with ``--old-src``, e.g. ``git archive e6c7175 src``, the code the
  throughput issue was filed against): that code's loop with the training config that code's
  demo writes (its model and sampling settings, e.g. four noise draws per sample), on the same
  recording, its default data path;
- ``upper bound``: the same loop fed ONE in-memory batch over and over (its loader replaced):
  everything of a step except getting samples; ``model-only step``: forward, backward, clip,
  AdamW on that batch (``benchmarks/train_step.py``'s loop), without EMA, noise draws or logging;
- ``glibc malloc defaults``: the frame-cache loop (0 workers) and the model-only step with
  ``keep_freed_memory=false`` (:mod:`xembody.cpu_malloc` not applied), the baseline of that
  setting in the same run.

``--set KEY=VALUE`` changes every run's training config, e.g. the navigation recipe of
docs/training.md (place goals need ``--runs-per-route 4``)::

    python benchmarks/train_loop.py --runs-per-route 4 --workers 0 --old-src OLD/src \
        --set data.sampling.navigation_place_goal_prob=0.5 \
        --set data.sampling.augment.domains=navigation --set data.sampling.augment.goal_shift_px=4 \
        --set data.sampling.augment.brightness=0.3 --out benchmarks/results/train_loop_nav.json

Each loop runs ``--warmup`` steps, then ``--steps`` timed steps; the figures are the loop's own
``perf/samples_per_s`` and ``perf/data_wait_fraction`` over the timed window (the share of
wall time spent in ``next(loader)``). ``--repeat`` runs the whole list again to show the noise.
Prints a table and writes ``benchmarks/results/train_loop.json``.

    python benchmarks/train_loop.py [--data DIR] [--old-src /path/to/old/src] [--repeat 2]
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

ROOT = Path(__file__).resolve().parents[1]


def record(data: Path, reach: int, nav: int, car: int, runs_per_route: int = 1):
    """Record the mixture (skipping datasets already there) and write the demo's configs;
    returns the training config, the mixture's datasets and the demo plan. ``runs_per_route`` > 1 records
    the LoCoBot runs as groups driving one route each (with ``places.json``), which place
    goals need."""
    from xembody import demo
    from xembody.sim.navigation.record import record_gnm_dataset

    plan = demo.DemoPlan(reach_episodes=reach, nav_trajectories=nav, car_clips=car,
                         train_steps=100, batch_size=64, eval_episodes=0, nav_eval_episodes=0,
                         workers=1)
    if runs_per_route > 1 and not (data / "data" / "sim_locobot_indoor").exists():
        size = (plan.image_size, plan.image_size)
        record_gnm_dataset("locobot", "indoor", nav, data / "data", image_size=size,
                           excursion_rate=plan.nav_excursion_rate,
                           runs_per_route=runs_per_route, progress=False)
    datasets = demo._record(plan, data / "data")
    return demo._configs(plan, data, datasets), datasets, plan


# Run under the old code's PYTHONPATH: that code's own demo configs for the same recording
# (argv: out folder, datasets JSON, steps, batch), printed as the training config's path.
OLD_CONFIGS = """
import dataclasses, json, sys
from pathlib import Path
from xembody import demo
fields = {f.name for f in dataclasses.fields(demo.DemoPlan)}
sizes = dict(reach_episodes=0, nav_trajectories=0, car_clips=0, train_steps=int(sys.argv[3]),
             batch_size=int(sys.argv[4]), eval_episodes=0, nav_eval_episodes=0, workers=1)
plan = demo.DemoPlan(**{k: v for k, v in sizes.items() if k in fields})
print(demo._configs(plan, Path(sys.argv[1]), json.loads(sys.argv[2])))
"""


def old_config(data: Path, datasets: list[dict], plan, old_src: Path) -> Path:
    """The demo's training config as the old code wrote it (its model and sampling settings),
    reading this run's recording, at ``plan``'s steps and batch: today's loop is that code
    with that config."""
    out = data / "old"
    out.mkdir(exist_ok=True)
    if not (out / "data").exists():
        (out / "data").symlink_to(data / "data")
    done = subprocess.run([sys.executable, "-c", OLD_CONFIGS, str(out), json.dumps(datasets),
                           str(plan.train_steps), str(plan.batch_size)],
                          capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(old_src)})
    if done.returncode != 0:
        raise SystemExit(f"--old-src {old_src}: could not write its demo configs\n{done.stderr[-2000:]}")
    return Path(done.stdout.strip().splitlines()[-1])


def overrides(args, variant: dict) -> list[str]:
    steps = args.warmup + args.steps
    out = [f"steps={steps}", f"log_every={args.steps}", f"out_dir={variant['out']}",
           "val_every=0", "ckpt_every=0", "val_samples=8", f"optim.warmup_steps={steps}",
           f"preset={variant.get('preset', 'cpu-small')}"]
    if variant.get("workers") is not None:
        out.append(f"data.num_workers={variant['workers']}")
    if variant.get("cache") is not None:
        out.append(f"data.frame_cache={'true' if variant['cache'] else 'false'}")
    if variant.get("compile"):
        out.append("compile=true")
    if variant.get("malloc_defaults"):
        out.append("keep_freed_memory=false")
    return out + list(args.set or [])


def run_loop(args, variant: dict) -> dict:
    """In this (child) process: one training run; returns its last window's figures."""
    import torch

    from xembody.train import loop
    from xembody.train.config import TrainConfig

    config = TrainConfig.from_file(args.config, overrides(args, variant))
    if variant["kind"] == "upper":
        real = loop.make_loader

        def one_batch_loader(mixture, batch_size, **kwargs):
            # Only the training stream repeats: validation (after the last step) also calls
            # loop.make_loader and iterates its loader to the end; an endless one hung it.
            if kwargs.get("split", "train") != "train":
                return real(mixture, batch_size, **kwargs)
            loader, sampler = real(mixture, batch_size, **{**kwargs, "num_workers": 0})
            batch = next(iter(loader))

            class Repeat:
                def __iter__(self):
                    while True:
                        yield {k: v.clone() for k, v in batch.items()}

            return Repeat(), sampler

        loop.make_loader = one_batch_loader
    if variant.get("cache"):  # built before timing, as `xembody data cache build` would
        from xembody.data.mixture import Mixture, MixtureConfig

        mixture = Mixture(MixtureConfig.from_file(config.mixture_path()), config.sampling_config())
        t0 = time.perf_counter()
        mixture.use_frame_cache(build=True, progress=False)
        build_s = time.perf_counter() - t0
    else:
        build_s = None
    t0 = time.perf_counter()
    profile = None
    if args.profile:
        from torch.profiler import ProfilerActivity
        from torch.profiler import profile as torch_profile

        with torch_profile(activities=[ProfilerActivity.CPU]) as prof:
            result = loop.train(config, progress=False)
        profile = prof.key_averages().table(sort_by="cpu_time_total", row_limit=12,
                                            max_name_column_width=48)
    else:
        result = loop.train(config, progress=False)
    wall = time.perf_counter() - t0
    m = result["metrics"]
    return {"samples_per_s": round(m["perf/samples_per_s"], 1),
            "data_wait": round(m["perf/data_wait_fraction"], 4),
            "steps_per_s": round(m["perf/samples_per_s"] / config.batch_size, 2),
            "run_s": round(wall, 1), "cache_open_or_build_s": None if build_s is None else round(build_s, 1),
            "threads": torch.get_num_threads(),
            "peak_rss_mb_main": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
            "peak_rss_mb_children": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024),
            **({"profile": profile} if profile else {})}


def run_model_only(args, variant: dict) -> dict:
    """Forward/backward/clip/AdamW of the configured model on one real batch (train_step.py)."""
    import torch

    from xembody.cpu_malloc import keep_freed_memory
    from xembody.data.loader import make_loader
    from xembody.data.mixture import Mixture, MixtureConfig
    from xembody.models.policy_model import PolicyModel
    from xembody.train.config import TrainConfig

    config = TrainConfig.from_file(args.config, overrides(args, variant))
    if config.keep_freed_memory:  # as the loop's runtime does on the CPU
        keep_freed_memory()
    mixture = Mixture(MixtureConfig.from_file(config.mixture_path()), config.sampling_config())
    loader, _ = make_loader(mixture, config.batch_size, seed=0, num_workers=0)
    batch = next(iter(loader))
    torch.manual_seed(0)
    model = PolicyModel(config.model_config())
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4)
    forward = torch.compile(model) if variant.get("compile") else model

    def step():
        loss = forward(batch)["loss"]
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)

    for _ in range(args.warmup):
        step()
    t0 = time.perf_counter()
    for _ in range(args.steps):
        step()
    elapsed = time.perf_counter() - t0
    sps = config.batch_size * args.steps / elapsed
    return {"samples_per_s": round(sps, 1), "data_wait": 0.0,
            "steps_per_s": round(sps / config.batch_size, 2), "threads": torch.get_num_threads(),
            "peak_rss_mb_main": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)}


def variants(args) -> list[dict]:
    out = []
    for preset in args.presets:
        tag = "" if args.presets == ["cpu-small"] else f"{preset}: "
        p = {"preset": preset}
        if args.old_src:
            # the old code's demo setting (it knows no num_workers "auto")
            out.append({"name": f"{tag}today's loop (--old-src, demo config)", "kind": "loop",
                        "old": True, "workers": 1, **p})
        for w in args.workers:
            out.append({"name": f"{tag}loop, decoding, {w} workers", "kind": "loop",
                        "cache": False, "workers": w, **p})
        for w in args.workers:
            out.append({"name": f"{tag}loop, frame cache, {w} workers", "kind": "loop",
                        "cache": True, "workers": w, **p})
        out.append({"name": f"{tag}loop, frame cache, 0 workers, glibc malloc defaults",
                    "kind": "loop", "cache": True, "workers": 0, "malloc_defaults": True, **p})
        out.append({"name": f"{tag}upper bound: loop on one in-memory batch", "kind": "upper",
                    "cache": False, "workers": 0, **p})
        out.append({"name": f"{tag}model-only step (in-memory batch)", "kind": "model", **p})
        out.append({"name": f"{tag}model-only step, glibc malloc defaults", "kind": "model",
                    "malloc_defaults": True, **p})
        if args.compile:
            out.append({"name": f"{tag}loop, frame cache, 0 workers, compiled", "kind": "loop",
                        "cache": True, "workers": 0, "compile": True, **p})
            out.append({"name": f"{tag}model-only step, compiled", "kind": "model",
                        "compile": True, **p})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, help="folder for the recording (reused if there); "
                                                   "default a temporary folder")
    parser.add_argument("--reach", type=int, default=60, help="WidowX reaching episodes")
    parser.add_argument("--nav", type=int, default=24, help="LoCoBot trajectories")
    parser.add_argument("--car", type=int, default=4, help="car clips (BDD100K video)")
    parser.add_argument("--steps", type=int, default=30, help="timed optimizer steps per run")
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--old-src", type=Path, help="src/ folder of the code to compare against "
                                                     "(today's loop), e.g. a git worktree")
    parser.add_argument("--repeat", type=int, default=1, help="run the list this many times")
    parser.add_argument("--profile", action="store_true",
                        help="run the loops under torch.profiler and print its top entries "
                             "(the profiler slows them: take the figures from a run without it)")
    parser.add_argument("--presets", nargs="+", default=["cpu-small"],
                        help="model presets (the demo's is cpu-small)")
    parser.add_argument("--compile", action="store_true",
                        help="also run the cached loop and the model-only step with torch.compile")
    parser.add_argument("--only", nargs="+", help="run only the variants whose name has one of these")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help="a training-config override for every run (repeatable), e.g. "
                             "--set data.sampling.navigation_place_goal_prob=0.5")
    parser.add_argument("--runs-per-route", type=int, default=1,
                        help="record the LoCoBot trajectories in groups of this many runs "
                             "of one route (for place goals; default 1, the demo's)")
    parser.add_argument("--timeout", type=float, default=1800,
                        help="seconds a variant may run before it counts as failed")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/train_loop.json")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--config", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        variant = json.loads(args.child)
        fn = run_model_only if variant["kind"] == "model" else run_loop
        print("RESULT " + json.dumps(fn(args, variant)), flush=True)
        return

    data = args.data or Path(tempfile.mkdtemp(prefix="xembody-train-loop-"))
    os.environ.setdefault("XEMBODY_CACHE_DIR", str(data / "cache"))
    t0 = time.perf_counter()
    config, datasets, plan = record(data, args.reach, args.nav, args.car, args.runs_per_route)
    config_old = old_config(data, datasets, plan, args.old_src) if args.old_src else None
    print(f"recording and configs in {data} ({time.perf_counter() - t0:.0f} s); cache "
          f"{os.environ['XEMBODY_CACHE_DIR']}", flush=True)
    rows = []
    header = f"{'run':<52} {'samples/s':>10} {'steps/s':>8} {'data wait':>10} {'peak RSS MB':>12}"
    for repeat in range(args.repeat):
        print(f"\n-- pass {repeat + 1}/{args.repeat}\n{header}", flush=True)
        for variant in variants(args):
            if args.only and not any(s in variant["name"] for s in args.only):
                continue
            variant = {**variant, "out": str(data / "runs" / f"r{repeat}-{len(rows)}")}
            env = dict(os.environ)
            if variant.get("old"):
                env["PYTHONPATH"] = str(args.old_src)
            run_config = config_old if variant.get("old") else config
            cmd = [sys.executable, __file__, "--child", json.dumps(variant), "--config", str(run_config),
                   "--steps", str(args.steps), "--warmup", str(args.warmup)]
            if args.profile and variant["kind"] != "model":
                cmd.append("--profile")
            for override in args.set or []:
                cmd += ["--set", override]
            try:
                done = subprocess.run(cmd, capture_output=True, text=True, env=env,
                                      timeout=args.timeout)
            except subprocess.TimeoutExpired as exc:
                tail = (exc.stderr or b"")[-3000:]
                tail = tail.decode(errors="replace") if isinstance(tail, bytes) else tail
                print(f"{variant['name']}: no result within --timeout {args.timeout:.0f} s\n{tail}",
                      flush=True)
                continue
            lines = [x for x in done.stdout.splitlines() if x.startswith("RESULT ")]
            if done.returncode != 0 or not lines:
                print(f"{variant['name']}: failed\n{done.stderr[-3000:]}", flush=True)
                continue
            row = {"pass": repeat + 1, "run": variant["name"], **json.loads(lines[-1][7:])}
            rows.append(row)
            rss = row["peak_rss_mb_main"] + row.get("peak_rss_mb_children", 0)
            print(f"{row['run']:<52} {row['samples_per_s']:>10.1f} {row['steps_per_s']:>8.2f} "
                  f"{100 * row['data_wait']:>9.1f}% {rss:>12}", flush=True)
            if row.get("profile"):
                print(row["profile"], flush=True)
    result = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                          "python": platform.python_version()},
              "setup": {"reach_episodes": args.reach, "nav_trajectories": args.nav,
                        "car_clips": args.car, "steps": args.steps, "warmup": args.warmup,
                        "config": str(config), "old_src": str(args.old_src) if args.old_src else None,
                        "old_config": str(config_old) if config_old else None,
                        "runs_per_route": args.runs_per_route, "set": args.set or []},
              "runs": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
