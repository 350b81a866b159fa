"""Policy-server latency: p50/p99 per request and requests/s, 1 and 8 concurrent clients.

For each checkpoint (by default freshly initialized cpu-tiny and cpu-small checkpoints; speed
does not depend on training) the same run measures:

- ``in-process``: ``Policy.predict`` on one history + goal in a loop (the baseline: no
  network, no serialization), and
- ``server xN``: N robots (threads with a ``PolicyClient`` each) sending ``act`` requests with a
  camera frame and a goal image to a local ``PolicyServer`` over websockets, each waiting for
  its reply before sending the next frame. Concurrent requests are batched by the server; the
  mean batch size is reported.

The difference between ``in-process`` and ``server x1`` is the server's overhead (msgpack,
websocket, event loop, thread hand-off). Prints a table and writes JSON.

    python benchmarks/serve_latency.py [--out benchmarks/results/serve_latency.json]
        [--checkpoint DIR ...] [--requests 100] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch

from xembody.deploy.client import PolicyClient
from xembody.deploy.policy import Policy
from xembody.deploy.server import PolicyServer, ServerConfig
from xembody.testing import write_untrained_checkpoint


def stats(latencies_s: list[float], wall_s: float) -> dict[str, float]:
    ms = np.asarray(latencies_s) * 1e3
    return {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)),
            "mean_ms": float(ms.mean()), "requests_per_s": len(ms) / wall_s,
            "requests": len(ms)}


def camera(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    return rng.integers(0, 256, (h, w, 3), dtype=np.uint8)


def bench_in_process(policy: Policy, dataset: str, requests: int, h: int, w: int) -> dict:
    rng = np.random.default_rng(0)
    history = np.stack([camera(rng, h, w) for _ in range(policy.config.num_frames)])[None]
    goal = camera(rng, h, w)[None]
    for _ in range(3):  # warm-up: first calls allocate and pick kernels
        policy.predict(history, goal, dataset=dataset)
    latencies = []
    start = time.perf_counter()
    for _ in range(requests):
        t0 = time.perf_counter()
        policy.predict(history, goal, dataset=dataset)
        latencies.append(time.perf_counter() - t0)
    return stats(latencies, time.perf_counter() - start)


def bench_server(policy: Policy, dataset: str, clients: int, requests: int, h: int,
                 w: int) -> dict:
    server = PolicyServer(policy, ServerConfig(port=0, max_batch=max(16, clients)))

    def robot(seed: int) -> list[float]:
        rng = np.random.default_rng(seed)
        frames = [camera(rng, h, w) for _ in range(8)]
        goal = camera(rng, h, w)
        out = []
        with PolicyClient(url) as client:
            for i in range(3):
                client.act(frames[i], goal, dataset=dataset)
            for i in range(requests):
                t0 = time.perf_counter()
                client.act(frames[i % len(frames)], goal, dataset=dataset)
                out.append(time.perf_counter() - t0)
        return out

    with server.running() as url, ThreadPoolExecutor(clients) as pool:
        start = time.perf_counter()
        per_client = list(pool.map(robot, range(clients)))
        wall = time.perf_counter() - start
    result = stats([t for lat in per_client for t in lat], wall)
    result["mean_batch"] = float(np.mean(server.batch_sizes))
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", type=Path, action="append",
                        help="checkpoint(s) to serve (default: untrained cpu-tiny and cpu-small)")
    parser.add_argument("--dataset", default="go_stanford", help="dataset asked for")
    parser.add_argument("--requests", type=int, default=100, help="requests per client")
    parser.add_argument("--clients", type=int, nargs="+", default=[1, 8])
    parser.add_argument("--image", default="240x320", help="camera HxW sent by the robots")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/serve_latency.json"))
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    h, w = (int(x) for x in args.image.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        checkpoints = args.checkpoint or [
            write_untrained_checkpoint(Path(tmp) / preset, preset) for preset in
            ("cpu-tiny", "cpu-small")]
        rows = []
        for ckpt in checkpoints:
            policy = Policy.from_pretrained(ckpt, device=args.device)
            name = json.loads((policy.checkpoint / "config.json").read_text()).get("preset", "?")
            runs = {"in-process": bench_in_process(policy, args.dataset, args.requests, h, w)}
            for n in args.clients:
                runs[f"server x{n}"] = bench_server(policy, args.dataset, n, args.requests, h, w)
            for mode, result in runs.items():
                rows.append({"checkpoint": str(ckpt), "preset": name, "mode": mode, **result})

    print(f"{'preset':<10} {'mode':<11} {'p50 ms':>8} {'p99 ms':>8} {'req/s':>8} {'batch':>6}")
    for r in rows:
        batch = f"{r['mean_batch']:.2f}" if "mean_batch" in r else "-"
        print(f"{r['preset']:<10} {r['mode']:<11} {r['p50_ms']:8.2f} {r['p99_ms']:8.2f} "
              f"{r['requests_per_s']:8.1f} {batch:>6}")
    report = {"machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                          "torch": torch.__version__, "threads": args.threads,
                          "device": args.device,
                          "load_average": list(os.getloadavg())},
              "image": [h, w], "dataset": args.dataset, "requests_per_client": args.requests,
              "results": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = args.out.with_name(f".{args.out.name}.tmp")
    tmp_out.write_text(json.dumps(report, indent=1))
    os.replace(tmp_out, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
